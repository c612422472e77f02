"""Figures drawn like the paper's: nut displacement in nm against time, and the tracking error (labels
and display scales from the signal table of :mod:`..model.system`)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend is chosen first)
import numpy as np  # noqa: E402

from ...model.system import SIGNAL  # noqa: E402

from ..files.atomic import replacing  # noqa: E402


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


def save_png(fig, path: Path, dpi: int = 120) -> None:
    """Write ``fig`` as a PNG at exactly ``path`` (matplotlib would append ``.png`` to a name without
    an extension: ``--plot out`` wrote ``out.png`` and reported ``out``), whole or not at all, and close
    it."""
    try:
        with replacing(path) as temporary:
            fig.savefig(temporary, dpi=dpi, format="png")
    finally:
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


#: Largest magnitude plotted as it is: matplotlib's axis limits and ticks take differences and margins
#: of the data range, which overflow near the largest double (1.8e308: "arange: cannot compute length").
PLOT_RANGE = 1e300


def _in_range(values: np.ndarray) -> tuple[np.ndarray, str]:
    """``values`` divided by ``10**k`` and the label suffix saying so (`` [x 1e308]``) if their finite
    magnitudes exceed :data:`PLOT_RANGE`, else unchanged and ``""``."""
    finite = np.abs(values[np.isfinite(values)])
    largest = float(finite.max()) if finite.size else 0.0
    if largest <= PLOT_RANGE:
        return values, ""
    k = int(np.floor(np.log10(largest)))
    return values / 10.0**k, f" [x 1e{k}]"


#: Most axes of :func:`plot_table` (a taller figure would exceed the 65,536-pixel limit of matplotlib's Agg).
MAX_AXES = 20


def plot_table(data: np.ndarray, path: Path, title: str) -> None:
    """The numeric columns of a run's table (``time`` and ``inst.var`` fields) against time, one axis
    each, at most :data:`MAX_AXES` (the first ones, the title says how many are left out); Integer,
    Enumeration and Boolean columns as steps held from each point, String columns left out."""
    names = [n for n in data.dtype.names[1:] if data.dtype[n] != object]
    shown = names[:MAX_AXES]
    fig, axes = plt.subplots(max(len(shown), 1), 1, sharex=True, squeeze=False,
                             figsize=(8, 1.0 + 1.6 * max(len(shown), 1)))
    t, t_unit = _in_range(data["time"])
    for ax, name in zip(axes[:, 0], shown):
        values, unit = _in_range(data[name].astype(float))
        if data.dtype[name].kind == "f":
            ax.plot(t, values, "C0", lw=1.0)
        else:
            ax.step(t, values, "C1", where="post", lw=1.0)
        ax.set_ylabel(name + unit, rotation=0, ha="right", va="center")
        ax.grid(True, alpha=0.3)
    left_out = len(names) - len(shown)
    axes[0, 0].set_title(title + (f" ({left_out} more columns not shown)" if left_out else "")
                         + ("" if names else " (no numeric column recorded)"))
    axes[-1, 0].set_xlabel(f"time [s]{t_unit}")
    fig.tight_layout()
    save_png(fig, path)
