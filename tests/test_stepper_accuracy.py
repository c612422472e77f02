"""Accuracy of the exact stepper :class:`model.plant.Plant` against independent references.

1. ``tests/reference_hybrid.py`` (scipy Radau, mode by mode with event location) for three torque
   profiles held over each communication step ``h`` (``torque[k] = profile(k*h)``), both presets and
   ``h`` = 1e-5, 1e-3, 1e-2 s. The reference runs at ``rtol = 1e-10`` and ``atol_scale = 1e-11``
   (the loosest settings allowed; they keep the file within its time budget).
2. The independent data ``tests/data/plant_cases.npz`` (cases E and F; see ``tests/data/README.md``).
3. Step-size robustness: the exact solution for a held torque does not depend on how the hold
   interval is cut into steps.

Profiles, with ``T`` the period chosen per ``h`` (table ``HORIZONS``):

* ``sine`` / ``triangle``: amplitude 2.5 x the *dynamic* breakaway torque at ``w = 2*pi/T``,
  ``theta0*|K - J*w**2 + i*(B + Br)*w|``, the amplitude at which the steady stick response reaches
  ``|p| = theta0``. For slow torques this is the static breakaway torque; for fast ones the
  microdynamic damping dominates (Table 1: 2.5 x static breakaway moves ``p`` by less than 5e-10 rad
  within 15 ms), and an amplitude of 2-3 x the static value would never leave stick.

A stick-only profile (0.5 x the breakaway torque; 6 cases, 14 s) is no longer run here: what it
checked is covered elsewhere. The stick mode's solution over a held step is the transition matrix
that ``tests/test_linear.py`` checks against 400-digit mpmath exponentials for both presets' stick
modes at t = 1e-6 .. 1 s (``*-stick-t*`` cases, 1e-11 relative); the stepper's stick stretches (the
fast path without a possible switch, and the decision that none occurs) run in every case below,
which start at rest in stick and stick between the slip bursts; staying in stick under a torque
below breakaway is checked on the boundary against Radau in ``tests/test_stepper_boundary.py`` and
for random states by the invariants of ``tests/test_stepper_invariants.py``.

Sample ``k`` of the stepper is its state after ``k`` steps, with the boundary mode decision made
for the torque of the following step (``Plant.settle``), which is how the references define the
stick/slip flag and the friction torque.
"""
import math

import numpy as np
import pytest

from ballscrew_cosim.model.params import PRESETS, PlantParams
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from tests.data import plant_cases
from tests.reference_hybrid import simulate

# Tolerances: a stated margin of about 20x above the worst case measured over the 18 reference cases
# of the earlier version of this file, which also ran the stick profile (theta 5.0e-11 of max |theta|
# in table1/stick/1e-5, p 6.6e-13 of theta0, omega 1.5e-11 of
# max(|omega|, theta0/h), friction 4.7e-9 of max |friction|; flags and switch counts equal everywhere;
# 2026-12-12). The shared cases: theta 7.5e-13 and 2.9e-12.
THETA_TOL = 1e-9  # x max |theta_ref|
P_TOL = 1e-11  # x theta0
OMEGA_TOL = 3e-10  # x max(max |omega_ref|, theta0/h)
FRICTION_TOL = 1e-7  # x max |friction torque of the reference|
SPLIT_TOL = 1e-9  # relative theta difference between step sizes

REFERENCE_RTOL = 1e-10
REFERENCE_ATOL_SCALE = 1e-11

#: h -> (number of steps, torque period [s]): 3 periods per run, 300-1500 steps.
HORIZONS = {1e-5: (1500, 5e-3), 1e-3: (600, 0.2), 1e-2: (300, 1.0)}



def _dynamic_breakaway(P: PlantParams, period: float) -> float:
    w = 2.0 * math.pi / period
    return P.theta0 * abs(complex(P.K - P.J * w * w, (P.B + P.Br) * w))


def _torque(profile: str, P: PlantParams, h: float) -> np.ndarray:
    n, period = HORIZONS[h]
    phase = np.arange(n) * h / period
    amplitude = 2.5 * _dynamic_breakaway(P, period)
    if profile == "sine":
        return amplitude * np.sin(2.0 * np.pi * phase)
    # triangle with the sine's phase: 0 -> +A at T/4 -> -A at 3T/4 -> 0 at T
    return amplitude * (2.0 / np.pi) * np.arcsin(np.sin(2.0 * np.pi * phase))


def _run_stepper(P: PlantParams, torque, h: float) -> dict[str, np.ndarray]:
    """Samples at ``t = k*h``, ``k = 0..n``, from rest, of theta, omega, p, friction torque and the
    stick flag (1.0 stick, 0.0 slip), as defined by the references (see the module docstring)."""
    plant = Plant(P)
    n = len(torque)
    out = {key: np.zeros(n + 1) for key in ("theta", "omega", "p", "friction_torque", "sticking")}
    state = PlantState()
    for k in range(n + 1):
        shown = plant.settle(state, float(torque[min(k, n - 1)]))
        out["theta"][k], out["omega"][k], out["p"][k] = shown.theta, shown.omega, shown.p
        out["friction_torque"][k] = plant.friction_torque(shown)
        out["sticking"][k] = 1.0 if shown.mode == Mode.STICK else 0.0
        if k < n:
            state = plant.advance(state, float(torque[k]), h)
    return out


