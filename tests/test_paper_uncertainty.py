"""The paper report's numerical uncertainty (``cosim/paper/uncertainty.py``) on synthetic numbers: the
Richardson spread of a number between h and h/2, the three-valued verdict of margins, and for each
claim a verdict that survives its uncertainty and one that does not, on both sides of every threshold
(a margin just larger and just smaller than its uncertainty), a verdict that differs at h/2, and the
margins at zero uncertainty giving the judge's own verdict on the judge's synthetic runs.
"""
from __future__ import annotations

import dataclasses
import math

import pytest

from ballscrew_cosim.cosim.studies.paper import criteria as C
from ballscrew_cosim.cosim.studies.paper import uncertainty as U
from tests.test_paper_judge import BASE, _rows


def test_spread_is_twice_the_change_at_half_the_step():
    assert U.spread(1.0, 0.9) == pytest.approx(0.2)
    assert U.spread(0.9, 1.0) == pytest.approx(0.2)
    assert U.spread(2.0, 2.0) == 0.0 and U.spread(math.inf, math.inf) == 0.0 and U.spread(None, None) == 0.0
    assert U.spread(1.0, None) == math.inf and U.spread(1.0, math.inf) == math.inf
    assert U.spread(math.nan, 1.0) == math.inf
    assert U.spread(1.0, 0.0, ratio=0.1) == pytest.approx(1 / 0.9)  # a tenth of the tolerance


@pytest.mark.parametrize("conditions, expected", [
    ([[(0.2, 0.1)]], True),  # met with margin
    ([[(0.05, 0.1)]], None),  # within the uncertainty: open
    ([[(-0.2, 0.1)]], False),
    ([[(-0.2, 0.1), (0.3, 0.1)]], True),  # one alternative suffices
    ([[(-0.2, 0.1), (0.05, 0.1)]], None),
    ([[(-0.2, 0.1), (-0.3, 0.1)]], False),
    ([[(0.2, 0.1)], [(-0.2, 0.1)]], False),  # every condition is needed
    ([[(0.2, 0.1)], [(0.05, 0.1)]], None),
    ([[(-0.2, 0.1)], [(0.05, 0.1)]], False),  # one failed condition decides
    ([[(math.nan, 0.0)]], False),  # an undefined comparison is not met
    ([[(0.0, 0.0)]], False), ([[(1e-12, 0.0)]], True),  # zero uncertainty: the plain comparison
])
def test_three_valued_verdict(conditions, expected):
    assert U.verdict(conditions) is expected


def _claims(metrics: dict) -> dict[int, C.Claim]:
    runs = {k: C.Run(k, k, None, _rows(), None, m, 0.0) for k, m in metrics.items()}
    return {c.number: c for c in C.judge_claims("synthetic", runs)}


def _changed(**changes) -> dict:
    metrics = dict(BASE)
    for key, fields in changes.items():
        metrics[key] = dataclasses.replace(metrics[key], **fields)
    return metrics


#: (claim, the run whose nRMS or rise time moves, field, value at h, its threshold value)
#: Each case puts a deciding number a margin d = 0.01 (relative) from its threshold at h; at h/2 it moves
#: by a fraction of d: u = 2 x change, so a change of 0.4 d survives (u = 0.8 d < d), 0.6 d does not.
THRESHOLDS = [
    (1, "pi125_400", "nrms", 0.1 * C.RATIO_DIFFERENT),  # R1 = nRMS(400)/0.1 near 2
    (1, "pi125_400", "nrms", 0.1 / C.RATIO_DIFFERENT),  # R1 near 1/2
    (2, "ff_25", "overshoot", C.OVERSHOOT_MIN),
    (2, "ff_400", "rise_time", 1.0 + C.FASTER_FACTOR * 0.5),  # lag FF near 0.5 x the PI's 0.5 s
    (3, "aff_400", "nrms", 0.05 * C.RATIO_CONSISTENT),  # R3 near 2
    (3, "aff_400", "nrms", 0.05 / C.RATIO_CONSISTENT),  # R3 near 1/2
    (4, "aff_Kr70_400", "nrms", 0.06 * (1 + C.POOR_CHANGE)),  # relative change near 25 %
    (4, "aff_Br70_25", "nrms", 0.05 * (1 - C.POOR_CHANGE)),
]


@pytest.mark.parametrize("claim, key, name, threshold", THRESHOLDS)
@pytest.mark.parametrize("side", [1.0, -1.0])  # above and below the threshold
def test_verdict_survives_a_margin_larger_than_its_uncertainty(claim, key, name, threshold, side):
    d = 0.01 * threshold
    coarse = _claims(_changed(**{key: {name: threshold + side * d}}))[claim]
    for change, survives in ((0.4 * d, True), (0.6 * d, False)):  # u = 0.8 d and 1.2 d
        fine = _claims(_changed(**{key: {name: threshold + side * d + change}}))[claim]
        s = U.survival(coarse, fine)
        assert s.holds == fine.holds == coarse.holds
        assert s.survives is survives, (claim, key, side, change, s.margins)


