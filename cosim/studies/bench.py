"""``ballscrew bench``: the cost of one communication step, against its floor and another engine.

Every timing is the median over repeated runs (with min and max) of the wall time per communication
step, measured in this process on this machine (libcosim in a subprocess of its own, since pythonfmu
FMUs share one interpreter per process):

* floor, direct: two trivial pythonfmu FMUs (``y = u``) stepped by a hand loop of ctypes calls with
  preallocated buffers: what any pythonfmu pair costs;
* floor, master: the same pair through the project's master;
* project: plant + controller through the master (Gauss-Seidel, Jacobi), the default scenario and one
  with many stick/slip switches, recording every step as ``ballscrew run`` does;
* ``ballscrew run`` end to end: the default scenario's run and its CSV written (target: at most 1.8x
  the direct floor per step);
* libcosim: the same plant + controller pair and step, run by libcosim;
* physics alone: the same loop on the ``model`` classes (:mod:`..loop.reference_loop`), no FMI;
* accuracy against cost (:mod:`.accuracy_cost`): fixed and controlled stepping of the PI+AFF 400 nm
  loop, RMS deviation from a converged reference against wall time, and ``accuracy_cost.png``;
* worst single step: the slowest ``Plant.advance`` and its peak extra traced memory over the grid of
  extreme accepted parameters x steps 1e-6..1e6 s of :mod:`.step_cost` (target: 10 ms, 50 MB).
"""
from __future__ import annotations

import json
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from ...model.system import COMPONENTS, CONNECTIONS, CONTROLLER, PLANT
from ..files.atomic import replacing
from ..fmi.fmu import FmuFile
from ..fmi.master import Component, Master
from ..loop.child_build import run_build
from ..loop.reference_loop import run_direct
from ..loop.run import run_loop
from ..loop.scenario import Scenario, closed_loop, metrics, run_scenario, write_csv
from . import accuracy_cost
from .step_cost import PARAMETER_SETS, measure_steps

DEFAULT = Scenario(stop_time=2.0)  # PI+AFF, 400 nm, dual-mode, step 1e-4
SWITCHING = Scenario(controller="ff", stop_time=2.0)  # PI+FF at 400 nm: a stick/slip switch every ~25 ms
END_TO_END = "ballscrew run end to end: 13 outputs recorded and the CSV written"


@dataclass
class Timing:
    """One measured case: wall time per communication step [us], median, min and max over the repeats."""

    name: str
    median_us: float
    min_us: float
    max_us: float
    steps: int
    note: str = ""


def _timing(name: str, per_step_us: list[float], steps: int, note: str = "") -> Timing:
    return Timing(name, statistics.median(per_step_us), min(per_step_us), max(per_step_us), steps, note)


def _time(fn, steps: int, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) / steps * 1e6)
    return out


def _direct_floor(fmu: FmuFile, steps: int) -> None:
    insts = [fmu.instantiate(f"floor{i}") for i in range(2)]
    for inst in insts:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
    (a, b), h = (i.slave for i in insts), 1e-4
    ca, cb = a.component, b.component
    sa, da, ga = (a._functions[f] for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))
    sb, db, gb = (b._functions[f] for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))
    vu = (fmi2ValueReference * 1)(insts[0].vr("u"))
    vy = (fmi2ValueReference * 1)(insts[0].vr("y"))
    ya, yb = (fmi2Real * 1)(), (fmi2Real * 1)()
    for k in range(steps):
        t = k * h
        sa(ca, vu, 1, yb)
        da(ca, t, h, 1)
        ga(ca, vy, 1, ya)
        sb(cb, vu, 1, ya)
        db(cb, t, h, 1)
        gb(cb, vy, 1, yb)
    for inst in insts:
        inst.slave.terminate()
        inst.free()


def _master_floor(fmu: FmuFile, steps: int, algorithm: str) -> None:
    master = Master([Component("a", fmu), Component("b", fmu)], [("a.y", "b.u"), ("b.y", "a.u")], 1e-4, algorithm)
    session = master.start(steps * 1e-4)
    session.advance(steps)
    session.close()


def _connections_only(plant: FmuFile, controller: FmuFile, algorithm: str) -> None:
    master = closed_loop(replace(DEFAULT, algorithm=algorithm), plant, controller, record=())
    session = master.start(DEFAULT.stop_time)
    session.advance(session.total_steps)
    session.close()


def _run_end_to_end(plant: FmuFile, controller: FmuFile, out: Path) -> None:
    """What ``ballscrew run`` does once the FMUs are loaded: the default scenario through its door
    (:func:`..loop.run.run_loop`: 13 outputs recorded, the metrics), and the CSV of its table written
    to ``out``."""
    write_csv(run_loop(DEFAULT, plant, controller).rows, out)


