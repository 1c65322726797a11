"""The reaction delay: one delay line for one driver and for a batch of them.

:class:`DelayLine` ``push(x)`` returns what was pushed ``steps`` pushes ago; while fewer have
been pushed since the last :meth:`DelayLine.reset`, the first value pushed (a driver that has
just appeared acts on its first perception). ``x`` is an array or a tuple of arrays; a batch
keeps its sub-environments on an axis, and :meth:`DelayLine.fill_rows` restarts some of them
(the vector env's autoreset), which gives each row exactly the single-driver semantics.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _copy(x: Any) -> Any:
    return tuple(np.array(m, copy=True) for m in x) if isinstance(x, tuple) else \
        np.array(x, copy=True)


class DelayLine:
    """A fixed delay of ``steps`` pushes (ring buffer of ``steps + 1`` entries). ``copy=False``
    stores pushed arrays as they are, for callers that never modify them after pushing."""

    def __init__(self, steps: int, copy: bool = True) -> None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"delay steps must be an integer >= 0, got {steps!r}")
        self.steps = steps
        self.copy = copy
        self._buf: list[Any] = []
        self._head = 0

    def reset(self) -> None:
        """Forget the history: the next push fills it."""
        self._buf = []
        self._head = 0

    def push(self, x: Any) -> Any:
        """Store ``x`` (copied) and return the value pushed ``steps`` pushes ago."""
        if self.copy:
            x = _copy(x)
        if not self._buf:
            self._buf = [x] + [_copy(x) for _ in range(self.steps)]
        self._buf[self._head] = x
        self._head = (self._head + 1) % (self.steps + 1)  # now the oldest entry
        return self._buf[self._head]

    def fill_rows(self, rows: np.ndarray, x: tuple[np.ndarray, ...], axis: int = 1) -> None:
        """Restart batch rows ``rows`` (indices along ``axis`` of every array of ``x``): their
        whole history becomes their value in ``x``, as after a :meth:`reset` and a push."""
        index = (slice(None),) * axis + (rows,)
        for slot in self._buf:
            for dst, src in zip(slot, x, strict=True):
                dst[index] = src[index]

    def fill(self, mask: np.ndarray, x: np.ndarray) -> None:
        """Restart the entries ``mask`` (a boolean array over the leading axes of ``x``, one
        array): their whole history becomes their value in ``x``, so that the next :meth:`push`
        of ``x`` returns it for them (a driver that has just appeared acts on its first
        perception). Before the first push there is no history to fill."""
        for slot in self._buf:
            slot[mask] = x[mask]