@pytest.mark.parametrize("claim, key, name, threshold", THRESHOLDS)
def test_verdict_that_differs_at_half_the_step_does_not_survive(claim, key, name, threshold):
    d = 0.01 * threshold
    coarse = _claims(_changed(**{key: {name: threshold + d}}))[claim]
    fine = _claims(_changed(**{key: {name: threshold - d}}))[claim]
    assert coarse.holds != fine.holds
    assert not U.survival(coarse, fine).survives


def test_verdict_decided_by_one_alternative_survives_an_open_other():
    """Claim 4 at 25 nm: the relative change is far beyond 25 % and uncertain, but the change is far
    below the equality floor: the criterion's other alternative decides, and the verdict survives."""
    tiny = {"aff_25": {"nrms": 1e-5}, **{f"aff_{p}70_25": {"nrms": 3e-5} for p in C.POOR}}
    coarse = _claims(_changed(**tiny))[4]
    fine = _claims(_changed(**{**tiny, "aff_25": {"nrms": 2e-5}}))[4]
    assert coarse.holds and fine.holds
    assert U.survival(coarse, fine).survives


@pytest.mark.parametrize("changes", [
    {}, {"pi125_400": {"nrms": 0.19}}, {"pi125_400": {"nrms": 0.051}}, {"pi125_400": {"nrms": 0.049}},
    {"ff_25": {"overshoot": 0.009}}, {"ff_400": {"rise_time": 1.3}}, {"ff_25": {"rise_time": None}},
    {"pi_retuned_400": {"rise_time": None}}, {"aff_400": {"nrms": 0.11}}, {"aff_400": {"nrms": 0.024}},
    {"aff_Kr70_25": {"nrms": 0.07}}, {"aff_theta070_400": {"nrms": 0.04}},
    {"pi_25": {"nrms": 2e-4}, "pi125_400": {"nrms": 8e-4}},
])
def test_margins_at_zero_uncertainty_give_the_judges_verdict(changes):
    for claim in _claims(_changed(**changes)).values():
        assert U.verdict([[(m, 0.0) for _, m in alts] for alts in U.margins(claim)]) is claim.holds, claim.number


def test_run_diverging_at_half_the_step_only_does_not_survive():
    """Divergence is not a margin: the same numbers, the PI+AFF run at 400 nm diverged at h/2 only."""
    coarse = _claims(dict(BASE))[3]
    fine = _claims(_changed(aff_400={"diverged": True}))[3]
    assert coarse.holds and not fine.holds
    assert not U.survival(coarse, fine).survives


def test_reproduce_with_check_reruns_every_run_at_half_the_step(tmp_path, plant_file, controller_file):
    """The rerun on real runs (dual-mode at a coarse 5 ms, the rate and Kc grids cut to one point each):
    the same scenarios at half the step, each number's uncertainty twice its change, and the report
    giving every verdict's survival and the numbers with their uncertainty."""
    from ballscrew_cosim.cosim.studies import paper
    from ballscrew_cosim.cosim.studies.paper import report as paper_report
    from ballscrew_cosim.cosim.studies.paper import runs as paper_runs

    step = 5e-3
    with pytest.MonkeyPatch.context() as patch:  # the grids run_preset runs and the report's tables list
        for module in (paper_runs, paper_report):
            patch.setattr(module, "RATES", (10 ** -0.5,))
        patch.setattr(paper_runs, "RETUNE_KC", (125.0,))
        result = paper.reproduce(["dual-mode"], tmp_path, step, plant=plant_file, controller=controller_file,
                                 check=True)
    (p,) = result.presets
    check = p.check
    assert check.step == step / 2 and set(check.runs) == {*p.runs, *p.grid_runs}
    for key, run in p.runs.items():
        fine = check.runs[key]
        assert fine.scenario.step == step / 2 and fine.scenario.overrides == run.scenario.overrides
        assert fine.scenario.plant_scale == run.scenario.plant_scale
        assert len(fine.rows) == len(run.rows)  # every second row of the rerun: the report's grid
        assert check.u(key, "rms") == pytest.approx(2 * abs(run.metrics.rms - fine.metrics.rms))
    assert check.u("aff_400", "rms") > 0.0  # the 400 nm run does change with the step
    text = result.report.read_text()
    assert "Numerical uncertainty: every run is repeated at half the step (h = 0.0025 s" in text
    assert text.count("the numerical uncertainty (closest margin") == 2 * 4  # verdict table and claims section
    assert text.count("Its numbers with their numerical uncertainty:") == 4
    assert " +- " in next(line for line in text.splitlines() if line.startswith("| `aff_400`"))
