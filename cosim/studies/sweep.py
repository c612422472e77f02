"""Parameter sweeps on Dask distributed: each sample is a full co-simulation of the closed loop.

Samples scale plant parameters relative to the preset (``Kr=0.7:1.3``: uniform between 0.7 and 1.3
times the preset value), Monte-Carlo from a seeded generator or on a grid; the controller keeps the
design values (as in the paper's poor-model runs). They run on a ``LocalCluster`` of worker processes
(one per core, one thread each: every pythonfmu call holds the GIL) or on an existing cluster by
address. The FMU files travel to the workers once (a worker plugin); each worker loads them once and
reuses one pair of instances, resetting it (``fmi2Reset``) between samples. A failed sample is a row
with its error, not a failed sweep. Rows are ordered by sample index, so the file is the same, byte
for byte, whatever the number of workers.

Workers leave nothing in the temporary folder (each used to leave a ``bscosim_worker_*`` folder and
two extractions, 3 MB): the archives exist only while they are extracted, the extractions are
removed when the worker closes (:class:`WorkerFmus`) or else when its process exits
(:class:`~.fmu.FmuFile`'s finalizer), and a local cluster's scratch folder goes with the cluster.
"""
from __future__ import annotations

import asyncio
import atexit
import contextlib
import hashlib
import itertools
import logging
import math
import os
import shutil
import signal
import socket
import struct
import tempfile
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from ...model.params import PARAMETER_NAMES
from ...model.system import COMPONENTS, CONTROLLER, PLANT, SIGNAL
from ..files import csv_text
from ..files.table import MAX_BYTES, MAX_ROWS, read_table, write_table
from ..files.values import shown, split_pair
from ..fmi.errors import CosimError
from ..fmi.fmu import FmuFile, Instance
from ..fmi.memory import MEMORY_SHARE, available_memory
from ..loop.scenario import Scenario, closed_loop, metrics, table, total_steps


@dataclass(frozen=True)
class Range:
    name: str
    low: float
    high: float

    @classmethod
    def parse(cls, text: str) -> Range:
        expected = f"expected NAME=LOW:HIGH with NAME one of {', '.join(PARAMETER_NAMES)}"
        name, span = split_pair(text, "--vary", expected)
        low, sep, high = span.partition(":")
        if not sep or name not in PARAMETER_NAMES:
            raise ValueError(f"--vary {shown(text)}: {expected}")
        try:
            lo, hi = float(low), float(high)
        except ValueError:
            raise ValueError(f"--vary {text!r}: {low!r} and {high!r} must be numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ValueError(f"--vary {text!r}: the factors must be finite with 0 < LOW <= HIGH")
        return cls(name, lo, hi)


def check_ranges(base: Scenario, ranges: list[Range]) -> None:
    """``ValueError`` (one line) naming the ranges, the factors and the plant's limit if some sample
    of ``ranges`` would put the plant of ``base`` out of range (``PlantParams``: each parameter's limit
    and :func:`~.params.check_model`'s). Every limit is monotonic in each parameter (a lower bound on
    ``J`` and ``theta0``, overflow and the stick-mode rate growing with ``B``, ``Br``, ``Kr``, ``A``
    and ``1/J``), so the corners of the box of factors bound every sample: checked before the sweep
    (``--vary Kr=1:1e308`` was a ValueError traceback from the first sample)."""
    design = base.design()
    for corner in itertools.product(*[(r.low, r.high) for r in ranges]):
        factors = {r.name: f for r, f in zip(ranges, corner, strict=True)}
        try:
            design.scaled(**factors)
        except ValueError as exc:
            given = ", ".join(f"{r.name}={r.low:g}:{r.high:g}" for r in ranges)
            at = ", ".join(f"{name} x {f:g}" for name, f in factors.items())
            raise ValueError(f"--vary {given}: at the factors {at} on preset {base.preset}: {exc}") from None


def samples(ranges: list[Range], n: int, seed: int, method: str = "random") -> np.ndarray:
    """``(n_samples, len(ranges))`` factors: uniform Monte-Carlo from ``seed``, or a grid of ``n`` points
    per range (``n**len(ranges)`` samples, the last range varying fastest)."""
    if method == "random":
        rng = np.random.Generator(np.random.PCG64(seed))
        return rng.uniform([r.low for r in ranges], [r.high for r in ranges], size=(n, len(ranges)))
    if method == "grid":
        axes = [np.linspace(r.low, r.high, n) for r in ranges]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(ranges))
    raise ValueError(f"sampling method {method!r} is unknown (known: random, grid)")


