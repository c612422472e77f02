"""Reproduction of the paper's "Discussion of results": every experiment, through the FMUs.

:func:`run_paper` runs, for each preset named, every closed-loop experiment of the paper with the
plant and controller FMUs and the fmpy master (:func:`cosim.scenario.run_scenario`; one
:class:`~cosim.fmu.FmuFile` per FMU for the whole report), writes one PNG per figure, the CSV of every
run and ``report.md`` with the metrics and, for each of the four claims of ``NOTES.md``, a verdict
computed by the criteria fixed below (:data:`CRITERIA`: the thresholds suggested in the issue plus the
0.1 % equality floor, fixed before the reproduction was run and not tuned to make a claim hold). :func:`reproduce` returns the same as data (:class:`PaperResult`,
with the :class:`Claim` verdicts), which the tests assert on.

Experiments per preset (trajectory ``rise-return``, ``time_scale`` 1 s, stop time 4 s):

* PI (Kc = 125 N.m/rad, tau = 0.05, Eq. 6 as written) at 25 nm and at 400 nm (same gains; claim 1);
  PI re-tuned for 400 nm (Figure 5): the Kc of :data:`RETUNE_KC` with the smallest RMS error at 400 nm;
* PI+FF (Eq. 14 micro coefficients, Gamma = 0): Kc = 125 at 25 nm, Kc = 1800 at 400 nm;
* PI+AFF, Kc = 125, tau = 0.05 at both amplitudes, adaptation gains
  ``adaptation_gains(design, amplitude, rate)`` with the rate chosen by :func:`choose_rate` from the
  sweep over :data:`RATES` (at 25 and 400 nm);
* PI+AFF with the plant's Kr, theta0 or Br at 70 % of the design value, the controller at the design
  values (Figures 6-9 and the Br remark), at 25 and 400 nm.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from model.control import FFCoefficients, model_coefficients
from model.params import PRESETS, preset as get_preset

from .fmu import FmuFile
from .scenario import Scenario, adaptation_gains, metrics, run_scenario, write_csv

NM = 1e9
AMPLITUDES = (25e-9, 400e-9)  # [m] the paper's two trajectories
STOP_TIME = 4.0  # [s] the move takes 2 s; 2 s of hold show the settling
TIME_SCALE = 1.0  # [s] rise time of the rise-and-return move
KC_PAPER, TAU_PAPER, KC_FF_400 = 125.0, 0.05, 1800.0
#: Grid of the PI re-tuning for 400 nm (Figure 5): the Kc with the smallest RMS error wins.
RETUNE_KC = (125.0, 250.0, 500.0, 1000.0, 1800.0, 4000.0, 8000.0)
#: Adaptation-rate sweep: half-decades from 0.01 to 1e4 (multiplier of ``adaptation_gains``).
RATES = tuple(10.0 ** (k / 2) for k in range(-4, 9))
#: A run diverged if the master stopped it (FMU error, e.g. a non-finite torque), a value is not
#: finite, or the tracking error exceeds this multiple of the amplitude.
DIVERGENCE_FACTOR = 10.0
#: Margin of the rate rule: only rates at most 1/RATE_MARGIN of the smallest diverging rate qualify.
RATE_MARGIN = 10.0
POOR = ("Kr", "theta0", "Br")
POOR_FACTOR = 0.7
#: Normalized RMS errors (fraction of the amplitude) closer than this are "the same" (0.1 % of the
#: amplitude: 0.025 nm at 25 nm, far below anything visible in the paper's figures); it keeps the
#: ratio tests from deciding on differences of numerical noise when an error is almost zero.
EQUAL_FLOOR = 1e-3
RATIO_DIFFERENT = 2.0  # claim 1: the PI nRMS ratio 400/25 nm is > 2 or < 1/2
RATIO_CONSISTENT = 2.0  # claim 3: the PI+AFF nRMS ratio 400/25 nm lies in [1/2, 2]
FASTER_FACTOR = 0.5  # claim 2: PI+FF lag of the 90 % point at most half the PI's
OVERSHOOT_MIN = 0.01  # claim 2: overshoot > 1 % of the amplitude
POOR_CHANGE = 0.25  # claim 4: nRMS with a parameter at 70 % changes by < 25 % (or < EQUAL_FLOOR)
CSV_SPACING = 1e-3  # [s] row spacing of the CSVs of the figure runs (sweep and grid runs: 10x)

CRITERIA = {
    1: (f"nRMS = RMS error / amplitude of PI (Kc = {KC_PAPER:g}, tau = {TAU_PAPER:g}) at 400 nm and at 25 nm; "
        f"holds if the ratio R1 = nRMS(400)/nRMS(25) is > {RATIO_DIFFERENT:g} or < {1 / RATIO_DIFFERENT:g} "
        f"and the two differ by more than {100 * EQUAL_FLOOR:g} % of the amplitude"),
    2: (f"at each amplitude (PI+FF Kc = {KC_PAPER:g} at 25 nm, {KC_FF_400:g} at 400 nm, against the PI of "
        f"Figures 4 and 5: Kc = {KC_PAPER:g} at 25 nm, re-tuned at 400 nm): PI+FF reaches 90 % of the maximum "
        f"desired displacement with a lag behind the reference's own 90 % time of at most "
        f"{FASTER_FACTOR:g} x the PI's lag (or the PI never reaches it), and overshoots by more than "
        f"{100 * OVERSHOOT_MIN:g} % of the amplitude; holds if both amplitudes pass"),
    3: (f"PI+AFF (Kc = {KC_PAPER:g}, tau = {TAU_PAPER:g}) at both amplitudes, no run diverged; holds if "
        f"R3 = nRMS(400)/nRMS(25) lies in [{1 / RATIO_CONSISTENT:g}, {RATIO_CONSISTENT:g}] (or the two differ "
        f"by less than {100 * EQUAL_FLOOR:g} % of the amplitude) and |ln R3| < |ln R1| of the PI "
        f"(a ratio within the floor counts as ln R = 0)"),
    4: (f"PI+AFF with the plant's Kr, theta0, Br each at {100 * POOR_FACTOR:g} % (controller at the design "
        f"values), at 25 and 400 nm: holds if none diverged and every nRMS changes from the nominal by less "
        f"than {100 * POOR_CHANGE:g} % of the nominal value (or by less than {100 * EQUAL_FLOOR:g} % of the "
        f"amplitude)"),
}
CLAIM_TEXT = {
    1: "PI tuned on the 25 nm trajectory behaves very differently on the 400 nm one",
    2: "PI+FF responds much faster (rise time about 0.1 s) but overshoots at the turn",
    3: "PI+AFF with the same Kc = 125 and tau = 0.05 gives consistent responses at 25 nm and 400 nm",
    4: "with Kr, theta0 or Br at 70 % of the design value, the PI+AFF tracking error barely changes",
}
RATE_RULE = (f"r_div = the smallest rate of the sweep at which the run at 25 nm or at 400 nm diverges "
             f"(FMU error, non-finite value, or |error| > {DIVERGENCE_FACTOR:g} x amplitude); the candidates "
             f"are the rates <= r_div/{RATE_MARGIN:g} (one decade of margin; every rate if none diverges); the "
             f"rate is the candidate with the smallest max(nRMS(25 nm), nRMS(400 nm)), the smaller rate on a tie")

DIST = Path("dist")


# ---------------------------------------------------------------------------------------------------
# Data


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run; errors in metres, fractions of the amplitude in ``n*``."""

    rms: float
    max: float
    nrms: float
    nmax: float
    rise_time: float | None  # first time x >= 90 % of max x_ref, from the trajectory start [s]
    rise_time_ref: float  # the reference's own 90 % time [s]
    overshoot: float  # (max x - max x_ref) / amplitude
    peak: float  # max x / amplitude
    stick_fraction: float
    switches: int
    completed: bool
    diverged: bool
    final_w: tuple[float, float, float, float]

    @property
    def lag(self) -> float | None:
        return None if self.rise_time is None else self.rise_time - self.rise_time_ref


