"""Parameter sweeps on Dask distributed: each sample is a full co-simulation of the closed loop.

Samples scale plant parameters relative to the preset (``Kr=0.7:1.3``: uniform between 0.7 and 1.3
times the preset value), Monte-Carlo from a seeded generator or on a grid; the controller keeps the
design values (as in the paper's poor-model runs). They run on a ``LocalCluster`` of worker processes
(one per core, one thread each: every pythonfmu call holds the GIL) or on an existing cluster by
address. The FMU files travel to the workers once (scattered bytes); each worker loads them once and
reuses one pair of instances, resetting it (``fmi2Reset``) between samples. A failed sample is a row
with its error, not a failed sweep. Rows are ordered by sample index, so the file is the same, byte
for byte, whatever the number of workers.

Workers leave nothing in the temporary folder (each used to leave a ``bscosim_worker_*`` folder and
two extractions, 3 MB): the archives exist only while they are extracted, the extractions are
removed when the worker closes (:class:`ReleaseWorkerFmus`) or else when its process exits
(:class:`~.fmu.FmuFile`'s finalizer), and a local cluster's scratch folder goes with the cluster.
"""
from __future__ import annotations

import hashlib
import itertools
import math
import shutil
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from ..model.params import PARAMETER_NAMES
from ..model.system import COMPONENTS, CONTROLLER, PLANT, SIGNAL

from .fmu import FmuFile
from .master import CosimError
from .scenario import Scenario, closed_loop, metrics, table


@dataclass(frozen=True)
class Range:
    name: str
    low: float
    high: float

    @classmethod
    def parse(cls, text: str) -> "Range":
        name, sep, span = text.partition("=")
        low, sep2, high = span.partition(":")
        if not sep or not sep2 or name not in PARAMETER_NAMES:
            raise ValueError(f"--vary {text!r}: expected NAME=LOW:HIGH with NAME one of {', '.join(PARAMETER_NAMES)}")
        try:
            lo, hi = float(low), float(high)
        except ValueError:
            raise ValueError(f"--vary {text!r}: {low!r} and {high!r} must be numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ValueError(f"--vary {text!r}: the factors must be finite with 0 < LOW <= HIGH")
        return cls(name, lo, hi)


def samples(ranges: list[Range], n: int, seed: int, method: str = "random") -> np.ndarray:
    """``(n_samples, len(ranges))`` factors: uniform Monte-Carlo from ``seed``, or a grid of ``n`` points
    per range (``n**len(ranges)`` samples)."""
    if method == "random":
        rng = np.random.Generator(np.random.PCG64(seed))
        return rng.uniform([r.low for r in ranges], [r.high for r in ranges], size=(n, len(ranges)))
    if method == "grid":
        axes = [np.linspace(r.low, r.high, n) for r in ranges]
        return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(ranges))
    raise ValueError(f"sampling method {method!r} is unknown (known: random, grid)")


METRICS = ("rms_error", "max_error", "stick_fraction", "switches", "w0", "w1", "w2", "w3")


# -- on the workers -------------------------------------------------------------------------------------
_WORKER_CACHE: dict[str, object] = {}


def _worker_fmus(blobs: dict[str, bytes]) -> dict[str, FmuFile]:
    """This worker's FMU files, loaded once per content. The archives exist on disk only while
    :class:`FmuFile` reads and extracts them."""
    key = hashlib.sha256(b"".join(blobs[k] for k in sorted(blobs))).hexdigest()
    if key not in _WORKER_CACHE:
        files = {}
        with tempfile.TemporaryDirectory(prefix="bscosim_worker_") as folder:
            for name, data in blobs.items():
                path = Path(folder) / f"{name}.fmu"
                path.write_bytes(data)
                files[name] = FmuFile(path)
        _WORKER_CACHE[key] = (files, {})
    return _WORKER_CACHE[key]


class ReleaseWorkerFmus(WorkerPlugin):
    """At the close of each worker: free its reused instances and remove its extractions.
    ``idempotent``: registering it again (every sweep on the same client) keeps the workers' caches."""

    name = "ballscrew-cosim-release-fmus"
    idempotent = True

    def teardown(self, worker) -> None:
        while _WORKER_CACHE:
            _, (files, instances) = _WORKER_CACHE.popitem()
            for instance in instances.values():
                instance.free()
            for fmu in files.values():
                fmu.close()


def run_sample(blobs: dict[str, bytes], scenario: Scenario, index: int) -> dict:
    """One sample: a full co-simulation on this worker's reused instances; never raises."""
    files, instances = _worker_fmus(blobs)
    if not instances:
        instances.update({name: files[name].instantiate(name) for name in COMPONENTS})
    row: dict = {"sample": index, "error": ""}
    try:
        session = closed_loop(scenario, files[PLANT], files[CONTROLLER]).start(scenario.stop_time, reuse=instances)
        try:
            session.advance(session.total_steps)
        finally:
            session.close()
        result = session.result()
        rows = table(result.data)
        m = metrics(rows)
        row.update(rms_error=m.rms_error, max_error=m.max_error, stick_fraction=m.stick_fraction,
                   switches=m.switches, **{f"w{i}": float(rows[f"w{i}"][-1]) for i in range(4)})
        if not result.completed:
            row["error"] = result.error
    except (CosimError, ValueError) as exc:
        row["error"] = str(exc)
    return row


