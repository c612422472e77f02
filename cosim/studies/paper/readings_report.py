"""Issue 14: ``ballscrew paper --readings``: screen every reading of :mod:`.readings` on a local Dask
cluster, confirm the best ones through the FMUs, and write ``readings.md``, ``readings.csv`` and
``readings_fig4_fig5.png`` (the best reading's Figures 4 and 5 beside ``dual-mode``'s), each atomically
(:func:`...files.atomic.replacing`)."""
from __future__ import annotations

import csv
import io
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ...files.atomic import replacing
from ...fmi.interrupt import interrupt_flag
from . import readings_criteria as rc
from .readings import (
    AFF_RATE,
    COMMANDS,
    CONFIRM_STEPS,
    FF_COEFFICIENTS,
    INTEGRAL_FORMS,
    KR_VALUES,
    SCREEN_STEP,
    THETA0_VALUES,
    Job,
    Reading,
    Screened,
    confirm,
    deviation,
    grid,
    run_job,
    screen,
)

CONFIRM_TOP = 2  # readings confirmed through the FMUs
FIT_MIN = 5  # statements a reading must meet to become the paper-fit preset
TABLE_ROWS = 15  # rows of the table in readings.md (the CSV has them all)
#: ``dual-mode`` as a reading: Table 1 with Kr = 160 and theta0 = 0.1 mrad, the project's defaults.
DUAL_MODE = Reading(160.0, 1e-4, "written", "rise-return", 1.0, "micro")
DUAL_MODE_KC = 125.0  # today's Figure 4/5 PI gain (the paper's)


@dataclass
class ReadingsResult:
    screened: list[Screened]
    confirmed: dict[Reading, dict]
    seconds: float
    screen_seconds: float
    paths: list[Path]


def dask_mapper(client):
    def mapper(jobs: Sequence[Job]) -> list:
        return client.gather(client.map(run_job, list(jobs), pure=False)) if jobs else []
    return mapper


def run_readings(out: Path, plant, controller, workers: int | None = None,
                 readings: Sequence[Reading] | None = None) -> ReadingsResult:
    """Screen ``readings`` (default: :func:`grid`) on a local cluster of ``workers``, confirm the best
    :data:`CONFIRM_TOP` with the FMUs (open files ``plant``, ``controller``) and write the outputs."""
    from distributed import Client

    from ...loop.reference_loop import run_direct
    from ..sweep import local_cluster

    t0 = time.perf_counter()
    readings = list(readings or grid())
    cluster = local_cluster(workers)
    try:
        with Client(cluster) as client:
            screened = screen(readings, SCREEN_STEP, dask_mapper(client))
    finally:
        cluster.close()
    t_screen = time.perf_counter() - t0
    with interrupt_flag() as interrupted:  # the FMUs run in this process: Ctrl-C waits for a safe point
        confirmed = {}
        for s in screened[:CONFIRM_TOP]:
            confirmed[s.reading] = confirm(s, plant, controller)
            if interrupted.is_set():
                raise KeyboardInterrupt
    best = screened[0]
    h = CONFIRM_STEPS[-1]
    dual = {key: _rows(run_direct(Job(DUAL_MODE, key, DUAL_MODE_KC if key.startswith("pi_") else rc.fixed_gain(key), h)
                                  .scenario()))
            for key in ("pi_25", "ff_25", "aff_25", "pi_400", "ff_400", "aff_400")}
    out = Path(out)
    paths = [out / "readings.md", out / "readings.csv", out / "readings_fig4_fig5.png"]
    _write_figure(paths[2], best, confirmed[best.reading][h][1], dual)
    with replacing(paths[1]) as tmp:
        tmp.write_text(render_csv(screened))
    result = ReadingsResult(screened, confirmed, time.perf_counter() - t0, t_screen, paths)
    with replacing(paths[0]) as tmp:
        tmp.write_text(render_markdown(result))
    return result


def _rows(out):
    return {"time": out[:, 0], "x_ref": out[:, 1], "x": out[:, 2]}


# ---------------------------------------------------------------------------------------------------
# Table