@dataclass
class Run:
    key: str
    label: str
    scenario: Scenario
    rows: np.ndarray
    error: str | None
    metrics: RunMetrics
    seconds: float


@dataclass(frozen=True)
class SweepPoint:
    rate: float
    amplitude: float
    metrics: RunMetrics
    error: str | None


@dataclass(frozen=True)
class Claim:
    number: int
    name: str
    preset: str
    holds: bool
    numbers: dict[str, float]
    criterion: str
    why: str = ""


@dataclass
class PresetResult:
    preset: str
    runs: dict[str, Run]
    sweep: list[SweepPoint]
    rate: float
    rate_divergent: float | None
    retune: list[tuple[float, RunMetrics]]
    kc_retuned: float
    claims: list[Claim]
    grid_runs: dict[str, Run] = field(default_factory=dict)  # sweep and re-tune runs by key
    figures: list[Path] = field(default_factory=list)
    seconds: float = 0.0


@dataclass
class PaperResult:
    presets: list[PresetResult]
    step: float
    out: Path
    report: Path
    seconds: float

    def claims(self) -> list[Claim]:
        return [c for p in self.presets for c in p.claims]


# ---------------------------------------------------------------------------------------------------
# Metrics


def run_metrics(rows: np.ndarray, amplitude: float, error: str | None) -> RunMetrics:
    amp = abs(amplitude)
    finite = len(rows) > 0 and all(np.all(np.isfinite(rows[n])) for n in rows.dtype.names)
    if len(rows):
        with np.errstate(all="ignore"):
            m = metrics(rows)
        rms, mx, stick, switches = m.rms_error, m.max_error, m.stick_fraction, m.switches
    else:
        rms = mx = math.inf
        stick, switches = 0.0, 0
    t, x, xr = rows["time"], rows["x"], rows["x_ref"]
    level = 0.9 * float(np.max(xr)) if len(rows) else math.inf
    rise = _first_time(t, x, level)
    rise_ref = _first_time(t, xr, level)
    overshoot = (float(np.max(x)) - float(np.max(xr))) / amp if len(rows) else math.nan
    peak = float(np.max(x)) / amp if len(rows) else math.nan
    diverged = error is not None or not finite or not (mx <= DIVERGENCE_FACTOR * amp)
    final_w = tuple(float(rows[f"w{i}"][-1]) for i in range(4)) if len(rows) else (math.nan,) * 4
    return RunMetrics(rms, mx, rms / amp, mx / amp, rise, rise_ref if rise_ref is not None else math.nan,
                      overshoot, peak, stick, switches, error is None, diverged, final_w)