def sweep_size(controllers: int, ranges: int, n: int, method: str) -> int:
    """The runs of a sweep: ``n`` samples (random) or ``n**ranges`` grid points, per controller."""
    return controllers * (n ** ranges if method == "grid" else n)


#: [B] Memory of the client per run of a sweep: its job (scenario and factors), its finished row and
#: its row of the ordered result table; 1.84 kB measured (tracemalloc, 4 varied parameters, 20,000
#: samples), about twice that for the columns of the Parquet write and a failed run's message.
BYTES_PER_RUN = 4096
#: [B] Memory of one local worker process: 80 MB measured (RSS after its first sample, the FMUs loaded
#: and extracted), twice that as margin; the rows of its run are :func:`~.scenario.check_memory`'s.
BYTES_PER_WORKER = 160 * 2**20


def check_sweep_size(runs: int, workers: int, what: str) -> None:
    """Refuse (``ValueError``, one line) a sweep whose result table (``runs`` x :data:`BYTES_PER_RUN`)
    or whose ``workers`` local processes (x :data:`BYTES_PER_WORKER`) need more than
    :data:`~.memory.MEMORY_SHARE` of the available memory, before anything is built: a grid of
    100,000 points on two ranges (1e10 runs) ended in a MemoryError building its samples, and
    ``--workers 100000`` started processes until the machine ran out."""
    budget = MEMORY_SHARE * available_memory()
    share = f"{budget / 1e9:.3g} GB, {100 * MEMORY_SHARE:g} % of the available memory"
    if workers * BYTES_PER_WORKER > budget:
        raise ValueError(f"--workers {workers}: {workers} local worker processes are more than the limit of "
                         f"{int(budget // BYTES_PER_WORKER)} ({share}, at {BYTES_PER_WORKER / 2**20:g} MiB a worker)")
    if runs * BYTES_PER_RUN > budget:
        raise ValueError(f"{what}: {runs} runs are more than the limit of {int(budget // BYTES_PER_RUN)} "
                         f"({share}, at {BYTES_PER_RUN} B a run of the result table)")


METRICS = ("rms_error", "max_error", "stick_fraction", "switches", "w0", "w1", "w2", "w3")


# -- on the workers -------------------------------------------------------------------------------------
_WORKER_BLOBS: dict[str, dict[str, bytes]] = {}
_WORKER_CACHE: dict[str, tuple[dict[str, FmuFile], dict[str, Instance]]] = {}


def fmus_digest(blobs: dict[str, bytes]) -> str:
    """The sha256 of a sweep's FMU archives (by component name): the key of a worker's copy."""
    digest = hashlib.sha256()
    for name in sorted(blobs):
        digest.update(f"{name}:{len(blobs[name])}:".encode())
        digest.update(blobs[name])
    return digest.hexdigest()


def _worker_fmus(key: str) -> tuple[dict[str, FmuFile], dict[str, Instance]]:
    """This worker's FMU files of the archives ``key`` (:class:`WorkerFmus`), loaded once. The archives
    exist on disk only while :class:`FmuFile` reads and extracts them."""
    if key not in _WORKER_CACHE:
        files: dict[str, FmuFile] = {}
        with tempfile.TemporaryDirectory(prefix="bscosim_worker_") as folder:
            for name, data in _WORKER_BLOBS[key].items():
                path = Path(folder) / f"{name}.fmu"
                path.write_bytes(data)
                files[name] = FmuFile(path)
        _WORKER_CACHE[key] = (files, {})
    return _WORKER_CACHE[key]


