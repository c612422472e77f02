"""The controller FMU's options of README "BallScrewController" that the other tests leave at their
defaults: ``ff_coefficients = 1`` (macro-mode Eq. 14), ``w_from_model = false`` with ``w*_start``,
``t_start`` and a non-default ``blend`` of the rise-return move.

Each option is checked three ways:

* through the FMU against ``model/control.py`` and ``model/trajectories.py`` built with the same
  setting, bit-identical at every communication point (torque, w, theta_ref, x_ref, error: the slave
  runs the same arithmetic on the same inputs);
* against values written out by hand from the README (Eq. 14, the profile's formulas), exact where
  the value is a parameter copied through, else at a stated tolerance;
* that the option changes the output: the model built *without* the option differs from the FMU run
  *with* it at the compared points, so a slave that ignored the option (and so behaved as without
  it) would fail the bit-identical comparison; and the FMU run without the option equals that model.
"""
from __future__ import annotations

import math

import pytest

from ballscrew_cosim.model.control import Controller, ControllerParams, Reference
from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.trajectories import PROFILE_INDEX, RiseAndReturn, make_profile

DUAL = PRESETS["dual-mode"]
LEAD = DUAL.lead
MODEL = {f"{n}_model": getattr(DUAL, n) for n in ("J", "B", "Br", "Kr", "A")}  # the design model (Eq. 14)
AMPLITUDE = 400e-9  # [m]
GAINS = (1e12, 1e9, 1e4, 1e3)  # gamma0..gamma3 of PI+AFF (as tests/test_controller_fmu.py)
KC, TAU, H, STEPS = 125.0, 0.05, 1e-3, 2500  # default gains; 2.5 s of 1 ms steps covers every move below
OUTPUTS = ("torque", "w0", "w1", "w2", "w3", "theta_ref", "x_ref", "error")
#: Eq. 14 with the design model's micro mode (J, B + Br, Kr*(1+A)) and macro mode (J, B, Kr), by hand.
MICRO = (DUAL.Kr * (1.0 + DUAL.A), DUAL.B + DUAL.Br, DUAL.J, 0.0)
MACRO = (DUAL.Kr, DUAL.B, DUAL.J, 0.0)
W_START = (150.0, 10.0, 3e-4, 1e-3)  # [N.m/rad, N.m.s/rad, N.m.s2/rad, N.m], none an Eq. 14 value


def measured(t: float) -> float:
    """A "measured" angle [rad] fed to the controller: not the reference, so e, I and w all move."""
    return 0.5 * AMPLITUDE / LEAD * math.sin(3.0 * t) + 1e-6 * math.sin(7.0 * t)


def fmu_run(controller_file, name: str, mode: int, reals: dict | None = None, ints: dict | None = None,
            bools: dict | None = None) -> list[list[float]]:
    """The FMU's OUTPUTS right after initialization and after each of STEPS steps of H, with the
    measured angle held over each step."""
    inst = controller_file.instantiate(name)
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    ints = {"mode": mode, **(ints or {})}
    reals = {"amplitude": AMPLITUDE, **MODEL, **{f"gamma{i}": g for i, g in enumerate(GAINS)}, **(reals or {})}
    s.setInteger([inst.vr(k) for k in ints], list(ints.values()))
    s.setReal([inst.vr(k) for k in reals], [float(v) for v in reals.values()])
    if bools:
        s.setBoolean([inst.vr(k) for k in bools], list(bools.values()))
    s.exitInitializationMode()
    vrs = [inst.vr(n) for n in OUTPUTS]
    out = [s.getReal(vrs)]
    for k in range(STEPS):
        s.setReal([inst.vr("theta")], [measured(k * H)])
        s.doStep(k * H, H)
        out.append(s.getReal(vrs))
    s.terminate()
    inst.free()
    return out


