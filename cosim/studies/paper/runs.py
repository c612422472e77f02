"""Running the experiments: the runner on the shared FMU files, one preset's runs
(:func:`run_preset`), the whole reproduction (:func:`reproduce`, :func:`run_paper`) and the CSVs."""
from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ....model.params import preset as get_preset
from ....model.system import adaptation_gains
from ...files.atomic import replacing
from ...fmi.fmu import FmuFile
from ...loop.scenario import Scenario, run_scenario, write_csv
from .criteria import (
    AMPLITUDES,
    CSV_SPACING,
    KC_FF_400,
    KC_PAPER,
    NM,
    POOR,
    POOR_FACTOR,
    RATES,
    RETUNE_KC,
    STOP_TIME,
    TAU_PAPER,
    TIME_SCALE,
    PaperResult,
    PresetResult,
    Run,
    SweepPoint,
    choose_kc,
    choose_rate,
    judge_claims,
    run_metrics,
)
from .figures import draw_figures
from .report import render_report
from .uncertainty import RATIO, Check, metric_spread

DIST = Path("dist")


def runs_per_preset() -> int:
    """Distinct co-simulations per preset (the figure runs reuse sweep and grid runs)."""
    return 2 * len(RATES) + len(RETUNE_KC) + 3 + 2 * len(POOR)


def total_steps(presets: list[str], step: float, check: bool = False) -> int:
    """Communication steps of the reproduction; with ``check`` also those of its rerun at half the step."""
    return len(presets) * runs_per_preset() * round(STOP_TIME / step) * (3 if check else 1)


class _Runner:
    """Runs scenarios on the shared FMU files; identical scenarios run once. The metrics are those of
    every step; the rows kept are every ``keep``-th (the rerun at half the step keeps the points of the
    report's grid: the memory of one reproduction, and the shape differences on the same times)."""

    def __init__(self, plant: FmuFile, controller: FmuFile, step: float, progress, keep: int = 1):
        self.plant, self.controller, self.step, self.progress, self.keep = plant, controller, step, progress, keep
        self.cache: dict[tuple, Run] = {}

    def run(self, key: str, label: str, preset: str, controller: str, amplitude: float,
            plant_scale: dict | None = None, overrides: dict | None = None) -> Run:
        plant_scale, overrides = dict(plant_scale or {}), dict(overrides or {})
        ident = (preset, controller, amplitude, tuple(sorted(plant_scale.items())), tuple(sorted(overrides.items())))
        if ident in self.cache:
            cached = self.cache[ident]
            return Run(key, label, cached.scenario, cached.rows, cached.error, cached.metrics, cached.seconds)
        scenario = Scenario(preset=preset, controller=controller, amplitude=amplitude, profile="rise-return",
                            time_scale=TIME_SCALE, stop_time=STOP_TIME, step=self.step,
                            plant_scale=plant_scale, overrides=overrides)
        steps = round(STOP_TIME / self.step)
        done = [0]

        def advance(n: int) -> None:
            done[0] += n
            if self.progress is not None:
                self.progress(n)

        t0 = time.perf_counter()
        rows, result = run_scenario(scenario, self.plant, self.controller, advance)
        seconds = time.perf_counter() - t0
        if self.progress is not None and steps > done[0]:
            self.progress(steps - done[0])
        run = Run(key, label, scenario, _every(rows, self.keep), result.error,
                  run_metrics(rows, amplitude, result.error), seconds)
        self.cache[ident] = run
        return run


def _aff_overrides(name: str, amplitude: float, rate: float) -> dict[str, float]:
    gains = adaptation_gains(get_preset(name), amplitude, rate)
    return {"controller.Kc": KC_PAPER, "controller.tau": TAU_PAPER,
            **{f"controller.gamma{i}": g for i, g in enumerate(gains)}}


def _pi(kc: float) -> dict[str, float]:
    return {"controller.Kc": kc, "controller.tau": TAU_PAPER}


def run_preset(name: str, runner: _Runner) -> PresetResult:
    t0 = time.perf_counter()
    sweep, grid_runs = [], {}
    for rate in RATES:
        for amp in AMPLITUDES:
            key = f"sweep_rate{rate:.3g}_{amp * NM:g}"
            r = grid_runs[key] = runner.run(key, f"PI+AFF rate {rate:.3g}", name, "aff", amp,
                                            overrides=_aff_overrides(name, amp, rate))
            sweep.append(SweepPoint(rate, amp, r.metrics, r.error))
    rate, r_div = choose_rate(sweep)

    retune = []
    for kc in RETUNE_KC:
        key = f"retune_kc{kc:g}_400"
        r = grid_runs[key] = runner.run(key, f"PI Kc={kc:g}", name, "pi", 400e-9, overrides=_pi(kc))
        retune.append((kc, r.metrics))
    kc_retuned = choose_kc(retune)

    runs: dict[str, Run] = {}

    def add(key, label, controller, amp, scale=None, overrides=None):
        runs[key] = runner.run(key, label, name, controller, amp, scale, overrides)

    add("pi_25", f"PI (Kc={KC_PAPER:g})", "pi", 25e-9, overrides=_pi(KC_PAPER))
    add("pi125_400", f"PI (Kc={KC_PAPER:g}, not re-tuned)", "pi", 400e-9, overrides=_pi(KC_PAPER))
    add("pi_retuned_400", f"PI (re-tuned, Kc={kc_retuned:g})", "pi", 400e-9, overrides=_pi(kc_retuned))
    add("ff_25", f"PI+FF (Kc={KC_PAPER:g})", "ff", 25e-9, overrides=_pi(KC_PAPER))
    add("ff_400", f"PI+FF (Kc={KC_FF_400:g})", "ff", 400e-9, overrides=_pi(KC_FF_400))
    for amp in AMPLITUDES:
        a = f"{amp * NM:g}"
        add(f"aff_{a}", f"PI+AFF (Kc={KC_PAPER:g})", "aff", amp, overrides=_aff_overrides(name, amp, rate))
        for p in POOR:
            add(f"aff_{p}70_{a}", f"PI+AFF, plant {p} at {100 * POOR_FACTOR:g} %", "aff", amp,
                scale={p: POOR_FACTOR}, overrides=_aff_overrides(name, amp, rate))
    claims = judge_claims(name, runs)
    return PresetResult(name, runs, sweep, rate, r_div, retune, kc_retuned, claims, grid_runs,
                        seconds=time.perf_counter() - t0)