class WorkerFmus(WorkerPlugin):
    """A sweep's FMU archives on every worker, those that join later included, so that a sample needs
    no other worker's data; at the close of a worker, its reused instances freed and its extractions
    removed. (Scattered to the workers instead, the archives kept one replica under Dask's active
    memory manager, and a sample waited for ever on a stopped worker that held it.) ``idempotent``: a
    sweep on the same client with the same archives keeps the workers' loaded FMUs."""

    idempotent = True

    def __init__(self, blobs: dict[str, bytes]):
        self.blobs = blobs
        self.key = fmus_digest(blobs)
        self.name = f"ballscrew-cosim-fmus-{self.key[:16]}"

    def setup(self, worker) -> None:
        _WORKER_BLOBS[self.key] = self.blobs
        # the worker's FMU extractions in its own folder, which its cluster removes: a worker killed
        # (or stopped, then killed at the cluster's close) left them in the temporary folder
        tempfile.tempdir = worker.local_directory

    def teardown(self, worker) -> None:
        _WORKER_BLOBS.pop(self.key, None)
        files, instances = _WORKER_CACHE.pop(self.key, ({}, {}))
        for instance in instances.values():
            instance.free()
        for fmu in files.values():
            fmu.close()


#: The answer of a worker that missed the sweep's FMUs: its sample goes to another worker.
NO_FMUS = "this worker never received the sweep's FMUs (it did not answer their registration)"


def run_sample(key: str, scenario: Scenario, index: int) -> dict:
    """One sample on the FMUs ``key`` (:class:`WorkerFmus`): a full co-simulation on this worker's
    reused instances; never raises. A failed run's row has its error and no metrics (NaN in the file:
    the metrics of the rows before a failure describe a shorter run; a failure at the first step gave
    an RMS error of 0.0). A worker that never got the FMUs (:func:`_register`) answers
    :data:`NO_FMUS` with its address, for the client to run the sample elsewhere."""
    if key not in _WORKER_BLOBS and key not in _WORKER_CACHE:
        from distributed import get_worker

        return {"sample": index, "error": NO_FMUS, "worker": get_worker().address}
    files, instances = _worker_fmus(key)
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
        if not result.completed:
            row["error"] = result.error
            return row
        rows = table(result.data)
        m = metrics(rows)
        row.update(rms_error=m.rms_error, max_error=m.max_error, stick_fraction=m.stick_fraction,
                   switches=m.switches, **{f"w{i}": float(rows[f"w{i}"][-1]) for i in range(4)})
    except (CosimError, ValueError) as exc:
        row["error"] = str(exc)
    return row


# -- on the client ------------------------------------------------------------------------------------
def local_cluster(workers: int | None = None):
    """A ``LocalCluster`` of worker processes, one thread each (pythonfmu holds the GIL).

    The workers start with SIGINT ignored (inherited): Ctrl-C on a terminal signals the whole process
    group, and a ``KeyboardInterrupt`` raised inside an FMU's Python code on a worker fails its sample
    (fmi2Fatal); the client alone handles Ctrl-C (:class:`SweepInterrupted`)."""
    from distributed import LocalCluster

    scratch = tempfile.mkdtemp(prefix="bscosim_dask_")  # for the dask-scratch-space of the scheduler and workers
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=":0", local_directory=scratch,
                               scheduler_kwargs={"local_directory": scratch})
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    weakref.finalize(cluster, shutil.rmtree, scratch, ignore_errors=True)
    # and again at exit: a worker the nanny restarts while the cluster closes (after a killed or
    # stopped worker) re-creates its workspace lock files there after the first removal (seen once in
    # a full test session: dask-scratch-space/global.lock and purge.lock left behind)
    atexit.register(shutil.rmtree, scratch, ignore_errors=True)
    return cluster


#: [s] How long a client waits for the scheduler of ``--scheduler`` (Dask's default is 30 s, then a
#: traceback).
CONNECT_TIMEOUT = 5.0
#: [s] How long a sweep waits for the first worker of its cluster (an existing cluster's workers may
#: still be starting; with none, the sweep waited for ever).
WORKER_TIMEOUT = 60.0
#: The default per-sample timeout: a fixed allowance (start-up, the first load of the FMUs on a
#: worker) plus a bound per step about 60 x the measured cost of a step (15 us).
TIMEOUT_BASE, TIMEOUT_PER_STEP = 60.0, 1e-3  # [s], [s]