def _first_time(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First time ``y >= level``, linearly interpolated between samples; ``None`` if never."""
    hit = np.flatnonzero(y >= level)
    if not len(hit):
        return None
    i = int(hit[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    return float(t[i - 1] + (t[i] - t[i - 1]) * (level - y0) / (y1 - y0))


# ---------------------------------------------------------------------------------------------------
# Rules


def choose_rate(sweep: list[SweepPoint]) -> tuple[float, float | None]:
    """The rate of :data:`RATE_RULE` and the smallest diverging rate (``None`` if none diverged)."""
    rates = sorted({p.rate for p in sweep})
    divergent = [r for r in rates if any(p.metrics.diverged for p in sweep if p.rate == r)]
    r_div = divergent[0] if divergent else None
    candidates = [r for r in rates if r_div is None or r <= r_div / RATE_MARGIN * (1 + 1e-9)]
    if not candidates:  # even the smallest rate diverges: take it, the report shows it
        return rates[0], r_div

    def worst(r: float) -> float:
        return max(p.metrics.nrms for p in sweep if p.rate == r)

    return min(candidates, key=lambda r: (worst(r), r)), r_div


def choose_kc(retune: list[tuple[float, RunMetrics]]) -> float:
    """The Kc of the grid with the smallest RMS error at 400 nm among the runs that did not diverge."""
    ok = [(m.nrms, kc) for kc, m in retune if not m.diverged]
    return min(ok)[1] if ok else KC_PAPER


def _same(a: float, b: float) -> bool:
    return abs(a - b) < EQUAL_FLOOR


def _log_ratio(a400: float, a25: float) -> float:
    if _same(a400, a25):
        return 0.0
    if a25 <= 0.0 or a400 <= 0.0:
        return math.inf
    return abs(math.log(a400 / a25))


def judge_claims(name: str, runs: dict[str, Run]) -> list[Claim]:
    """The four claims of NOTES.md for one preset, by :data:`CRITERIA`."""
    m = {k: r.metrics for k, r in runs.items()}
    claims = []

    # 1. PI with the same gains at 25 and 400 nm.
    p25, p400 = m["pi_25"], m["pi125_400"]
    r1 = p400.nrms / p25.nrms if p25.nrms > 0 else math.inf
    different = (r1 > RATIO_DIFFERENT or r1 < 1 / RATIO_DIFFERENT) and not _same(p400.nrms, p25.nrms)
    claims.append(Claim(1, CLAIM_TEXT[1], name, bool(different and not (p25.diverged or p400.diverged)),
                        {"nrms_pi_25": p25.nrms, "nrms_pi_400": p400.nrms, "R1": r1,
                         "nmax_pi_25": p25.nmax, "nmax_pi_400": p400.nmax, "peak_pi_25": p25.peak,
                         "peak_pi_400": p400.peak,
                         "shape_difference": shape_difference(runs["pi_25"].rows, runs["pi125_400"].rows)},
                        CRITERIA[1]))

    # 2. PI+FF against the PI of Figures 4 and 5.
    numbers, passes = {}, []
    for amp_nm, ff_key, pi_key in ((25, "ff_25", "pi_25"), (400, "ff_400", "pi_retuned_400")):
        ff, pi = m[ff_key], m[pi_key]
        lag_ff, lag_pi = ff.lag, pi.lag
        if lag_ff is None or ff.diverged:
            faster = False
        elif lag_pi is None:
            faster = True
        else:
            faster = lag_pi > 0 and lag_ff <= FASTER_FACTOR * lag_pi
        over = ff.overshoot > OVERSHOOT_MIN
        passes.append(faster and over)
        numbers.update({f"rise_ff_{amp_nm}": _num(ff.rise_time), f"rise_pi_{amp_nm}": _num(pi.rise_time),
                        f"rise_ref_{amp_nm}": ff.rise_time_ref, f"lag_ff_{amp_nm}": _num(lag_ff),
                        f"lag_pi_{amp_nm}": _num(lag_pi), f"overshoot_ff_{amp_nm}": ff.overshoot,
                        f"faster_{amp_nm}": float(faster), f"overshoots_{amp_nm}": float(over)})
    claims.append(Claim(2, CLAIM_TEXT[2], name, all(passes), numbers, CRITERIA[2]))

    # 3. PI+AFF consistency.
    a25, a400 = m["aff_25"], m["aff_400"]
    r3 = a400.nrms / a25.nrms if a25.nrms > 0 else math.inf
    within = (1 / RATIO_CONSISTENT <= r3 <= RATIO_CONSISTENT) or _same(a400.nrms, a25.nrms)
    l3, l1 = _log_ratio(a400.nrms, a25.nrms), _log_ratio(p400.nrms, p25.nrms)
    better = l3 < l1
    claims.append(Claim(3, CLAIM_TEXT[3], name, bool(within and better and not (a25.diverged or a400.diverged)),
                        {"nrms_aff_25": a25.nrms, "nrms_aff_400": a400.nrms, "R3": r3, "abs_ln_R3": l3,
                         "abs_ln_R1": l1, "within_factor": float(within), "more_consistent_than_pi": float(better),
                         "shape_difference": shape_difference(runs["aff_25"].rows, runs["aff_400"].rows)},
                        CRITERIA[3]))

    # 4. Poor model.
    numbers, passes = {}, []
    for amp_nm, nominal in ((25, a25), (400, a400)):
        for p in POOR:
            poor = m[f"aff_{p}70_{amp_nm}"]
            change = abs(poor.nrms - nominal.nrms)
            rel = change / nominal.nrms if nominal.nrms > 0 else math.inf
            ok = not poor.diverged and (rel < POOR_CHANGE or change < EQUAL_FLOOR)
            passes.append(ok)
            numbers.update({f"nrms_{p}70_{amp_nm}": poor.nrms, f"rel_change_{p}_{amp_nm}": rel,
                            f"ok_{p}_{amp_nm}": float(ok)})
        numbers[f"nrms_nominal_{amp_nm}"] = nominal.nrms
    claims.append(Claim(4, CLAIM_TEXT[4], name, all(passes), numbers, CRITERIA[4]))
    return claims


def shape_difference(rows_a: np.ndarray, rows_b: np.ndarray) -> float:
    """RMS over time of the difference of the two responses normalized by their amplitudes (0 for a
    linear closed loop); informative only, not part of a criterion."""
    n = min(len(rows_a), len(rows_b))
    if n == 0:
        return math.nan
    xa = rows_a["x"][:n] / np.max(np.abs(rows_a["x_ref"][:n]))
    xb = rows_b["x"][:n] / np.max(np.abs(rows_b["x_ref"][:n]))
    return float(np.sqrt(np.mean((xa - xb) ** 2)))


def _num(v: float | None) -> float:
    return math.nan if v is None else float(v)


# ---------------------------------------------------------------------------------------------------
# Running


def runs_per_preset() -> int:
    """Distinct co-simulations per preset (the figure runs reuse sweep and grid runs)."""
    return 2 * len(RATES) + len(RETUNE_KC) + 3 + 2 * len(POOR)


def total_steps(presets: list[str], step: float) -> int:
    return len(presets) * runs_per_preset() * round(STOP_TIME / step)


class _Runner:
    """Runs scenarios on the shared FMU files; identical scenarios run once."""

    def __init__(self, plant: FmuFile, controller: FmuFile, step: float, progress):
        self.plant, self.controller, self.step, self.progress = plant, controller, step, progress
        self.cache: dict[tuple, Run] = {}

    def run(self, key: str, label: str, preset: str, controller: str, amplitude: float,
            plant_scale: dict | None = None, overrides: dict | None = None) -> Run:
        plant_scale, overrides = dict(plant_scale or {}), dict(overrides or {})
        ident = (preset, controller, amplitude, tuple(sorted(plant_scale.items())), tuple(sorted(overrides.items())))
        if ident in self.cache:
            cached = self.cache[ident]
            return Run(key, label, cached.scenario, cached.rows, cached.error, cached.metrics, cached.seconds)
        scenario = Scenario(preset=preset, controller=controller, amplitude=amplitude, profile="rise-return",
                            time_scale=TIME_SCALE, stop_time=STOP_TIME, step=self.step,
                            plant_scale=plant_scale, overrides=overrides)
        steps = round(STOP_TIME / self.step)
        done = [0]

        def advance(n: int) -> None:
            done[0] += n
            if self.progress is not None:
                self.progress(n)

        t0 = time.perf_counter()
        rows, result = run_scenario(scenario, self.plant, self.controller, advance)
        seconds = time.perf_counter() - t0
        if self.progress is not None and steps > done[0]:
            self.progress(steps - done[0])
        run = Run(key, label, scenario, rows, result.error, run_metrics(rows, amplitude, result.error), seconds)
        self.cache[ident] = run
        return run


def _aff_overrides(name: str, amplitude: float, rate: float) -> dict[str, float]:
    gains = adaptation_gains(get_preset(name), amplitude, rate)
    return {"controller.Kc": KC_PAPER, "controller.tau": TAU_PAPER,
            **{f"controller.gamma{i}": g for i, g in enumerate(gains)}}


def _pi(kc: float) -> dict[str, float]:
    return {"controller.Kc": kc, "controller.tau": TAU_PAPER}


def run_preset(name: str, runner: _Runner) -> PresetResult:
    t0 = time.perf_counter()
    sweep, grid_runs = [], {}
    for rate in RATES:
        for amp in AMPLITUDES:
            key = f"sweep_rate{rate:.3g}_{amp * NM:g}"
            r = grid_runs[key] = runner.run(key, f"PI+AFF rate {rate:.3g}", name, "aff", amp,
                                            overrides=_aff_overrides(name, amp, rate))
            sweep.append(SweepPoint(rate, amp, r.metrics, r.error))
    rate, r_div = choose_rate(sweep)

    retune = []
    for kc in RETUNE_KC:
        key = f"retune_kc{kc:g}_400"
        r = grid_runs[key] = runner.run(key, f"PI Kc={kc:g}", name, "pi", 400e-9, overrides=_pi(kc))
        retune.append((kc, r.metrics))
    kc_retuned = choose_kc(retune)

    runs: dict[str, Run] = {}

    def add(key, label, controller, amp, scale=None, overrides=None):
        runs[key] = runner.run(key, label, name, controller, amp, scale, overrides)

    add("pi_25", f"PI (Kc={KC_PAPER:g})", "pi", 25e-9, overrides=_pi(KC_PAPER))
    add("pi125_400", f"PI (Kc={KC_PAPER:g}, not re-tuned)", "pi", 400e-9, overrides=_pi(KC_PAPER))
    add("pi_retuned_400", f"PI (re-tuned, Kc={kc_retuned:g})", "pi", 400e-9, overrides=_pi(kc_retuned))
    add("ff_25", f"PI+FF (Kc={KC_PAPER:g})", "ff", 25e-9, overrides=_pi(KC_PAPER))
    add("ff_400", f"PI+FF (Kc={KC_FF_400:g})", "ff", 400e-9, overrides=_pi(KC_FF_400))
    for amp in AMPLITUDES:
        a = f"{amp * NM:g}"
        add(f"aff_{a}", f"PI+AFF (Kc={KC_PAPER:g})", "aff", amp, overrides=_aff_overrides(name, amp, rate))
        for p in POOR:
            add(f"aff_{p}70_{a}", f"PI+AFF, plant {p} at {100 * POOR_FACTOR:g} %", "aff", amp,
                scale={p: POOR_FACTOR}, overrides=_aff_overrides(name, amp, rate))
    claims = judge_claims(name, runs)
    return PresetResult(name, runs, sweep, rate, r_div, retune, kc_retuned, claims, grid_runs,
                        seconds=time.perf_counter() - t0)


def reproduce(presets: list[str], out: Path, step: float = 1e-4, progress: Callable[[int], None] | None = None,
              plant: FmuFile | Path = DIST / "BallScrewPlant.fmu",
              controller: FmuFile | Path = DIST / "BallScrewController.fmu",
              write: bool = True) -> PaperResult:
    """Run every experiment for ``presets``; write figures, CSVs and ``report.md`` into ``out`` (unless
    ``write`` is false). ``plant`` and ``controller`` are FMU paths (opened once here) or open files."""
    for name in presets:
        get_preset(name)  # KeyError naming the known presets
    out = Path(out)
    t0 = time.perf_counter()
    opened = []
    if not isinstance(plant, FmuFile):
        plant = FmuFile(plant)
        opened.append(plant)
    if not isinstance(controller, FmuFile):
        controller = FmuFile(controller)
        opened.append(controller)
    try:
        runner = _Runner(plant, controller, step, progress)
        results = [run_preset(name, runner) for name in presets]
    finally:
        for f in opened:
            f.close()
    report = out / "report.md"
    paper = PaperResult(results, step, out, report, time.perf_counter() - t0)
    if write:
        out.mkdir(parents=True, exist_ok=True)
        for p in results:
            _write_csvs(p, out, step)
            p.figures = draw_figures(p, out)
        report.write_text(render_report(paper))
    return paper


def run_paper(presets: list[str], out: Path, step: float = 1e-4, progress: Callable[[int], None] | None = None,
              **fmus) -> Path:
    """Run the reproduction (see :func:`reproduce`) and return the path of ``report.md``."""
    return reproduce(presets, out, step, progress, **fmus).report




def _write_csvs(p: PresetResult, out: Path, step: float) -> None:
    """Every run's CSV: figure runs every ``CSV_SPACING`` s, sweep and grid runs 10x coarser."""
    every = max(1, round(CSV_SPACING / step))
    for key, run in p.runs.items():
        write_csv(_every(run.rows, every), out / "csv" / p.preset / f"{key}.csv", _note(run.error))
    for key, run in p.grid_runs.items():
        write_csv(_every(run.rows, 10 * every), out / "csv" / p.preset / "grid" / f"{key}.csv", _note(run.error))


def _every(rows: np.ndarray, n: int) -> np.ndarray:
    """Every ``n``-th row, and always the last one (where a failed run stopped)."""
    index = np.arange(0, len(rows), n)
    if len(rows) and index[-1] != len(rows) - 1:
        index = np.append(index, len(rows) - 1)
    return rows[index]


def _note(error: str | None) -> str | None:
    return None if error is None else f"run stopped: {error}"


# ---------------------------------------------------------------------------------------------------
# Figures


def draw_figures(p: PresetResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    name = p.preset
    r = p.runs

    def save(fig, stem: str) -> None:
        path = out / f"{stem}_{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    # Figures 4 and 5: responses.
    for fig_no, amp_nm, keys in ((4, 25, ("pi_25", "ff_25", "aff_25")),
                                 (5, 400, ("pi_retuned_400", "ff_400", "aff_400", "pi125_400"))):
        fig, ax = plt.subplots(figsize=(8, 4.8))
        ref = r[keys[0]].rows
        ax.plot(ref["time"], ref["x_ref"] * NM, "k--", lw=1.4, label="desired path")
        styles = (dict(color="C0", lw=1.3), dict(color="C1", lw=2.8, alpha=0.6), dict(color="C2", lw=1.3),
                  dict(color="0.45", lw=1.0, ls=":"))
        for key, style in zip(keys, styles):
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
        ax.set_title(f"Figure {fig_no}: PI+AFF tracking error, poor {_sym(par)} model "
                     f"(maximum displacement {amp_nm} nm), preset {name}", fontsize=10)
        save(fig, f"fig{fig_no}")
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5))
    for ax, amp_nm in zip(axes, (25, 400)):
        _error_panel(ax, r[f"aff_{amp_nm}"], r[f"aff_Br70_{amp_nm}"], "Br", amp_nm)
        ax.set_title(f"PI+AFF tracking error, poor Br model (maximum displacement {amp_nm} nm), preset {name}",
                     fontsize=10)
    save(fig, "fig_br")

    # Consistency (claims 1 and 3): responses normalized by the amplitude.
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (title, k25, k400) in zip(axes, (("PI, Kc = 125 (same gains)", "pi_25", "pi125_400"),
                                             ("PI+AFF, Kc = 125", "aff_25", "aff_400"))):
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
    for amp, color, y_div, marker in zip(AMPLITUDES, ("C0", "C3"), (1e3, 3e3), ("x", "+")):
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


