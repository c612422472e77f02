"""The paper reproduction (``cosim.paper``) at a coarse communication step, as a regression test.

The full report runs at h = 1e-4 s (``ballscrew paper``, about 2.5 minutes). Here the same
reproduction runs at h = 5e-4 s: the dual-mode preset completely (figures, CSVs, report), the table1
preset without writing files. 5e-4 s is accurate enough for what is asserted (checked once against
the 1e-4 s report): the same adaptation rate, first diverging rate and re-tuned Kc for dual-mode; the
PI normalized RMS errors within 1 %; PI+AFF at 400 nm 4.2 % vs 3.75 %; PI+FF overshoot at 400 nm
7.3 % vs 7.5 %; table1 R1 = 0.21 vs 0.22 and R3 = 0.89 vs 0.91. (table1's high-gain runs, Kc >= 1000
and PI+FF with Kc = 1800, exceed the sampled loop's slip-mode stability bound Kc < 2B/h = 400 N.m/rad
at this step and diverge.) The table1 fixture runs the rate sweep over :data:`TABLE1_RATES` and the
re-tuning over :data:`TABLE1_RETUNE_KC` only, not the full grids of ``cosim.paper`` (26 + 7 runs, about
27 s): the full grids and the rules on them are exercised by the dual-mode fixture, and the rules on
synthetic data by ``test_rate_rule_and_divergence``; the subsets keep every run the table1 verdicts
and rate depend on (the chosen rate 1.0, the first diverging rate, the best non-diverging Kc).

Exactly the claims the 1e-4 s report finds reproduced hold here (:data:`HOLDS`), the others do not
(the judge itself is tested on both sides of every threshold in test_paper_judge.py); for the dual-mode
preset, where the report finds none of the four reproduced, the numbers that decide them are held
to their 1e-4 s values instead, so that a regression in the physics or the controllers shows up.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from ballscrew_cosim.cosim.loop.scenario import COLUMNS
from ballscrew_cosim.cosim.studies import paper
from ballscrew_cosim.cosim.studies.paper import runs as paper_runs
from ballscrew_cosim.model.params import preset
from ballscrew_cosim.model.trajectories import make_profile

STEP = 5e-4
#: Claims that the 1e-4 s report finds reproduced, per preset.
HOLDS = {"dual-mode": set(), "table1": {1, 3, 4}}
#: Deciding numbers of the dual-mode preset in the 1e-4 s report, and the relative tolerance at STEP.
DUAL_MODE_1E4 = {
    (1, "nrms_pi_25"): (0.2278, 0.02),
    (1, "nrms_pi_400"): (0.2416, 0.03),
    (1, "peak_pi_25"): (0.44, 0.05),
    (3, "nrms_aff_400"): (0.0375, 0.25),
    (2, "overshoot_ff_400"): (0.0749, 0.15),
}

#: The table1 fixture's subsets of paper.RATES and paper.RETUNE_KC (see the module docstring): the rates
#: from 10**-0.5 to 10**2 (the report's rate 1 and first diverging rate 31.6 with a half-decade on each
#: side) and the Kc below the diverging ones (>= 1000 at this step).
TABLE1_RATES = tuple(10.0 ** (k / 2) for k in range(-1, 5))
TABLE1_RETUNE_KC = (125.0, 250.0, 500.0)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def dual_mode(tmp_path_factory, plant_file, controller_file):
    out = tmp_path_factory.mktemp("paper")
    result = paper.reproduce(["dual-mode"], out, STEP, plant=plant_file, controller=controller_file)
    return result


@pytest.fixture(scope="module")
def table1(tmp_path_factory, native_plant_file, native_controller_file):
    """On the native pair (faster; the same numbers as the pythonfmu pair's, which
    test_the_native_pair_gives_the_same_verdicts_and_digits checks on the dual-mode reproduction and
    test_the_native_pair_gives_the_same_table1_reproduction on this one)."""
    out = tmp_path_factory.mktemp("paper_table1")
    with pytest.MonkeyPatch.context() as patch:  # the grids run_preset reads (see the module docstring)
        patch.setattr(paper_runs, "RATES", TABLE1_RATES)
        patch.setattr(paper_runs, "RETUNE_KC", TABLE1_RETUNE_KC)
        return paper.reproduce(["table1"], out, STEP, plant=native_plant_file, controller=native_controller_file,
                               write=False)


def _claims(result, name):
    return {c.number: c for c in result.claims() if c.preset == name}


def test_report_and_files(dual_mode):
    out = dual_mode.out
    text = dual_mode.report.read_text()
    assert dual_mode.report == out / "report.md"
    for n in range(1, 5):
        assert f"| {n}. {paper.CLAIM_TEXT[n]} |" in text
    assert "Preset `dual-mode`" in text and "Breakaway torque" in text and "breakaway travel" in text
    assert "Adaptation-rate sweep" in text and "strictly positive real" in text
    for stem in ("fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig_br", "fig_consistency", "sweep"):
        png = out / f"{stem}_dual-mode.png"
        assert png.stat().st_size > 10_000, png
        assert f"]({png.name})" in text
    (pre,) = dual_mode.presets
    csvs = sorted((out / "csv" / "dual-mode").rglob("*.csv"))
    assert len(csvs) == len(pre.runs) + len(pre.grid_runs)
    header = (out / "csv" / "dual-mode" / "aff_400.csv").read_text().splitlines()[0]
    assert header == ",".join(f"{n} [{u}]" for n, u in COLUMNS)


def test_every_experiment_ran(dual_mode):
    (pre,) = dual_mode.presets
    assert set(pre.runs) == {"pi_25", "pi125_400", "pi_retuned_400", "ff_25", "ff_400", "aff_25", "aff_400",
                             *(f"aff_{p}70_{a}" for p in paper.POOR for a in (25, 400))}
    assert len(pre.sweep) == 2 * len(paper.RATES) and len(pre.retune) == len(paper.RETUNE_KC)
    s = {k: r.scenario for k, r in pre.runs.items()}
    assert s["ff_400"].overrides["controller.Kc"] == 1800.0 and s["ff_25"].overrides["controller.Kc"] == 125.0
    assert s["pi125_400"].overrides["controller.Kc"] == 125.0
    assert s["aff_Kr70_400"].plant_scale == {"Kr": 0.7}
    assert s["aff_Kr70_400"].overrides == s["aff_400"].overrides  # the controller keeps the design values
    for key in pre.runs:
        if not key.startswith("sweep"):
            assert not pre.runs[key].metrics.diverged, key


def test_dual_mode_claims_and_numbers(dual_mode):
    claims = _claims(dual_mode, "dual-mode")
    assert sorted(claims) == [1, 2, 3, 4]
    assert {n for n, c in claims.items() if c.holds} == HOLDS["dual-mode"], {n: c.numbers for n, c in claims.items()}
    for (n, name), (value, rel) in DUAL_MODE_1E4.items():
        assert claims[n].numbers[name] == pytest.approx(value, rel=rel), (n, name)
    (pre,) = dual_mode.presets
    # the gain rule and the re-tuning give what the 1e-4 s report gives
    assert pre.rate == pytest.approx(10 ** -0.5) and pre.rate_divergent == pytest.approx(10 ** 0.5)
    assert pre.kc_retuned == 8000.0
    m = {k: r.metrics for k, r in pre.runs.items()}
    # the 25 nm move stays in microdynamics; the 400 nm one breaks away
    for key in ("pi_25", "ff_25", "aff_25"):
        assert m[key].stick_fraction == 1.0 and m[key].switches == 0, key
    assert m["aff_400"].switches > 5
    # in stick the Eq. 14 feedforward is the exact inverse: only the co-simulation's error is left
    assert m["ff_25"].nrms < 0.5 * paper.EQUAL_FLOOR and m["aff_25"].nrms < 0.5 * paper.EQUAL_FLOOR
    # the PI in stick peaks near Kc/(Kc + Kr(1+A)) of the reference
    assert m["pi_25"].peak == pytest.approx(125 / (125 + 168), abs=0.03)
    # PI+AFF beats the same PI at 400 nm by far
    assert m["aff_400"].nrms < 0.3 * m["pi125_400"].nrms


def _adapted_w(run) -> np.ndarray:
    """w0..w3 after every step by the documented rule, recomputed from the run's full-resolution rows:
    ``psi += h*Gamma*phi(t+h)*e(t+h)`` (backward rectangle, ``model/control.py``) from the Eq. 14 micro
    values of the design model, with ``e`` the recorded angle error, ``theta_d`` the recorded reference
    over the lead and ``theta_d'``, ``theta_d''`` of the trajectory at the step's end ``t + h`` (as
    the controller evaluates it: the previous point plus the step)."""
    scenario, rows = run.scenario, run.rows
    design = preset(scenario.preset)
    gamma = np.array([scenario.overrides[f"controller.gamma{i}"] for i in range(4)])
    psi = np.array([design.Kr * (1.0 + design.A), design.B + design.Br, design.J, 0.0])  # Eq. 14, micro
    profile = make_profile(scenario.profile, scenario.amplitude, scenario.time_scale)
    out = np.empty((len(rows), 4))
    out[0] = psi
    for k in range(1, len(rows)):
        h = STEP  # the step size the master passes to fmi2DoStep
        _, v, a = profile.evaluate(rows["time"][k - 1] + h)
        phi = np.array([rows["x_ref"][k] / design.lead, v / design.lead, a / design.lead, 1.0])  # v_c = 1
        psi = psi + h * gamma * phi * rows["theta_error"][k]
        out[k] = psi
    return out


def test_final_w_is_what_the_adaptation_law_gives(dual_mode):
    """The PI+AFF runs' w (every step and the reported final_w) against the law recomputed from the
    recorded error and reference; the adaptation moved w by far more than the tolerance."""
    (pre,) = dual_mode.presets
    for key in ("aff_400", "aff_Kr70_400"):
        run = pre.runs[key]
        expected = _adapted_w(run)
        got = np.column_stack([run.rows[f"w{i}"] for i in range(4)])
        moved = np.max(np.abs(expected - expected[0]), axis=0)
        # the same sums of 8000 increments in another association (numpy arrays): rounding only
        tol = 1e-9 * (np.abs(expected[0]) + moved)
        assert np.all(np.abs(got - expected) <= tol), (key, np.max(np.abs(got - expected), axis=0), tol)
        np.testing.assert_array_equal(run.metrics.final_w, got[-1])
        assert np.all(moved > 1e3 * tol), (key, moved, tol)


def test_table1_claims(table1):
    claims = _claims(table1, "table1")
    assert sorted(claims) == [1, 2, 3, 4]
    assert {n for n, c in claims.items() if c.holds} == HOLDS["table1"], {n: c.numbers for n, c in claims.items()}
    (pre,) = table1.presets
    assert pre.rate == 1.0 and pre.rate_divergent == pytest.approx(10 ** 1.5)
    assert pre.kc_retuned in TABLE1_RETUNE_KC


def test_rate_rule_and_divergence():
    m = paper.run_metrics

    def rows(err):
        out = np.zeros(3, dtype=[(n, "f8") for n, _ in COLUMNS])
        out["x_ref"] = [0.0, 1e-7, 0.0]
        out["x"] = out["x_ref"] - err
        out["error"] = err
        return out

    ok = m(rows(np.array([0.0, 1e-9, 0.0])), 1e-7, None)
    blown = m(rows(np.array([0.0, 2e-6, 0.0])), 1e-7, None)
    failed = m(rows(np.array([0.0, 1e-9, 0.0])), 1e-7, "plant: fmi2DoStep failed")
    assert not ok.diverged and blown.diverged and failed.diverged
    pts = [paper.SweepPoint(r, a, ok if r < 10 else blown, None) for r in (0.1, 1.0, 10.0) for a in (25e-9, 4e-7)]
    rate, r_div = paper.choose_rate(pts)
    assert r_div == 10.0 and rate == 0.1  # one decade of margin below the first divergence
    assert math.isclose(paper.choose_rate(pts[:4])[0], 0.1) and paper.choose_rate(pts[:4])[1] is None



def test_the_native_pair_gives_the_same_verdicts_and_digits(dual_mode, tmp_path, native_plant_file,
                                                             native_controller_file):
    """Issue 20 items 4 and 7: the same reproduction with the native FMUs writes the same ``report.md``
    (every printed digit; only the wall times differ), the same CSVs byte for byte and the same
    verdicts with the same deciding numbers (what ``ballscrew paper`` prints)."""
    from ballscrew_cosim.cosim.studies.paper.report import claim_numbers

    native = paper.reproduce(["dual-mode"], tmp_path, STEP, plant=native_plant_file,
                             controller=native_controller_file)

    def text(result):
        return re.sub(r"([Ww]all time) \d+ s", r"\1 N s", result.report.read_text())

    assert text(native) == text(dual_mode) and text(dual_mode).count("Wall time N s") == 1
    assert [(c.number, c.holds, claim_numbers(c)) for c in native.claims()] == \
           [(c.number, c.holds, claim_numbers(c)) for c in dual_mode.claims()]
    csvs = sorted(p.relative_to(dual_mode.out) for p in (dual_mode.out / "csv").rglob("*.csv"))
    assert len(csvs) > 20
    assert all((native.out / p).read_bytes() == (dual_mode.out / p).read_bytes() for p in csvs)


def test_the_native_pair_gives_the_same_table1_reproduction(table1, native_plant_file, plant_file, controller_file):
    """The table1 reproduction (the fixture's on the native pair, with its subsets of the grids) run
    again on the pythonfmu pair: the same verdicts with the same deciding numbers (what ``ballscrew
    paper`` prints, and the exact values behind them), the same chosen and first diverging rates and
    re-tuned Kc, every sweep and re-tune point's metrics, and every run's rows bit for bit, its
    failure message included (table1's high-gain runs diverge at this step)."""
    from ballscrew_cosim.cosim.studies.paper.report import claim_numbers

    assert table1.presets[0].runs["pi_25"].scenario.preset == "table1"
    with pytest.MonkeyPatch.context() as patch:  # the table1 fixture's grids
        patch.setattr(paper_runs, "RATES", TABLE1_RATES)
        patch.setattr(paper_runs, "RETUNE_KC", TABLE1_RETUNE_KC)
        python = paper.reproduce(["table1"], table1.out, STEP, plant=plant_file, controller=controller_file,
                                 write=False)
    assert [(c.number, c.holds, claim_numbers(c), c.numbers) for c in python.claims()] == \
           [(c.number, c.holds, claim_numbers(c), c.numbers) for c in table1.claims()]
    (a,), (b,) = python.presets, table1.presets
    assert (a.rate, a.rate_divergent, a.kc_retuned) == (b.rate, b.rate_divergent, b.kc_retuned)
    assert a.retune == b.retune
    assert [(p.rate, p.amplitude, p.metrics, p.error) for p in a.sweep] == \
           [(p.rate, p.amplitude, p.metrics, p.error) for p in b.sweep]
    runs = {**a.runs, **a.grid_runs}
    assert runs.keys() == {**b.runs, **b.grid_runs}.keys() and len(runs) > 20
    for key, run in runs.items():
        other = b.runs.get(key) or b.grid_runs[key]
        assert run.rows.dtype == other.rows.dtype and run.rows.tobytes() == other.rows.tobytes(), key
        assert (run.error, run.metrics) == (other.error, other.metrics), key
    assert any(run.error for run in runs.values())  # the diverging runs are compared too