def default_sample_timeout(scenario: Scenario) -> float:
    """[s] ``TIMEOUT_BASE + TIMEOUT_PER_STEP * steps``: 100 s for the default 4 s run at 1e-4 s."""
    return TIMEOUT_BASE + TIMEOUT_PER_STEP * total_steps(scenario)


#: [B] Largest first message accepted from ``--scheduler`` (a Dask handshake is about 100 B; a
#: server answering garbage announced 3 EiB, which distributed then tried to allocate).
MAX_HANDSHAKE = 2**16


class SchedulerUnreachable(Exception):
    """No Dask scheduler answered at the address given, the address is malformed, or no worker joined."""


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """``SchedulerUnreachable`` (one line) unless ``address`` is a scheduler address and, for a
    ``tcp://`` one, a Dask handshake arrives from it within ``timeout`` seconds (one connection; at most
    :data:`MAX_HANDSHAKE` bytes read, decoded as plain msgpack, nothing unpickled). A Dask server
    sends its handshake first (``distributed.comm.core.Listener.on_connection``): an HTTP server sends
    nothing (the sweep hung in distributed for over 40 s), a garbage server no handshake. An empty
    address would start Dask's default local cluster, past the checks of the workers and memory and
    leaving its ``dask-scratch-space`` in the temporary folder. Other schemes (``tls://``) are left to
    distributed."""
    from distributed.comm.addressing import parse_address, parse_host_port

    if not address.strip():
        raise SchedulerUnreachable(f"--scheduler {address!r}: empty (give tcp://HOST:PORT, or leave the option "
                                   "out for a local cluster)")
    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location) if scheme == "tcp" else ("", 0)
    except ValueError as exc:  # distributed's parse of the address
        raise SchedulerUnreachable(f"--scheduler {address!r}: not a scheduler address ({exc})") from None
    if scheme != "tcp":
        return
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, port), timeout=timeout) as connection:
            (size,) = struct.unpack("Q", _receive(connection, 8, deadline))  # distributed.comm.tcp's framing
            data = _receive(connection, size, deadline) if 16 <= size <= MAX_HANDSHAKE else b""
    except (OSError, TimeoutError) as exc:
        raise SchedulerUnreachable(f"--scheduler {address!r}: no Dask scheduler answered within {timeout:g} s "
                                   f"({exc or type(exc).__name__})") from None
    if not data:
        raise SchedulerUnreachable(f"--scheduler {address!r}: not a Dask scheduler (its first message announces "
                                   f"{size} bytes; a Dask handshake has 16 to {MAX_HANDSHAKE})")
    if not _is_handshake(data):
        raise SchedulerUnreachable(f"--scheduler {address!r}: not a Dask scheduler (its first message is not a "
                                   "Dask handshake)")


def _receive(connection: socket.socket, n: int, deadline: float) -> bytes:
    """``n`` bytes from ``connection`` by ``deadline`` (``time.monotonic``); ``TimeoutError`` or
    ``ConnectionError`` otherwise."""
    data = b""
    while len(data) < n:
        try:
            connection.settimeout(max(deadline - time.monotonic(), 1e-3))
            chunk = connection.recv(n - len(data))
        except TimeoutError:
            raise TimeoutError("it sent nothing" if not data else f"it sent {len(data)} bytes of {n}") from None
        if not chunk:
            raise ConnectionError("it closed the connection")
        data += chunk
    return data


def _is_handshake(data: bytes) -> bool:
    """Whether ``data`` (the frames of one message, ``distributed.protocol.utils.pack_frames``) holds a
    Dask handshake: a msgpack map with ``compression`` and ``python``."""
    import msgpack

    try:
        (frames,) = struct.unpack_from("Q", data)
        if not 1 <= frames <= (len(data) - 8) // 8:
            return False
        first = struct.unpack_from("Q", data, 8)[0]
        start = 8 * (1 + frames)
        message = msgpack.unpackb(data[start:start + first], raw=False, use_list=False)
    except Exception:  # struct.error, msgpack's ExtraData, FormatError, StackError, ValueError
        return False
    return isinstance(message, dict) and "compression" in message and "python" in message


class SweepInterrupted(Exception):
    """Ctrl-C during a sweep: ``rows`` are the samples finished before it (ordered), out of ``total``."""

    def __init__(self, rows: list[dict], total: int) -> None:
        super().__init__(f"sweep interrupted: {len(rows)} of {total} samples finished")
        self.rows, self.total = rows, total


