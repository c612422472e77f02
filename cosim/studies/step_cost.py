"""The grid behind the bound on the cost of one step (issue 11, item 3): extreme accepted parameter
sets x steps 1e-6..1e6 s x held torques around breakaway, each ``Plant.advance`` timed and its peak
extra memory traced. Used by ``ballscrew bench`` (the worst figures) and by tests/test_step_cost.py
(the bound, per step, in a subprocess with a memory cap).

The sets: the presets; the cases of the issue (an underdamped ``dual-mode`` with ``Br = 0``, which
took 54 s and 1.4 GB per 1e5 s step, and ``Kr = 1e14``, 100x slower per step); stick modes at the
rate limit of ``model.params.check_model`` (undamped, lightly, critically and over damped); and each
parameter at an extreme (``J``, ``theta0`` at their lower limits and at 1e300, ``A = 1e20``, ``Kr = 0``).
"""
from __future__ import annotations

import time
import tracemalloc
from collections.abc import Iterator
from dataclasses import replace

from ...model.linear import MAX_RATE
from ...model.params import J_MIN, PRESETS, THETA0_MIN, PlantParams
from ...model.plant import Mode, Plant, PlantState

REPEATS = 3  # the time of a step is the least of this many (the machine is shared: a spike is not the step)
STEPS = (1e-6, 1e-4, 1e-2, 1.0, 1e2, 1e4, 1e6)
#: Held torques as multiples of breakaway ``Kr*(1+A)*theta0`` (1 N.m where that is 0).
TORQUES = (0.0, 0.3, 0.5, 0.999, 1.0, 1.001, 2.0, -3.0)
SEQUENCE = (2.0, -0.5, 0.5, -2.0, 0.9, 0.0, 1.2, -0.2)  # stepped in turn from rest, the state carried

TABLE1, DUAL = PRESETS["table1"], PRESETS["dual-mode"]


def at_rate(zeta: float, J: float = 2.5e-4, fraction: float = 0.999) -> PlantParams:
    """A stick mode at ``fraction`` of the rate limit with damping ratio ``zeta`` (``Br`` carries it)."""
    w = fraction * MAX_RATE / (1.0 + 2.0 * zeta)  # rate = 2*zeta*w + w
    return PlantParams(J=J, B=0.0, Br=2.0 * zeta * w * J, Kr=J * w * w, theta0=1e-7, A=0.0)


PARAMETER_SETS = {
    "table1": TABLE1,
    "dual-mode": DUAL,
    "dual-mode Br=0 (underdamped; 54 s and 1.4 GB per 1e5 s step before)": replace(DUAL, Br=0.0),
    "dual-mode B=Br=0 (undamped)": replace(DUAL, B=0.0, Br=0.0),
    "dual-mode B=1e-300, Br=0 (damped, but periodic to rounding)": replace(DUAL, B=1e-300, Br=0.0),
    "table1 Kr=1e14 (100x slower per step before)": replace(TABLE1, Kr=1e14),
    "undamped at the rate limit": at_rate(0.0),
    "zeta=1e-6 at the rate limit": at_rate(1e-6),
    "critically damped at the rate limit": at_rate(1.0),
    "overdamped at the rate limit": PlantParams(B=0.5 * MAX_RATE * 2.5e-4, Br=0.499 * MAX_RATE * 2.5e-4, Kr=1e-3),
    "J=1e-300, Kr at the rate limit": at_rate(0.01, J=1e-300),
    "J=J_MIN, free mass": PlantParams(J=J_MIN, B=0.0, Br=0.0, Kr=0.0),
    "J=1e300": replace(TABLE1, J=1e300),
    "theta0=THETA0_MIN": replace(DUAL, theta0=THETA0_MIN),
    "theta0=1e300": replace(TABLE1, theta0=1e300),
    "A=1e20, Kr=1e-10": replace(TABLE1, Kr=1e-10, A=1e20),
    "Kr=0": replace(DUAL, Kr=0.0),
}


def _calls(P: PlantParams) -> Iterator[tuple[float, float, PlantState | None]]:
    """``(h, torque, start state or None for the previous end state)`` of the grid."""
    scale = P.breakaway_torque if P.breakaway_torque > 0.0 else 1.0
    for h in STEPS:
        for m in TORQUES:
            yield h, m * scale, PlantState()
        for i, m in enumerate(SEQUENCE):
            yield h, m * scale, PlantState() if i == 0 else None


def measure_steps(P: PlantParams) -> list[dict]:
    """Each call of the grid: its time (untraced), peak extra traced memory, start and end state."""
    plant = Plant(P)
    calls = list(_calls(plant.params))
    records: list[dict] = []
    state = PlantState()  # replaced by the first call's start state
    for h, u, start in calls:
        state = start if start is not None else state
        seconds = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            end = plant.advance(state, u, h)
            seconds.append(time.perf_counter() - t0)
        records.append({"h": h, "u": u, "start": list(state), "end": list(end), "s": min(seconds)})
        state = end
    tracemalloc.start()
    for record in records:
        theta, omega, p, mode = record["start"]
        start = PlantState(theta, omega, p, Mode(mode))
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        plant.advance(start, record["u"], record["h"])
        record["bytes"] = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    return records