def _sym(par: str) -> str:
    return {"Kr": "Kr", "theta0": "theta0", "Br": "Br"}[par]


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


# ---------------------------------------------------------------------------------------------------
# Report


def _f(v: float | None, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.{digits}g}"


def _pct(v: float) -> str:
    return _f(100 * v) + " %"


def render_report(paper: PaperResult) -> str:
    L = []
    add = L.append
    add("# Reproduction of *Control of dual-mode dynamics for nanometer positioning of ball screw*\n")
    add(f"Generated by `cosim.paper.run_paper` (`ballscrew paper`): presets "
        f"{', '.join('`' + p.preset + '`' for p in paper.presets)}, communication step {paper.step:g} s, "
        f"Gauss-Seidel, rise-and-return trajectory (rise time {TIME_SCALE:g} s, blends 2 x 20 ms), stop time "
        f"{STOP_TIME:g} s. Every run goes through the plant and controller FMUs and the fmpy master; "
        f"wall time {paper.seconds:.0f} s.\n")
    add("## Verdicts\n")
    add("| claim | " + " | ".join(f"`{p.preset}`" for p in paper.presets) + " |")
    add("| --- |" + " --- |" * len(paper.presets))
    for n in range(1, 5):
        cells = []
        for p in paper.presets:
            c = next(c for c in p.claims if c.number == n)
            cells.append(("**holds**" if c.holds else "**does not hold**") + ": " + _claim_numbers(c))
        add(f"| {n}. {CLAIM_TEXT[n]} | " + " | ".join(cells) + " |")
    add("")
    add("## Definitions and criteria (fixed before the reproduction was run)\n")
    add(f"* Tracking error `e = x_ref - x` (nut, nm). **RMS** and **max** over all communication points of "
        f"[0, {STOP_TIME:g}] s; **nRMS**, **nmax**: the same divided by the amplitude (25 or 400 nm).")
    add("* **Rise time** t90: time from the trajectory start (t = 0) until the response first reaches 90 % of "
        "the maximum desired displacement (linear interpolation between samples); the reference's own t90 "
        "is given as t90_ref, and the **lag** is t90 - t90_ref. \"not reached\" if the response never gets there.")
    add("* **Overshoot** = (max x - max x_ref) / amplitude (negative: the response stays below the maximum).")
    add("* **Stick**: fraction of the communication points in the microdynamic mode (and the time in s).")
    add(f"* **Diverged**: the master stopped the run (an FMU error such as a non-finite torque), a value is not "
        f"finite, or |e| exceeded {DIVERGENCE_FACTOR:g} x the amplitude.")
    add(f"* Normalized RMS errors differing by less than {100 * EQUAL_FLOOR:g} % of the amplitude count as "
        f"equal (0.025 nm at 25 nm: ratios of two almost-zero errors are noise, not behaviour).")
    for n in range(1, 5):
        add(f"* Claim {n}: {CRITERIA[n]}.")
    add(f"* PI re-tuned for 400 nm (Figure 5): the Kc of the grid {', '.join(f'{k:g}' for k in RETUNE_KC)} N.m/rad "
        f"(tau = {TAU_PAPER:g}) with the smallest RMS error at 400 nm (runs that diverged excluded).")
    add(f"* Adaptation rate: `adaptation_gains(design, amplitude, rate)` gives diag Gamma; sweep of rate over "
        f"{', '.join(_f(r, 3) for r in RATES)} at 25 and 400 nm; rule: {RATE_RULE}.")
    add("* PI+FF and the initial PI+AFF parameters: Eq. 14 with the micro-mode coefficients "
        "(w0 = Kr(1+A), w1 = B+Br, w2 = J, w3 = 0) of the design model.")
    add("* `shape_difference` (informative, in no criterion): RMS over time of x_400/400 nm - x_25/25 nm; "
        "0 for a linear closed loop.\n")
    add("Stability of the adaptation: the paper's Popov argument needs G(s) of Eq. 13 to be strictly positive "
        "real, but G(s) = s/(a s^3 + b s^2 + (c + Kc) s + 1/tau) has relative degree 2, so it is not SPR "
        "(its phase goes to -180 deg); the argument does not hold, and the adaptive loop is stable only for "
        "small enough gains. The sweep below measures where it goes unstable.\n")
    add(f"Sampling: over a communication step the torque is held (zero-order hold). While the plant slips "
        f"(damping B only) the sampled proportional loop is stable only for about Kc < 2B/h "
        f"({', '.join(f'{2 * get_preset(p.preset).B / paper.step:.4g} N.m/rad for `{p.preset}`' for p in paper.presets)} "
        f"at h = {paper.step:g} s; poles of the ZOH-discretized J s^2 + B s + Kc: their product is about exp(-B h/J) + Kc h^2/(2J)); "
        f"stick phases are damped by Br. High gains (the paper's Kc = 1800 and the re-tuning grid) therefore "
        f"need a small step in a slip-dominated preset.\n")
    for p in paper.presets:
        L.extend(_preset_section(p, paper))
    add("## Files\n")
    add("* `fig4_<preset>.png`, `fig5_<preset>.png`: nut displacement (nm) vs time, desired path and the "
        "PI, PI+FF and PI+AFF responses (Figure 5 also shows the un-retuned PI, dotted).")
    add("* `fig6..fig9_<preset>.png`, `fig_br_<preset>.png`: PI+AFF tracking error (nm), nominal vs poor model.")
    add("* `fig_consistency_<preset>.png`: responses normalized by the amplitude, PI and PI+AFF at 25 and 400 nm.")
    add("* `sweep_<preset>.png`: nRMS vs adaptation rate.")
    add(f"* `csv/<preset>/<run>.csv`: every figure run (`cosim.scenario.write_csv` columns) every "
        f"{CSV_SPACING:g} s; `csv/<preset>/grid/`: the sweep and re-tune runs every {10 * CSV_SPACING:g} s "
        f"(`ballscrew run` with the same options gives every step).")
    return "\n".join(L) + "\n"