def reproduce(presets: list[str], out: Path, step: float = 1e-4, progress: Callable[[int], None] | None = None,
              plant: FmuFile | Path = DIST / "BallScrewPlant.fmu",
              controller: FmuFile | Path = DIST / "BallScrewController.fmu",
              write: bool = True, check: bool = False) -> PaperResult:
    """Run every experiment for ``presets``; write figures, CSVs and ``report.md`` into ``out`` (unless
    ``write`` is false). ``plant`` and ``controller`` are FMU paths (opened once here) or open files.
    ``check``: every run again at half the step (:func:`recheck`), the report's numbers with their
    numerical uncertainty and each verdict whether it survives it (:mod:`.uncertainty`; twice the cost
    of the runs at ``step``)."""
    for name in presets:
        get_preset(name)  # ValueError naming the known presets
    out = Path(out)
    t0 = time.perf_counter()
    opened = []
    if not isinstance(plant, FmuFile):
        plant = FmuFile(plant)
        opened.append(plant)
    if not isinstance(controller, FmuFile):
        controller = FmuFile(controller)
        opened.append(controller)
    try:
        runner = _Runner(plant, controller, step, progress)
        results = [run_preset(name, runner) for name in presets]
        if check:
            finer = _Runner(plant, controller, step * RATIO, progress, keep=round(1 / RATIO))
            for p in results:
                p.check = recheck(p, finer)
    finally:
        for f in opened:
            f.close()
    report = out / "report.md"
    paper = PaperResult(results, step, out, report, time.perf_counter() - t0)
    if write:
        out.mkdir(parents=True, exist_ok=True)
        for p in results:
            _write_csvs(p, out, step)
            p.figures = draw_figures(p, out)
        with replacing(report) as temporary:
            temporary.write_text(render_report(paper))
    return paper


def recheck(p: PresetResult, runner: _Runner) -> Check:
    """Every run of ``p`` (the same scenario: gains, rate, plant) by ``runner`` (at half the step),
    the claims and the rules on those runs, and the uncertainty of every run's metrics."""
    def again(run: Run) -> Run:
        s = run.scenario
        return runner.run(run.key, run.label, s.preset, s.controller, s.amplitude, s.plant_scale, s.overrides)

    runs = {key: again(run) for key, run in {**p.grid_runs, **p.runs}.items()}
    sweep = [SweepPoint(s.rate, s.amplitude, runs[f"sweep_rate{s.rate:.3g}_{s.amplitude * NM:g}"].metrics,
                        runs[f"sweep_rate{s.rate:.3g}_{s.amplitude * NM:g}"].error) for s in p.sweep]
    rate, r_div = choose_rate(sweep)
    kc = choose_kc([(k, runs[f"retune_kc{k:g}_400"].metrics) for k, _ in p.retune])
    spreads = {key: metric_spread(run.metrics, runs[key].metrics) for key, run in {**p.grid_runs, **p.runs}.items()}
    return Check(runner.step, runs, judge_claims(p.preset, runs), rate, r_div, kc, spreads)


def run_paper(presets: list[str], out: Path, step: float = 1e-4, progress: Callable[[int], None] | None = None,
              **fmus) -> Path:
    """Run the reproduction (see :func:`reproduce`) and return the path of ``report.md``."""
    return reproduce(presets, out, step, progress, **fmus).report


def _write_csvs(p: PresetResult, out: Path, step: float) -> None:
    """Every run's CSV: figure runs every ``CSV_SPACING`` s, sweep and grid runs 10x coarser."""
    every = max(1, round(CSV_SPACING / step))
    for key, run in p.runs.items():
        write_csv(_every(run.rows, every), out / "csv" / p.preset / f"{key}.csv", _note(run.error))
    for key, run in p.grid_runs.items():
        write_csv(_every(run.rows, 10 * every), out / "csv" / p.preset / "grid" / f"{key}.csv", _note(run.error))


def _every(rows: np.ndarray, n: int) -> np.ndarray:
    """Every ``n``-th row, and always the last one (where a failed run stopped)."""
    index = np.arange(0, len(rows), n)
    if len(rows) and index[-1] != len(rows) - 1:
        index = np.append(index, len(rows) - 1)
    return rows[index]


def _note(error: str | None) -> str | None:
    return None if error is None else f"run stopped: {error}"