def _cell(v: rc.Verdict) -> str:
    return f"{'pass' if v.holds else 'fail'}: {v.value}"


def render_csv(screened: Sequence[Screened]) -> str:
    """One row per reading, sorted by statements met: the reading, the S1 gain and S1..S7."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["rank", "met", "Kr", "theta0", "eq6", "profile", "time_scale", "ff", "kc_pi",
                *(f"S{n}" for n in rc.STATEMENTS)])
    for i, s in enumerate(screened, 1):
        r = s.reading
        w.writerow([i, s.met, repr(r.Kr), repr(r.theta0), r.integral, r.profile, repr(r.time_scale), r.ff,
                    repr(s.kc_pi), *(_cell(v) for v in s.verdicts)])
    return buf.getvalue()


def parse_csv(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


def never_together(screened: Sequence[Screened]) -> list[tuple[int, int]]:
    """Pairs of statements that no reading meets together."""
    held = [{v.number for v in s.verdicts if v.holds} for s in screened]
    return [(a, b) for a, b in itertools.combinations(rc.STATEMENTS, 2) if not any({a, b} <= h for h in held)]


def never_met(screened: Sequence[Screened]) -> list[int]:
    return [n for n in rc.STATEMENTS if not any(v.holds for s in screened for v in s.verdicts if v.number == n)]


def render_markdown(res: ReadingsResult) -> str:
    s = res.screened
    best = s[0]
    lines = ["# Which reading of the paper reproduces its own numbers? (issue 14)", "",
             f"{len(s)} readings screened on the `model` classes (`run_direct`, the loop the FMU co-simulation "
             f"equals exactly) at h = {SCREEN_STEP:g} s on a local Dask cluster in {res.screen_seconds:.0f} s; "
             f"the best {len(res.confirmed)} confirmed through the FMUs at h = "
             f"{', '.join(f'{h:g}' for h in CONFIRM_STEPS)} s. Total {res.seconds:.0f} s.", "",
             "## Criteria (fixed in `cosim/paper/readings_criteria.py` before the runs)", ""]
    lines += [f"- {t}" for t in rc.criteria_text()]
    lines += [f"- Rise time: 10-90 % of the maximum desired displacement; nRMS = RMS error / amplitude; "
              f"a run diverged if it raised, is not finite or |error| > {rc.DIVERGENCE_FACTOR:g} x amplitude.",
              f"- PI+AFF: adaptation gains `adaptation_gains(design, amplitude, {AFF_RATE:.3g})` (the rate the "
              f"paper report's rule gives `dual-mode`).", "",
              "## Readings", "",
              f"- Kr [N.m/rad]: {', '.join(f'{v:g}' for v in KR_VALUES)}; theta0 [rad]: "
              f"{', '.join(f'{v:g}' for v in THETA0_VALUES)}; the rest of Table 1 as printed.",
              f"- Eq. 6: {' / '.join(INTEGRAL_FORMS)}. The textbook form `Kc*(e + (1/tau)*int e)` is the written "
              f"controller `Kc*e + (1/tau')*int e` with `tau' = tau/Kc` (tested), so no controller change.",
              f"- Command: {', '.join(f'{p} {t:g} s' for p, t in COMMANDS)} (rise-hold-return: rise, hold "
              f"{_hold():g} s, return; every run goes on {1:g} s after the command ends).",
              f"- Eq. 14: {' / '.join(FF_COEFFICIENTS)} coefficients.", "",
              f"## Table (top {TABLE_ROWS} of {len(s)}; all in `readings.csv`)", "",
              "| rank | met | Kr | theta0 | Eq. 6 | command | Eq. 14 | " + " | ".join(f"S{n}" for n in rc.STATEMENTS)
              + " |", "|" + " --- |" * (7 + len(rc.STATEMENTS))]
    for i, x in enumerate(s[:TABLE_ROWS], 1):
        r = x.reading
        lines.append(f"| {i} | {x.met} | {r.Kr:g} | {r.theta0:g} | {r.integral} | {r.profile} {r.time_scale:g} s | "
                     f"{r.ff} | " + " | ".join(_cell(v) for v in x.verdicts) + " |")
    lines += ["", "## Confirmation through the FMUs", ""]
    for reading, by_step in res.confirmed.items():
        screened = next(x for x in s if x.reading == reading)
        lines.append(f"- {reading.name} (S1 gain {screened.kc_pi:.4g}):")
        for h, (runs, _, verdicts) in by_step.items():
            met = sum(v.holds for v in verdicts)
            same = [v.holds for v in verdicts] == [v.holds for v in screened.verdicts]
            held = ", ".join(f"S{v.number}" for v in verdicts if v.holds) or "none"
            lines.append(f"  - h = {h:g} s: {met} met ({held}); "
                         f"verdicts {'equal to' if same else 'DIFFER from'} the screening; largest relative "
                         f"deviation of nRMS and rise times from the screening {deviation(runs, screened.runs):.3g}")
        steps = list(by_step)
        lines.append(f"  - convergence: h = {steps[-2]:g} vs {steps[-1]:g} s: largest relative deviation "
                     f"{deviation(by_step[steps[-2]][0], by_step[steps[-1]][0]):.3g}")
    together = never_together(s)
    lines += ["", "## Conclusion", ""]
    if best.met >= FIT_MIN:
        lines.append(f"The reading {best.reading.name} meets {best.met} of the 7 statements: it is the "
                     f"`paper-fit` preset.")
    else:
        closest = [x for x in s if x.met == best.met]
        lines.append(f"No reading meets {FIT_MIN} or more of the 7 statements: the best meet {best.met} "
                     f"({len(closest)} readings), so there is no `paper-fit` preset. Closest readings: "
                     + "; ".join(f"{x.reading.name} ({', '.join(f'S{v.number}' for v in x.verdicts if v.holds)})"
                                 for x in closest[:5]) + ".")
    lines.append(f"Statements no reading meets: {', '.join(f'S{n}' for n in never_met(s)) or 'none'}. "
                 f"Pairs no reading meets together: {', '.join(f'S{a}+S{b}' for a, b in together) or 'none'}.")
    lines += ["", "![Figures 4 and 5: best reading and dual-mode](readings_fig4_fig5.png)", ""]
    return "\n".join(lines)


def _hold() -> float:
    from ....model.trajectories import HOLD
    return HOLD


# ---------------------------------------------------------------------------------------------------
# Figure


def _write_figure(path: Path, best: Screened, rows: dict, dual: dict) -> None:
    """Figures 4 (25 nm) and 5 (400 nm): PI, PI+FF, PI+AFF of the best reading (FMU runs) and of
    ``dual-mode`` (PI at Kc = 125 at both amplitudes)."""
    from ...files.plot import plt, save_png

    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
    columns = ((f"best reading: {best.reading.name}\nPI Kc = {best.kc_pi:.3g}", rows),
               (f"dual-mode (today): PI Kc = {DUAL_MODE_KC:g}", dual))
    for col, (title, data) in enumerate(columns):
        for row, amp_nm in enumerate((25, 400)):
            ax = axes[row, col]
            ref = data[f"pi_{amp_nm}"]
            ax.plot(ref["time"], ref["x_ref"] * 1e9, "k--", lw=1.3, label="desired path")
            for key, label, color in (("pi", "PI", "C0"), ("ff", "PI+FF", "C1"), ("aff", "PI+AFF", "C2")):
                r = data[f"{key}_{amp_nm}"]
                x = r["x"] * 1e9
                ax.plot(r["time"], [v if math.isfinite(v) and abs(v) < 100 * amp_nm else math.nan for v in x],
                        color=color, lw=1.2, label=label)
            ax.set_title(f"Figure {4 + row}, {amp_nm} nm - {title}", fontsize=9)
            ax.set_xlabel("time [s]")
            ax.set_ylabel("nut displacement [nm]")
            ax.set_ylim(-0.5 * amp_nm, 1.8 * amp_nm)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    save_png(fig, path, dpi=100)
