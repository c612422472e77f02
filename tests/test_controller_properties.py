"""Property tests of the controller: over the full valid ranges of its parameters and inputs, every
step either gives finite outputs or is refused cleanly (fmi2Discard with a one-line message naming
the value); and an FMU state that survives serialization exactly.

The valid ranges are those the controller FMU accepts (``fmu_build/slaves/controller.py``, the checks
of ``model/checks.py``): ``Kc``, ``gamma0..3``, ``v_c`` finite and >= 0; ``tau`` finite and > 0;
``amplitude``, ``w*_start``, ``t_start`` and the inputs ``theta``, ``*_ref_in`` any finite number;
``time_scale`` and ``blend`` > 0 (with ``blend < time_scale/2`` for rise-return).
"""
from __future__ import annotations

import math
import sys

from hypothesis import example, given
from hypothesis import strategies as st

from tests.fmi_helpers import initialize, initialized
from tests.properties import examples

MAX = sys.float_info.max
finite = st.floats(-MAX, MAX, allow_nan=False, allow_infinity=False)
nonnegative = st.floats(0.0, MAX, allow_nan=False, allow_infinity=False)
positive = st.floats(5e-324, MAX, allow_nan=False, allow_infinity=False)
gains = st.tuples(*[nonnegative for _ in range(4)])
angles = st.lists(finite, min_size=1, max_size=40)
OUTPUTS = ["torque", "w0", "w1", "w2", "w3", "error", "theta_ref", "x_ref"]


def _start(controller_file, name, integers: dict, reals: dict, booleans: dict | None = None):
    return initialize(controller_file.instantiate(name), reals, integers, booleans)


@examples(60)
@given(mode=st.sampled_from([0, 1, 2]), Kc=nonnegative, tau=positive, gamma=gains, v_c=nonnegative,
       amplitude=finite, external=st.booleans(), refs=st.tuples(finite, finite, finite), thetas=angles,
       h=st.floats(1e-9, 10.0))
@example(mode=2, Kc=MAX, tau=1.0, gamma=(0.0,) * 4, v_c=1.0, amplitude=25e-9, external=False,
         refs=(0.0, 0.0, 0.0), thetas=[10.0], h=1e-3)  # Kc*e = -1.8e309 overflows: the step must be refused
def test_outputs_finite_or_step_refused(controller_file, mode, Kc, tau, gamma, v_c, amplitude, external, refs,
                                        thetas, h):
    reals = {"Kc": Kc, "tau": tau, "v_c": v_c, "amplitude": amplitude,
             **{f"gamma{i}": g for i, g in enumerate(gamma)}}
    inst = _start(controller_file, "prop_range", {"mode": mode}, reals, {"external_reference": external})
    s = inst.slave
    try:
        for k, theta in enumerate(thetas):
            s.setReal([inst.vr(n) for n in ("theta", "theta_ref_in", "dtheta_ref_in", "ddtheta_ref_in")],
                      [theta, *refs])
            try:
                s.doStep(k * h, h)
            except Exception as exc:  # a refusal: fmi2Discard with a message naming the value
                assert "(discard)" in str(exc), str(exc)
                assert "refused" in inst.last_message(), inst.last_message()
                break
            values = s.getReal([inst.vr(n) for n in OUTPUTS])
            assert all(math.isfinite(v) for v in values), dict(zip(OUTPUTS, values, strict=True))
    finally:
        s.terminate()
        inst.free()


@examples(25)
@given(mode=st.sampled_from([0, 1, 2]), Kc=st.floats(0.0, 1e4), gamma=st.tuples(*[st.floats(0.0, 1e6)] * 4),
       thetas=st.lists(st.floats(-1e-3, 1e-3), min_size=1, max_size=40))
def test_fmu_state_serializes_round_trip(controller_file, mode, Kc, gamma, thetas):
    values = {"Kc": Kc, **{f"gamma{i}": g for i, g in enumerate(gamma)}, "amplitude": 400e-9}
    a = _start(controller_file, "prop_a", {"mode": mode}, values)
    h = 1e-3
    half = len(thetas) // 2
    for k, theta in enumerate(thetas[:half]):
        a.slave.setReal([a.vr("theta")], [theta])
        a.slave.doStep(k * h, h)
    blob = a.slave.serializeFMUstate(a.slave.getFMUstate())
    b = initialized(controller_file, "prop_b")
    b.slave.setFMUstate(b.slave.deSerializeFMUstate(blob))
    outs = ["torque", "w0", "w1", "w2", "w3", "error", "theta_ref"]
    for k, theta in enumerate(thetas[half:], start=half):
        for inst in (a, b):
            inst.slave.setReal([inst.vr("theta")], [theta])
            inst.slave.doStep(k * h, h)
        assert a.slave.getReal([a.vr(n) for n in outs]) == b.slave.getReal([b.vr(n) for n in outs])
        assert all(math.isfinite(v) for v in a.slave.getReal([a.vr(n) for n in outs]))
    for inst in (a, b):
        inst.slave.terminate()
        inst.free()
