"""Issue 14, the readings study: the S1-S7 criteria on synthetic responses on both sides of every
threshold, the S1 gain rule, the textbook form of Eq. 6 as the written one with tau/Kc, the
rise-hold-return command (also through the controller FMU), the screening against its own table, and
the verdicts of the best reading."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.cosim.loop.reference_loop import Diverged, run_direct
from ballscrew_cosim.cosim.loop.scenario import run_scenario
from ballscrew_cosim.cosim.studies.paper import readings
from ballscrew_cosim.cosim.studies.paper import readings_criteria as rc
from ballscrew_cosim.cosim.studies.paper.readings import SCREEN_STEP, Job, Reading, run_job, screen
from ballscrew_cosim.cosim.studies.paper.readings_report import never_together, parse_csv, render_csv
from ballscrew_cosim.model.control import Controller, ControllerMode, ControllerParams, Reference
from ballscrew_cosim.model.trajectories import HOLD, PROFILE_INDEX, RiseHoldReturn, make_profile

R = rc.Response


def passing() -> dict[str, rc.Response]:
    """Runs on which every statement holds (see the margins in the comments)."""
    runs = {
        "pi_25": R(0.3, 0.5, 0.0, 3.0, -1.0, False, (0.0, 0.5, 1.0)),
        "pi_400": R(0.6, 0.9, 0.0, None, -1.0, False, (0.0, 0.2, 0.6)),  # shape difference 0.3
        "ff_25": R(0.02, 0.05, 0.05, 0.1, 0.01, False),
        "ff_400": R(0.03, 0.05, 0.05, 0.1, 0.01, False),
        "ff125_400": R(0.1, 0.2, 0.0, 0.2, 0.0, False),  # 3.3 x ff_400 (S7); |ln| 1.6 vs FF at 25 nm (S5)
        "aff_25": R(0.02, 0.04, 0.0, 0.1, 0.0, False),
        "aff_400": R(0.025, 0.05, 0.0, 0.1, 0.0, False),  # |ln R5| 0.22 < PI 0.69
    }
    for amp in (25, 400):
        for p in rc.POOR:
            runs[f"aff_{p}70_{amp}"] = runs[f"aff_{amp}"]
    return runs


def holds(runs, number: int) -> bool:
    return next(v.holds for v in rc.judge(runs, 10.0) if v.number == number)


def with_run(key: str, **change) -> dict:
    runs = passing()
    runs[key] = replace(runs[key], **change)
    return runs


def test_passing_runs_meet_every_statement():
    assert [v.holds for v in rc.judge(passing(), 10.0)] == [True] * 7


@pytest.mark.parametrize("rise, ok", [(1.99, False), (2.01, True), (4.49, True), (4.51, False), (None, False)])
def test_s1_rise_time_band(rise, ok):
    assert holds(with_run("pi_25", rise=rise), 1) is ok


@pytest.mark.parametrize("overshoot, ok", [(0.0099, True), (0.0101, False)])
def test_s1_no_overshoot(overshoot, ok):
    assert holds(with_run("pi_25", overshoot=overshoot), 1) is ok


@pytest.mark.parametrize("shape, nrms, ok", [((0.0, 0.5, 0.85), 0.6, True),  # difference 0.087
                                             ((0.0, 0.35, 0.85), 0.6, True),  # 0.104
                                             ((0.0, 0.5, 0.9), 0.6, False),  # 0.058
                                             ((0.0, 0.2, 0.6), 0.29, False)])  # better at 400 nm
def test_s2_varies_and_worse(shape, nrms, ok):
    got = holds(with_run("pi_400", shape=shape, nrms=nrms), 2)
    assert got is (ok and rc.shape_difference((0.0, 0.5, 1.0), shape) > rc.SHAPE_DIFFERENT)


def test_s2_diverged_run_counts_as_unacceptable():
    assert holds(with_run("pi_400", shape=(0.0, 0.5, 1.0), diverged=True), 2)


@pytest.mark.parametrize("key", ["ff_25", "ff_400"])
@pytest.mark.parametrize("rise, ok", [(0.0666, False), (0.0668, True), (0.1499, True), (0.1501, False)])
def test_s3_rise_time_band(key, rise, ok):
    assert holds(with_run(key, rise=rise), 3) is ok


@pytest.mark.parametrize("key", ["ff_25", "ff_400"])
@pytest.mark.parametrize("change, ok", [({"overshoot": 0.0099}, False), ({"overshoot": 0.0101}, True),
                                        ({"lead": -1e-6}, False), ({"lead": 1e-6}, True), ({"lead": None}, False)])
def test_s4_overshoot_and_lead(key, change, ok):
    assert holds(with_run(key, **change), 4) is ok


@pytest.mark.parametrize("nrms_400, ok", [(0.0399, True), (0.0401, False), (0.0101, True), (0.0099, False)])
def test_s5_consistency_factor(nrms_400, ok):
    runs = with_run("aff_400", nrms=nrms_400)
    runs["pi_400"] = replace(runs["pi_400"], nrms=30.0)  # PI and FF far less consistent
    runs["ff125_400"] = replace(runs["ff125_400"], nrms=2.0)
    assert holds(runs, 5) is ok


def test_s5_within_the_floor_is_consistent_and_must_beat_the_others():
    runs = with_run("aff_25", nrms=1e-6)
    runs["aff_400"] = replace(runs["aff_400"], nrms=0.9e-3)  # ratio 900, but within 0.1 % of the amplitude
    assert holds(runs, 5)
    runs["pi_400"] = replace(runs["pi_400"], nrms=runs["pi_25"].nrms)  # PI as consistent (ln R = 0): not more robust
    assert not holds(runs, 5)


@pytest.mark.parametrize("key", ["aff_Kr70_25", "aff_theta070_400", "aff_Br70_400"])
@pytest.mark.parametrize("factor, ok", [(1.24, True), (1.26, False), (0.76, True), (0.74, False)])
def test_s6_not_degraded(key, factor, ok):
    nominal = passing()["aff_25" if key.endswith("_25") else "aff_400"].nrms
    nrms = nominal * factor
    ok = ok or abs(nrms - nominal) < rc.EQUAL_FLOOR
    assert holds(with_run(key, nrms=nrms), 6) is ok


def test_s6_diverged_poor_run_fails():
    assert not holds(with_run("aff_Br70_25", diverged=True), 6)


@pytest.mark.parametrize("nrms, ok", [(0.0601, True), (0.0599, False)])
def test_s7_clearly_worse(nrms, ok):
    runs = with_run("ff125_400", nrms=nrms)
    runs["pi_400"] = replace(runs["pi_400"], nrms=30.0)
    assert holds(runs, 7) is ok


def test_response_metrics_on_a_synthetic_run():
    t = np.linspace(0.0, 2.0, 2001)
    x_ref = np.clip(t, 0.0, 1.0) * 25e-9
    x = np.clip(t + 0.1, 0.0, 1.05) * 25e-9  # leads by 0.1 s, overshoots 5 %
    r = rc.response(t, x, x_ref, 25e-9)
    assert r.rise == pytest.approx(0.8, abs=1e-9)
    assert r.lead == pytest.approx(0.1, abs=1e-9)
    assert r.overshoot == pytest.approx(0.05, abs=1e-12)
    assert not r.diverged and len(r.shape) == 201
    assert rc.response(t, 20 * x, x_ref, 25e-9).diverged


def test_pi_gain_rule():
    def p(overshoot, rise):
        return R(0.1, 0.1, overshoot, rise, 0.0, False)

    # As-written Eq. 6: small gains overshoot; the boundary of the lowest gain, with its neighbour.
    pts = {1.0: p(0.2, 1.0), 3.0: p(0.05, 1.5), 10.0: p(0.0, 2.0), 30.0: p(0.0, 0.5), 100.0: p(0.03, 0.1)}
    assert rc.choose_pi_gain(pts) == (10.0, 3.0)
    assert rc.choose_pi_gain({1.0: p(0.0, 3.0), 10.0: p(0.0, 1.0)}) == (10.0, None)  # none overshoots: fastest
    assert rc.choose_pi_gain({1.0: p(0.2, 3.0), 10.0: p(0.1, 1.0)}) == (10.0, None)  # all do: the least


def test_textbook_eq6_is_the_written_form_with_tau_over_kc():
    """Kc*(e + (1/T)*int e) == Kc*e + (1/tau')*int e with tau' = T/Kc, step by step."""
    kc, T, h = 42.0, 0.05, 1e-3
    ctl = Controller(ControllerParams(ControllerMode.PI, Kc=kc, tau=T / kc))
    integral = 0.0
    for k in range(1, 50):
        ref, theta = Reference(1e-6 * k, 0.0, 0.0), 0.7e-6 * k
        ctl.advance(ref, theta, h)
        integral += h * (ref.theta - theta)
        assert ctl.torque(ref, theta) == pytest.approx(kc * ((ref.theta - theta) + integral / T), rel=1e-12)
    sc = Job(Reading(integral="textbook"), "pi_25", kc, 1e-3).scenario()
    assert sc.controller_params().tau == pytest.approx(T / kc) and sc.start_values()["controller.tau"] == T / kc
    assert Job(Reading(), "pi_25", kc, 1e-3).scenario().controller_params().tau == T


def test_rise_hold_return_exact_derivatives():
    prof = RiseHoldReturn(25e-9, 0.1, 0.02)
    assert prof.duration == pytest.approx(0.2 + HOLD)
    for t in np.linspace(0.001, 0.2 + HOLD + 0.5, 4001):
        x, v, a = prof.evaluate(t)
        d = 1e-7
        (xm, vm, _), (xp, vp, _) = prof.evaluate(t - d), prof.evaluate(t + d)
        if abs(vp - vm) < 2 * d * abs(a) + 1e-12 or a == 0.0:  # away from the acceleration jumps
            assert (xp - xm) / (2 * d) == pytest.approx(v, abs=1e-15)
            assert (vp - vm) / (2 * d) == pytest.approx(a, abs=1e-9)
    assert prof.evaluate(0.1) == pytest.approx((25e-9, 0.0, 0.0), abs=1e-22)
    assert prof.evaluate(0.1 + HOLD / 2) == (prof.evaluate(0.1)[0], 0.0, 0.0)
    assert prof.evaluate(0.2 + HOLD + 1.0) == pytest.approx((0.0, 0.0, 0.0), abs=1e-22)
    with pytest.raises(ValueError, match=r"hold = -1.0 is out of range"):
        RiseHoldReturn(hold=-1.0)


def test_rise_hold_return_in_the_controller_fmu(plant_fmu, controller_fmu):
    """The controller slave takes the new profile from PROFILES: the FMU loop equals the direct loop."""
    assert PROFILE_INDEX["rise-hold-return"] == 3 and make_profile("rise-hold-return", 1e-8, 0.1).hold == HOLD
    sc = replace(Job(Reading(16.0, 1e-4, "textbook", "rise-hold-return", 0.1, "macro"), "ff_400", 1800.0, 1e-3)
                 .scenario(), stop_time=0.3)
    with FmuFile(plant_fmu) as p, FmuFile(controller_fmu) as c:
        rows, result = run_scenario(sc, p, c)
    assert result.error is None
    direct = run_direct(sc)
    assert np.array_equal(rows["x"], direct[:, 2]) and np.array_equal(rows["x_ref"], direct[:, 1])


SMALL = [Reading(160.0, 1e-4, "textbook", "rise-return", 0.1, "micro"),
         Reading(160.0, 1e-4, "textbook", "rise-return", 0.1, "macro")]


def test_screening_reproduces_its_own_table():
    """A two-reading grid at h = 1 ms: the CSV rows are the verdicts of runs made one by one."""
    h = 1e-3
    screened = screen(SMALL, h)
    rows = parse_csv(render_csv(screened))
    assert [int(r["met"]) for r in rows] == sorted((s.met for s in screened), reverse=True)
    for row, s in zip(rows, screened, strict=True):
        runs = {key: run_job(Job(s.reading, key, s.kc_pi if key.startswith("pi_") else rc.RUNS[key][2], h))
                for key in rc.RUNS}
        verdicts = rc.judge(runs, s.kc_pi)
        assert [row[f"S{v.number}"] for v in verdicts] == [f"{'pass' if v.holds else 'fail'}: {v.value}"
                                                          for v in verdicts]
        assert row["ff"] == s.reading.ff and float(row["kc_pi"]) == s.kc_pi
        assert s.search[s.kc_pi] == runs["pi_25"]
    assert render_csv(screen(SMALL, h)) == render_csv(screened)  # deterministic
    assert all(isinstance(p, tuple) for p in never_together(screened))
    assert not math.isnan(screened[0].kc_pi)


#: The best reading of the full study (``ballscrew paper --readings``, 256 readings at h = 2e-4 s,
#: 2026-12-12; results/paper/readings.md): 4 of 7 statements, S1 gain 64.938 N.m/rad.
BEST = Reading(1.6, 1e-5, "written", "rise-return", 3.0, "micro")
BEST_MET = {1, 5, 6, 7}


def test_best_reading_verdicts():
    """The best reading screened alone at the study's step gives the report's verdicts and S1 gain
    (the numbers in its row: S1 rise 2.16 s with 0.943 % overshoot, R5 = 1.12, S7 nRMS 3.53 vs 0.254 %)."""
    (s,) = screen([BEST], SCREEN_STEP)
    assert {v.number for v in s.verdicts if v.holds} == BEST_MET, [(v.number, v.holds, v.value) for v in s.verdicts]
    assert s.kc_pi == pytest.approx(64.93816315762113, rel=1e-9)
    values = {v.number: v.value for v in s.verdicts}
    assert values[1] == "Kc 64.9: rise 2.16 s, overshoot 0.943 %"
    assert values[5].startswith("R5 1.12,") and values[7] == "nRMS 3.53 vs 0.254 %"


#: A PI gain and step at which the loop is unstable: the torque overflows within the run.
UNSTABLE = Job(Reading(1.6, 1e-7, "written", "rise-return", 0.1, "micro"), "pi_25", 1e4, 1e-2)


def test_a_diverging_run_is_refused_at_its_first_non_finite_torque():
    """run_direct fed the plant a NaN torque and ran on with NaN states (the plant takes finite torques
    only; with complex stick-mode eigenvalues its velocity-zero search raised ValueError on them)."""
    with pytest.raises(Diverged, match=r"^torque = (nan|-?inf) at t = \S+ s is not finite: the closed loop diverged$"):
        run_direct(UNSTABLE.scenario())
    assert run_job(UNSTABLE) == R(math.inf, math.inf, math.inf, None, None, True)


@pytest.mark.parametrize("bug", [ValueError("a bug in a reading"), ZeroDivisionError("float division by zero")])
def test_a_bug_in_a_run_is_not_a_diverged_response(monkeypatch, bug):
    """Only :class:`Diverged` means "diverged": every ValueError and ArithmeticError used to become a
    diverged response, so a bug in a reading was a silently failed statement."""
    def broken(scenario):
        raise bug

    monkeypatch.setattr(readings, "run_direct", broken)
    with pytest.raises(type(bug), match=str(bug)):
        run_job(UNSTABLE)
