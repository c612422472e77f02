"""Property tests of the controller: finite outputs for valid parameters and bounded inputs, and an
FMU state that survives serialization exactly."""
from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from ballscrew_cosim.model.control import Controller, ControllerMode, ControllerParams, Reference
from tests.fmi_helpers import initialized
from tests.properties import examples

gains = st.tuples(*[st.floats(0.0, 1e6) for _ in range(4)])
angles = st.lists(st.floats(-1e-3, 1e-3), min_size=1, max_size=40)


@examples(200)
@given(mode=st.sampled_from(list(ControllerMode)), Kc=st.floats(0.0, 1e4), tau=st.floats(1e-4, 10.0),
       gamma=gains, thetas=angles, h=st.floats(1e-6, 1e-2))
def test_outputs_finite(mode, Kc, tau, gamma, thetas, h):
    law = Controller(ControllerParams(mode, Kc, tau, gamma, 1.0), (168.0, 14.6, 2.5e-4, 0.0))
    for k, theta in enumerate(thetas):
        ref = Reference(1e-4 * math.sin(k * h), 1e-4 * math.cos(k * h), -1e-4 * math.sin(k * h))
        law.advance(ref, theta, h)
        assert math.isfinite(law.torque(ref, theta))
        assert all(math.isfinite(w) for w in law.state.psi) and math.isfinite(law.state.integral)
    if mode != ControllerMode.PI_AFF:
        assert law.state.psi == ((0.0,) * 4 if mode == ControllerMode.PI else (168.0, 14.6, 2.5e-4, 0.0))


@examples(25)
@given(mode=st.sampled_from([0, 1, 2]), Kc=st.floats(0.0, 1e4), gamma=gains, thetas=angles)
def test_fmu_state_serializes_round_trip(controller_file, mode, Kc, gamma, thetas):
    values = {"Kc": Kc, **{f"gamma{i}": g for i, g in enumerate(gamma)}, "amplitude": 400e-9}
    a = controller_file.instantiate("prop_a")
    a.slave.setupExperiment(startTime=0.0)
    a.slave.enterInitializationMode()
    a.slave.setInteger([a.vr("mode")], [mode])
    a.slave.setReal([a.vr(k) for k in values], list(values.values()))
    a.slave.exitInitializationMode()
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
