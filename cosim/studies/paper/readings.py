"""Issue 14: the readings of the paper and their runs: the grid of readings, one run of a reading (on
the ``model`` classes with :func:`~..direct.run_direct`, or through the FMUs with
:func:`~..scenario.run_scenario`), the screening of a grid (the S1 gain search included) and the
verdicts of :mod:`.readings_criteria`.

A reading is a documented choice for each thing the text leaves open:

* Table 1: ``Kr`` as printed (1.6 N.m/rad) or with a lost exponent, ``theta0`` from 0.1 urad to 0.1 mrad;
  the rest of Table 1 as printed;
* Eq. 6: ``"written"``, ``u = Kc*e + (1/tau)*int e`` (the controller as implemented), or ``"textbook"``,
  ``u = Kc*(e + (1/tau)*int e)`` with ``tau`` the integral time. The textbook form is the written one
  with the integral constant ``tau' = tau/Kc`` (``Kc/tau = 1/tau'``), so it needs no controller change:
  :meth:`ReadingScenario.controller_params` sets ``tau'`` (tested in ``tests/test_readings.py``);
* the command: ``rise-return`` with its rise time as a parameter, or ``rise-hold-return`` (fast rise,
  hold of :data:`~...model.trajectories.HOLD`, return);
* Eq. 14: micro (``J, B+Br, Kr*(1+A)``) or macro (``J, B, Kr``) feedforward coefficients;
* the PI gain of S1, searched per reading (:data:`~.readings_criteria.PI_GAIN_RULE`).

PI+AFF uses the project's adaptation-gain rule (:func:`~...model.system.adaptation_gains`) with the
fixed rate :data:`AFF_RATE` (the rate the paper report's rule finds for ``dual-mode``).
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from ....model.control import Controller, ControllerParams, FFCoefficients, model_coefficients
from ....model.params import PlantParams, preset
from ....model.trajectories import make_profile
from ...loop.reference_loop import Diverged, run_direct
from ...loop.scenario import Scenario, run_scenario
from . import readings_criteria as rc

BASE_PRESET = "table1"  # J, B, Br, A, lead as printed
AFF_RATE = 10 ** -0.5
SETTLE = 1.0  # [s] simulated after the command ends
SCREEN_STEP = 2e-4  # [s] communication step of the screening
CONFIRM_STEPS = (SCREEN_STEP, 1e-4, 5e-5)  # [s] FMU confirmation: equality with the screening, then convergence

KR_VALUES = (1.6, 16.0, 160.0, 1600.0)  # [N.m/rad] as printed, or an exponent lost
THETA0_VALUES = (1e-7, 1e-6, 1e-5, 1e-4)  # [rad] 0.1 urad (printed) ... 0.1 mrad
INTEGRAL_FORMS = ("written", "textbook")
COMMANDS = (("rise-return", 0.1), ("rise-return", 1.0), ("rise-return", 3.0), ("rise-hold-return", 0.1))
FF_COEFFICIENTS = ("micro", "macro")


@dataclass(frozen=True)
class Reading:
    """One reading of the paper (see the module docstring)."""

    Kr: float = 160.0
    theta0: float = 1e-4
    integral: str = "written"
    profile: str = "rise-return"
    time_scale: float = 1.0
    ff: str = "micro"

    def __post_init__(self) -> None:
        if self.integral not in INTEGRAL_FORMS:
            raise ValueError(f"integral = {self.integral!r} is unknown (known: {', '.join(INTEGRAL_FORMS)})")
        if self.ff not in FF_COEFFICIENTS:
            raise ValueError(f"ff = {self.ff!r} is unknown (known: {', '.join(FF_COEFFICIENTS)})")

    @property
    def name(self) -> str:
        return (f"Kr={self.Kr:g} theta0={self.theta0:g} Eq6={self.integral} {self.profile} "
                f"{self.time_scale:g}s FF={self.ff}")

    @property
    def pi_key(self) -> Reading:
        """The part of the reading the PI runs depend on (not the Eq. 14 coefficients)."""
        return replace(self, ff="micro")

    def design(self) -> PlantParams:
        return replace(preset(BASE_PRESET), Kr=self.Kr, theta0=self.theta0)

    def stop_time(self) -> float:
        return make_profile(self.profile, 25e-9, self.time_scale).duration + SETTLE

    def scenario(self, controller: str, amplitude: float, kc: float, poor: str | None, step: float) -> ReadingScenario:
        return ReadingScenario(preset=BASE_PRESET, controller=controller, amplitude=amplitude, profile=self.profile,
                               time_scale=self.time_scale, plant_scale={poor: rc.POOR_FACTOR} if poor else {},
                               adaptation_rate=AFF_RATE, stop_time=self.stop_time(), step=step, reading=self, Kc=kc)


def grid() -> list[Reading]:
    """The readings of the study, in a fixed order."""
    return [Reading(kr, t0, form, profile, ts, ff) for kr, t0, form, (profile, ts), ff
            in itertools.product(KR_VALUES, THETA0_VALUES, INTEGRAL_FORMS, COMMANDS, FF_COEFFICIENTS)]


@dataclass(frozen=True)
class ReadingScenario(Scenario):
    """A :class:`Scenario` of a reading: the design model and plant from the reading, the PI gain ``Kc``,
    the Eq. 6 form and the Eq. 14 coefficients; the same loop in :func:`run_direct` and through the FMUs."""

    reading: Reading = Reading()
    Kc: float = rc.KC_AFF

    def design(self) -> PlantParams:
        return self.reading.design()

    def tau(self) -> float:
        """The controller's ``tau`` [rad.s/(N.m)]: Eq. 6 as written takes the paper's 0.05; the textbook
        form ``Kc*(e + (1/T)*int e)`` is the written one with ``tau' = T/Kc``."""
        return rc.TAU if self.reading.integral == "written" else rc.TAU / self.Kc

    def controller_params(self) -> ControllerParams:
        return replace(super().controller_params(), Kc=self.Kc, tau=self.tau())

    def ff_coefficients(self) -> FFCoefficients:
        return FFCoefficients.MICRO if self.reading.ff == "micro" else FFCoefficients.MACRO

    def make_controller(self) -> Controller:
        return Controller(self.controller_params(), model_coefficients(self.design(), self.ff_coefficients()))

    def start_values(self) -> dict[str, float | int | bool]:
        values = super().start_values()
        values.update({"controller.Kc": self.Kc, "controller.tau": self.tau(),
                       "controller.ff_coefficients": int(self.ff_coefficients())})
        return values