def model_run(mode: int, psi0: tuple, profile) -> list[list[float]]:
    """The same sequence from ``model/``: Controller(psi0) on ``profile`` (what the slave should build)."""
    law = Controller(ControllerParams(mode, KC, TAU, GAINS, 1.0), psi0)

    def reference(t):
        x, v, a = profile.evaluate(t)
        return Reference(x / LEAD, v / LEAD, a / LEAD)

    def outputs(ref, theta):
        return [law.torque(ref, theta), *law.state.psi, ref.theta, LEAD * ref.theta, ref.theta - theta]

    out = [outputs(reference(0.0), 0.0)]  # the input theta starts at 0
    for k in range(STEPS):
        theta, ref = measured(k * H), reference(k * H + H)
        law.advance(ref, theta, H)
        out.append(outputs(ref, theta))
    return out


def column(rows, name):
    return [r[OUTPUTS.index(name)] for r in rows]


DEFAULT_PROFILE = RiseAndReturn(AMPLITUDE, 1.0, 0.02)


# -- ff_coefficients = 1: w = (Kr, B, J, 0) of the design model --------------------------------------
@pytest.mark.parametrize("mode", [1, 2])
def test_macro_coefficients(controller_file, mode):
    got = fmu_run(controller_file, f"macro{mode}", mode, ints={"ff_coefficients": 1})
    assert got[0][1:5] == [160.0, 0.1, 2.5e-4, 0.0] == list(MACRO)  # Eq. 14, macro mode, by hand
    assert got == model_run(mode, MACRO, DEFAULT_PROFILE)
    micro = model_run(mode, MICRO, DEFAULT_PROFILE)  # what a slave ignoring the option gives
    assert column(got, "torque") != column(micro, "torque") and got[0][1:5] != micro[0][1:5]
    assert fmu_run(controller_file, f"micro{mode}", mode) == micro


def test_pi_has_no_feedforward_whatever_the_coefficients(controller_file):
    got = fmu_run(controller_file, "macro_pi", 0, ints={"ff_coefficients": 1})
    assert all(r[1:5] == [0.0] * 4 for r in got) and got == model_run(0, (0.0,) * 4, DEFAULT_PROFILE)


# -- w_from_model = false with w*_start ---------------------------------------------------------------
W_START_PARAMS = {f"w{i}_start": w for i, w in enumerate(W_START)}


@pytest.mark.parametrize("ff_coefficients", [0, 1])
@pytest.mark.parametrize("mode", [1, 2])
def test_w_start_values(controller_file, mode, ff_coefficients):
    """``w_from_model = false``: w starts at (PI+AFF) or stays at (PI+FF) w*_start, whatever
    ff_coefficients says."""
    got = fmu_run(controller_file, f"wstart{mode}{ff_coefficients}", mode, reals=W_START_PARAMS,
                  ints={"ff_coefficients": ff_coefficients}, bools={"w_from_model": False})
    assert got[0][1:5] == list(W_START)  # copied through exactly
    if mode == 1:
        assert all(r[1:5] == list(W_START) for r in got)  # fixed
    else:
        assert got[-1][1:5] != list(W_START)  # adapted from there
    assert got == model_run(mode, W_START, DEFAULT_PROFILE)
    from_model = model_run(mode, (MICRO, MACRO)[ff_coefficients], DEFAULT_PROFILE)  # a slave ignoring the option
    assert column(got, "torque") != column(from_model, "torque")


@pytest.mark.parametrize("mode", [1, 2])
def test_w_start_ignored_while_w_from_model(controller_file, mode):
    """The other side: w*_start set but ``w_from_model`` left true: the Eq. 14 values are used."""
    got = fmu_run(controller_file, f"wmodel{mode}", mode, reals=W_START_PARAMS)
    assert got[0][1:5] == list(MICRO) and got == model_run(mode, MICRO, DEFAULT_PROFILE)


