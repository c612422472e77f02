"""Convergence of the FMU co-simulation of the closed loop to an independent monolithic reference.

The reference (``tests/reference_closed_loop.py``) integrates plant and controller together in
continuous time (Radau, rtol 1e-10, stick/slip events located).  The co-simulation couples the two
FMUs with a zero-order hold of the exchanged signals over the communication step ``h``, so its
deviation from the continuous loop should vanish at first order in ``h``:

(a) Gauss-Seidel, 25 nm (always in stick), PI+AFF and PI: ``D(h) = max |e_cosim - e_ref|`` over the
    communication points, observed order from a least-squares fit of ``log D`` vs ``log h`` and from
    successive ratios, in [0.8, 1.2]; ``D(3e-5)`` small; the reference converged in its own rtol.
    Also PI+AFF with a plant off the design model, where the adaptation is active in the reference
    (with the exact design model the Eq. 14 feedforward inverts the stick dynamics exactly, so the
    continuous loop's error is identically 0 and the reference's w's never move).
(b) Jacobi: the Gauss-Seidel / Jacobi difference also vanishes at order ~1 (same limit).
(c) 400 nm (breaks away): the observed order is irregular (about 0.14: a switch-time shift of O(h)
    moves whole slip bursts), so ``D(h)`` and the co-simulation's switch count are held to what they
    measure today (:data:`BREAKAWAY_MEASURED`: ``D`` within 20 %, the counts exactly), to be tightened
    as the accuracy improves; ``D`` must also decrease coarse -> fine.
(d) The FMU loop equals ``cosim.direct.run_direct`` (same algorithm on the model classes) to 1e-12.

Run with ``-s`` to see the tables; the values are also recorded with ``record_property``.
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.cosim.loop.reference_loop import run_direct
from ballscrew_cosim.cosim.loop.scenario import Scenario, run_scenario
from ballscrew_cosim.model.control import ControllerParams, FFCoefficients, model_coefficients
from ballscrew_cosim.model.params import preset
from ballscrew_cosim.model.system import ADAPTATION_RATES
from tests.reference_closed_loop import adaptation_gains, eq14_micro, simulate_closed_loop

DESIGN = preset("dual-mode")
H_LIST = (1e-3, 3e-4, 1e-4, 3e-5)
#: [s] the 2 s move and 0.4 s of hold; k*h equals 2.4 exactly in floating point for every h of H_LIST
#: (2.5 is not a multiple of 3e-4 or 3e-5), so every step of every run is h.
STOP = 2.4
RISE, BLEND = 1.0, 0.02
#: The paper's PI gains Kc [N.m/rad], tau [rad.s/(N.m)] and v_c [1] (Eq. 6-9), which every scenario
#: here runs with (the controller FMU's defaults: test_reference_inputs_are_the_projects checks that).
KC, TAU, V_C = 125.0, 0.05, 1.0
#: The multiplier of the adaptation-gain rule for dual-mode, 10**-0.5 (chosen by the paper's rate sweep,
#: README "Reproducing the paper"; the project's value is ADAPTATION_RATES["dual-mode"], checked below).
RATE = 10 ** -0.5
SMALL, LARGE = 25e-9, 400e-9
DEGRADED = {"Kr": 0.7, "Br": 1.3, "J": 1.2}  # plant_scale of the off-design adaptation case

#: Measured on 2026-12-12 with ``.venv/bin/python -m pytest -s tests/test_cosim_convergence.py``
#: (the tables it prints): D(3e-5)/amplitude of the 25 nm cases is 1.66e-5 (aff), 1.57e-5 (aff,
#: degraded plant) and 4.72e-6 (pi); the first-order constant D/(h*amplitude) is 0.554, 0.524 and
#: 0.157 /s, constant to 0.5 % over the four steps. The bound is 3x (aff) and 10x (pi) the measured
#: value, i.e. it allows for the constant, not for a change of order. It is far below anything a
#: wrong coupling would give: the PI loop's own tracking error is 0.57*amplitude and the AFF error at
#: h = 1e-3 is already 5.5e-4*amplitude (the same run's D(1e-3)).
D_FINEST_REL_BOUND = 5e-5
#: The 400 nm PI+AFF case, measured on 2026-12-12 with ``.venv/bin/python -m pytest -s
#: tests/test_cosim_convergence.py -k breakaway`` (its table): h -> (D(h)/amplitude, stick/slip switches
#: of the co-simulation at the communication points). The monolithic reference switches 24 times
#: (total and at the points of every grid). Asserted: D within BREAKAWAY_D_TOLERANCE of these
#: values, the switch counts exactly.
BREAKAWAY_MEASURED = {1e-3: (0.31095, 16), 3e-4: (0.23599, 20), 1e-4: (0.19414, 20), 3e-5: (0.19171, 22)}
BREAKAWAY_REFERENCE_SWITCHES = 24
BREAKAWAY_D_TOLERANCE = 0.2


def _grid(h: float, stop: float = STOP) -> np.ndarray:
    """The master's communication points ``0.0 + k*h`` (``stop`` a multiple of ``h``)."""
    n = round(stop / h)
    assert n * h == stop, (stop, h)
    return np.arange(n + 1) * h


