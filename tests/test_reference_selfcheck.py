"""Self-check of the independent hybrid reference integrator (tests/reference_hybrid.py).

Compares it with the independently computed responses in tests/data/plant_cases.npz
and checks its energy balance.  To keep the runtime small (Radau at rtol 1e-11 needs ~100 steps
per hold interval because of the stiff stick mode), only the first 1.5 s of each case is
simulated; that prefix still contains 4 (E) and 6 (F) stick/slip switches.
"""


import numpy as np
import pytest

from tests.data import plant_cases
from tests.reference_hybrid import breakaway_torque, simulate

PARAM_NAMES = ("J", "B", "Br", "Kr", "theta0", "A", "lead")
PREFIX_SECONDS = 1.5


@pytest.fixture(scope="module")
def cases():
    return plant_cases()


@pytest.mark.parametrize("name", ["E_table1_triangle", "F_dualmode_sine"])
def test_matches_shared_reference(cases, name):
    params = dict(zip(PARAM_NAMES, cases[f"{name}__params"], strict=True))
    h = float(cases[f"{name}__step"])
    n = int(round(PREFIX_SECONDS / h))
    res = simulate(params, cases[f"{name}__torque"][:n], h)

    ref_theta = cases[f"{name}__theta"][: n + 1]
    ref_stick = cases[f"{name}__sticking"][: n + 1]
    scale = np.max(np.abs(cases[f"{name}__theta"]))
    assert np.max(np.abs(res["theta"] - ref_theta)) <= 1e-5 * scale
    assert np.mean(res["sticking"] == ref_stick) >= 0.99
    assert res["switches"][-1] == np.count_nonzero(np.diff(ref_stick))

    K = params["Kr"] * (1.0 + params["A"])
    residual = (res["work"] - 0.5 * params["J"] * res["omega"] ** 2
                - 0.5 * K * res["p"] ** 2 - res["dissipated"])
    assert np.max(np.abs(residual)) <= 1e-6 * np.max(np.abs(res["work"]))


def test_breakaway_torque():
    params = {"J": 1.0, "B": 0.0, "Br": 0.0, "Kr": 2.0, "theta0": 1e-4, "A": 0.5}
    assert breakaway_torque(params) == pytest.approx(3e-4, rel=1e-15)
