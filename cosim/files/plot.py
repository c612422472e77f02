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

#: Most axes of :func:`plot_table` (a taller figure would exceed the 65,536-pixel limit of matplotlib's Agg).
MAX_AXES = 20

__all__ = ["MAX_AXES", "plot_table", "plt", "save_png"]


def save_png(fig: Figure, path: Path, dpi: int = 120) -> None:
    """Write ``fig`` as a PNG at exactly ``path`` (matplotlib appends ``.png`` to a name without an
    extension), whole or not at all (:func:`~.atomic.replacing`), and close it."""
    try:
        with replacing(path) as temporary:
            fig.savefig(temporary, dpi=dpi, format="png")
    finally:
        plt.close(fig)


def plot_table(data: np.ndarray, path: Path, title: str) -> None:
    """The numeric columns of a table (``time`` first) against time, one axis each, at most
    :data:`MAX_AXES` (the first ones, the title says how many are left out); Integer, Enumeration and
    Boolean columns as steps held from each point, String columns left out."""
    names = [n for n in (data.dtype.names or ())[1:] if data.dtype[n].kind != "O"]
    shown = names[:MAX_AXES]
    fig, axes = plt.subplots(max(len(shown), 1), 1, sharex=True, squeeze=False,
                             figsize=(8, 1.0 + 1.6 * max(len(shown), 1)))
    t = data["time"]
    for ax, name in zip(axes[:, 0], shown, strict=False):
        if data.dtype[name].kind == "f":
            ax.plot(t, data[name], "C0", lw=1.0)
        else:
            ax.step(t, data[name].astype(float), "C1", where="post", lw=1.0)
        ax.set_ylabel(name, rotation=0, ha="right", va="center")
        ax.grid(True, alpha=0.3)
    left_out = len(names) - len(shown)
    axes[0, 0].set_title(title + (f" ({left_out} more columns not shown)" if left_out else "")
                         + ("" if names else " (no numeric column recorded)"))
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    save_png(fig, path)
