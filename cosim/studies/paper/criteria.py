"""What the reproduction measures and how it decides: the fixed constants and criteria, the result
types, the metrics of one run and the rules (adaptation rate, PI re-tuning, the four claims).

Nothing here runs a co-simulation; :mod:`.runs` feeds the runs in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ....model.control import ControllerParams
from ...loop.scenario import Scenario, metrics

NM = 1e9
AMPLITUDES = (25e-9, 400e-9)  # [m] the paper's two trajectories
STOP_TIME = 4.0  # [s] the move takes 2 s; 2 s of hold show the settling
TIME_SCALE = 1.0  # [s] rise time of the rise-and-return move
#: The paper's PI gains (Kc [N.m/rad], tau [rad.s/(N.m)]) are the controller's defaults; its PI+FF at
#: 400 nm has Kc = 1800 N.m/rad.
_DEFAULTS = ControllerParams()
KC_PAPER, TAU_PAPER = _DEFAULTS.Kc, _DEFAULTS.tau
KC_FF_400 = 1800.0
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
    check: object | None = None  # the rerun at half the step (.uncertainty.Check), if made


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
    finite = len(rows) > 0 and all(np.all(np.isfinite(rows[n])) for n in rows.dtype.names or ())
    if len(rows):
        with np.errstate(all="ignore"):
            m = metrics(rows)
        rms, mx, stick, switches = m.rms_error, m.max_error, m.stick_fraction, m.switches
    else:
        rms = mx = math.inf
        stick, switches = 0.0, 0
    t, x, xr = rows["time"], rows["x"], rows["x_ref"]
    level = 0.9 * float(np.max(xr)) if len(rows) else math.inf
    rise = first_time(t, x, level)
    rise_ref = first_time(t, xr, level)
    overshoot = (float(np.max(x)) - float(np.max(xr))) / amp if len(rows) else math.nan
    peak = float(np.max(x)) / amp if len(rows) else math.nan
    diverged = error is not None or not finite or not (mx <= DIVERGENCE_FACTOR * amp)
    w0, w1, w2, w3 = (float(rows[f"w{i}"][-1]) for i in range(4)) if len(rows) else (math.nan,) * 4
    final_w = (w0, w1, w2, w3)
    return RunMetrics(rms, mx, rms / amp, mx / amp, rise, rise_ref if rise_ref is not None else math.nan,
                      overshoot, peak, stick, switches, error is None, diverged, final_w)


def first_time(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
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


def same(a: float, b: float) -> bool:
    """Two normalized errors equal within :data:`EQUAL_FLOOR` (0.1 % of the amplitude)."""
    return abs(a - b) < EQUAL_FLOOR


def log_ratio(a400: float, a25: float) -> float:
    """``|ln(a400/a25)|``: 0 for errors equal within the floor, inf for a zero or non-finite one."""
    if same(a400, a25):
        return 0.0
    if a25 <= 0.0 or a400 <= 0.0 or not (math.isfinite(a400) and math.isfinite(a25)):
        return math.inf
    return abs(math.log(a400 / a25))


def not_degraded(poor, nominal, limit: float) -> tuple[float, bool]:
    """The relative change of a poor-model run's nRMS from the nominal one, and whether it stays below
    ``limit`` (or within the floor) without diverging (claim 4, statement S6)."""
    change = abs(poor.nrms - nominal.nrms)
    rel = change / nominal.nrms if nominal.nrms > 0 else math.inf
    return rel, not poor.diverged and (rel < limit or change < EQUAL_FLOOR)


def judge_claims(name: str, runs: dict[str, Run]) -> list[Claim]:
    """The four claims of NOTES.md for one preset, by :data:`CRITERIA`."""
    m = {k: r.metrics for k, r in runs.items()}
    claims = []

    # 1. PI with the same gains at 25 and 400 nm.
    p25, p400 = m["pi_25"], m["pi125_400"]
    r1 = p400.nrms / p25.nrms if p25.nrms > 0 else math.inf
    different = (r1 > RATIO_DIFFERENT or r1 < 1 / RATIO_DIFFERENT) and not same(p400.nrms, p25.nrms)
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
    within = (1 / RATIO_CONSISTENT <= r3 <= RATIO_CONSISTENT) or same(a400.nrms, a25.nrms)
    l3, l1 = log_ratio(a400.nrms, a25.nrms), log_ratio(p400.nrms, p25.nrms)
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
            rel, ok = not_degraded(poor, nominal, POOR_CHANGE)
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