# ---------------------------------------------------------------------------------------------------
# One run


@dataclass(frozen=True)
class Job:
    """One run of a reading: ``key`` of :data:`~.readings_criteria.RUNS` (or ``"pi_25"`` of the gain
    search) with the PI gain ``kc`` [N.m/rad]."""

    reading: Reading
    key: str
    kc: float
    step: float

    def scenario(self) -> ReadingScenario:
        controller, amplitude, _, poor = rc.RUNS[self.key]
        return self.reading.scenario(controller, amplitude, self.kc, poor, self.step)


def run_job(job: Job) -> rc.Response:
    """The job on the ``model`` classes (:func:`run_direct`); a run whose torque stops being finite
    (:class:`~..direct.Diverged`) is a diverged response. Any other exception is a bug and goes on (every
    ``ValueError`` and ``ArithmeticError`` used to become a silent "diverged")."""
    scenario = job.scenario()
    try:
        out = run_direct(scenario)
    except Diverged:
        return rc.Response(math.inf, math.inf, math.inf, None, None, True)
    return rc.response(out[:, 0], out[:, 2], out[:, 1], scenario.amplitude)


def run_job_fmu(job: Job, plant, controller):
    """The job through the FMUs (open :class:`~..fmu.FmuFile` s): ``(Response, rows)``."""
    scenario = job.scenario()
    rows, result = run_scenario(scenario, plant, controller)
    failed = result.error is not None or len(rows) == 0
    if not len(rows):
        return rc.Response(math.inf, math.inf, math.inf, None, None, True), rows
    return rc.response(rows["time"], rows["x"], rows["x_ref"], scenario.amplitude, failed), rows


Mapper = Callable[[Sequence[Job]], list]


def serial_map(jobs: Sequence[Job]) -> list[rc.Response]:
    return [run_job(j) for j in jobs]


# ---------------------------------------------------------------------------------------------------
# Screening


