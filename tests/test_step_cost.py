"""Cost of one step and the parameter limits (issue 11, item 3).

Target: for any accepted parameters and any step size, one ``Plant.advance`` (and one FMU ``doStep``)
takes under 10 ms and 50 MB of extra memory. Asserted here with a generous margin (100 ms, 200 MB)
over a grid of extreme accepted parameter sets (at the rate limit of ``model.params.check_model``,
undamped, lightly/critically/over damped, tiny and huge ``J``, ``theta0``, ``A``) x steps 1e-6..1e6 s
x held torques around breakaway, from rest and along a torque sequence (so that slip states are
stepped too). Each parameter set runs in a subprocess whose address space is capped at its size
after the imports plus the memory bound (``RLIMIT_AS``) and which has a timeout: a runaway step
(before the fix, ``Kr = 1e300`` was killed by the kernel on a 23 GB machine and a 1e5 s step of an
underdamped mode took 54 s and 1.4 GB) is a failed test, not a dead session. The time of each step is
measured without tracing (the least of 3 runs); its peak extra memory in a second pass under ``tracemalloc``.

Where cheap, the end state is checked against an independent closed form: after a step much longer
than the slowest time constant the plant is at its equilibrium (stick at ``p = u/K``, or slip at the
terminal velocity ``(u - Kr*theta0)/B`` once both the approach to breakaway and the slip have decayed);
an undamped stick mode under a torque below half of
breakaway follows ``p = (u/K)*(1 - cos(w*t))`` from rest.
"""
from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from ballscrew_cosim.cosim.studies.step_cost import PARAMETER_SETS, at_rate, measure_steps
from ballscrew_cosim.model.linear import MAX_RATE, LinearMode
from ballscrew_cosim.model.params import J_MIN, PRESETS, THETA0_MIN, PlantParams
from ballscrew_cosim.model.plant import Mode, Plant, PlantState, _bracketed_root
from tests.fmi_helpers import refused

TIME_LIMIT_S = 0.1  # per step (the target is 10 ms)
MEMORY_LIMIT_B = 200 * 2**20  # per step (the target is 50 MB)
SUBPROCESS_TIMEOUT_S = 120.0
EQUILIBRIUM_DECAYS = 50.0  # a step this many slowest time constants long ends at the equilibrium
REPO = Path(__file__).resolve().parents[1]

TABLE1, DUAL = PRESETS["table1"], PRESETS["dual-mode"]

#: Sets whose long steps leave the float range (``u/J*h**2`` overflows; at ``u = 0`` the coefficient
#: ``h**2/(2*J)`` alone does, and times 0 gives NaN).
OVERFLOWS = {"J=J_MIN, free mass"}


# -- the measurement, run in a subprocess (see _run) --------------------------------------------------
def _vm_bytes() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))


def _child() -> None:
    """Entry point of the subprocess: cap the address space, measure, print the records as JSON."""
    limit = _vm_bytes() + MEMORY_LIMIT_B
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    print(json.dumps(measure_steps(PlantParams(**json.loads(sys.argv[1])))))


def _run(script: str, *args: str) -> str:
    run = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT_S, cwd=REPO)
    assert run.returncode == 0, f"exit {run.returncode}: {run.stderr[-2000:]}"
    return run.stdout.strip().splitlines()[-1]


# -- independent checks ---------------------------------------------------------------------------------
def _slowest_rate(P: PlantParams) -> float:
    """Decay rate [1/s] of the slowest stick-mode component (0 if undamped or a free mass)."""
    a, w2 = (P.B + P.Br) / P.J, P.K / P.J
    if a * a > 4.0 * w2:
        return w2 / (0.5 * a + math.sqrt(0.25 * a * a - w2))  # -lam1, without cancellation
    return 0.5 * a


