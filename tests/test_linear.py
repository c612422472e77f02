"""Exactness of :class:`model.linear.LinearMode` (transition coefficients and velocity zeros).

``LinearMode(J, c, k).response(t)`` must equal the exponential of the augmented matrix
``[[0, 1, 0], [-k/J, -c/J, 1/J], [0, 0, 0]] * t``, whose upper 2x3 block holds ``xx xv xf`` and
``vx vv vf``. The reference is ``mpmath.expm`` with the float inputs taken as exact. At 100 digits
mpmath's Taylor scaling-and-squaring is only accurate *relative to the matrix norm*: a coefficient
like ``vf = 2.1e-151`` comes out as ``-1.1e-116``. So the reference is evaluated at 400 and at
440 digits, and the test first checks that the two agree to 30 digits on every coefficient above
the underflow limit.

Accuracy required of every coefficient (``q = LinearMode.q``: the phase error of an oscillatory
mode grows like ``q*t``)::

    |got - ref| <= 1e-11 * (1 + q*t) * |ref| + 1e-300

Coefficients whose exact value is below 1e-280 in magnitude are not compared; there
``|got| < 1e-270`` is required instead (they must underflow rather than blow up).

``velocity_zeros(x0, v0, f, t_end)`` is checked against the velocity ``vx*x0 + vv*v0 + vf*f``
evaluated through ``response`` (itself verified above): the
velocity must vanish at each returned zero to ``1e-9*max|v|``, and every sign change must lie within
``1e-9*t_end`` of a returned zero.
"""
import math
import random
from itertools import pairwise

import mpmath as mp
import pytest

from ballscrew_cosim.model.linear import LinearMode, Response
from ballscrew_cosim.model.params import PRESETS

REL_TOL = 1e-11
UNDERFLOW_REF = 1e-280
UNDERFLOW_GOT = 1e-270
REFERENCE_DPS = (400, 440)
REFERENCE_AGREEMENT = mp.mpf("1e-30")
NEAR_CRITICAL = (-1e-3, -1e-6, -1e-12, 0.0, 1e-12, 1e-6, 1e-3)
PRESET_TIMES = (1e-6, 1e-5, 1e-3, 1e-2, 0.1, 1.0)


def _log_uniform(rng, lo, hi):
    return 10.0 ** rng.uniform(math.log10(lo), math.log10(hi))


def _ids(cases):
    return [f"case{i}" for i in range(len(cases))]


def _exact_response(J, c, k, t):
    """The six coefficients as mpf, certified by agreement of two working precisions."""
    levels = []
    for dps in REFERENCE_DPS:
        with mp.workdps(dps):
            Jm, cm, km, tm = (mp.mpf(x) for x in (J, c, k, t))
            E = mp.expm(mp.matrix([[0, 1, 0], [-km / Jm, -cm / Jm, 1 / Jm], [0, 0, 0]]) * tm)
            levels.append([E[0, 0], E[0, 1], E[1, 0], E[1, 1], E[0, 2], E[1, 2]])
    low, high = levels
    for name, a, b in zip(Response._fields, low, high, strict=True):
        if abs(b) >= UNDERFLOW_REF:
            assert abs(a - b) <= REFERENCE_AGREEMENT * abs(b), f"mpmath reference of {name} not converged"
    return high


def _random_cases(n, seed):
    """``(J, c, k, t)`` log-uniform over the tested box, with ``c = 0`` and ``k = 0`` 10% each."""
    rng = random.Random(seed)
    cases = []
    for _ in range(n):
        J = _log_uniform(rng, 1e-6, 10.0)
        c = 0.0 if rng.random() < 0.1 else _log_uniform(rng, 1e-6, 1e3)
        k = 0.0 if rng.random() < 0.1 else _log_uniform(rng, 1e-4, 1e4)
        cases.append((J, c, k, _log_uniform(rng, 1e-7, 10.0)))
    return cases


def _near_critical_cases(per_offset, seed):
    """``c = 2*sqrt(J*k)*(1 + d)``; ``t = tau/omega_n`` with ``tau`` in [1e-3, 1e3] (clipped to
    [1e-7, 10] s), so that the times where the damping regime matters are actually sampled."""
    rng = random.Random(seed)
    cases = []
    for d in NEAR_CRITICAL:
        for _ in range(per_offset):
            J = _log_uniform(rng, 1e-6, 10.0)
            k = _log_uniform(rng, 1e-4, 1e4)
            t = _log_uniform(rng, 1e-3, 1e3) / math.sqrt(k / J)
            cases.append((J, 2.0 * math.sqrt(J * k) * (1.0 + d), k, min(max(t, 1e-7), 10.0)))
    return cases


def _preset_cases():
    cases = []
    for name, P in PRESETS.items():
        for mode, c, k in (("stick", P.B + P.Br, P.K), ("slip", P.B, 0.0)):
            cases += [pytest.param(P.J, c, k, t, id=f"{name}-{mode}-t{t:g}") for t in PRESET_TIMES]
    return cases


