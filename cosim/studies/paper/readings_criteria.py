"""Issue 14: the numerical criteria for the paper's seven quantitative statements S1-S7, fixed here
before any run of the readings study, the metrics of one response and the verdicts.

Every number is a fraction of the amplitude (``n*``) or a time in seconds. Nothing here runs a
simulation: :mod:`.readings` feeds the responses in, as :class:`Response` (the metrics of one run).

Rise time is the 10-90 % rise time of the nut displacement: ``t90 - t10``, the first times the
response reaches 10 % and 90 % of the maximum desired displacement (linearly interpolated between
samples); it is undefined (``None``) if the response never reaches 90 %.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .criteria import (
    AMPLITUDES,
    DIVERGENCE_FACTOR,
    EQUAL_FLOOR,
    POOR,
    POOR_FACTOR,
    first_time,
    log_ratio,
    not_degraded,
    same,
)

KC_FF_25, KC_FF_400 = 125.0, 1800.0  # [N.m/rad] PI+FF gains of the paper (S3, S7)
KC_AFF = 125.0  # [N.m/rad] PI+AFF gain at both amplitudes (S5, S6)
TAU = 0.05  # [s] the "integral time" of the paper

RISE_PI = 3.0  # [s] S1: the PI's rise time
RISE_FF = 0.1  # [s] S3: the PI+FF rise time
RISE_FACTOR = 1.5  # S1, S3: a rise time within a factor 1.5 of the stated value
NO_OVERSHOOT = 0.01  # S1: "no overshoot" = overshoot at most 1 % of the amplitude (S4: more than that)
RATIO = 2.0  # S2: "varies significantly", S5: "consistent" (factor 2 on nRMS), S7: "clearly worse"
SHAPE_DIFFERENT = 0.1  # S2: the normalized responses differ by more than 10 % of the amplitude (RMS)
NOT_DEGRADED = 0.25  # S6: nRMS changes by less than 25 %
# AMPLITUDES, POOR, POOR_FACTOR, EQUAL_FLOOR (errors closer than 0.1 % of the amplitude are "the same")
# and DIVERGENCE_FACTOR (a run diverged: not finite, stopped, or |error| > 10 x amplitude) are the paper
# report's (criteria.py).
SHAPE_SPACING = 0.01  # [s] sampling of the normalized response kept for S2's shape difference

#: The PI gain of S1 ("adjusted to provide a slightly overdamped response to a 25 nm command"),
#: searched per reading: PI at 25 nm on the half-decade grid KC_GRID; "overdamped" = overshoot at most
#: NO_OVERSHOOT; "slightly" = on the boundary of the overdamped gains: an overdamped grid gain next to
#: an overshooting one, refined by KC_BISECTIONS geometric bisections towards it (keeping the
#: overdamped end). Among several boundaries the one of the lowest gain wins (the first a tuner raising
#: Kc from small values meets: the paper's PI is "slow"); if no grid gain overshoots, the fastest grid
#: gain; if every one does, the one that overshoots least.
KC_GRID = tuple(10.0 ** (k / 2) for k in range(-2, 9))  # 0.1 ... 1e4 N.m/rad
KC_BISECTIONS = 3

STATEMENTS = {
    1: "PI tuned slightly overdamped at 25 nm: slow, rise time 3 s, no overshoot",
    2: "the same PI at 400 nm varies significantly and is unacceptable",
    3: "PI+FF (Kc = 125 at 25 nm, 1800 at 400 nm): rise time 0.1 s",
    4: "PI+FF overshoots at the turn and the actual path leads the desired path",
    5: "PI+AFF (Kc = 125 at both): consistent, more robust than PI and PI+FF",
    6: "PI+AFF with Kr, theta0 or Br at 70 %: tracking error not degraded",
    7: "PI+FF at 400 nm with Kc = 125 clearly worse than with 1800",
}
CRITERIA = {
    1: (f"PI with the S1 gain (search rule below) at 25 nm: rise time in [{RISE_PI / RISE_FACTOR:g}, "
        f"{RISE_PI * RISE_FACTOR:g}] s and overshoot <= {100 * NO_OVERSHOOT:g} % of the amplitude"),
    2: (f"the same PI at 400 nm: diverged, or nRMS(400) > nRMS(25) and the responses normalized by their "
        f"amplitudes differ by more than {100 * SHAPE_DIFFERENT:g} % of the amplitude (RMS over the run)"),
    3: (f"PI+FF (Eq. 14, Gamma = 0) Kc = {KC_FF_25:g} at 25 nm and {KC_FF_400:g} at 400 nm, tau = {TAU:g}: "
        f"both rise times in [{RISE_FF / RISE_FACTOR:.3g}, {RISE_FF * RISE_FACTOR:g}] s"),
    4: (f"the same two PI+FF runs: both overshoot by more than {100 * NO_OVERSHOOT:g} % of the amplitude and "
        f"lead the desired path (the response reaches 50 % of the maximum before the reference does)"),
    5: (f"PI+AFF Kc = {KC_AFF:g}, tau = {TAU:g} at both amplitudes, neither diverged: R5 = nRMS(400)/nRMS(25) "
        f"in [{1 / RATIO:g}, {RATIO:g}] (or the two within {100 * EQUAL_FLOOR:g} % of the amplitude), and "
        f"|ln R5| smaller than that of the PI of S1 and of PI+FF with Kc = {KC_FF_25:g} at both amplitudes "
        f"(a ratio within the floor counts as ln R = 0)"),
    6: (f"PI+AFF with the plant's Kr, theta0, Br each at {100 * POOR_FACTOR:g} % (controller at the design), "
        f"at both amplitudes: none diverged and every nRMS within {100 * NOT_DEGRADED:g} % of the nominal "
        f"(or within {100 * EQUAL_FLOOR:g} % of the amplitude of it)"),
    7: (f"PI+FF at 400 nm: nRMS with Kc = {KC_FF_25:g} more than {RATIO:g} x nRMS with Kc = {KC_FF_400:g} "
        f"(and more than {100 * EQUAL_FLOOR:g} % of the amplitude apart), the Kc = {KC_FF_400:g} run not diverged"),
}
PI_GAIN_RULE = (f"PI at 25 nm on Kc = {', '.join(f'{k:.3g}' for k in KC_GRID)} N.m/rad; overdamped = overshoot "
                f"<= {100 * NO_OVERSHOOT:g} %; the overdamped grid gain next to an overshooting one, "
                f"{KC_BISECTIONS} geometric bisections towards it keeping the overdamped end; several: the "
                f"lowest gain; none overshoots: the fastest; all overshoot: the least overshooting")

#: The runs a reading's verdicts need, by key: ``(controller, amplitude [m], Kc or None for the S1
#: gain, plant parameter at 70 % or None)``.
RUNS = {
    "pi_25": ("pi", 25e-9, None, None),
    "pi_400": ("pi", 400e-9, None, None),
    "ff_25": ("ff", 25e-9, KC_FF_25, None),
    "ff_400": ("ff", 400e-9, KC_FF_400, None),
    "ff125_400": ("ff", 400e-9, KC_FF_25, None),
    "aff_25": ("aff", 25e-9, KC_AFF, None),
    "aff_400": ("aff", 400e-9, KC_AFF, None),
    **{f"aff_{p}70_{a * 1e9:g}": ("aff", a, KC_AFF, p) for a in AMPLITUDES for p in POOR},
}


def fixed_gain(key: str) -> float:
    """The PI gain [N.m/rad] :data:`RUNS` fixes for run ``key``: every run but the ``pi_*`` ones, whose
    gain the S1 search chooses (``ValueError`` for those)."""
    kc = RUNS[key][2]
    if kc is None:
        raise ValueError(f"run {key!r} has no fixed gain: the S1 search chooses it")
    return kc


@dataclass(frozen=True)
class Response:
    """Metrics of one run: errors as fractions of the amplitude, times in seconds."""

    nrms: float
    nmax: float
    overshoot: float  # (max x - max x_ref) / amplitude
    rise: float | None  # 10-90 % rise time of x [s]
    lead: float | None  # t50 of x_ref minus t50 of x [s]: > 0 when the response leads
    diverged: bool
    shape: tuple[float, ...] = ()  # x / amplitude every SHAPE_SPACING s (S2)


@dataclass(frozen=True)
class Verdict:
    number: int
    holds: bool
    value: str  # the deciding numbers, short
    numbers: dict


def response(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray, amplitude: float, failed: bool = False) -> Response:
    """The :class:`Response` of a run sampled at ``t`` [s] (``x``, ``x_ref`` in metres); ``failed``:
    the run stopped early or raised."""
    amp = abs(amplitude)
    with np.errstate(all="ignore"):
        e = (x_ref - x) / amp
        finite = bool(np.all(np.isfinite(x)))
        nrms = float(np.sqrt(np.mean(e * e))) if len(e) else math.inf
        nmax = float(np.max(np.abs(e))) if len(e) else math.inf
    top = float(np.max(x_ref))
    overshoot = (float(np.max(x)) - top) / amp if finite else math.inf
    t10, t90 = first_time(t, x, 0.1 * top), first_time(t, x, 0.9 * top)
    rise = None if t10 is None or t90 is None else t90 - t10
    t50, t50_ref = first_time(t, x, 0.5 * top), first_time(t, x_ref, 0.5 * top)
    lead = None if t50 is None or t50_ref is None else t50_ref - t50
    diverged = failed or not finite or not (nmax <= DIVERGENCE_FACTOR)
    every = max(1, round(SHAPE_SPACING / (t[1] - t[0]))) if len(t) > 1 else 1
    shape = tuple(float(v) for v in x[::every] / amp) if finite else ()
    return Response(nrms, nmax, overshoot, rise, lead, diverged, shape)


def choose_pi_gain(points: dict[float, Response]) -> tuple[float, float | None]:
    """The rule :data:`PI_GAIN_RULE` on the runs so far: ``(gain, other)`` where ``other`` is the
    overshooting neighbour to bisect towards (``None``: the gain is final)."""
    gains = sorted(points)
    over = {k: points[k].diverged or points[k].overshoot > NO_OVERSHOOT for k in gains}
    ok = [k for k in gains if not over[k]]
    if not ok:
        return min(gains, key=lambda k: (points[k].diverged, points[k].overshoot)), None

    def rise(k: float) -> float:
        r = points[k].rise
        return math.inf if r is None else r

    pairs = [(k, n) for i, k in enumerate(gains) if not over[k]
             for n in (gains[i - 1] if i else None, gains[i + 1] if i + 1 < len(gains) else None)
             if n is not None and over[n]]
    if not pairs:
        return min(ok, key=lambda k: (rise(k), k)), None
    return min(pairs, key=lambda p: p[0])


def bisect_gain(a: float, b: float) -> float:
    return math.sqrt(a * b)


def shape_difference(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """RMS of the difference of two normalized responses (``x / amplitude``) over their common samples."""
    n = min(len(a), len(b))
    if n == 0:
        return math.inf
    d = np.asarray(a[:n]) - np.asarray(b[:n])
    return float(np.sqrt(np.mean(d * d)))


def _in(value: float | None, low: float, high: float) -> bool:
    return value is not None and low <= value <= high


def _fmt(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.3g}{unit}"


def judge(runs: dict[str, Response], kc_pi: float) -> list[Verdict]:
    """The verdicts on S1-S7 by :data:`CRITERIA`, from the runs of :data:`RUNS` (``kc_pi``: the S1 gain)."""
    p25, p400 = runs["pi_25"], runs["pi_400"]
    f25, f400, f125 = runs["ff_25"], runs["ff_400"], runs["ff125_400"]
    a25, a400 = runs["aff_25"], runs["aff_400"]
    out = []

    s1 = (not p25.diverged and _in(p25.rise, RISE_PI / RISE_FACTOR, RISE_PI * RISE_FACTOR)
          and p25.overshoot <= NO_OVERSHOOT)
    out.append(Verdict(1, s1, f"Kc {kc_pi:.3g}: rise {_fmt(p25.rise, ' s')}, overshoot {100 * p25.overshoot:.3g} %",
                       {"kc_pi": kc_pi, "rise_pi_25": p25.rise, "overshoot_pi_25": p25.overshoot}))

    shape = shape_difference(p25.shape, p400.shape)
    s2 = p400.diverged or (p400.nrms > p25.nrms and shape > SHAPE_DIFFERENT)
    out.append(Verdict(2, s2, f"nRMS {100 * p25.nrms:.3g} -> {100 * p400.nrms:.3g} %, shape {100 * shape:.3g} %",
                       {"nrms_pi_25": p25.nrms, "nrms_pi_400": p400.nrms, "shape": shape}))

    band = (RISE_FF / RISE_FACTOR, RISE_FF * RISE_FACTOR)
    s3 = all(not r.diverged and _in(r.rise, *band) for r in (f25, f400))
    out.append(Verdict(3, s3, f"rise {_fmt(f25.rise, ' s')} / {_fmt(f400.rise, ' s')}",
                       {"rise_ff_25": f25.rise, "rise_ff_400": f400.rise}))

    s4 = all(not r.diverged and r.overshoot > NO_OVERSHOOT and r.lead is not None and r.lead > 0 for r in (f25, f400))
    out.append(Verdict(4, s4, f"overshoot {100 * f25.overshoot:.3g} / {100 * f400.overshoot:.3g} %, "
                              f"lead {_fmt(f25.lead, ' s')} / {_fmt(f400.lead, ' s')}",
                       {"overshoot_ff_25": f25.overshoot, "overshoot_ff_400": f400.overshoot,
                        "lead_ff_25": f25.lead, "lead_ff_400": f400.lead}))

    r5 = a400.nrms / a25.nrms if a25.nrms > 0 else math.inf
    l5 = log_ratio(a400.nrms, a25.nrms)
    l_pi, l_ff = log_ratio(p400.nrms, p25.nrms), log_ratio(f125.nrms, f25.nrms)
    within = (1 / RATIO <= r5 <= RATIO) or same(a400.nrms, a25.nrms)
    s5 = not (a25.diverged or a400.diverged) and within and l5 < l_pi and l5 < l_ff
    out.append(Verdict(5, s5, f"R5 {r5:.3g}, |ln R| AFF {l5:.3g} / PI {l_pi:.3g} / FF {l_ff:.3g}",
                       {"R5": r5, "ln_aff": l5, "ln_pi": l_pi, "ln_ff": l_ff}))

    worst, numbers, s6 = 0.0, {}, True
    for amp, nominal in ((25, a25), (400, a400)):
        for p in POOR:
            rel, ok = not_degraded(runs[f"aff_{p}70_{amp}"], nominal, NOT_DEGRADED)
            s6 = s6 and ok
            numbers[f"rel_{p}_{amp}"] = rel
            if not ok:
                worst = max(worst, rel)
    out.append(Verdict(6, s6, "all within" if s6 else f"worst change {100 * worst:.3g} %", numbers))

    r7 = f125.nrms / f400.nrms if f400.nrms > 0 else math.inf
    s7 = not f400.diverged and r7 > RATIO and not same(f125.nrms, f400.nrms)
    out.append(Verdict(7, s7, f"nRMS {100 * f125.nrms:.3g} vs {100 * f400.nrms:.3g} %",
                       {"nrms_ff125_400": f125.nrms, "nrms_ff_400": f400.nrms, "R7": r7}))
    return out


def criteria_text() -> list[str]:
    """The criteria as printed in the report, one line each."""
    return [f"S{n} ({STATEMENTS[n]}): {CRITERIA[n]}" for n in sorted(CRITERIA)] + [f"S1 gain: {PI_GAIN_RULE}"]
