"""The figures of the report: one PNG per figure of the paper (4-9, the Br remark), the consistency
plot of claims 1 and 3 and the adaptation-rate sweep."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .criteria import AMPLITUDES, NM, POOR_FACTOR, PresetResult, Run


def draw_figures(p: PresetResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...files.plot import save_png

    paths = []
    name = p.preset
    r = p.runs

    def save(fig, stem: str) -> None:
        path = out / f"{stem}_{name}.png"
        fig.tight_layout()
        save_png(fig, path, dpi=110)
        paths.append(path)

    # Figures 4 and 5: responses.
    for fig_no, amp_nm, keys in ((4, 25, ("pi_25", "ff_25", "aff_25")),
                                 (5, 400, ("pi_retuned_400", "ff_400", "aff_400", "pi125_400"))):
        fig, ax = plt.subplots(figsize=(8, 4.8))
        ref = r[keys[0]].rows
        ax.plot(ref["time"], ref["x_ref"] * NM, "k--", lw=1.4, label="desired path")
        styles: tuple[dict[str, Any], ...] = (dict(color="C0", lw=1.3), dict(color="C1", lw=2.8, alpha=0.6),
                                              dict(color="C2", lw=1.3), dict(color="0.45", lw=1.0, ls=":"))
        for key, style in zip(keys, styles, strict=False):
            run = r[key]
            ax.plot(run.rows["time"], _clip(run.rows["x"], amp_nm * 1e-9) * NM, **style,
                    label=run.label + (" [diverged]" if run.metrics.diverged else ""))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("nut displacement [nm]")
        ax.set_title(f"Figure {fig_no}: responses to a maximum desired displacement of {amp_nm} nm, preset {name}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        _limit(ax, ref["x_ref"] * NM)
        save(fig, f"fig{fig_no}")

    # Figures 6-9 and Br: tracking error, nominal vs poor model.
    specs = [(6, "Kr", 25), (7, "Kr", 400), (8, "theta0", 25), (9, "theta0", 400)]
    for fig_no, par, amp_nm in specs:
        fig, ax = plt.subplots(figsize=(8, 4))
        _error_panel(ax, r[f"aff_{amp_nm}"], r[f"aff_{par}70_{amp_nm}"], par, amp_nm)
        ax.set_title(f"Figure {fig_no}: PI+AFF tracking error, poor {par} model "
                     f"(maximum displacement {amp_nm} nm), preset {name}", fontsize=10)
        save(fig, f"fig{fig_no}")
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5))
    for ax, amp_nm in zip(axes, (25, 400), strict=True):
        _error_panel(ax, r[f"aff_{amp_nm}"], r[f"aff_Br70_{amp_nm}"], "Br", amp_nm)
        ax.set_title(f"PI+AFF tracking error, poor Br model (maximum displacement {amp_nm} nm), preset {name}",
                     fontsize=10)
    save(fig, "fig_br")

    # Consistency (claims 1 and 3): responses normalized by the amplitude.
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (title, k25, k400) in zip(axes, (("PI, Kc = 125 (same gains)", "pi_25", "pi125_400"),
                                             ("PI+AFF, Kc = 125", "aff_25", "aff_400")), strict=True):
        ref = r[k25].rows
        ax.plot(ref["time"], ref["x_ref"] / np.max(ref["x_ref"]), "k--", lw=1.2, label="desired path")
        for key, color, amp_nm in ((k25, "C0", 25), (k400, "C3", 400)):
            rows = r[key].rows
            ax.plot(rows["time"], _clip(rows["x"], amp_nm * 1e-9) / (amp_nm * 1e-9), color=color, lw=1.1,
                    label=f"{amp_nm} nm" + (" [diverged]" if r[key].metrics.diverged else ""))
        ax.set_title(f"{title}, preset {name}", fontsize=10)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_ylim(-0.6, 1.6)
    axes[0].set_ylabel("nut displacement / amplitude")
    save(fig, "fig_consistency")

    # Rate sweep.
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for amp, color, y_div, marker in zip(AMPLITUDES, ("C0", "C3"), (1e3, 3e3), ("x", "+"), strict=True):
        pts = [s for s in p.sweep if s.amplitude == amp]
        ok = [s for s in pts if not s.metrics.diverged]
        bad = [s for s in pts if s.metrics.diverged]
        ax.loglog([s.rate for s in ok], [100 * s.metrics.nrms for s in ok], "o-", color=color,
                  label=f"{amp * NM:g} nm")
        if bad:
            ax.loglog([s.rate for s in bad], [y_div] * len(bad), marker, color=color, ms=10,
                      mew=2, label=f"{amp * NM:g} nm diverged (drawn at {y_div:g} %)")
    ax.axvline(p.rate, color="k", lw=1, ls="--", label=f"chosen rate {p.rate:.3g}")
    if p.rate_divergent is not None:
        ax.axvline(p.rate_divergent, color="C3", lw=1, ls=":", label=f"first divergence {p.rate_divergent:.3g}")
    ax.set_xlabel("adaptation rate (multiplier of adaptation_gains)")
    ax.set_ylabel("RMS tracking error [% of amplitude]")
    ax.set_title(f"PI+AFF adaptation-rate sweep, preset {name}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "sweep")
    return paths


def _clip(y: np.ndarray, amplitude: float) -> np.ndarray:
    """``y`` with the values of a diverged run beyond 100 x amplitude blanked (so the axes stay usable)."""
    with np.errstate(all="ignore"):
        return np.where(np.abs(y) < 100 * abs(amplitude), y, np.nan)


def _limit(ax, ref_nm: np.ndarray) -> None:
    top = float(np.max(ref_nm))
    lo, hi = ax.get_ylim()
    ax.set_ylim(max(lo, -0.6 * top), min(hi, 1.8 * top))


def _error_panel(ax, nominal: Run, poor: Run, par: str, amp_nm: int) -> None:
    amp = amp_nm * 1e-9
    ax.plot(nominal.rows["time"], _clip(nominal.rows["error"], amp) * NM, "C0", lw=1.1,
            label="nominal (design) plant")
    ax.plot(poor.rows["time"], _clip(poor.rows["error"], amp) * NM, "C3", lw=1.0, alpha=0.85,
            label=f"plant {par} at {100 * POOR_FACTOR:g} %" + (" [diverged]" if poor.metrics.diverged else ""))
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tracking error [nm]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
