"""Hostile input, third round (issue 21 items 5 and 6): ``sweep --scheduler`` at something that is not
a Dask scheduler, and ``--vary`` factors that put a parameter out of range.

Item 5: a web server at ``--scheduler`` hung the sweep for over 40 s; a server answering garbage ended
in ``_ArrayMemoryError`` (distributed allocating the 3 EiB its first 8 bytes announced); ``--scheduler
''`` started Dask's default local cluster (past the worker and memory checks) and left
``dask-scratch-space`` in the temporary folder. The servers here run in this process on 127.0.0.1
(threads, ports the system chooses); the command lines run in a child under an address-space limit,
and each must be refused in one line within :data:`PROBE_SECONDS`.

Item 6: ``--vary Kr=1:1e308`` and ``--vary J=1e-320:1e-310`` ended in a ``ValueError`` traceback from
the first sample; they are refused before the sweep naming the range, the factors and the limit.
"""
from __future__ import annotations

import http.server
import re
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ballscrew_cosim.cosim.loop.scenario import Scenario
from ballscrew_cosim.cosim.studies.sweep import (
    CONNECT_TIMEOUT,
    MAX_HANDSHAKE,
    Range,
    SchedulerUnreachable,
    check_ranges,
    local_cluster,
    probe_scheduler,
    run_sweep,
)
from ballscrew_cosim.model.params import J_MIN, PRESETS
from tests.cli_batch import cli_batch

#: [s] Most a refusal of item 5 may take: the probe's timeout (5 s) and a margin of 5 s for a loaded
#: machine (measured: at once for garbage, 5.0 s for a server that sends nothing).
PROBE_SECONDS = CONNECT_TIMEOUT + 5.0


class _Server:
    """A TCP server on 127.0.0.1 in a thread: each connection gets ``answer`` (bytes, then the
    connection is kept open until the test ends, so the client must not wait for its end)."""

    def __init__(self, answer: bytes) -> None:
        self.answer = answer
        self.socket = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.socket.getsockname()[1]}"
        self.held: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while True:
            try:
                connection, _ = self.socket.accept()
            except OSError:  # closed
                return
            connection.sendall(self.answer)
            self.held.append(connection)

    def close(self) -> None:
        self.socket.close()
        for connection in self.held:
            connection.close()
        self.thread.join(5)


@pytest.fixture
def servers():
    """A web server, and servers answering garbage: 3 EiB announced, a size in range but no
    handshake, nothing at all (silent)."""
    web = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    web_thread = threading.Thread(target=web.serve_forever, daemon=True)
    web_thread.start()
    raw = {"3 EiB": _Server(struct.pack("Q", 3 * 2**60) + b"\x00" * 64),
           "in range, not msgpack": _Server(struct.pack("Q", 64) + struct.pack("QQ", 1, 48) + b"\xc1" * 48),
           "silent": _Server(b"")}
    yield {"web": f"tcp://127.0.0.1:{web.server_address[1]}", **{name: s.address for name, s in raw.items()}}
    web.shutdown()
    web.server_close()
    for server in raw.values():
        server.close()


def _sweep(fmu_dir: Path, out: Path, *options: str) -> list[str]:
    return ["sweep", "--plant", str(fmu_dir / "BallScrewPlant.fmu"), "--controller-fmu",
            str(fmu_dir / "BallScrewController.fmu"), "--samples", "2", "--stop-time", "0.01", "--out", str(out),
            *options]


def test_not_a_scheduler_is_refused_fast(fmu_dir, servers, tmp_path, child_env):
    out = tmp_path / "sweep.csv"
    expected = {
        "web": "no Dask scheduler answered within 5 s (it sent nothing)",
        "3 EiB": f"not a Dask scheduler (its first message announces {3 * 2**60} bytes; a Dask handshake has 16 "
                 f"to {MAX_HANDSHAKE})",
        "in range, not msgpack": "not a Dask scheduler (its first message is not a Dask handshake)",
        "silent": "no Dask scheduler answered within 5 s (it sent nothing)",
    }
    for case, tail in expected.items():
        start = time.monotonic()
        [(code, stderr, _)] = cli_batch([_sweep(fmu_dir, out, "--vary", "Kr=0.9:1.1", "--scheduler",
                                                servers[case])], child_env)
        seconds = time.monotonic() - start
        message = f"ballscrew: error: --scheduler '{servers[case]}': {tail}\n"
        assert (code, stderr) == (2, message), case
        assert seconds < PROBE_SECONDS + 5.0, (case, seconds)  # the child's start (2 s) included
        assert not out.exists()
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_probe_times(servers):
    """The probe alone, in this process: at once for garbage, the timeout for silence."""
    for case, low, high in (("3 EiB", 0.0, 1.0), ("in range, not msgpack", 0.0, 1.0), ("silent", 0.9, 3.0)):
        start = time.monotonic()
        with pytest.raises(SchedulerUnreachable):
            probe_scheduler(servers[case], timeout=1.0)
        assert low <= time.monotonic() - start < high, case


