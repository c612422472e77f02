"""Figures drawn like the paper's: nut displacement in nm against time, and the tracking error (labels
and display scales from the signal table of :mod:`..model.system`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from ...model.system import SIGNAL
from ..files.plot import plt, save_png


def plot_run(rows: np.ndarray, path: Path, title: str) -> None:
    """Reference and response [nm] above, tracking error ``x_ref - x`` [nm] below, stick shaded."""
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), height_ratios=(2, 1))
    time, x_ref, x, error = (SIGNAL[name] for name in ("time", "x_ref", "x", "error"))
    t = rows[time.name]
    top.plot(t, rows[x_ref.name] * x_ref.scale, "k--", lw=1.2, label=x_ref.label)
    top.plot(t, rows[x.name] * x.scale, "C0", lw=1.2, label=x.label)
    _shade_slip(top, t, rows["sticking"])
    top.set_ylabel(x.axis_label)
    top.legend(loc="upper right")
    top.set_title(title)
    bottom.plot(t, rows[error.name] * error.scale, "C3", lw=1.0)
    bottom.axhline(0.0, color="0.6", lw=0.6)
    bottom.set_ylabel(error.axis_label)
    bottom.set_xlabel(time.axis_label)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save_png(fig, path)


def _shade_slip(ax: Axes, t: np.ndarray, sticking: np.ndarray) -> None:
    """Shade the intervals in slip (macrodynamics)."""
    slip = sticking < 0.5
    if not slip.any():
        return
    edges = np.flatnonzero(np.diff(slip.astype(int)))
    starts = [0] if slip[0] else []
    starts += [i + 1 for i in edges if slip[i + 1]]
    ends = [i for i in edges if slip[i]] + ([len(t) - 1] if slip[-1] else [])
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        ax.axvspan(t[a], t[b], color="C1", alpha=0.15, lw=0, label="slip" if k == 0 else None)
