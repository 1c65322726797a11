"""Provenance of results: the code's git commit and the machine it ran on."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def git_commit() -> str | None:
    """The commit of the checkout this package runs from, or ``None`` (not a git checkout)."""
    here = Path(__file__).resolve().parent
    try:
        res = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    out = res.stdout.strip()
    return out if res.returncode == 0 and len(out) == 40 else None


def machine_info() -> dict[str, Any]:
    """CPU model, core count, Python version and platform of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "implementation": sys.implementation.name, "platform": platform.platform()}


def library_versions(distributions: Sequence[str]) -> dict[str, str]:
    """Python's and merge-marl's versions (the package's own ``__version__``: an editable
    install's metadata can lag it) and each installed distribution's in ``distributions``
    (``importlib.metadata``; "not installed" for a missing one): what a training run records."""
    from importlib.metadata import PackageNotFoundError, version

    import merge_marl

    out = {"python": platform.python_version(), "merge-marl": merge_marl.__version__}
    for dist in distributions:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "not installed"
    return out
