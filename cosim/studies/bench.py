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
* the native FMUs (``dist/native/``, the same model in C), in the same run: their floor (two trivial C
  FMUs ``y = u``, the build's ``native-passthrough``) by the direct loop and through the master, the
  native pair through the master (connections only, 13 outputs, ``ballscrew run`` end to end), in
  libcosim, the ``paper --readings`` runs through the FMUs with either pair, and the C physics step
  alone (``physics_step.c`` beside this module on the ``sources/`` of the native plant FMU, checked
  bit for bit against the FMU's run of the same torques); the native FMUs' targets are ratios of
  these, each printed ``ok`` or ``missed`` with where the time goes (per FMI call, per master step, per
  recorded row);
* accuracy against cost (:mod:`.accuracy_cost`): fixed and controlled stepping of the PI+AFF 400 nm
  loop, RMS deviation from a converged reference against wall time, and ``accuracy_cost.png``;
* worst single step: the slowest ``Plant.advance`` and its peak extra traced memory over the grid of
  extreme accepted parameters x steps 1e-6..1e6 s of :mod:`.step_cost` (target: 10 ms, 50 MB).
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from ...model.system import COMPONENTS, CONNECTIONS, CONTROLLER, MODEL_NAMES, PLANT
from ..files.atomic import replacing
from ..fmi.fmu import FmuFile
from ..fmi.master import Component, Master
from ..loop.child_build import run_build
from ..loop.reference_loop import run_direct
from ..loop.run import run_loop
from ..loop.scenario import Scenario, closed_loop, metrics, run_scenario, write_csv
from . import accuracy_cost
from .interop.c_host import WARNINGS
from .step_cost import PARAMETER_SETS, measure_steps

if TYPE_CHECKING:
    from .paper.readings import Job

DEFAULT = Scenario(stop_time=2.0)  # PI+AFF, 400 nm, dual-mode, step 1e-4
SWITCHING = Scenario(controller="ff", stop_time=2.0)  # PI+FF at 400 nm: a stick/slip switch every ~25 ms
#: How bench.md names the pair of ``run_bench``'s ``fmus``
PAIRS = {"python": "pythonfmu pair", "native": "native pair (the C FMUs)"}
END_TO_END = "ballscrew run end to end: 13 outputs recorded and the CSV written"
NATIVE = "native"  # the native FMUs' folder of the build (fmu_build.native_build.FOLDER)
PHYSICS_STEP = Path(__file__).resolve().parent / "physics_step.c"
#: The core sources the C physics step needs (of the native plant FMU's ``sources/``).
PHYSICS_SOURCES = ("linear.c", "plant.c", "checks.c")
CFLAGS = (*WARNINGS, "-O2", "-fno-fast-math", "-ffp-contract=off")  # the native build's (warnings as errors)
FMI_CALLS_PER_FLOOR_STEP = 6  # two instances x (set, step, get)
#: ``paper --readings`` through the FMUs (its confirmation runs, ``readings.run_job_fmu``), reduced: these
#: jobs of the dual-mode reading at the screening step, with each pair (the screening runs on the model
#: classes, no FMU, and is the same with either pair).
READINGS_JOBS = ("pi_25", "ff_400", "aff_400", "aff_Kr70_400")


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


def _native_cases(passthrough: FmuFile, plant: FmuFile, controller: FmuFile, steps: int, n: int,
                  tmp: Path) -> list[tuple[str, Callable[[], object], int, str]]:
    """The native FMUs' cases: their floor (direct loop, master) and the pair (connections only, 13
    outputs recorded, ``ballscrew run`` end to end), Gauss-Seidel as the targets' pythonfmu cases."""
    return [
        ("native floor: trivial C pair, direct ctypes loop", partial(_direct_floor, passthrough, steps), steps, ""),
        ("native floor: trivial C pair, project master (gauss-seidel)",
         partial(_master_floor, passthrough, steps, "gauss-seidel"), steps, ""),
        ("native: plant + controller, default scenario, connections only (gauss-seidel)",
         partial(_connections_only, plant, controller, "gauss-seidel"), n, "the native pair"),
        ("native: plant + controller, default scenario, 13 outputs recorded (gauss-seidel)",
         partial(run_scenario, DEFAULT, plant, controller), n, "the native pair"),
        (f"native: {END_TO_END}", partial(_run_end_to_end, plant, controller, tmp / "native_run.csv"), n,
         "the native pair"),
    ]


def _readings_jobs() -> list[Job]:
    from .paper.readings import SCREEN_STEP, Job, Reading

    return [Job(Reading(), key, 125.0, SCREEN_STEP) for key in READINGS_JOBS]


def _job_steps(job: Job) -> int:
    scenario = job.scenario()
    return round(float(scenario.stop_time) / float(scenario.step))


def _readings_runs(jobs: list[Job], plant: FmuFile, controller: FmuFile) -> None:
    from .paper.readings import run_job_fmu

    for job in jobs:
        run_job_fmu(job, plant, controller)


def _c_physics(plant_fmu: Path, plant: FmuFile, controller: FmuFile, repeats: int, tmp: Path) -> Timing:
    """The C physics step alone: :data:`PHYSICS_STEP` compiled with the native build's flags on the core
    sources of the native plant FMU, stepping the torques of the native pair's default run; its final
    angle must be the FMU's, bit for bit (else the row says so)."""
    name = "C physics alone (the native plant's stepper, no FMI), default scenario"
    n = round(DEFAULT.stop_time / DEFAULT.step)
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        return Timing(name, float("nan"), float("nan"), float("nan"), n, f"no C compiler {cc!r} on PATH")
    rows, _ = run_scenario(DEFAULT, plant, controller)
    folder = tmp / "physics_step"
    with zipfile.ZipFile(plant_fmu) as archive:
        archive.extractall(folder, [m for m in archive.namelist() if m.startswith("sources/")])
    sources = folder / "sources"
    exe = folder / "physics_step"
    subprocess.run([cc, *CFLAGS, f"-I{sources}", "-o", str(exe), str(PHYSICS_STEP),
                    *(str(sources / f) for f in PHYSICS_SOURCES), "-lm"], check=True, capture_output=True, timeout=300)
    P = DEFAULT.plant_params()
    numbers = (P.J, P.B, P.Br, P.Kr, P.theta0, P.A, P.lead, DEFAULT.step)
    text = " ".join(repr(float(v)) for v in numbers) + "\n" + "\n".join(repr(float(u)) for u in rows["torque"][:-1])
    times = []
    for _ in range(repeats):
        run = subprocess.run([str(exe), "20"], input=text, capture_output=True, text=True, check=True, timeout=300)
        us, theta = (float(v) for v in run.stdout.split())
        times.append(us)
    same = theta == float(rows["theta"][-1])
    return _timing(name, times, n, "best of 20 in C per repeat; final angle "
                   + ("bit-identical to the native FMU's run" if same else f"DIFFERS from the FMU's ({theta!r})"))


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


def run_bench(out_dir: Path, repeats: int = 5, steps: int = 20000, fmus: str = "python") -> dict:
    """Measure every timing, write ``bench.md``, ``bench.json`` and ``accuracy_cost.png`` into ``out_dir``,
    return the data. The step rows measure both pairs (the targets compare them); ``fmus`` (``"python"``
    or ``"native"``) is the pair of the sweep and accuracy-against-cost sections.

    The in-process cases are measured in rounds (each case once per round), so that a slow spell of
    the machine affects the floor and the project alike rather than one of them."""
    with tempfile.TemporaryDirectory(prefix="bench_") as folder:
        tmp = Path(folder)
        run_build(tmp)  # both pairs: the pythonfmu FMUs in tmp, the native ones in tmp/native
        passthrough_path, native_passthrough_path = run_build(tmp, ["passthrough", "native-passthrough"])
        plant_path, controller_path = (tmp / f"{MODEL_NAMES[name]}.fmu" for name in (PLANT, CONTROLLER))
        native_plant_path, native_controller_path = (tmp / NATIVE / path.name for path in (plant_path, controller_path))
        passthrough, native_passthrough = FmuFile(passthrough_path), FmuFile(native_passthrough_path)
        plant, controller = FmuFile(plant_path), FmuFile(controller_path)
        native_plant, native_controller = FmuFile(native_plant_path), FmuFile(native_controller_path)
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
        cases += _native_cases(native_passthrough, native_plant, native_controller, steps, n, tmp)
        jobs = _readings_jobs()
        for kind, pair in (("pythonfmu", (plant, controller)), ("native", (native_plant, native_controller))):
            cases.append((f"paper --readings through the FMUs, {kind} pair ({len(jobs)} runs)",
                          partial(_readings_runs, jobs, *pair), sum(_job_steps(j) for j in jobs),
                          "the confirmation runs of the readings study, reduced: " + ", ".join(READINGS_JOBS)))
        times: dict[str, list[float]] = {name: [] for name, _, _, _ in cases}
        for _ in range(repeats):
            for name, fn, count, _ in cases:
                times[name] += _time(fn, count, 1)
        timings = [_timing(name, times[name], count, note) for name, _, count, note in cases]
        for label, paths in (("libcosim: plant + controller, default scenario", (plant_path, controller_path)),
                             ("libcosim: native plant + controller, default scenario",
                              (native_plant_path, native_controller_path))):
            cosim = _libcosim(*paths, DEFAULT, n, repeats)
            if isinstance(cosim, str):
                timings.append(Timing(label, float("nan"), float("nan"), float("nan"), n, cosim))
            else:
                timings.append(_timing(label, cosim, n))
        timings.append(_c_physics(native_plant_path, native_plant, native_controller, repeats, tmp))
        timings.append(_worst_step())
        native = fmus == "native"
        accuracy = accuracy_cost.measure(*((native_plant, native_controller) if native else (plant, controller)))
        for f in (plant, controller, passthrough, native_plant, native_controller, native_passthrough):
            f.close()
        swept = (native_plant_path, native_controller_path) if native else (plant_path, controller_path)
        throughput = {w: _sweep_throughput(dict(zip((PLANT, CONTROLLER), swept, strict=True)), w, samples=24)
                      for w in (1, 2)}
    data = {"machine": _machine(), "pair": PAIRS[fmus], "timings": [asdict(f) for f in timings],
            "ratios": _ratios(medians := _medians(timings)),
            "native_breakdown": _where_the_time_goes(medians),
            "sweep": {"runs per second, 1 worker": {"value": throughput[1], "target": ""},
                      "runs per second, 2 workers": {"value": throughput[2], "target": ""},
                      "2 workers / 1 worker": {"value": throughput[2] / throughput[1], "target": ">= 1.7"}},
            "accuracy_cost": accuracy}
    accuracy_cost.plot(accuracy, out_dir / "accuracy_cost.png")
    for name, text in (("bench.json", json.dumps(data, indent=2)), ("bench.md", _markdown(data))):
        with replacing(out_dir / name) as temporary:  # whole or not at all (files.atomic)
            temporary.write_text(text)
    return data


#: The rows the ratios and the breakdown read, by a short name: the start of each row's name
ROWS = {
    "floor": "floor: trivial pair, direct",
    "master": "floor: trivial pair, project master (gauss-seidel)",
    "project": "project: plant + controller, default scenario, connections only (gauss-seidel)",
    "recorded": "project: plant + controller, default scenario, 13 outputs recorded (gauss-seidel)",
    "physics": "physics alone (model/ classes, no FMI), default",
    "end_to_end": END_TO_END,
    "libcosim": "libcosim: plant",
    "native_floor": "native floor: trivial C pair, direct",
    "native_master": "native floor: trivial C pair, project master",
    "native": "native: plant + controller, default scenario, connections only",
    "native_recorded": "native: plant + controller, default scenario, 13 outputs recorded",
    "native_end_to_end": f"native: {END_TO_END}",
    "native_libcosim": "libcosim: native",
    "native_physics": "C physics alone",
    "readings": "paper --readings through the FMUs, pythonfmu",
    "native_readings": "paper --readings through the FMUs, native",
}


def _medians(timings: list[Timing]) -> dict[str, float]:
    """The median of each row of :data:`ROWS` [us per step], by its short name; ``KeyError`` naming a
    prefix that no row has (a case renamed in :func:`run_bench` and not here)."""
    medians = {}
    for key, prefix in ROWS.items():
        found = [f.median_us for f in timings if f.name.startswith(prefix)]
        if not found:
            raise KeyError(f"no bench row starts with {prefix!r} (ROWS[{key!r}])")
        medians[key] = found[0]
    return medians


def _ratios(m: dict[str, float]) -> dict[str, dict]:
    """The ratios of the medians ``m`` (:func:`_medians`), each with its target and result."""
    ratios: dict[str, dict[str, float | str]] = {
        "master over trivial pair / direct floor": {"value": m["master"] / m["floor"], "target": "<= 1.15"},
        "plant + controller step / direct floor": {"value": m["project"] / m["floor"], "target": "<= 1.6"},
        "plant + controller step, 13 outputs recorded / direct floor":
            {"value": m["recorded"] / m["floor"], "target": ""},
        "ballscrew run end to end (13 outputs recorded, CSV written) / direct floor":
            {"value": m["end_to_end"] / m["floor"], "target": "<= 1.8"},
        "libcosim / project (same pair, same step)": {"value": m["libcosim"] / m["project"], "target": ">= 2.5"},
        "physics share of a project step": {"value": m["physics"] / m["project"], "target": ""},
        "plant + controller step, pythonfmu pair / native pair":
            {"value": m["project"] / m["native"], "target": ">= 2.5"},
        "ballscrew run end to end, pythonfmu pair / native pair":
            {"value": m["end_to_end"] / m["native_end_to_end"], "target": ">= 2.5"},
        "master over the native floor / native direct floor":
            {"value": m["native_master"] / m["native_floor"], "target": "<= 1.3"},
        "libcosim / project, native pair": {"value": m["native_libcosim"] / m["native"], "target": ">= 3"},
        "paper --readings through the FMUs, pythonfmu pair / native pair":
            {"value": m["readings"] / m["native_readings"], "target": ">= 2.5"},
    }
    return {name: {**r, "result": _result(float(r["value"]), str(r["target"]))} for name, r in ratios.items()}


def _result(value: float, target: str) -> str:
    """``ok`` or ``missed`` for a target ``<= X`` or ``>= X`` (``""`` without a target)."""
    if not target:
        return ""
    bound = float(target[2:])
    return "ok" if (value <= bound if target.startswith("<=") else value >= bound) else "missed"


def _where_the_time_goes(m: dict[str, float]) -> list[str]:
    """The cost of one native step taken apart from the medians ``m`` (:func:`_medians`): per FMI call
    (the native floor's direct loop makes 6), the master's own cost per step (over the native floor)
    and per recorded row (13 outputs against the connected ones), the physics (C) and what remains of
    a plant + controller step."""
    floor, master, pair, recorded = m["native_floor"], m["native_master"], m["native"], m["native_recorded"]
    return [f"* per FMI call through ctypes (native floor / {FMI_CALLS_PER_FLOOR_STEP}): "
            f"{floor / FMI_CALLS_PER_FLOOR_STEP:.3f} us",
            f"* the master per step, over the direct loop on the native floor: {master - floor:.3f} us",
            f"* the native pair through the master, over the master on the native floor: {pair - master:.3f} us "
            f"(the C physics {m['native_physics']:.3f} us of it; the rest the controller, the FMUs' checks and the "
            "extra inputs and outputs)",
            f"* per recorded row (13 outputs against the connected ones): {recorded - pair:.3f} us",
            f"* the CSV and the metrics of `ballscrew run`, per row: {m['native_end_to_end'] - recorded:.3f} us"]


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
    lines += ["", "| ratio | value | target | result |", "| --- | ---: | --- | --- |"]
    for name, r in data["ratios"].items():
        lines.append(f"| {name} | {r['value']:.3f} | {r['target']} | {r.get('result', '')} |")
    lines += ["", "Where a native step's time goes (medians above):", "", *data.get("native_breakdown", [])]
    lines += ["", f"The sweep and accuracy-against-cost sections below run the {data['pair']}.", "",
              "Sweep throughput (1 s runs of PI+AFF at 400 nm, 24 samples on a warm local cluster):", "",
              "| sweep | value | target |", "| --- | ---: | --- |"]
    for name, r in data["sweep"].items():
        lines.append(f"| {name} | {r['value']:.3f} | {r['target']} |")
    lines += accuracy_cost.markdown(data["accuracy_cost"]) + ["", "![accuracy against cost](accuracy_cost.png)"]
    return "\n".join(lines) + "\n"