_LIBCOSIM = '''
import json, sys, time
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimSlave import CosimLocalSlave
fmus, connections, values, steps, step_ns, repeats = json.loads(sys.argv[1])
out = []
for _ in range(repeats):
    ex = CosimExecution.from_step_size(step_size=step_ns)
    idx = {name: ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name=name)) for name, path in fmus}
    refs = {name: {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(i)} for name, i in idx.items()}
    for path, value in values.items():
        name, var = path.split(".", 1)
        ref, kind = refs[name][var]
        if isinstance(value, bool):
            ex.boolean_initial_value(idx[name], ref, value)
        elif isinstance(value, int):
            ex.integer_initial_value(idx[name], ref, value)
        else:
            ex.real_initial_value(idx[name], ref, float(value))
    for source, target in connections:
        (si, sv), (ti, tv) = source.split(".", 1), target.split(".", 1)
        ex.connect_real_variables(idx[si], refs[si][sv][0], idx[ti], refs[ti][tv][0])
    t0 = time.perf_counter()
    ex.simulate_until(steps * step_ns)
    out.append((time.perf_counter() - t0) / steps * 1e6)
    del ex
print(json.dumps(out))
'''


def _libcosim(plant: Path, controller: Path, scenario: Scenario, steps: int, repeats: int) -> list[float] | str:
    """Per-step times of libcosim on the pair (the closed loop of the system description), or the reason
    it could not run."""
    fmus = {PLANT: str(plant), CONTROLLER: str(controller)}
    args = json.dumps([[(name, fmus[name]) for name in COMPONENTS], CONNECTIONS, scenario.start_values(), steps,
                       round(scenario.step * 1e9), repeats])
    run = subprocess.run([sys.executable, "-c", textwrap.dedent(_LIBCOSIM), args], capture_output=True,
                         text=True, timeout=600)
    if run.returncode != 0:
        return f"libcosim failed: {run.stderr.strip().splitlines()[-1] if run.stderr.strip() else run.returncode}"
    return json.loads(run.stdout.strip().splitlines()[-1])


def _sweep_throughput(fmus: dict[str, Path], workers: int, samples: int) -> float:
    """Runs per second of a sweep on a warm local cluster of ``workers`` processes (the cluster start
    and each worker's first load of the FMUs are excluded: a warm-up sweep of one run per worker)."""
    from distributed import Client

    from .sweep import Range, local_cluster, run_sweep

    base = Scenario(stop_time=1.0)
    ranges = [Range("Kr", 0.7, 1.3), Range("theta0", 0.7, 1.3), Range("Br", 0.7, 1.3)]
    with local_cluster(workers) as cluster, Client(cluster) as client:
        run_sweep(base, ["aff"], ranges, workers, 0, fmus, client=client)
        t0 = time.perf_counter()
        rows = run_sweep(base, ["aff"], ranges, samples, 1, fmus, client=client)
        elapsed = time.perf_counter() - t0
    failed = [r for r in rows if r["error"]]
    if failed:
        raise RuntimeError(f"sweep benchmark: {len(failed)} runs failed: {failed[0]['error']}")
    return samples / elapsed


def _worst_step() -> Timing:
    """The slowest single step over the extreme grid (each timed as the least of a few runs)."""
    records = [(name, r) for name, P in PARAMETER_SETS.items() for r in measure_steps(P)]
    name, worst = max(records, key=lambda nr: nr[1]["s"])
    times = [r["s"] * 1e6 for _, r in records]
    peak = max(r["bytes"] for _, r in records)
    return Timing("physics alone: worst single step, extreme parameters x steps 1e-6..1e6 s", max(times),
                  min(times), max(times), len(records),
                  f"{name}, h = {worst['h']:g} s; peak extra memory {peak / 1024:.1f} kB; target < 10 ms, < 50 MB")