def test_pi_ignores_w_start(controller_file):
    got = fmu_run(controller_file, "wstart_pi", 0, reals=W_START_PARAMS, bools={"w_from_model": False})
    assert all(r[1:5] == [0.0] * 4 for r in got) and got == model_run(0, (0.0,) * 4, DEFAULT_PROFILE)


# -- t_start: the trajectory starts later ---------------------------------------------------------------
T_START = 0.3  # [s]
TIMES = [0.0] + [k * H + H for k in range(STEPS)]  # [s] the communication points of fmu_run's rows, as computed


@pytest.mark.parametrize("trajectory", ["rise-return", "quintic", "sine"])
def test_t_start_delays_the_trajectory(controller_file, trajectory):
    got = fmu_run(controller_file, f"tstart_{trajectory}", 1, reals={"t_start": T_START},
                  ints={"trajectory": PROFILE_INDEX[trajectory]})
    assert got == model_run(1, MICRO, make_profile(trajectory, AMPLITUDE, 1.0, 0.02, T_START))
    theta_ref = column(got, "theta_ref")
    before = [k for k, t in enumerate(TIMES) if t <= T_START]
    assert len(before) in (300, 301) and all(theta_ref[k] == 0.0 for k in before)  # at rest at 0 until t_start
    assert any(theta_ref[len(before):])
    # The delayed move is the undelayed one shifted by t_start: the same formula on t - t_start, whose
    # rounding (t and t_start are not multiples of a power of 2) moves the argument by a few ulps of t;
    # measured worst 2.2e-16 of the amplitude, allowed 1e-14 (45x).
    unshifted = make_profile(trajectory, AMPLITUDE, 1.0, 0.02, 0.0)
    scale = AMPLITUDE / LEAD
    for k in range(len(before), STEPS + 1):
        shifted = unshifted.evaluate(TIMES[k] - T_START)[0] / LEAD
        assert abs(theta_ref[k] - shifted) <= 1e-14 * scale, (k, theta_ref[k], shifted)
    not_delayed = model_run(1, MICRO, unshifted)  # what a slave ignoring t_start gives
    assert any(column(not_delayed, "theta_ref")[1:len(before)])
    assert column(got, "torque") != column(not_delayed, "torque")


# -- blend: a non-default half-duration of the rise-return turns ---------------------------------------
BLEND = 0.1  # [s] (default 0.02)


def test_blend_of_the_rise_return_move(controller_file):
    got = fmu_run(controller_file, "blend", 1, reals={"blend": BLEND})
    assert got == model_run(1, MICRO, RiseAndReturn(AMPLITUDE, 1.0, BLEND))
    # By hand (README "Reference trajectories", T = 1 s): cruise speed V = A/(T - blend), acceleration
    # a = V/blend in the start blend [0, blend], so x = a*t^2/2 there, x = V*(t - blend/2) at constant
    # speed, x = A at the turn t = T, x = 0 at the end t = 2T; to 1e-14 of the amplitude (rounding:
    # measured worst 2e-16).
    V = AMPLITUDE / (1.0 - BLEND)
    theta_ref = column(got, "theta_ref")
    for t, x in [(0.05, 0.5 * V / BLEND * 0.05**2), (0.1, 0.5 * V * BLEND), (0.5, V * (0.5 - 0.5 * BLEND)),
                 (1.0, AMPLITUDE), (1.5, V * (0.5 - 0.5 * BLEND)), (2.0, 0.0), (2.3, 0.0)]:
        assert abs(theta_ref[round(t / H)] - x / LEAD) <= 1e-14 * AMPLITUDE / LEAD, (t, theta_ref[round(t / H)], x)
    default = model_run(1, MICRO, DEFAULT_PROFILE)  # what a slave ignoring blend gives
    assert abs(column(default, "theta_ref")[50] - 0.5 * V / BLEND * 0.05**2 / LEAD) > 1e-3 * AMPLITUDE / LEAD
    assert column(got, "torque") != column(default, "torque")
    assert fmu_run(controller_file, "blend_default", 1) == default