@pytest.mark.parametrize("h", list(HORIZONS), ids=lambda h: f"h{h:g}")
@pytest.mark.parametrize("profile", ["sine", "triangle"])
@pytest.mark.parametrize("preset", list(PRESETS))
def test_matches_radau_reference(preset, profile, h):
    """theta, p, omega and the friction torque within the tolerances above, the stick/slip flags equal
    at every sample and the switch counts equal; the reference must show >= 2 switches (so the
    comparison covers switching)."""
    P = PRESETS[preset]
    torque = _torque(profile, P, h)
    ref = simulate(P.as_dict(), torque, h, rtol=REFERENCE_RTOL, atol_scale=REFERENCE_ATOL_SCALE)
    switches = ref["switches"][-1]
    assert switches >= 2, f"the {profile} profile switched only {switches} times in the reference"
    got = _run_stepper(P, torque, h)

    theta_err = np.max(np.abs(got["theta"] - ref["theta"]))
    assert theta_err <= THETA_TOL * np.max(np.abs(ref["theta"])), (
        f"theta error {theta_err:.3e} rad, max |theta_ref| {np.max(np.abs(ref['theta'])):.3e} rad")
    p_err = np.max(np.abs(got["p"] - ref["p"]))
    assert p_err <= P_TOL * P.theta0, f"p error {p_err:.3e} rad, theta0 {P.theta0:g} rad"
    omega_scale = max(np.max(np.abs(ref["omega"])), P.theta0 / h)
    omega_err = np.max(np.abs(got["omega"] - ref["omega"]))
    assert omega_err <= OMEGA_TOL * omega_scale, f"omega error {omega_err:.3e} rad/s, scale {omega_scale:.3e} rad/s"
    friction_err = np.max(np.abs(got["friction_torque"] - ref["friction_torque"]))
    assert friction_err <= FRICTION_TOL * np.max(np.abs(ref["friction_torque"])), (
        f"friction error {friction_err:.3e} N.m")
    assert np.array_equal(got["sticking"], ref["sticking"]), (
        f"stick/slip flags differ at {np.flatnonzero(got['sticking'] != ref['sticking'])[:10]}")
    assert int(np.sum(np.abs(np.diff(got["sticking"])))) == switches, "switch counts differ"


@pytest.fixture(scope="module")
def shared_cases():
    return plant_cases()


@pytest.mark.parametrize("name", ["E_table1_triangle", "F_dualmode_sine"])
def test_matches_shared_reference(shared_cases, name):
    """Against the whole shared case: theta within THETA_TOL of max|theta|, friction torque within
    FRICTION_TOL of max|friction torque|, stick/slip flags equal at every sample."""
    P = PlantParams(*(float(x) for x in shared_cases[f"{name}__params"]))
    h = float(shared_cases[f"{name}__step"])
    got = _run_stepper(P, shared_cases[f"{name}__torque"], h)

    theta_ref = shared_cases[f"{name}__theta"]
    theta_err = np.max(np.abs(got["theta"] - theta_ref))
    assert theta_err <= THETA_TOL * np.max(np.abs(theta_ref)), f"theta error {theta_err:.3e} rad"
    friction_ref = shared_cases[f"{name}__friction_torque"]
    friction_err = np.max(np.abs(got["friction_torque"] - friction_ref))
    assert friction_err <= FRICTION_TOL * np.max(np.abs(friction_ref)), (
        f"friction torque error {friction_err:.3e} N.m")
    assert np.array_equal(got["sticking"], shared_cases[f"{name}__sticking"]), "stick/slip flags differ"


@pytest.mark.parametrize("preset", list(PRESETS))
def test_step_size_does_not_change_held_torque_solution(preset):
    """A constant torque over [0, 0.1 s] that breaks away after ~10 ms (breakaway torque plus the
    microdynamic damping torque ``(B+Br)*theta0/10 ms``): one step of 0.1 s, 100 steps of 1 ms and
    100000 steps of 1 us give the same theta to 1e-9 relative and end in the same (slip) mode."""
    P = PRESETS[preset]
    torque = P.breakaway_torque + (P.B + P.Br) * P.theta0 / 0.01
    plant = Plant(P)
    one = plant.advance(PlantState(), torque, 0.1)
    assert one.mode == Mode.SLIP_POS, f"the torque {torque:g} N.m did not break away within 0.1 s"
    for h, n in ((1e-3, 100), (1e-6, 100_000)):
        state = PlantState()
        for _ in range(n):
            state = plant.advance(state, torque, h)
        assert state.mode == one.mode, f"{n} steps of {h:g} s end in {state.mode!r}, one step in {one.mode!r}"
        assert abs(state.theta - one.theta) <= SPLIT_TOL * abs(one.theta), (
            f"{n} steps of {h:g} s: theta {state.theta!r}, one step of 0.1 s: {one.theta!r}")
