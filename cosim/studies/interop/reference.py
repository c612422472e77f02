"""The references the importers are compared with, and the measures of deviation.

The closed-loop reference is the project's master (run in the calling process); the plant-alone
reference is ``model.plant.Plant`` stepped with the same torques and step sizes.
"""
from __future__ import annotations

import math

import numpy as np

from . import InteropError

STEP = 1e-4  # the scenario's communication step [s]
STEP_NS = 100_000  # the same in libcosim's integer nanoseconds
PLANT_STEP = 1e-3  # plant-alone runs [s]


def master_run(plant_file, controller_file, scenario) -> dict[str, np.ndarray]:
    """The project's master on ``scenario`` (its algorithm as given): time, x, torque, theta per step."""
    from ...loop.scenario import run_scenario

    rows, result = run_scenario(scenario, plant_file, controller_file)
    if result.error:
        raise InteropError(f"master: {result.error}")
    return {"time": rows["time"].copy(), "x": rows["x"].copy(), "torque": rows["torque"].copy(),
            "theta": rows["theta"].copy()}


def plant_reference(params, torques: np.ndarray, steps: np.ndarray) -> dict[str, np.ndarray]:
    """``model.plant.Plant`` from rest, torque ``torques[k]`` held over step ``k`` of size ``steps[k]``:
    theta, x and sticking at the start and after every step."""
    from ....model.plant import Mode, Plant, PlantState

    plant = Plant(params)
    state = plant.settle(PlantState(), float(torques[0]) if len(torques) else 0.0)  # as the FMU initializes
    n = len(torques)
    theta, stick = np.zeros(n + 1), np.zeros(n + 1, dtype=bool)
    theta[0], stick[0] = state.theta, state.mode == Mode.STICK
    for k in range(n):
        state = plant.advance(state, float(torques[k]), float(steps[k]))
        theta[k + 1], stick[k + 1] = state.theta, state.mode == Mode.STICK
    return {"theta": theta, "x": params.lead * theta, "sticking": stick}


def sine_torques(params, steps: int, h: float, factor: float = 2.0, frequency: float = 1.0) -> np.ndarray:
    """``factor`` times the breakaway torque [N.m], sine of ``frequency`` [Hz], sampled at ``k*h`` (held)."""
    amplitude = factor * params.breakaway_torque
    return np.array([amplitude * math.sin(2.0 * math.pi * frequency * k * h) for k in range(steps)])


def relative_deviation(values: np.ndarray, reference: np.ndarray) -> float:
    """``max |values - reference| / max |reference|`` (absolute if the reference is all zero)."""
    values, reference = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
    if values.shape != reference.shape:
        raise InteropError(f"compared series differ in length: {values.shape} vs {reference.shape}")
    scale = float(np.max(np.abs(reference))) if reference.size else 0.0
    error = float(np.max(np.abs(values - reference))) if reference.size else 0.0
    return error / scale if scale > 0.0 else error


def closed_loop_deviation(result: dict, reference: dict, rows: np.ndarray | None = None) -> dict[str, float]:
    """Deviation of ``x`` and ``torque`` of ``result`` (rows ``rows`` of the reference, default all)
    relative to the reference's amplitude, and ``max`` of both."""
    rows = np.arange(len(reference["x"])) if rows is None else rows
    dev = {name: relative_deviation(result[name], reference[name][rows]) for name in ("x", "torque")}
    dev["max"] = max(dev.values())
    return dev


def first_divergence(data: dict, reference: dict, rows: np.ndarray, tolerance: float) -> int | None:
    """Index (into ``rows``) of the first row where ``x`` or ``torque`` deviates by more than
    ``tolerance`` of the reference's amplitude; None if none does."""
    bad = np.zeros(len(rows), dtype=bool)
    for name in ("x", "torque"):
        ref = reference[name][rows]
        bad |= np.abs(np.asarray(data[name]) - ref) > tolerance * float(np.max(np.abs(ref)))
    return int(np.argmax(bad)) if bad.any() else None
