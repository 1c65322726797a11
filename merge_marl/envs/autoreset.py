"""The vector envs' autoreset modes (Gymnasium's ``AutoresetMode``): ``NEXT_STEP``, the 1.x
default, and ``SAME_STEP``, what Stable-Baselines3 expects."""

from __future__ import annotations

from gymnasium.vector import AutoresetMode


def check_autoreset_mode(autoreset_mode: AutoresetMode | str) -> AutoresetMode:
    """``NEXT_STEP`` or ``SAME_STEP`` (the enum, its value or its lower-case name), or a
    ValueError naming the valid ones."""
    modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    names = {k: m for m in modes for k in (m, m.value, m.name.lower())}
    mode = names.get(autoreset_mode) if isinstance(autoreset_mode, str | AutoresetMode) \
        else None
    if mode is None:
        raise ValueError(f"autoreset_mode must be one of {[m.value for m in modes]}, "
                         f"got {autoreset_mode!r}")
    return mode