def _check_response(J, c, k, t):
    """All six coefficients against the reference, to the tolerance of the module docstring."""
    mode = LinearMode(J, c, k)
    got = mode.response(t)
    ref = _exact_response(J, c, k, t)
    rel = REL_TOL * (1.0 + mode.q * t)
    failures = []
    for name, g, r in zip(Response._fields, got, ref, strict=True):
        if abs(r) < UNDERFLOW_REF:
            if not abs(g) < UNDERFLOW_GOT:
                failures.append(f"{name}: got {g!r}, exact {mp.nstr(r, 5)} (should underflow)")
        elif abs(mp.mpf(g) - r) > rel * abs(r) + mp.mpf("1e-300"):
            failures.append(f"{name}: got {g!r}, exact {mp.nstr(r, 17)}, "
                            f"rel. error {mp.nstr(abs(g - r) / abs(r), 3)} > {rel:.2e}")
    assert not failures, f"LinearMode({J!r}, {c!r}, {k!r}).response({t!r}): " + "; ".join(failures)


RANDOM_CASES = _random_cases(250, seed=1)
NEAR_CRITICAL_CASES = _near_critical_cases(12, seed=2)


@pytest.mark.parametrize("J, c, k, t", RANDOM_CASES, ids=_ids(RANDOM_CASES))
def test_response_random(J, c, k, t):
    """J in [1e-6, 10], c in {0} + [1e-6, 1e3], k in {0} + [1e-4, 1e4], t in [1e-7, 10] s."""
    _check_response(J, c, k, t)


@pytest.mark.parametrize("J, c, k, t", NEAR_CRITICAL_CASES, ids=_ids(NEAR_CRITICAL_CASES))
def test_response_near_critical_damping(J, c, k, t):
    """c = 2*sqrt(J*k)*(1 + d), d in {0, +/-1e-12, +/-1e-6, +/-1e-3}."""
    _check_response(J, c, k, t)


@pytest.mark.parametrize("J, c, k, t", _preset_cases())
def test_response_presets(J, c, k, t):
    """Stick (c = B + Br, k = Kr*(1+A)) and slip (c = B, k = 0) modes of both presets."""
    _check_response(J, c, k, t)


# -- velocity zeros ------------------------------------------------------------------------------
ZERO_VELOCITY_TOL = 1e-9  # |v(zero)| relative to max |v| over the step
ZERO_LOCATION_TOL = 1e-9  # distance of a sign change to the nearest returned zero, relative to t_end
GRID_POINTS = 2000
BISECTION_WIDTH = 1e-10  # sign changes found on the grid are narrowed to this * t_end


def _velocity(mode, x0, v0, f, t):
    """``(v(t), resolved)`` with ``v(t) = vx*x0 + vv*v0 + vf*f`` from ``response``.

    ``resolved`` is False where the sign of ``v`` is not determined by the coefficients' accuracy
    (``|v|`` below 10x the error bound ``1e-11*(1 + q*t)`` of the summed terms) or where a
    coefficient is in the underflow range.
    """
    r = mode.response(t)
    v = r.vx * x0 + r.vv * v0 + r.vf * f
    size = abs(r.vx * x0) + abs(r.vv * v0) + abs(r.vf * f)
    coefficients_normal = all(x == 0.0 or abs(x) >= UNDERFLOW_REF for x in (r.vx, r.vv, r.vf))
    resolved = coefficients_normal and abs(v) > 10.0 * REL_TOL * (1.0 + mode.q * t) * size
    return v, resolved


def _sign_changes(mode, x0, v0, f, t_end):
    """Sign changes of the velocity: brackets from a uniform grid of resolved points, each narrowed
    by bisection to ``BISECTION_WIDTH*t_end``; returns ``(brackets, max |v| on the grid)``."""
    points = []
    vmax = 0.0
    for i in range(GRID_POINTS + 1):
        t = t_end * i / GRID_POINTS
        v, resolved = _velocity(mode, x0, v0, f, t)
        vmax = max(vmax, abs(v))
        if resolved:
            points.append((t, v))
    brackets = []
    for (ta, va), (tb, vb) in pairwise(points):
        if (va > 0.0) == (vb > 0.0):
            continue
        while tb - ta > BISECTION_WIDTH * t_end:
            tm = 0.5 * (ta + tb)
            vm = _velocity(mode, x0, v0, f, tm)[0]
            if vm == 0.0:
                ta = tb = tm
            elif (vm > 0.0) == (va > 0.0):
                ta = tm
            else:
                tb = tm
        brackets.append((ta, tb))
    return brackets, vmax