def _order(hs, ds) -> tuple[float, np.ndarray]:
    hs, ds = np.asarray(hs, float), np.asarray(ds, float)
    fit = float(np.polyfit(np.log(hs), np.log(ds), 1)[0])
    successive = np.log(ds[:-1] / ds[1:]) / np.log(hs[:-1] / hs[1:])
    return fit, successive


def _report(record_property, label: str, hs, ds, amplitude: float) -> tuple[float, np.ndarray]:
    fit, successive = _order(hs, ds)
    lines = [f"{label}:", "      h [s]      D(h) [m]    D/amplitude"]
    lines += [f"    {h:8.1e}   {d:11.4e}   {d / amplitude:11.4e}" for h, d in zip(hs, ds, strict=True)]
    lines.append(f"    observed order: least squares {fit:.4f}, successive "
                 + ", ".join(f"{s:.4f}" for s in successive))
    print("\n" + "\n".join(lines))
    record_property(f"{label} D(h)", [float(d) for d in ds])
    record_property(f"{label} order", fit)
    record_property(f"{label} successive orders", [float(s) for s in successive])
    return fit, successive


# -- fixtures ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def controller_file(fmu_dir):
    fmu = FmuFile(fmu_dir / "BallScrewController.fmu")
    yield fmu
    fmu.close()


@pytest.fixture(scope="module")
def cosim(plant_file, controller_file):
    """``cosim(controller, amplitude, h, algorithm, stop)`` -> rows (cached per module)."""
    cache: dict = {}

    def run(controller: str, amplitude: float, h: float, algorithm: str = "gauss-seidel",
            stop: float = STOP, plant_scale: dict | None = None) -> np.ndarray:
        key = (controller, amplitude, h, algorithm, stop, tuple(sorted((plant_scale or {}).items())))
        if key not in cache:
            scenario = Scenario(preset="dual-mode", controller=controller, amplitude=amplitude,
                                profile="rise-return", time_scale=RISE, stop_time=stop, step=h,
                                algorithm=algorithm, plant_scale=dict(plant_scale or {}))
            t0 = time.perf_counter()
            rows, result = run_scenario(scenario, plant_file, controller_file)
            elapsed = time.perf_counter() - t0
            assert result.completed, result.error
            np.testing.assert_array_equal(rows["time"], _grid(h, stop))
            print(f"\n  co-sim {controller} {amplitude * 1e9:g} nm {algorithm} h={h:g} {plant_scale or ''}: "
                  f"{len(rows) - 1} steps in {elapsed:.2f} s")
            cache[key] = rows
        return cache[key]

    return run


