"""A guard for Numba's on-disk cache (``@njit(cache=True)``).

Numba keys a cached function by its own source file's timestamp only. A compiled function that
calls (and inlines) a compiled function of another module keeps its cached machine code when
only the callee's file changes: the caller then runs the old callee (``envs.step_kernel`` calls
``sim.kernels`` and ``sim.rewards``; ``sim.idm`` calls ``games``). This guard keeps one stamp of
every package source file (relative path, size, modification time); when the stamp differs from
the last one, it deletes the package's Numba cache files before anything compiled is loaded.
Called once, from ``merge_marl/__init__.py``; an unwritable package directory (an installed,
read-only package: its sources do not change) is left alone.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
STAMP = PACKAGE / "__pycache__" / "numba-sources.stamp"


def sources_stamp(package: Path = PACKAGE) -> str:
    """One line per ``.py`` file under ``package``: its relative path, size and mtime (ns)."""
    lines = []
    for path in sorted(package.rglob("*.py")):
        st = path.stat()
        lines.append(f"{path.relative_to(package).as_posix()} {st.st_size} {st.st_mtime_ns}")
    return "\n".join(lines) + "\n"


def cache_files(package: Path = PACKAGE) -> list[Path]:
    """The Numba cache files (index ``.nbi``, data ``.nbc``) in the package's ``__pycache__``."""
    return [p for pattern in ("*.nbi", "*.nbc") for p in package.rglob(f"__pycache__/{pattern}")]


def refresh(package: Path = PACKAGE, stamp: Path | None = None) -> bool:
    """Delete the package's Numba cache files if any source changed since the last stamp (or
    there is none); return whether it did. Never raises on file-system errors."""
    stamp = stamp or package / "__pycache__" / STAMP.name
    try:
        now = sources_stamp(package)
        if stamp.is_file() and stamp.read_text() == now:
            return False
        for path in cache_files(package):
            path.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(now)
        tmp.replace(stamp)  # atomic: a concurrent import reads the old stamp or the new one
        return True
    except OSError:
        return False