def _check_velocity_zeros(J, c, k, x0, v0, f, t_end):
    """``velocity_zeros(x0, v0, f, t_end)`` against the velocity evaluated through ``response``
    (see ``test_velocity_zeros_random``)."""
    mode = LinearMode(J, c, k)
    zeros = mode.velocity_zeros(x0, v0, f, t_end)
    label = f"LinearMode({J!r}, {c!r}, {k!r}), x0={x0!r}, v0={v0!r}, f={f!r}, t_end={t_end!r}"
    assert all(0.0 < z < t_end for z in zeros), f"{label}: zeros {zeros} outside (0, t_end)"
    assert zeros == sorted(zeros), f"{label}: zeros not increasing"
    brackets, vmax = _sign_changes(mode, x0, v0, f, t_end)
    for z in zeros:
        v = _velocity(mode, x0, v0, f, z)[0]
        assert abs(v) <= ZERO_VELOCITY_TOL * vmax, f"{label}: v({z!r}) = {v!r}, max |v| = {vmax!r}"
    slack = ZERO_LOCATION_TOL * t_end
    for ta, tb in brackets:
        if ta <= slack or tb >= t_end - slack:
            continue  # a zero this close to an end may round out of the open interval (0, t_end)
        assert any(ta - slack <= z <= tb + slack for z in zeros), (
            f"{label}: velocity changes sign in [{ta!r}, {tb!r}], returned zeros {zeros[:5]}")


def _velocity_zero_cases(n, seed):
    """Random modes (30% near critical), ``x0`` in [-1, 1], ``v0`` and ``f`` on the mode's scales
    (``v0 = 0`` in 10%); ``t_end`` log-uniform, capped at 40 half periods for oscillatory modes."""
    rng = random.Random(seed)
    cases = []
    for _ in range(n):
        J = _log_uniform(rng, 1e-6, 10.0)
        k = 0.0 if rng.random() < 0.15 else _log_uniform(rng, 1e-4, 1e4)
        if k > 0.0 and rng.random() < 0.3:
            c = 2.0 * math.sqrt(J * k) * (1.0 + rng.choice(NEAR_CRITICAL))
        else:
            c = 0.0 if rng.random() < 0.15 else _log_uniform(rng, 1e-6, 1e3)
        mode = LinearMode(J, c, k)
        rate = max(mode.rate, 1e-3)
        t_end = _log_uniform(rng, 1e-7, 10.0)
        if mode.disc < 0.0:
            t_end = min(t_end, 40.0 * math.pi / mode.q)
        x0 = rng.uniform(-1.0, 1.0)
        v0 = 0.0 if rng.random() < 0.1 else rng.uniform(-1.0, 1.0) * rate
        f = rng.uniform(-1.0, 1.0) * (k if k > 0.0 else J * rate * rate)
        cases.append((J, c, k, x0, v0, f, t_end))
    return cases


VELOCITY_ZERO_CASES = _velocity_zero_cases(500, seed=3)


@pytest.mark.parametrize("J, c, k, x0, v0, f, t_end", VELOCITY_ZERO_CASES, ids=_ids(VELOCITY_ZERO_CASES))
def test_velocity_zeros_random(J, c, k, x0, v0, f, t_end):
    """At each returned zero ``|v| <= 1e-9*max|v|``; every sign change of ``v`` on a 2000-point grid
    (narrowed by bisection) lies within ``1e-9*t_end`` of a returned zero, except within
    ``1e-9*t_end`` of either end of the step."""
    _check_velocity_zeros(J, c, k, x0, v0, f, t_end)


def test_velocity_zero_late_in_step_of_table1_stick_mode():
    """Table 1 stick mode (eigenvalues -0.115 and -58,400 1/s) over a step of 1 ms, started with a
    velocity that is almost purely the fast mode (the slow component is 1e-13 of ``v0``). The
    velocity then changes sign once, at ~0.51 ms; the zero is computed here to 30 digits from the
    float inputs, and ``velocity_zeros`` must return it to within ``1e-9*t_end``."""
    P = PRESETS["table1"]
    J, c, k = P.J, P.B + P.Br, P.K
    x0, v0, f, t_end = 0.0, 1e-3, 2.876717850922791e-08, 1e-3
    with mp.workdps(60):
        Jm, cm, km = mp.mpf(J), mp.mpf(c), mp.mpf(k)
        root = mp.sqrt((cm / Jm) ** 2 - 4 * km / Jm)
        l1, l2 = (-cm / Jm + root) / 2, (-cm / Jm - root) / 2
        alpha = ((mp.mpf(f) - km * x0) / Jm + l1 * v0) / (l1 - l2)  # v = alpha*e^(l1 t) + beta*e^(l2 t)
        exact = float(mp.log((alpha - v0) / alpha) / (l1 - l2))
    zeros = LinearMode(J, c, k).velocity_zeros(x0, v0, f, t_end)
    assert len(zeros) == 1 and abs(zeros[0] - exact) <= ZERO_LOCATION_TOL * t_end, (
        f"velocity_zeros returned {zeros}, exact zero {exact!r} (tolerance {ZERO_LOCATION_TOL * t_end:g} s)")
    _check_velocity_zeros(J, c, k, x0, v0, f, t_end)
