"""Figures on disk: :func:`save_png` (every figure of the project is written by it) and
:func:`plot_table`, the numeric columns of any table against time. matplotlib's Agg backend is chosen
here, before ``pyplot`` is imported, so that no display is needed."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend is chosen first)
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .atomic import replacing  # noqa: E402

#: Largest magnitude plotted as it is: matplotlib's axis limits and ticks take differences and margins
#: of the data range, which overflow near the largest double (1.8e308: "arange: cannot compute length").
PLOT_RANGE = 1e300
#: Most axes of :func:`plot_table` (a taller figure would exceed the 65,536-pixel limit of matplotlib's Agg).
MAX_AXES = 20

__all__ = ["MAX_AXES", "PLOT_RANGE", "plot_table", "plt", "save_png"]


def save_png(fig: Figure, path: Path, dpi: int = 120) -> None:
    """Write ``fig`` as a PNG at exactly ``path`` (matplotlib appends ``.png`` to a name without an
    extension), whole or not at all (:func:`~.atomic.replacing`), and close it."""
    try:
        with replacing(path) as temporary:
            fig.savefig(temporary, dpi=dpi, format="png")
    finally:
        plt.close(fig)


def _in_range(values: np.ndarray) -> tuple[np.ndarray, str]:
    """``values`` divided by ``10**k`` and the label suffix saying so (`` [x 1e308]``) if their finite
    magnitudes exceed :data:`PLOT_RANGE`, else unchanged and ``""``."""
    finite = np.abs(values[np.isfinite(values)])
    largest = float(finite.max()) if finite.size else 0.0
    if largest <= PLOT_RANGE:
        return values, ""
    k = int(np.floor(np.log10(largest)))
    return values / 10.0**k, f" [x 1e{k}]"


def plot_table(data: np.ndarray, path: Path, title: str) -> None:
    """The numeric columns of a table (``time`` first) against time, one axis each, at most
    :data:`MAX_AXES` (the first ones, the title says how many are left out); Integer, Enumeration and
    Boolean columns as steps held from each point, String columns left out."""
    names = [n for n in (data.dtype.names or ())[1:] if data.dtype[n].kind != "O"]
    shown = names[:MAX_AXES]
    fig, axes = plt.subplots(max(len(shown), 1), 1, sharex=True, squeeze=False,
                             figsize=(8, 1.0 + 1.6 * max(len(shown), 1)))
    t, t_unit = _in_range(data["time"])
    for ax, name in zip(axes[:, 0], shown, strict=False):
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