@pytest.fixture(scope="module")
def reference():
    """``reference(controller, amplitude, rtol)`` -> {h: result dict on the grid of h} (cached)."""
    cache: dict = {}

    def run(controller: str, amplitude: float, rtol: float = 1e-10, plant_scale: dict | None = None) -> dict:
        key = (controller, amplitude, rtol, tuple(sorted((plant_scale or {}).items())))
        if key not in cache:
            plant = DESIGN.scaled(**(plant_scale or {}))  # the controller keeps the design values
            grids = [_grid(h) for h in H_LIST]
            design = DESIGN.as_dict()  # Eq. 14 and the gain rule from the reference's own formulas
            gamma = adaptation_gains(design, amplitude, RATE) if controller == "aff" else (0.0,) * 4
            t0 = time.perf_counter()
            res = simulate_closed_loop(plant.as_dict(), controller, KC, TAU, gamma, V_C, eq14_micro(design),
                                       amplitude, RISE, BLEND, np.concatenate(grids), rtol=rtol)
            elapsed = time.perf_counter() - t0
            print(f"\n  reference {controller} {amplitude * 1e9:g} nm rtol={rtol:g} {plant_scale or ''}: "
                  f"{res['n_steps']} Radau "
                  f"steps, {res['total_switches']} switches, {elapsed:.2f} s")
            bounds = np.cumsum([0] + [g.size for g in grids])
            out = {}
            for h, lo, hi in zip(H_LIST, bounds[:-1], bounds[1:], strict=True):
                out[h] = {k: (v[lo:hi] if isinstance(v, np.ndarray) else v) for k, v in res.items()}
            cache[key] = out
        return cache[key]

    return run