@dataclass
class Screened:
    """A reading's screening: its S1 gain, the search, the runs and the verdicts."""

    reading: Reading
    kc_pi: float
    search: dict[float, rc.Response]
    runs: dict[str, rc.Response]
    verdicts: list[rc.Verdict]

    @property
    def met(self) -> int:
        return sum(v.holds for v in self.verdicts)


def search_gains(keys: Sequence[Reading], step: float, mapper: Mapper) -> dict[Reading, tuple[float, dict]]:
    """The S1 gain of each PI reading by :data:`~.readings_criteria.PI_GAIN_RULE`: the grid in one batch,
    then the bisections, one batch per round."""
    search: dict[Reading, dict[float, rc.Response]] = {k: {} for k in keys}
    jobs = [Job(k, "pi_25", kc, step) for k in keys for kc in rc.KC_GRID]
    for job, res in zip(jobs, mapper(jobs), strict=True):
        search[job.reading][job.kc] = res
    bracket = {k: rc.choose_pi_gain(search[k]) for k in keys}
    for _ in range(rc.KC_BISECTIONS):
        todo = [(k, rc.bisect_gain(good, bad)) for k, (good, bad) in bracket.items() if bad is not None]
        jobs = [Job(k, "pi_25", kc, step) for k, kc in todo]
        for job, res in zip(jobs, mapper(jobs), strict=True):
            search[job.reading][job.kc] = res
            ok = not (res.diverged or res.overshoot > rc.NO_OVERSHOOT)
            good, bad = bracket[job.reading]
            bracket[job.reading] = (job.kc, bad) if ok else (good, job.kc)
    return {k: (bracket[k][0], search[k]) for k in keys}


def screen(readings: Sequence[Reading], step: float = SCREEN_STEP, mapper: Mapper = serial_map) -> list[Screened]:
    """Every run of every reading on the ``model`` classes, batched through ``mapper``; the verdicts.
    Sorted by statements met (most first), the grid order on ties."""
    pi_keys = list(dict.fromkeys(r.pi_key for r in readings))
    gains = search_gains(pi_keys, step, mapper)
    jobs = [Job(k, "pi_400", gains[k][0], step) for k in pi_keys]
    jobs += [Job(r, key, rc.fixed_gain(key), step) for r in readings for key in rc.RUNS if not key.startswith("pi_")]
    results = dict(zip(((j.reading, j.key) for j in jobs), mapper(jobs), strict=True))
    out = []
    for r in readings:
        kc, search = gains[r.pi_key]
        runs = {"pi_25": search[kc], "pi_400": results[(r.pi_key, "pi_400")],
                **{key: results[(r, key)] for key in rc.RUNS if not key.startswith("pi_")}}
        out.append(Screened(r, kc, search, runs, rc.judge(runs, kc)))
    order = {r: i for i, r in enumerate(readings)}
    return sorted(out, key=lambda s: (-s.met, order[s.reading]))


def confirm(s: Screened, plant, controller, steps: Sequence[float] = CONFIRM_STEPS) -> dict[float, tuple]:
    """The reading's runs through the FMUs at each step, with the screening's S1 gain:
    ``{step: (runs, rows, verdicts)}``."""
    out = {}
    for h in steps:
        runs, rows = {}, {}
        for key in rc.RUNS:
            kc = s.kc_pi if key.startswith("pi_") else rc.fixed_gain(key)
            runs[key], rows[key] = run_job_fmu(Job(s.reading, key, kc, h), plant, controller)
        out[h] = (runs, rows, rc.judge(runs, s.kc_pi))
    return out


def deviation(a: dict[str, rc.Response], b: dict[str, rc.Response]) -> float:
    """Largest relative difference of nRMS (relative to the larger of the two and the equality floor
    :data:`~.readings_criteria.EQUAL_FLOOR`, below which errors count as equal) and of the rise time
    between two sets of the same runs."""
    worst = 0.0
    for key in a:
        x, y = a[key], b[key]
        pairs = [(x.nrms, y.nrms, rc.EQUAL_FLOOR)]
        if x.rise is not None and y.rise is not None:
            pairs.append((x.rise, y.rise, 0.0))
        for u, v, floor in pairs:
            if not (math.isfinite(u) and math.isfinite(v)):
                worst = worst if u == v else math.inf
            elif max(abs(u), abs(v), floor) > 0:
                worst = max(worst, abs(u - v) / max(abs(u), abs(v), floor))
    return worst