def run_bench(out_dir: Path, repeats: int = 5, steps: int = 20000) -> dict:
    """Measure every timing, write ``bench.md``, ``bench.json`` and ``accuracy_cost.png`` into ``out_dir``,
    return the data.

    The in-process cases are measured in rounds (each case once per round), so that a slow spell of
    the machine affects the floor and the project alike rather than one of them."""
    with tempfile.TemporaryDirectory(prefix="bench_") as folder:
        tmp = Path(folder)
        passthrough_path, plant_path, controller_path = run_build(tmp, ["passthrough", PLANT, CONTROLLER])
        passthrough = FmuFile(passthrough_path)
        plant, controller = FmuFile(plant_path), FmuFile(controller_path)
        n = round(DEFAULT.stop_time / DEFAULT.step)
        cases: list[tuple[str, Callable[[], object], int, str]] = [
            ("floor: trivial pair, direct ctypes loop", lambda: _direct_floor(passthrough, steps), steps, "")]
        for algorithm in ("gauss-seidel", "jacobi"):
            cases.append((f"floor: trivial pair, project master ({algorithm})",
                          partial(_master_floor, passthrough, steps, algorithm), steps, ""))
        for algorithm in ("gauss-seidel", "jacobi"):
            cases.append((f"project: plant + controller, default scenario, connections only ({algorithm})",
                          partial(_connections_only, plant, controller, algorithm), n,
                          "no output recorded but the two connected ones"))
        for label, scenario in (("default scenario", DEFAULT), ("many switches", SWITCHING)):
            for algorithm in ("gauss-seidel", "jacobi"):
                sc = replace(scenario, algorithm=algorithm)
                rows, _ = run_scenario(sc, plant, controller)
                cases.append((f"project: plant + controller, {label}, 13 outputs recorded ({algorithm})",
                              partial(run_scenario, sc, plant, controller), n,
                              f"{metrics(rows).switches} stick/slip switches"))
            cases.append((f"physics alone (model/ classes, no FMI), {label}",
                          partial(run_direct, scenario), n, ""))
        cases.append((END_TO_END, lambda: _run_end_to_end(plant, controller, tmp / "run.csv"), n,
                      "run_loop and write_csv of its table (default scenario, gauss-seidel)"))
        times: dict[str, list[float]] = {name: [] for name, _, _, _ in cases}
        for _ in range(repeats):
            for name, fn, count, _ in cases:
                times[name] += _time(fn, count, 1)
        timings = [_timing(name, times[name], count, note) for name, _, count, note in cases]
        n = round(DEFAULT.stop_time / DEFAULT.step)
        cosim = _libcosim(plant_path, controller_path, DEFAULT, n, repeats)
        if isinstance(cosim, str):
            timings.append(Timing("libcosim: plant + controller, default scenario", float("nan"), float("nan"),
                                  float("nan"), n, cosim))
        else:
            timings.append(_timing("libcosim: plant + controller, default scenario", cosim, n))
        timings.append(_worst_step())
        accuracy = accuracy_cost.measure(plant, controller)
        for f in (plant, controller, passthrough):
            f.close()
        fmus = {"plant": plant_path, "controller": controller_path}
        throughput = {w: _sweep_throughput(fmus, w, samples=24) for w in (1, 2)}
    data = {"machine": _machine(), "timings": [asdict(f) for f in timings], "ratios": _ratios(timings),
            "sweep": {"runs per second, 1 worker": {"value": throughput[1], "target": ""},
                      "runs per second, 2 workers": {"value": throughput[2], "target": ""},
                      "2 workers / 1 worker": {"value": throughput[2] / throughput[1], "target": ">= 1.7"}},
            "accuracy_cost": accuracy}
    accuracy_cost.plot(accuracy, out_dir / "accuracy_cost.png")
    for name, text in (("bench.json", json.dumps(data, indent=2)), ("bench.md", _markdown(data))):
        with replacing(out_dir / name) as temporary:  # whole or not at all (files.atomic)
            temporary.write_text(text)
    return data


def _by_name(timings: list[Timing], prefix: str) -> float:
    return next(f.median_us for f in timings if f.name.startswith(prefix))


def _ratios(timings: list[Timing]) -> dict[str, dict]:
    floor = _by_name(timings, "floor: trivial pair, direct")
    master = _by_name(timings, "floor: trivial pair, project master (gauss-seidel)")
    project = _by_name(timings, "project: plant + controller, default scenario, connections only (gauss-seidel)")
    recorded = _by_name(timings, "project: plant + controller, default scenario, 13 outputs recorded (gauss-seidel)")
    physics = _by_name(timings, "physics alone (model/ classes, no FMI), default")
    end_to_end = _by_name(timings, END_TO_END)
    libcosim = _by_name(timings, "libcosim")
    return {
        "master over trivial pair / direct floor": {"value": master / floor, "target": "<= 1.15"},
        "plant + controller step / direct floor": {"value": project / floor, "target": "<= 1.6"},
        "plant + controller step, 13 outputs recorded / direct floor": {"value": recorded / floor, "target": ""},
        "ballscrew run end to end (13 outputs recorded, CSV written) / direct floor":
            {"value": end_to_end / floor, "target": "<= 1.8"},
        "libcosim / project (same pair, same step)": {"value": libcosim / project, "target": ">= 2.5"},
        "physics share of a project step": {"value": physics / project, "target": ""},
    }


def _machine() -> dict:
    import os

    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def _markdown(data: dict) -> str:
    m = data["machine"]
    lines = ["# Benchmark: cost of one communication step", "",
             f"Machine: {m['platform']}, Python {m['python']}, {m['cpus']} CPUs, {m['date']}. "
             "Median of repeated runs, min-max in brackets; written by `ballscrew bench`.", "",
             "| what | us per step | min-max | steps | note |", "| --- | ---: | --- | ---: | --- |"]
    for f in data["timings"]:
        lines.append(f"| {f['name']} | {f['median_us']:.2f} | {f['min_us']:.2f}-{f['max_us']:.2f} | "
                     f"{f['steps']} | {f['note']} |")
    lines += ["", "| ratio | value | target |", "| --- | ---: | --- |"]
    for name, r in data["ratios"].items():
        lines.append(f"| {name} | {r['value']:.3f} | {r['target']} |")
    lines += ["", "Sweep throughput (1 s runs of PI+AFF at 400 nm, 24 samples on a warm local cluster):", "",
              "| sweep | value | target |", "| --- | ---: | --- |"]
    for name, r in data["sweep"].items():
        lines.append(f"| {name} | {r['value']:.3f} | {r['target']} |")
    lines += accuracy_cost.markdown(data["accuracy_cost"]) + ["", "![accuracy against cost](accuracy_cost.png)"]
    return "\n".join(lines) + "\n"