def _lag(v: float) -> str:
    return "not reached" if math.isnan(v) else f"{v:.3g} s"


def _claim_numbers(c: Claim) -> str:
    n = c.numbers
    if c.number == 1:
        return (f"nRMS {_pct(n['nrms_pi_25'])} (25 nm) vs {_pct(n['nrms_pi_400'])} (400 nm), R1 = {_f(n['R1'])} "
                f"(needs > {RATIO_DIFFERENT:g} or < {1 / RATIO_DIFFERENT:g})")
    if c.number == 2:
        parts = []
        for a in (25, 400):
            parts.append(f"{a} nm: lag FF {_lag(n[f'lag_ff_{a}'])} vs PI {_lag(n[f'lag_pi_{a}'])} "
                         f"({'ok' if n[f'faster_{a}'] else 'not much faster'}), overshoot "
                         f"{_pct(n[f'overshoot_ff_{a}'])} ({'ok' if n[f'overshoots_{a}'] else f'needs > {100 * OVERSHOOT_MIN:g} %'})")
        return "; ".join(parts)
    if c.number == 3:
        return (f"nRMS {_pct(n['nrms_aff_25'])} (25 nm) vs {_pct(n['nrms_aff_400'])} (400 nm), R3 = {_f(n['R3'])} "
                f"({'within' if n['within_factor'] else 'outside'} [{1 / RATIO_CONSISTENT:g}, {RATIO_CONSISTENT:g}]); "
                f"abs ln R3 = {_f(n['abs_ln_R3'])} vs PI abs ln R1 = {_f(n['abs_ln_R1'])}")
    parts = []
    for a in (25, 400):
        items = ", ".join(f"{p} {_pct(n[f'nrms_{p}70_{a}'])} ({'+' if n[f'nrms_{p}70_{a}'] >= n[f'nrms_nominal_{a}'] else '-'}"
                          f"{_f(100 * n[f'rel_change_{p}_{a}'])} %{'' if n[f'ok_{p}_{a}'] else ' FAIL'})"
                          for p in POOR)
        parts.append(f"{a} nm: nominal {_pct(n[f'nrms_nominal_{a}'])}; {items}")
    return "; ".join(parts)