def test_reference_inputs_are_the_projects():
    """The reference's Eq. 14 values, gain rule and PI gains (written out from the paper's formulas in
    tests/reference_closed_loop.py) are what the co-simulated controller runs with."""
    assert RATE == ADAPTATION_RATES["dual-mode"]
    for amplitude in (SMALL, LARGE):
        ours = adaptation_gains(DESIGN.as_dict(), amplitude, RATE)
        theirs = Scenario(preset="dual-mode", amplitude=amplitude).gains()
        np.testing.assert_allclose(ours, theirs, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(eq14_micro(DESIGN.as_dict()), model_coefficients(DESIGN, FFCoefficients.MICRO),
                               rtol=1e-15, atol=0.0)
    defaults = ControllerParams()  # the scenarios set no Kc, tau, v_c: the FMU runs with these defaults
    assert (KC, TAU, V_C) == (defaults.Kc, defaults.tau, defaults.v_c)
    assert not any(k.split(".")[1] in ("Kc", "tau", "v_c") for k in Scenario(preset="dual-mode").start_values())


def _distance(rows: np.ndarray, ref: dict) -> float:
    """Max nut-error difference [m] at the communication points."""
    return float(np.max(np.abs(rows["error"] - ref["nut_error"])))


# -- (a) Gauss-Seidel convergence, 25 nm -------------------------------------------------------------------
@pytest.mark.parametrize("controller", ["aff", "pi"])
def test_gauss_seidel_converges_at_first_order_in_stick(controller, cosim, reference, record_property):
    refs = reference(controller, SMALL)
    ds = []
    for h in H_LIST:
        rows, ref = cosim(controller, SMALL, h), refs[h]
        # the 25 nm move stays in stick in both
        assert ref["total_switches"] == 0 and np.all(ref["sticking"] == 1.0)
        assert np.all(rows["sticking"] == 1.0)
        # the independent trajectories agree (rounding only)
        assert np.max(np.abs(rows["x_ref"] - ref["x_ref"])) <= 1e-12 * SMALL
        ds.append(_distance(rows, ref))
    fit, successive = _report(record_property, f"GS vs reference, {controller}, 25 nm", H_LIST, ds, SMALL)
    assert 0.8 <= fit <= 1.2
    assert np.all((successive >= 0.8) & (successive <= 1.2))
    assert ds[-1] / SMALL < D_FINEST_REL_BOUND


@pytest.mark.parametrize("controller, plant_scale", [("aff", None), ("pi", None), ("aff", DEGRADED)],
                         ids=["aff", "pi", "aff-degraded"])
def test_reference_is_converged(controller, plant_scale, cosim, reference, record_property):
    """The reference at rtol 1e-11 differs from rtol 1e-10 far less than the co-sim at h = 3e-5."""
    loose = reference(controller, SMALL, 1e-10, plant_scale)
    tight = reference(controller, SMALL, 1e-11, plant_scale)
    ref_change = max(float(np.max(np.abs(loose[h]["nut_error"] - tight[h]["nut_error"]))) for h in H_LIST)
    d_finest = _distance(cosim(controller, SMALL, H_LIST[-1], plant_scale=plant_scale), loose[H_LIST[-1]])
    print(f"\n  reference {controller} 25 nm {plant_scale or ''}: |e(rtol 1e-10) - e(rtol 1e-11)| = "
          f"{ref_change:.3e} m, D(3e-5) = {d_finest:.3e} m")
    record_property(f"reference rtol change {controller} {plant_scale or ''}", ref_change)
    assert ref_change <= 1e-3 * d_finest
    if plant_scale is not None:
        psi_change = max(float(np.max(np.abs(loose[h]["psi"] - tight[h]["psi"]))) for h in H_LIST)
        assert psi_change <= 1e-6 * float(np.max(np.abs(loose[H_LIST[-1]]["psi"][:, :3])))


def test_adaptation_converges_at_first_order_with_a_degraded_plant(cosim, reference, record_property):
    """PI+AFF, 25 nm, plant off the design model (Kr x0.7, Br x1.3, J x1.2; the controller keeps the
    design values): the feedforward is no longer an exact inverse, so the reference's error is not
    zero and its w's adapt; the co-sim's error and its w0..w3 both converge at order 1."""
    refs = reference("aff", SMALL, plant_scale=DEGRADED)
    ref_error = float(np.max(np.abs(refs[H_LIST[-1]]["nut_error"])))
    print(f"\n  degraded plant: reference max |nut error| = {ref_error:.3e} m")
    assert ref_error > 1e-12  # adaptation has something to do (the exact-model case has 3e-22 m)
    ds, dw = [], []
    for h in H_LIST:
        rows, ref = cosim("aff", SMALL, h, plant_scale=DEGRADED), refs[h]
        assert ref["total_switches"] == 0 and np.all(rows["sticking"] == 1.0)
        ds.append(_distance(rows, ref))
        w = np.column_stack([rows[f"w{i}"] for i in range(4)])
        dw.append(np.max(np.abs(w - ref["psi"]), axis=0) / np.max(np.abs(ref["psi"]), axis=0))
    fit, successive = _report(record_property, "GS vs reference, aff, 25 nm, degraded plant", H_LIST, ds, SMALL)
    assert 0.8 <= fit <= 1.2
    assert np.all((successive >= 0.8) & (successive <= 1.2))
    assert ds[-1] / SMALL < D_FINEST_REL_BOUND
    dw = np.array(dw)
    for i in range(4):
        fit_w, _ = _order(H_LIST, dw[:, i])
        print(f"    w{i}: relative max difference " + ", ".join(f"{d:.3e}" for d in dw[:, i])
              + f"; order {fit_w:.4f}")
        record_property(f"degraded w{i} order", fit_w)
        assert 0.8 <= fit_w <= 1.2


# -- (b) Jacobi ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("controller", ["aff", "pi"])
def test_jacobi_converges_to_the_same_limit(controller, cosim, reference, record_property):
    refs = reference(controller, SMALL)
    d_gs_jacobi, d_jacobi_ref = [], []
    for h in H_LIST:
        gs, jac = cosim(controller, SMALL, h), cosim(controller, SMALL, h, "jacobi")
        assert np.all(jac["sticking"] == 1.0)
        d_gs_jacobi.append(float(np.max(np.abs(gs["error"] - jac["error"]))))
        d_jacobi_ref.append(_distance(jac, refs[h]))
    fit, successive = _report(record_property, f"GS vs Jacobi, {controller}, 25 nm", H_LIST, d_gs_jacobi, SMALL)
    assert 0.8 <= fit <= 1.2
    assert np.all((successive >= 0.8) & (successive <= 1.2))
    fit_ref, successive_ref = _report(record_property, f"Jacobi vs reference, {controller}, 25 nm", H_LIST,
                                      d_jacobi_ref, SMALL)
    assert 0.8 <= fit_ref <= 1.2


# -- (c) 400 nm: crosses breakaway --------------------------------------------------------------------------
def _switch_times(t: np.ndarray, sticking: np.ndarray) -> np.ndarray:
    s = np.asarray(sticking, dtype=float)
    return t[1:][np.diff(s) != 0.0]


def test_breakaway_case_against_the_measured_accuracy(cosim, reference, record_property):
    refs = reference("aff", LARGE)
    ds, counts, lines = [], [], []
    for h in H_LIST:
        rows, ref = cosim("aff", LARGE, h), refs[h]
        ds.append(_distance(rows, ref))
        sw_c, sw_r = _switch_times(rows["time"], rows["sticking"]), _switch_times(ref["time"], ref["sticking"])
        counts.append(int(sw_c.size))
        assert ref["total_switches"] == sw_r.size == BREAKAWAY_REFERENCE_SWITCHES
        shift = float(np.max(np.abs(sw_c - sw_r))) if sw_c.size == sw_r.size else float("nan")
        lines.append(f"    h={h:g}: switches co-sim {sw_c.size}, reference {sw_r.size}, "
                     f"max switch-time shift {shift:.4g} s")
        record_property(f"400 nm switches h={h:g}", [int(sw_c.size), int(sw_r.size), shift])
    fit, successive = _report(record_property, "GS vs reference, aff, 400 nm", H_LIST, ds, LARGE)
    print("\n".join(lines))
    assert ds[-1] < ds[0]
    for h, d, count in zip(H_LIST, ds, counts, strict=True):
        measured_d, measured_count = BREAKAWAY_MEASURED[h]
        assert abs(d / LARGE - measured_d) <= BREAKAWAY_D_TOLERANCE * measured_d, (h, d / LARGE, measured_d)
        assert count == measured_count, (h, count, measured_count)


# -- (d) FMU loop == direct loop ---------------------------------------------------------------------------
_DIRECT_COLUMNS = {"x": 2, "torque": 3, "w0": 5, "w1": 6, "w2": 7, "w3": 8}


@pytest.mark.parametrize("amplitude", [LARGE, SMALL], ids=["400nm", "25nm"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("controller", ["pi", "ff", "aff"])
def test_fmu_loop_equals_direct_loop(controller, algorithm, amplitude, cosim):
    h, stop = 1e-4, 1.0
    rows = cosim(controller, amplitude, h, algorithm, stop)
    direct = run_direct(Scenario(preset="dual-mode", controller=controller, amplitude=amplitude,
                                 profile="rise-return", time_scale=RISE, stop_time=stop, step=h,
                                 algorithm=algorithm))
    assert direct.shape[0] == len(rows)
    np.testing.assert_array_equal(direct[:, 0], rows["time"])
    for name, j in _DIRECT_COLUMNS.items():
        scale = float(np.max(np.abs(direct[:, j])))
        diff = np.abs(rows[name] - direct[:, j])
        assert np.all(diff <= 1e-12 * scale), (name, float(np.max(diff)), scale)
    np.testing.assert_array_equal(rows["sticking"], direct[:, 4])
