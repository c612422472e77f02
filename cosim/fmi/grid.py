"""The communication points of a run: the one rule the master, the direct loop and the studies share.

From ``start`` to ``stop`` with the step ``h`` [s]: ``t_k = start + k*h`` for ``k < n`` (a product,
not a running sum, so no rounding accumulates over the steps) and ``t_n = stop`` exactly. Every step
is ``h`` but the last, ``stop - t_(n-1)``, which is shorter when ``h`` does not divide ``stop - start``
(``--step 0.6 --stop-time 1``: steps 0.6 and 0.4; the FMUs allow variable steps). When ``h`` divides
the span to rounding (``|start + n*h - stop| <= 4*eps*(|start| + |stop|)``, ``eps`` the float
epsilon: the error of the product and of the decimal inputs), every step is ``h``, so a fixed-step run
is exactly the uniform-grid run; only the last point is reported as ``stop``.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass

MAX_STEPS = 2**53  # beyond it k*h no longer gives distinct points (the float mantissa)


def resolution(start: float, stop: float) -> float:
    """[s] The time resolution of a run from ``start`` to ``stop``: ``4*eps*(|start| + |stop|)``, 4 ulps
    of its times (the rounding of ``start + k*h`` and of decimal inputs); a step must exceed it."""
    return 4.0 * sys.float_info.epsilon * (abs(start) + abs(stop))


@dataclass(frozen=True)
class Grid:
    """``n`` steps from ``start`` to ``stop``: ``h`` each but the last, ``last`` (``0 < last <= h``)."""

    start: float
    stop: float
    h: float
    n: int
    last: float

    @classmethod
    def of(cls, start: float, stop: float, h: float) -> Grid:
        """The grid of ``[start, stop]`` with step ``h``; ``ValueError`` (one line, the values and the
        limit) if it has no step or more than :data:`MAX_STEPS`."""
        span = stop - start
        ratio = span / h if math.isfinite(span) and math.isfinite(h) and h > 0.0 else math.nan
        if not 0.0 < ratio < MAX_STEPS:
            raise ValueError(f"stop time {stop!r} with step {h!r} s from {start!r} gives {ratio:.3g} steps "
                             f"(must be a finite stop time after the start and fewer than 2**53 steps)")
        tol = resolution(start, stop)
        if not tol < h:  # start + h would round to start, or the grid's rounding would exceed a step
            raise ValueError(f"step {h!r} s is below the time resolution of a run from {start!r} to {stop!r} s "
                             f"(must be more than {tol:.3g} s, 4 ulps of the times: the steps would not advance "
                             f"time exactly)")
        n = round(ratio)
        if n >= 1 and abs(start + n * h - stop) <= tol:
            return cls(start, stop, h, n, h)
        full = math.floor(ratio)  # steps of h that end before stop (adjusted for the rounding of ratio)
        while full > 0 and start + full * h >= stop - tol:
            full -= 1
        while start + (full + 1) * h < stop - tol:
            full += 1
        return cls(start, stop, h, full + 1, stop - (start + full * h))

    def time(self, k: int) -> float:
        """``t_k`` [s]: ``start + k*h``, and ``stop`` for ``k = n``."""
        return self.stop if k == self.n else self.start + k * self.h

    def size(self, k: int) -> float:
        """The size [s] of step ``k`` (from ``t_k`` to ``t_k+1``)."""
        return self.last if k == self.n - 1 else self.h