def _why(c: Claim, p: PresetResult, step: float) -> str:
    """What decides the verdict, from the runs' numbers (mechanisms stated only where the data show them)."""
    d, m, n = get_preset(p.preset), {k: r.metrics for k, r in p.runs.items()}, c.numbers
    travel = d.breakaway_travel * NM
    in_stick_25 = m["aff_25"].switches == 0 and m["aff_25"].stick_fraction == 1.0
    s = []
    if c.number == 1:
        if travel < 25:
            s.append(f"The breakaway travel ({travel:.3g} nm) is far below both amplitudes: no stick phase "
                     f"moves the nut by more than that (stick {_pct(m['pi_25'].stick_fraction)} of the 25 nm "
                     f"run, {m['pi_25'].switches} switches), and while moving the friction is the constant "
                     f"Coulomb torque Kr*theta0 = {d.coulomb_torque:.3g} N.m, whose effect "
                     f"relative to the move shrinks with the amplitude; that is what changes nRMS here, not a "
                     f"change between micro- and macrodynamics.")
        elif m["pi_25"].switches == 0:
            s.append(f"At 25 nm the plant stays in stick, where a proportional loop settles at "
                     f"Kc/(Kc + Kr(1+A)) = {KC_PAPER / (KC_PAPER + d.K):.2f} of the reference before the slow "
                     f"integral (1/tau = {1 / TAU_PAPER:g} N.m/(rad.s)) catches up: the response peaks at "
                     f"{_pct(n['peak_pi_25'])} of the amplitude. At 400 nm the breakaways "
                     f"({m['pi125_400'].switches} switches) release the spring and the response peaks at "
                     f"{_pct(n['peak_pi_400'])}: the responses differ in shape (shape difference "
                     f"{_f(n['shape_difference'])}), but both are poor and the normalized RMS errors are close.")
        if not c.holds:
            s.append("By the RMS criterion fixed in advance the claim is not reproduced.")
    elif c.number == 2:
        for a, key in ((25, "ff_25"), (400, "ff_400")):
            if not n[f"overshoots_{a}"]:
                why = ""
                if a == 25 and in_stick_25:
                    why = (" (the plant stays in stick, where the Eq. 14 micro coefficients are the exact "
                           "design model: the feedforward inverts the plant and the response follows the path)")
                s.append(f"At {a} nm PI+FF does not overshoot by more than {100 * OVERSHOOT_MIN:g} % "
                         f"({_pct(n[f'overshoot_ff_{a}'])}){why}.")
            if not n[f"faster_{a}"]:
                s.append(f"At {a} nm PI+FF is not much faster than the PI (lags {_lag(n[f'lag_ff_{a}'])} vs "
                         f"{_lag(n[f'lag_pi_{a}'])}).")
        if travel < 25 and n["overshoot_ff_25"] > OVERSHOOT_MIN:
            s.append("At 25 nm the plant mostly slips (damping B only) while the feedforward uses the micro "
                     "coefficients (w1 = B + Br): it over-drives the plant, the response leads the desired path "
                     "and overshoots at the turn, as the paper describes.")
        s.append(f"The paper's rise time of 0.1 s cannot be a 90 % time here (the reference itself needs "
                 f"{_f(n['rise_ref_25'])} s); the lags are the comparable numbers.")
    elif c.number == 3:
        if m["aff_25"].nrms < EQUAL_FLOOR and in_stick_25:
            s.append(f"At 25 nm the plant stays in stick and the PI+AFF error ({_pct(n['nrms_aff_25'])}) is only "
                     f"the co-simulation's (the Eq. 14 feedforward of the exact design model inverts the stick "
                     f"dynamics; the continuous loop's error is 0 and this one shrinks with the step); at 400 nm "
                     f"every breakaway ({m['aff_400'].switches} switches) leaves an error burst "
                     f"({_pct(n['nrms_aff_400'])}), so the ratio compares a breakaway error with about zero.")
        s.append(f"PI+AFF against PI with the same gains: {_pct(n['nrms_aff_25'])} vs {_pct(m['pi_25'].nrms)} at "
                 f"25 nm, {_pct(n['nrms_aff_400'])} vs {_pct(m['pi125_400'].nrms)} at 400 nm (shape difference "
                 f"{_f(n['shape_difference'])} vs {_f(p.claims[0].numbers['shape_difference'])} for the PI).")
        if n["nrms_aff_25"] > m["pi_25"].nrms and n["nrms_aff_400"] > m["pi125_400"].nrms:
            s.append("PI+AFF is consistent here but less accurate than the plain PI at both amplitudes.")
    elif c.number == 4:
        bad = [(p_, a) for a in (25, 400) for p_ in POOR if not n[f"ok_{p_}_{a}"]]
        for p_, a in bad:
            change_nm = abs(n[f"nrms_{p_}70_{a}"] - n[f"nrms_nominal_{a}"]) * a
            s.append(f"{p_} at 70 %, {a} nm: nRMS {_pct(n[f'nrms_nominal_{a}'])} -> {_pct(n[f'nrms_{p_}70_{a}'])} "
                     f"(RMS change {change_nm:.3g} nm).")
        if any(a == 25 for _, a in bad) and m["aff_25"].nrms < EQUAL_FLOOR:
            s.append("At 25 nm the nominal error is about zero (exact design model in stick), so any model "
                     "error is a large relative change, although it stays a fraction of a nanometre.")
        if travel < 25:
            s.append(f"No stick phase lasts beyond {travel:.3g} nm of travel, and while moving Kr and theta0 "
                     f"only set a tiny Coulomb torque (Br none): the micro-model parameters hardly matter.")
    return " ".join(s)