def _check_end(P: PlantParams, h: float, u: float, end: PlantState) -> str | None:
    """The end state of a step from rest against a closed form where one is cheap; a message or None."""
    theta, omega, p, mode = end
    if abs(u) < P.coulomb_torque and h * _slowest_rate(P) >= EQUILIBRIUM_DECAYS:
        ok = mode == Mode.STICK and abs(p - u / P.K) <= 1e-9 * P.theta0 and abs(omega) * h <= 1e-9 * P.theta0
        return None if ok else f"expected rest in stick at p = u/K = {u / P.K!r}"
    if u > P.breakaway_torque and h * min(_slowest_rate(P), P.B / P.J) >= EQUILIBRIUM_DECAYS:
        terminal = (u - P.coulomb_torque) / P.B
        ok = mode == Mode.SLIP_POS and abs(omega - terminal) <= 1e-9 * terminal
        return None if ok else f"expected slip at the terminal velocity {terminal!r}"
    if P.B == P.Br == 0.0 and P.K > 0.0 and 0.0 <= u <= 0.45 * P.breakaway_torque:
        w = math.sqrt(P.K / P.J)
        tol = 1e-9 * (1.0 + w * h) * P.theta0
        if w * h <= 1e6:  # beyond it the phase w*h itself is not resolved in floats
            ok = mode == Mode.STICK and abs(p - u / P.K * (1.0 - math.cos(w * h))) <= tol
            ok = ok and abs(omega - u / P.K * w * math.sin(w * h)) <= tol * w
            return None if ok else "expected the undamped oscillation (u/K)*(1 - cos(w*t))"
    return None


@pytest.mark.parametrize("name", PARAMETER_SETS)
def test_one_step_is_bounded_in_time_and_memory(name):
    P = PARAMETER_SETS[name]
    out = _run("from tests.test_step_cost import _child; _child()", json.dumps(P.as_dict()))
    failures = []
    for r in json.loads(out):
        label = f"h = {r['h']:g} s, u = {r['u']!r} N.m from {r['start']}"
        end = PlantState(*r["end"][:3], Mode(r["end"][3]))
        if r["s"] > TIME_LIMIT_S or r["bytes"] > MEMORY_LIMIT_B:
            failures.append(f"{label}: {r['s'] * 1e3:.1f} ms, {r['bytes'] / 2**20:.1f} MB")
        if name in OVERFLOWS and not all(map(math.isfinite, end[:3])):
            continue  # beyond the float range: the plant slave refuses such a step (issue 11, item 4)
        if not abs(end.p) <= P.theta0:
            failures.append(f"{label}: |p| = {abs(end.p)!r} > theta0")
        if r["start"] == list(PlantState()):
            message = _check_end(P, r["h"], r["u"], end)
            if message:
                failures.append(f"{label}: {message}, got {end}")
    assert not failures, f"{name} ({P}): " + "; ".join(failures[:10])



_FMU_STEP = '''
import json, resource, sys, time
from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from tests.fmi_helpers import initialized
from tests.test_step_cost import MEMORY_LIMIT_B, _vm_bytes

fmu = FmuFile(sys.argv[1])
params, torque, h = json.loads(sys.argv[2])
inst = initialized(fmu, "cost", **params)
inst.slave.setReal([inst.vr("torque")], [torque])
limit = _vm_bytes() + MEMORY_LIMIT_B
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
t0 = time.perf_counter()
inst.slave.doStep(0.0, h)
elapsed = time.perf_counter() - t0
print(json.dumps([elapsed, inst.slave.getReal([inst.vr("p")])[0]]))
'''


@pytest.mark.parametrize("params, h", [
    ({"Kr": DUAL.Kr, "theta0": DUAL.theta0, "Br": 0.0}, 1e5),  # 54 s and 1.4 GB before
    ({"Kr": 1e14}, 1e-4),  # 100x slower per step before
    ({**at_rate(1e-6).as_dict(), "lead": 1e-3}, 1e6),
])
def test_one_fmu_step_is_bounded_in_time_and_memory(plant_fmu, params, h):
    """One doStep of the plant FMU, in a subprocess with the address space capped as above, under half of
    breakaway: the time bound holds and ``p`` is the stepper's."""
    P = replace(TABLE1, **params)
    torque = 0.5 * P.breakaway_torque
    elapsed, p = json.loads(_run(_FMU_STEP, str(plant_fmu), json.dumps([params, torque, h])))
    assert elapsed <= TIME_LIMIT_S, f"doStep of {h} s took {elapsed * 1e3:.1f} ms"
    assert p == Plant(P).advance(PlantState(), torque, h).p


