"""Figures drawn like the paper's: nut displacement in nm against time, and the tracking error."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend is chosen first)
import numpy as np  # noqa: E402

NM = 1e9


def plot_run(rows: np.ndarray, path: Path, title: str) -> None:
    """Reference and response [nm] above, tracking error ``x_ref - x`` [nm] below, stick shaded."""
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), height_ratios=(2, 1))
    t = rows["time"]
    top.plot(t, rows["x_ref"] * NM, "k--", lw=1.2, label="desired path")
    top.plot(t, rows["x"] * NM, "C0", lw=1.2, label="nut displacement")
    _shade_slip(top, t, rows["sticking"])
    top.set_ylabel("nut displacement [nm]")
    top.legend(loc="upper right")
    top.set_title(title)
    bottom.plot(t, rows["error"] * NM, "C3", lw=1.0)
    bottom.axhline(0.0, color="0.6", lw=0.6)
    bottom.set_ylabel("tracking error [nm]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _shade_slip(ax, t: np.ndarray, sticking: np.ndarray) -> None:
    """Shade the intervals in slip (macrodynamics)."""
    slip = sticking < 0.5
    if not slip.any():
        return
    edges = np.flatnonzero(np.diff(slip.astype(int)))
    starts = [0] if slip[0] else []
    starts += [i + 1 for i in edges if slip[i + 1]]
    ends = [i for i in edges if slip[i]] + ([len(t) - 1] if slip[-1] else [])
    for k, (a, b) in enumerate(zip(starts, ends)):
        ax.axvspan(t[a], t[b], color="C1", alpha=0.15, lw=0, label="slip" if k == 0 else None)