def run_sweep(base: Scenario, controllers: list[str], ranges: list[Range], n: int, seed: int,
              fmus: dict[str, Path], method: str = "random", workers: int | None = None,
              scheduler: str | None = None, client=None,
              progress: Callable[[int], None] | None = None, sample_timeout: float | None = None) -> list[dict]:
    """Rows (one per controller and sample, ordered) with the factors, the metrics and any error.

    Runs on ``client`` if given, else on the cluster at ``scheduler``, else on a new local cluster of
    ``workers`` processes (default: one per core), after :func:`check_sweep_size`. A sample without a
    result after ``sample_timeout`` seconds (default :func:`default_sample_timeout`) is a failed row,
    and its worker gets no more samples (a stopped worker used to hang the sweep for ever). Ctrl-C raises
    :class:`SweepInterrupted` with the rows finished so far."""
    from distributed import Client

    check_sweep_size(sweep_size(len(controllers), len(ranges), n, method),
                     (workers or os.cpu_count() or 1) if client is None and scheduler is None else 0,
                     f"{n} samples ({method}) on {len(ranges)} ranges for {len(controllers)} controller(s)")
    check_ranges(base, ranges)
    factors = samples(ranges, n, seed, method)
    jobs = []
    for controller in controllers:
        for i, f in enumerate(factors):
            scale = {r.name: float(v) for r, v in zip(ranges, f, strict=True)}
            scenario = Scenario(**{**base.__dict__, "controller": controller, "plant_scale": scale})
            scenario.start_values()  # bad controller or profile names fail here, on the client
            jobs.append((controller, i, scale, scenario))
    timeout = default_sample_timeout(base) if sample_timeout is None else sample_timeout
    names = [r.name for r in ranges]
    blobs = {name: Path(path).read_bytes() for name, path in fmus.items()}
    done: dict[tuple[str, int], dict] = {}
    cluster = local_cluster(workers) if client is None and scheduler is None else None
    own_client = client is None
    try:
        if client is None:
            if scheduler is not None:
                probe_scheduler(scheduler)
            try:
                client = Client(scheduler or cluster, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise SchedulerUnreachable(f"--scheduler {scheduler!r}: no Dask scheduler answered within "
                                           f"{CONNECT_TIMEOUT:g} s ({exc})") from None
            except ValueError as exc:  # distributed's parse of the address
                raise SchedulerUnreachable(f"--scheduler {scheduler!r}: not a scheduler address ({exc})") from None
            except TypeError as exc:  # a scheme whose connector needs what the command does not give
                raise SchedulerUnreachable(f"--scheduler {scheduler!r}: this client cannot connect by that scheme "
                                           f"({exc})") from None
        plugin = WorkerFmus(blobs)
        _register(client, plugin)
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            where = f"--scheduler {scheduler!r}: " if scheduler is not None else ""
            raise SchedulerUnreachable(f"{where}no worker joined the cluster within {WORKER_TIMEOUT:g} s") from None
        _collect(client, plugin.key, jobs, timeout, done, progress)
    except KeyboardInterrupt:
        finished = [_complete(done[key], names) for key in _order(controllers, factors) if key in done]
        raise SweepInterrupted(finished, len(jobs)) from None
    finally:
        if own_client and client is not None:
            with _no_reconnect_traceback():
                client.close()
        if cluster is not None:
            cluster.close()
    return [_complete(done[key], names) for key in _order(controllers, factors)]


#: [s] How long the sweep waits for the scheduler to send its FMUs to the workers (milliseconds for
#: workers that answer; the archives are about 1.5 MB a worker).
REGISTER_TIMEOUT = 30.0


def _register(client, plugin: WorkerFmus) -> None:
    """Register ``plugin``, waited for at most :data:`REGISTER_TIMEOUT`; a worker that does not answer
    (stopped) does not end the sweep. The scheduler keeps the plugin before it sends it to each worker
    (those that join later get it too), and the workers that answer have it. ``Client.register_plugin``
    waits without a limit, and the scheduler's send to a stopped worker it had never connected to never
    ended (the sweep hung for ever; to a worker it had connected to, the send failed after distributed's
    connect timeout, 30 s, and the sweep ended in a ``CommClosedError`` traceback): its coroutine is run
    here with the client's own ``callback_timeout`` (``distributed`` pinned to the versions whose
    ``Client._register_worker_plugin`` takes these arguments, ``pyproject.toml``). Past the wait, or
    after the send failed, the sweep goes on: a sample sent to the stopped worker times out, as any
    stuck sample does, and it gets no more; a worker that resumes without the FMUs answers
    :data:`NO_FMUS` and gets no more either. If the scheduler does not hold the plugin, the failure was
    the scheduler's: ``SchedulerUnreachable``."""
    try:
        client.sync(client._register_worker_plugin, plugin=plugin, name=plugin.name, idempotent=plugin.idempotent,
                    callback_timeout=REGISTER_TIMEOUT)
    except OSError as exc:  # TimeoutError and distributed's CommClosedError are OSErrors
        name = plugin.name  # the check sends the name, not the plugin and its archives

        def held(dask_scheduler) -> bool:
            return name in dask_scheduler.worker_plugins

        try:
            kept = client.run_on_scheduler(held)
        except OSError:
            kept = False
        if not kept:
            raise SchedulerUnreachable(f"the sweep's FMUs did not reach the Dask scheduler "
                                       f"({exc or type(exc).__name__})") from None


class _CancelledReconnect(logging.Filter):
    """Drops the log record of a reconnection cancelled by the client's close."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.exc_info and record.exc_info[0] is not None
                    and issubclass(record.exc_info[0], asyncio.CancelledError))


@contextlib.contextmanager
def _no_reconnect_traceback():
    """Closing a client that lost its scheduler cancels its attempt to reconnect, which
    ``distributed.client`` logs as an ERROR with a 40-line ``CancelledError`` traceback: the command's
    stderr ended in it after its summary (``ballscrew sweep`` with the scheduler killed). The lost rows
    say what happened; that record alone is dropped while the client closes."""
    logger = logging.getLogger("distributed.client")
    quiet = _CancelledReconnect()
    logger.addFilter(quiet)
    try:
        yield
    finally:
        logger.removeFilter(quiet)


def _order(controllers: list[str], factors: np.ndarray) -> list[tuple[str, int]]:
    return [(c, i) for c in controllers for i in range(len(factors))]


#: [s] How long the client waits for the row of a finished sample from its worker (a few bytes: a
#: wait without bound hung the sweep on a worker stopped after it finished a sample, before it sent it).
RESULT_TIMEOUT = 5.0


def _collect(client, key: str, jobs: list, timeout: float, done: dict, progress) -> None:
    """Run ``jobs`` on the FMUs ``key`` (:class:`WorkerFmus`) with as many samples in flight as the
    usable workers have threads (so that a sample's clock starts when it can run), each with its
    deadline; fill ``done`` by (controller, sample). A sample past its deadline, or finished on a
    worker that does not send its row within :data:`RESULT_TIMEOUT`, is recorded as failed and its
    worker is no longer used; a sample that a worker without the FMUs answered (:data:`NO_FMUS`) goes
    back to the queue, and that worker is no longer used. When the connection to the scheduler is lost,
    the samples without a row are :data:`LOST`, and the finished ones are kept.

    On Ctrl-C the samples in flight are waited for (until their deadline; a second Ctrl-C stops the
    wait) before ``KeyboardInterrupt`` goes on: workers closed in the middle of a sample left their
    FMU extractions in the temporary folder."""
    queue = list(jobs)
    running: dict = {}  # future -> (controller, index, scale, scenario, deadline)
    stuck: set[str] = set()

    def settle(late: list) -> None:
        """Record the finished samples and the ``late`` ones (failed) and drop them from ``running``."""
        for future in [f for f in running if f.done()] + late:
            controller, i, scale, scenario, _ = running.pop(future)
            if future in late:
                future.cancel()
                row = {"sample": i, "error": f"no result within the sample timeout of {timeout:g} s "
                                             f"(worker stuck or too slow); its worker gets no more samples"}
            else:
                try:
                    row = future.result(timeout=RESULT_TIMEOUT)
                except TimeoutError:  # finished on a worker that stopped answering before it sent the row
                    stuck.update(*client.who_has([future]).values())
                    row = {"sample": i, "error": f"no result: the sample finished, but its worker did not send the row "
                                                 f"within {RESULT_TIMEOUT:g} s (worker stuck); it gets no more samples"}
                except (CancelledError, OSError):  # the scheduler lost: its row is LOST (it said "worker failure")
                    raise
                except Exception as exc:  # a worker died: record it, keep the sweep
                    row = {"sample": i, "error": f"worker failure: {exc!r}"}
                if row["error"] == NO_FMUS:
                    stuck.add(row["worker"])
                    queue.insert(0, (controller, i, scale, scenario))
                    continue
            done[(controller, i)] = {"controller": controller, **row, **scale}
            if progress is not None:
                progress(1)

    def run_all() -> None:
        while queue or running:
            usable = {w: threads for w, threads in _workers(client).items() if w not in stuck}
            if not usable and not running:
                _unfinished(queue, done, f"not run: every worker stopped answering or never received the FMUs "
                                         f"(sample timeout {timeout:g} s)", None)
                return
            while queue and len(running) < sum(usable.values()):
                controller, i, scale, scenario = queue.pop(0)
                where = {"workers": list(usable), "allow_other_workers": False} if stuck else {}
                future = client.submit(run_sample, key, scenario, i, pure=False, **where)
                running[future] = (controller, i, scale, scenario, time.monotonic() + timeout)
            _wait(client, running, "FIRST_COMPLETED")
            now = time.monotonic()
            late = [f for f, (*_, deadline) in running.items() if not f.done() and now >= deadline]
            if late:
                processing = client.processing()
                stuck.update(w for w, keys in processing.items() if any(f.key in keys for f in late))
            settle(late)

    try:
        run_all()
    except (CancelledError, OSError):  # the scheduler connection lost: every future cancelled, every call fails
        _unfinished(jobs, done, LOST, progress)
    except KeyboardInterrupt:
        try:
            _wait(client, running, "ALL_COMPLETED")
        except KeyboardInterrupt:
            pass
        settle([])
        raise


def _workers(client) -> dict[str, int]:
    """The threads of each worker of the scheduler, asked of it now; ``OSError`` if it does not answer
    within :data:`CONNECT_TIMEOUT` (distributed retries a refused connection for 30 s).
    (``Client.scheduler_info`` answers its cached copy when the scheduler does not, and the copy of its
    periodic refresh lists no workers: a sweep whose scheduler was killed had its samples "not run"
    instead of :data:`LOST`, the client's status still "running": 1 run in 12 of the lost-scheduler
    test on the API, 10 in 24 of the one on the command line, 4 at a time.)"""
    if client.status != "running":  # reconnecting, or closed after a failed reconnection
        raise OSError(f"the client's connection to the scheduler is {client.status}")
    info = client.sync(client.scheduler.identity, n_workers=-1, callback_timeout=CONNECT_TIMEOUT)
    return {address: worker["nthreads"] for address, worker in info["workers"].items()}


#: The row of a sample in flight or queued when the connection to the scheduler was lost
LOST = "no result: the connection to the Dask scheduler was lost"


def _unfinished(jobs: list, done: dict, error: str, progress) -> None:
    """Record every sample of ``jobs`` without a row as failed with ``error`` (``progress`` told of each,
    unless ``None``): the samples no worker can take, or those without a row when the scheduler was
    lost (:data:`LOST`: it ended the sweep in a ``FuturesCancelledError`` traceback, nothing written)."""
    for controller, i, scale, _ in jobs:
        if (controller, i) not in done:
            done[(controller, i)] = {"controller": controller, "sample": i, "error": error, **scale}
            if progress is not None:
                progress(1)


def _wait(client, running: dict, return_when: str) -> None:
    """Wait for the futures of ``running`` (``return_when`` as in ``distributed.wait``), at most until
    the nearest deadline."""
    from distributed import wait

    if not running:
        return
    seconds = max(0.0, min(deadline for *_, deadline in running.values()) - time.monotonic())
    try:
        with client.as_current():  # distributed.wait waits on the current client
            wait(list(running), timeout=seconds + 0.05, return_when=return_when)
    except TimeoutError:
        pass


def _complete(row: dict, names: list[str]) -> dict:
    out = {"controller": row["controller"], "sample": row["sample"], **{n: row[n] for n in names}}
    for m in METRICS:
        out[m] = row.get(m, math.nan)
    out["error"] = row.get("error", "")
    return out


def columns(names: list[str]) -> list[str]:
    """The columns of a sweep's rows, with ``names`` the varied parameters."""
    return ["controller", "sample", *names, *METRICS, "error"]


def write_rows(rows: list[dict], path: Path, names: list[str] | None = None) -> None:
    """The rows as a table (:func:`~..files.table.write_table`, CSV or Parquet by the extension);
    deterministic for the same rows. A column's type is that of its values (text, integers, else
    numbers); ``names`` (the varied parameters) give the columns of an empty table, by default read
    from the rows."""
    cols = columns(names) if names is not None else list(rows[0])
    values = {c: [r[c] for r in rows] for c in cols}
    data = np.empty(len(rows), dtype=[(c, _kind(c, values[c])) for c in cols])
    for c in cols:
        data[c] = values[c]
    write_table(data, path, first=None)


def _kind(column: str, values: list) -> str:
    """The dtype of a column of rows: ``O`` for text, ``i4`` for integers, else ``f8``; without rows,
    the type of the sweep's own column."""
    if not values:
        return "O" if column in TEXT_COLUMNS else "i4" if column == "sample" else "f8"
    if all(isinstance(v, str) for v in values):
        return "O"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "i4"
    return "f8"


#: The text columns of a sweep's rows; ``sample`` is an integer, every other column a number.
TEXT_COLUMNS = ("controller", "error")
#: Most characters of one cell of a sweep file read by :func:`read_rows`.
MAX_CELL = 131072


def read_rows(path: Path) -> list[dict]:
    """The rows of a sweep file (CSV or Parquet, read by :mod:`..files`); ``ValueError`` (one line) if
    it is not one (a run's CSV, say) or a cell has the wrong type, naming the file, the row (1 = the
    first after the header) and the column: ``rms_error=abc`` went on to a TypeError in the plot."""
    what = str(path)
    if path.suffix == ".parquet":
        data = read_table(path, first=None)
        present = list(data.dtype.names or ())
        rows = [dict(zip(present, values, strict=True)) for values in data.tolist()]
    else:
        cells = csv_text.read(path, MAX_BYTES, MAX_ROWS, what)
        present = cells.names
        text = [c.to_pylist() for c in cells.columns]
        for column in text:
            longest = max(range(len(column)), key=lambda j: len(column[j]), default=None)
            if longest is not None and len(column[longest]) > MAX_CELL:
                raise ValueError(f"{what}: row {longest + 1}: not CSV (field larger than field limit ({MAX_CELL}))")
        rows = [{name: value if name in TEXT_COLUMNS else _number(value) for name, value in zip(present, row,
                                                                                                  strict=True)}
                for row in zip(*text, strict=True)]
    missing = [c for c in ("controller", "sample", "rms_error", "error") if c not in present]
    if missing:
        raise ValueError(f"{path}: not a sweep result (no column {', '.join(repr(c) for c in missing)}; "
                         f"columns: {', '.join(present[:6]) or 'none'})")
    for i, row in enumerate(rows, 1):
        for column, value in row.items():
            _check_cell(path, i, column, value)
    return rows


def _number(text: str):
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def _check_cell(path: Path, i: int, column: str, value) -> None:
    """``ValueError`` naming the file, row ``i`` and ``column`` unless ``value`` has the column's type."""
    if column in TEXT_COLUMNS:
        ok, kind = isinstance(value, str), "text"
    elif column == "sample":
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
    else:
        ok, kind = isinstance(value, (int, float)) and not isinstance(value, bool), "a number"
    if not ok:
        raise ValueError(f"{path}: row {i}, column {column!r}: {value!r} is not {kind}")


def plot_rows(rows: list[dict], path: Path) -> None:
    """Distribution of the RMS tracking error [nm] per controller (failed samples counted in the title)."""
    from ..files.plot import plt, save_png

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
    save_png(fig, path)