# -- on the client ------------------------------------------------------------------------------------
def local_cluster(workers: int | None = None):
    """A ``LocalCluster`` of worker processes, one thread each (pythonfmu holds the GIL)."""
    import os

    from distributed import LocalCluster

    scratch = tempfile.mkdtemp(prefix="bscosim_dask_")  # for the dask-scratch-space of the scheduler and workers
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           dashboard_address=":0", local_directory=scratch,
                           scheduler_kwargs={"local_directory": scratch})
    weakref.finalize(cluster, shutil.rmtree, scratch, ignore_errors=True)
    return cluster


def run_sweep(base: Scenario, controllers: list[str], ranges: list[Range], n: int, seed: int,
              fmus: dict[str, Path], method: str = "random", workers: int | None = None,
              scheduler: str | None = None, client=None,
              progress: Callable[[int], None] | None = None) -> list[dict]:
    """Rows (one per controller and sample, ordered) with the factors, the metrics and any error.

    Runs on ``client`` if given, else on the cluster at ``scheduler``, else on a new local cluster of
    ``workers`` processes (default: one per core)."""
    from distributed import Client, as_completed

    factors = samples(ranges, n, seed, method)
    jobs = []
    for controller in controllers:
        for i, f in enumerate(factors):
            scale = {r.name: float(v) for r, v in zip(ranges, f)}
            scenario = Scenario(**{**base.__dict__, "controller": controller, "plant_scale": scale})
            scenario.start_values()  # bad controller or profile names fail here, on the client
            jobs.append((controller, i, scale, scenario))
    blobs = {name: Path(path).read_bytes() for name, path in fmus.items()}
    cluster = local_cluster(workers) if client is None and scheduler is None else None
    own_client = client is None
    client = client or Client(scheduler or cluster)
    try:
        client.register_plugin(ReleaseWorkerFmus())
        shared = client.scatter([blobs], broadcast=True, hash=False)[0]  # one future for the whole dict
        futures = {client.submit(run_sample, shared, sc, i, pure=False): (c, i, scale) for c, i, scale, sc in jobs}
        done: dict[tuple[str, int], dict] = {}
        for future in as_completed(futures):
            controller, i, scale = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # a worker died: record it, keep the sweep
                row = {"sample": i, "error": f"worker failure: {exc!r}"}
            done[(controller, i)] = {"controller": controller, **row, **scale}
            if progress is not None:
                progress(1)
    finally:
        if own_client:
            client.close()
        if cluster is not None:
            cluster.close()
    names = [r.name for r in ranges]
    order = [(c, i) for c in controllers for i in range(len(factors))]
    return [_complete(done[key], names) for key in order]


def _complete(row: dict, names: list[str]) -> dict:
    out = {"controller": row["controller"], "sample": row["sample"], **{n: row[n] for n in names}}
    for m in METRICS:
        out[m] = row.get(m, math.nan)
    out["error"] = row.get("error", "")
    return out


def write_rows(rows: list[dict], path: Path) -> None:
    """CSV or Parquet by the file's extension; deterministic for the same rows."""
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = list(rows[0])
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        tbl = pa.table({c: [r[c] for r in rows] for c in columns})
        pq.write_table(tbl, path)
    elif path.suffix == ".csv":
        with open(path, "w") as f:
            f.write(",".join(columns) + "\n")
            for r in rows:
                f.write(",".join(_cell(r[c]) for c in columns) + "\n")
    else:
        raise ValueError(f"--out {str(path)!r}: the extension must be .csv or .parquet")


def _cell(value) -> str:
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    return '"' + text.replace('"', '""') + '"' if ("," in text or '"' in text) else text


def read_rows(path: Path) -> list[dict]:
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    import csv

    with open(path) as f:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _parse(text: str):
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def plot_rows(rows: list[dict], path: Path) -> None:
    """Distribution of the RMS tracking error [nm] per controller (failed samples counted in the title)."""
    from .plots import plt

    error = SIGNAL["error"]
    by_controller: dict[str, list[float]] = {}
    failed = 0
    for r in rows:
        if r["error"] or not math.isfinite(r["rms_error"]):
            failed += 1
            continue
        by_controller.setdefault(r["controller"], []).append(r["rms_error"] * error.scale)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, values in by_controller.items():
        ax.hist(values, bins=30, alpha=0.6, label=f"{name} (n = {len(values)})")
    ax.set_xlabel(f"RMS {error.axis_label}")
    ax.set_ylabel("samples")
    ax.set_title(f"Sweep: RMS {error.label} per controller ({failed} failed samples)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
