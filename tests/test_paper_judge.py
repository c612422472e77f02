"""The paper's verdicts can fail: :func:`judge_claims` on synthetic runs built to pass and to fail each
criterion, on both sides of every threshold of :data:`CRITERIA` (``cosim/paper/criteria.py``).

A baseline set of runs satisfies all four claims; each case moves one number just across one
threshold (by 5 % of the threshold, far above rounding) and asserts which verdict flips. A judge
that says "holds" (or "does not hold") for everything fails here.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ballscrew_cosim.cosim.studies.paper import criteria as C

A = 1e-7  # amplitude of the synthetic responses [m]


def _metrics(nrms: float, rise: float | None = 1.0, overshoot: float = 0.0, diverged: bool = False) -> C.RunMetrics:
    return C.RunMetrics(rms=nrms * A, max=2 * nrms * A, nrms=nrms, nmax=2 * nrms, rise_time=rise, rise_time_ref=1.0,
                        overshoot=overshoot, peak=1.0 + overshoot, stick_fraction=1.0, switches=0, completed=True,
                        diverged=diverged, final_w=(0.0, 0.0, 0.0, 0.0))


def _rows(n: int = 5) -> np.ndarray:
    rows = np.zeros(n, dtype=[("x", "f8"), ("x_ref", "f8")])
    rows["x_ref"] = np.linspace(0.0, A, n)
    rows["x"] = 0.9 * rows["x_ref"]
    return rows


#: All four claims hold: R1 = 3 (> 2), PI+FF lag 0.2 s <= 0.5 x the PI's 0.5 s with 2 % overshoot,
#: R3 = 1.2 (in [1/2, 2], and |ln R3| < |ln R1|), every poor-model nRMS within 10 % of nominal.
BASE = {"pi_25": _metrics(0.1, rise=1.5), "pi125_400": _metrics(0.3), "pi_retuned_400": _metrics(0.1, rise=1.5),
        "ff_25": _metrics(0.01, rise=1.2, overshoot=0.02), "ff_400": _metrics(0.01, rise=1.2, overshoot=0.02),
        "aff_25": _metrics(0.05), "aff_400": _metrics(0.06),
        **{f"aff_{p}70_{amp}": _metrics((0.05 if amp == 25 else 0.06) * 1.1) for p in C.POOR for amp in (25, 400)}}


def _judge(**changes) -> dict[int, bool]:
    metrics = dict(BASE)
    for key, fields in changes.items():
        metrics[key] = dataclasses.replace(metrics[key], **fields)
    runs = {k: C.Run(k, k, None, _rows(), None, m, 0.0) for k, m in metrics.items()}
    return {c.number: c.holds for c in C.judge_claims("synthetic", runs)}


def test_baseline_holds_everything():
    assert _judge() == {1: True, 2: True, 3: True, 4: True}


D = C.RATIO_DIFFERENT
K = C.RATIO_CONSISTENT


@pytest.mark.parametrize("changes, claim, holds", [
    # claim 1: R1 = nRMS(PI, 400)/nRMS(PI, 25) > 2 or < 1/2, neither diverged, not equal within the floor
    ({"pi125_400": {"nrms": 0.1 * D * 1.05}}, 1, True),
    ({"pi125_400": {"nrms": 0.1 * D * 0.95}}, 1, False),
    ({"pi125_400": {"nrms": 0.1 / D * 0.95}}, 1, True),
    ({"pi125_400": {"nrms": 0.1 / D * 1.05}}, 1, False),
    ({"pi125_400": {"diverged": True}}, 1, False),
    ({"pi_25": {"nrms": 0.2 * C.EQUAL_FLOOR}, "pi125_400": {"nrms": 0.8 * C.EQUAL_FLOOR}}, 1, False),
    # claim 2: PI+FF lag <= 0.5 x PI lag and overshoot > 1 %, at 25 nm (vs PI) and 400 nm (vs re-tuned PI)
    ({"ff_25": {"rise_time": 1.0 + 0.5 * C.FASTER_FACTOR * 0.95}}, 2, True),
    ({"ff_25": {"rise_time": 1.0 + 0.5 * C.FASTER_FACTOR * 1.05}}, 2, False),
    ({"ff_400": {"rise_time": 1.0 + 0.5 * C.FASTER_FACTOR * 1.05}}, 2, False),
    ({"ff_25": {"overshoot": C.OVERSHOOT_MIN * 1.05}}, 2, True),
    ({"ff_25": {"overshoot": C.OVERSHOOT_MIN * 0.95}}, 2, False),
    ({"ff_400": {"overshoot": C.OVERSHOOT_MIN * 0.95}}, 2, False),
    ({"ff_400": {"rise_time": None}}, 2, False),
    ({"pi_retuned_400": {"rise_time": None}}, 2, True),
    ({"ff_25": {"diverged": True}}, 2, False),
    # claim 3: R3 = nRMS(AFF, 400)/nRMS(AFF, 25) in [1/2, 2] and |ln R3| < |ln R1|, neither diverged
    ({"aff_400": {"nrms": 0.05 * K * 0.95}}, 3, True),
    ({"aff_400": {"nrms": 0.05 * K * 1.05}}, 3, False),
    ({"aff_400": {"nrms": 0.05 / K * 1.05}}, 3, True),
    ({"aff_400": {"nrms": 0.05 / K * 0.95}}, 3, False),
    ({"aff_25": {"diverged": True}}, 3, False),
    ({"pi125_400": {"nrms": 0.1 * 1.6}, "aff_400": {"nrms": 0.05 * 1.6 * 1.05}}, 3, False),  # less consistent than PI
    ({"pi125_400": {"nrms": 0.1 * 1.6}, "aff_400": {"nrms": 0.05 * 1.6 * 0.95}}, 3, True),
    # claim 4: each poor-model nRMS within 25 % of nominal (or within the floor), none diverged
    *[({f"aff_{p}70_{amp}": {"nrms": nominal * (1 + C.POOR_CHANGE * f)}}, 4, f < 1)
      for p in C.POOR for amp, nominal in ((25, 0.05), (400, 0.06)) for f in (0.95, 1.05)],
    ({"aff_Kr70_25": {"nrms": 0.05 * (1 - C.POOR_CHANGE * 1.05)}}, 4, False),
    ({"aff_theta070_400": {"diverged": True}}, 4, False),
])
def test_each_threshold_both_sides(changes, claim, holds):
    verdicts = _judge(**changes)
    assert verdicts[claim] is holds, verdicts