# -- the parameter limits -------------------------------------------------------------------------------
RATE = "stick-mode rate (B+Br)/J + sqrt(Kr*(1+A)/J)"
LIMIT_CASES = [  # (parameters, message start, limit as printed)
    ({"Kr": 1e300}, f"{RATE} = 6.48074069840786e+151 is out of range", f"<= {MAX_RATE:g} 1/s"),
    ({"A": 1e300}, f"{RATE} = 8e+151 is out of range", f"<= {MAX_RATE:g} 1/s"),
    ({"J": 1e-200}, f"{RATE} = 1.46e+201 is out of range", f"<= {MAX_RATE:g} 1/s"),
    ({"B": 1e200}, f"{RATE} = 4e+203 is out of range", f"<= {MAX_RATE:g} 1/s"),
    ({"Br": 1e200}, f"{RATE} = 4e+203 is out of range", f"<= {MAX_RATE:g} 1/s"),
    ({"Kr": 1e308, "A": 1e308}, f"{RATE} = inf is out of range", f"<= {MAX_RATE:g} 1/s"),
    ({"J": 1e-309, "B": 0.0, "Br": 0.0, "Kr": 0.0}, "J = 1e-309 is out of range", f">= {J_MIN:g} kg.m2"),
    ({"theta0": 5e-324}, "theta0 = 5e-324 is out of range", f">= {THETA0_MIN:g} rad"),
    ({"Kr": 1e10, "theta0": 1e300}, "breakaway torque Kr*(1+A)*theta0 = inf is out of range", "<= 1.79769e+308 N.m"),
    ({"Kr": 0.0, "theta0": 1e300, "lead": 1e300}, "breakaway travel lead*theta0 = inf is out of range",
     "<= 1.79769e+308 m"),
]


@pytest.mark.parametrize("params, start, limit", LIMIT_CASES)
def test_each_limit_refuses_naming_value_and_limit(params, start, limit):
    with pytest.raises(ValueError) as info:
        replace(TABLE1, **params)
    assert str(info.value) == f"{start} (must be {limit})"


@pytest.mark.parametrize("params, start, limit", LIMIT_CASES[:2] + LIMIT_CASES[6:8])
def test_the_plant_fmu_refuses_each_limit_at_initialization(plant_file, params, start, limit):
    inst = plant_file.instantiate("limit")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([inst.vr(k) for k in params], list(params.values()))
    refused(s.exitInitializationMode, status="fatal")
    assert inst.last_message() == f"{start} (must be {limit})"
    inst.free()


def test_the_limits_sit_where_they_are_derived():
    """Just inside each limit the model is accepted and its stepper finite; beyond the rate limit the
    stepper's series does overflow (a critically damped mode at 2x the limit: NaN coefficients)."""
    w = 2.0 * MAX_RATE
    assert any(math.isnan(x) for x in LinearMode(1.0, 2.0 * w, w * w).response(0.5 / w))
    assert math.isfinite(1.0 / J_MIN) and math.isinf(1.0 / math.nextafter(J_MIN, 0.0))
    for P in (at_rate(0.0, fraction=1.0), at_rate(1.0, fraction=1.0), replace(DUAL, theta0=THETA0_MIN),
              PlantParams(J=J_MIN, B=0.0, Br=0.0, Kr=0.0)):
        plant = Plant(P)
        for h in (1e-12, 1e-9, 1e-6):
            end = plant.advance(PlantState(), 2.0 * P.breakaway_torque, h)
            assert all(map(math.isfinite, end[:3])), f"{P}, h = {h}: {end}"


def test_event_root_many_decades_below_the_step_is_located():
    """A crossing 1e-150 s into a bracket of 1e4 s (a free mass of tiny ``J`` under a large torque):
    200 Newton/bisection halvings stopped at 6e-57 s; bisecting the floats reaches it to a few ulps."""
    root = _bracketed_root(lambda t: t * t - 1e-300, lambda t: 2.0 * t, 0.0, 1e4)
    assert abs(root - 1e-150) <= 4.0 * math.ulp(1e-150), root