def _preset_section(p: PresetResult, paper: PaperResult) -> list[str]:
    L = []
    add = L.append
    d = get_preset(p.preset)
    add(f"## Preset `{p.preset}`\n")
    add(f"J = {d.J:g} kg.m2, B = {d.B:g} N.m.s/rad, Br = {d.Br:g} N.m.s/rad, Kr = {d.Kr:g} N.m/rad, "
        f"theta0 = {d.theta0:g} rad, A = {d.A:g}, lead = {d.lead:g} m/rad. "
        f"**Breakaway torque** Kr(1+A)theta0 = {d.breakaway_torque:.4g} N.m, **breakaway travel** "
        f"lead*theta0 = {d.breakaway_travel * NM:.4g} nm. Wall time {p.seconds:.0f} s.\n")
    add(f"Chosen adaptation rate: **{p.rate:.3g}** (first divergence at "
        f"{'none in the sweep' if p.rate_divergent is None else f'{p.rate_divergent:.3g}'}); "
        f"re-tuned PI for 400 nm: **Kc = {p.kc_retuned:g} N.m/rad**.\n")
    add("### Tracking runs\n")
    add("| run | amplitude | RMS error | max error | t90 (t90_ref) | overshoot | stick | switches | status |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for key, run in p.runs.items():
        m = run.metrics
        amp = run.scenario.amplitude
        rise = "not reached" if m.rise_time is None else f"{m.rise_time:.3f} s"
        status = "ok" if not m.diverged else ("diverged: " + (run.error or "error > limit"))
        add(f"| `{key}` {run.label} | {amp * NM:g} nm | {_f(m.rms * NM)} nm ({_pct(m.nrms)}) | "
            f"{_f(m.max * NM)} nm ({_pct(m.nmax)}) | {rise} ({m.rise_time_ref:.3f} s) | {_pct(m.overshoot)} | "
            f"{_pct(m.stick_fraction)} ({m.stick_fraction * STOP_TIME:.2f} s) | {m.switches} | {status} |")
    add("")
    add("### Adapted feedforward parameters (final w against Eq. 14)\n")
    eq14 = model_coefficients(d, FFCoefficients.MICRO)
    add("| run | w0 [N.m/rad] | w1 [N.m.s/rad] | w2 [N.m.s2/rad] | w3 [N.m] |")
    add("| --- | --- | --- | --- | --- |")
    add("| Eq. 14, design model (micro), initial value | " + " | ".join(f"{w:.5g}" for w in eq14) + " |")
    for par in POOR:
        plant_eq14 = model_coefficients(d.scaled(**{par: POOR_FACTOR}), FFCoefficients.MICRO)
        add(f"| Eq. 14 of the plant with {par} at 70 % | " + " | ".join(f"{w:.5g}" for w in plant_eq14) + " |")
    for key, run in p.runs.items():
        if run.scenario.controller == "aff":
            add(f"| `{key}` final | " + " | ".join(f"{w:.5g}" for w in run.metrics.final_w) + " |")
    add("")
    add("### PI re-tuning at 400 nm\n")
    add("| Kc [N.m/rad] | " + " | ".join(f"{kc:g}" for kc, _ in p.retune) + " |")
    add("| --- |" + " --- |" * len(p.retune))
    add("| nRMS | " + " | ".join("diverged" if m.diverged else _pct(m.nrms) for _, m in p.retune) + " |")
    add("| overshoot | " + " | ".join("-" if m.diverged else _pct(m.overshoot) for _, m in p.retune) + " |")
    add("")
    add(f"### Adaptation-rate sweep (PI+AFF, nominal plant)\n")
    add(f"![sweep](sweep_{p.preset}.png)\n")
    add("| rate | " + " | ".join(_f(r) for r in RATES) + " |")
    add("| --- |" + " --- |" * len(RATES))
    for amp in AMPLITUDES:
        cells = []
        for rate in RATES:
            s = next(s for s in p.sweep if s.rate == rate and s.amplitude == amp)
            if s.metrics.diverged:
                cells.append("**diverged**" + (" (FMU error)" if s.error else f" (max {_f(s.metrics.nmax)} x)"))
            else:
                cells.append(_pct(s.metrics.nrms))
        add(f"| nRMS {amp * NM:g} nm | " + " | ".join(cells) + " |")
    add("")
    errors = [s for s in p.sweep if s.error]
    if errors:
        add(f"First FMU error in the sweep: rate {errors[0].rate:.3g}, {errors[0].amplitude * NM:g} nm: "
            f"`{errors[0].error}`\n")
    add("### Claims\n")
    for c in p.claims:
        add(f"* **Claim {c.number}** ({c.name}): {'**holds**' if c.holds else '**does not hold**'}. "
            f"{_claim_numbers(c)}. {_why(c, p, paper.step)}")
    add("")
    add("### Figures\n")
    for fig in p.figures:
        add(f"![{fig.stem}]({fig.name})")
    add("")
    return L


# ---------------------------------------------------------------------------------------------------
# Command line (``ballscrew paper``)


def add_arguments(parser) -> None:
    parser.add_argument("--preset", action="append", choices=list(PRESETS), default=None,
                        help="preset to reproduce (repeatable; default: table1 and dual-mode)")
    parser.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder (default results/paper)")
    parser.add_argument("--step", type=_positive_step, default=1e-4, help="communication step [s] (default 1e-4)")
    parser.add_argument("--plant", type=Path, default=DIST / "BallScrewPlant.fmu")
    parser.add_argument("--controller-fmu", type=Path, default=DIST / "BallScrewController.fmu")


def _positive_step(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def command(args) -> int:
    from .progress import progress_bar

    from .cli import load_fmu  # refuses missing, corrupted or stale FMUs (not built from the current sources)

    presets = list(dict.fromkeys(args.preset or ["table1", "dual-mode"]))
    for name in presets:
        get_preset(name)
    with load_fmu(args.plant, "plant") as plant, load_fmu(args.controller_fmu, "controller") as controller:
        with progress_bar(total_steps(presets, args.step), "paper") as advance:
            paper = reproduce(presets, args.out, args.step, advance, plant=plant, controller=controller)
    for c in paper.claims():
        print(f"{c.preset}: claim {c.number} {'holds' if c.holds else 'does not hold'}: {_claim_numbers(c)}")
    print(f"report: {paper.report} ({paper.seconds:.0f} s)")
    return 0
