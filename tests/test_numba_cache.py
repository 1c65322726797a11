"""The Numba cache guard (merge_marl._numba_cache): a changed source file clears the cache files,
an unchanged tree keeps them."""

from __future__ import annotations

import os

from merge_marl import _numba_cache


def _tree(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    return pkg


def _cache(pkg):
    for name in ("b.f-1.py311.nbi", "b.f-1.py311.1.nbc"):
        (pkg / "sub" / "__pycache__" / name).write_bytes(b"compiled")


def test_a_changed_source_clears_the_cache_and_an_unchanged_one_keeps_it(tmp_path):
    pkg = _tree(tmp_path)
    _cache(pkg)
    assert _numba_cache.refresh(pkg)  # no stamp yet: the cache may be stale, cleared
    assert _numba_cache.cache_files(pkg) == []
    _cache(pkg)
    assert not _numba_cache.refresh(pkg)  # nothing changed: kept
    assert len(_numba_cache.cache_files(pkg)) == 2
    st = (pkg / "a.py").stat()  # a callee's module changes (same size, later mtime)
    os.utime(pkg / "a.py", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert _numba_cache.refresh(pkg)
    assert _numba_cache.cache_files(pkg) == []
    (pkg / "c.py").write_text("z = 3\n")  # a new module counts too
    _cache(pkg)
    assert _numba_cache.refresh(pkg) and _numba_cache.cache_files(pkg) == []


def test_the_package_itself_is_stamped():
    assert "sim/kernels.py" in _numba_cache.sources_stamp()
    assert _numba_cache.STAMP.is_file()  # importing merge_marl wrote it