def test_an_empty_scheduler_is_refused(fmu_dir, tmp_path, child_env):
    out = tmp_path / "sweep.csv"
    [(code, stderr, _)] = cli_batch([_sweep(fmu_dir, out, "--vary", "Kr=0.9:1.1", "--scheduler", "")], child_env)
    assert (code, stderr) == (2, "ballscrew: error: --scheduler '': empty (give tcp://HOST:PORT, or leave the "
                                 "option out for a local cluster)\n")
    assert not out.exists() and list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_a_real_scheduler_passes_the_probe_and_runs_the_sweep(fmu_dir):
    cluster = local_cluster(1)
    try:
        probe_scheduler(cluster.scheduler_address)
        fmus = {"plant": fmu_dir / "BallScrewPlant.fmu", "controller": fmu_dir / "BallScrewController.fmu"}
        rows = run_sweep(Scenario(stop_time=0.01, step=1e-3), ["aff"], [Range("Kr", 0.9, 1.1)], 2, 0, fmus,
                         scheduler=cluster.scheduler_address)
        assert [r["error"] for r in rows] == ["", ""] and all(math_finite(r["rms_error"]) for r in rows)
    finally:
        cluster.close()


def test_a_cluster_without_workers_is_refused_in_one_line(fmu_dir, tmp_path, monkeypatch):
    """A scheduler no worker joins: one line after :data:`~.sweep.WORKER_TIMEOUT` (shortened here), not a
    wait for ever, nor every sample "not run" (the sweep started before the workers of
    ``examples/sweep_on_dask.py`` had joined and failed every sample so)."""
    from distributed import LocalCluster

    from ballscrew_cosim.cosim.studies import sweep

    monkeypatch.setattr(sweep, "WORKER_TIMEOUT", 1.0)
    fmus = {"plant": fmu_dir / "BallScrewPlant.fmu", "controller": fmu_dir / "BallScrewController.fmu"}
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None, local_directory=tmp_path,
                      scheduler_kwargs={"local_directory": tmp_path}) as cluster:  # its scratch folder
        with pytest.raises(SchedulerUnreachable) as refused:
            run_sweep(Scenario(stop_time=0.01, step=1e-3), ["aff"], [Range("Kr", 0.9, 1.1)], 2, 0, fmus,
                      scheduler=cluster.scheduler_address)
    assert str(refused.value) == f"--scheduler {cluster.scheduler_address!r}: no worker joined the cluster within 1 s"


def math_finite(x: float) -> bool:
    return bool(np.isfinite(x))


# -- item 6 ------------------------------------------------------------------------------------------------
def test_factors_out_of_range_are_refused_before_the_sweep(fmu_dir, tmp_path, child_env):
    out = tmp_path / "sweep.csv"
    kr, j = PRESETS["dual-mode"].Kr, PRESETS["dual-mode"].J
    cases = {
        ("--vary", "Kr=1:1e308"): r"--vary Kr=1:1e\+308: at the factors Kr x 1e\+308 on preset dual-mode: Kr = inf is "
                                  r"not finite \(must be a finite number >= 0\)",
        ("--vary", "J=1e-320:1e-310"): rf"--vary J=9\.99989e-321:1e-310: at the factors J x 9\.99989e-321 on preset "
                                       rf"dual-mode: J = {re.escape(repr(j * 1e-320))} is out of range \(must be >= "
                                       rf"{J_MIN:g} kg\.m2\)",
        ("--vary", "Kr=1:2", "--vary", "J=1e-9:1"): r"--vary Kr=1:2, J=1e-09:1: at the factors Kr x 1, J x 1e-09 on "
                                                    r"preset dual-mode: stick-mode rate .* is out of range \(must be "
                                                    r"<= .* 1/s\)",
    }
    assert kr * 1e308 == float("inf")
    results = cli_batch([_sweep(fmu_dir, out, *case) for case in cases], child_env)
    for (case, message), (code, stderr, _) in zip(cases.items(), results, strict=True):
        assert code == 2 and re.fullmatch(f"ballscrew: error: {message}\n", stderr), (case, code, stderr)
    assert not out.exists() and list(Path(child_env["TMPDIR"]).iterdir()) == []


@pytest.mark.parametrize("ranges", [[Range("J", 1e-3, 1.0), Range("Kr", 1.0, 100.0)],
                                    [Range("Kr", 0.5, 2.0), Range("J", 0.1, 1.0), Range("B", 1.0, 100.0)],
                                    [Range("theta0", 1e-3, 1e3), Range("A", 0.5, 1e3)]])
def test_the_corners_bound_every_sample(ranges):
    """Ranges whose corners pass: 2,000 uniform samples inside the box are valid plants too (the
    monotonicity that makes the corners a bound)."""
    base = Scenario()
    design = base.design()
    check_ranges(base, ranges)
    rng = np.random.Generator(np.random.PCG64(5))
    for factors in rng.uniform([r.low for r in ranges], [r.high for r in ranges], size=(2000, len(ranges))):
        design.scaled(**{r.name: float(f) for r, f in zip(ranges, factors, strict=True)})
