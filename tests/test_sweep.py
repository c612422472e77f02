"""Sweeps on Dask: reproducible for a seed whatever the number of workers, reused instances equal
fresh runs, failed samples recorded; the size limits; a sweep file's cells checked on reading."""
from __future__ import annotations

import math

import pytest

from ballscrew_cosim.cosim.loop.scenario import Scenario, metrics, run_scenario
from ballscrew_cosim.cosim.studies import sweep
from ballscrew_cosim.cosim.studies.sweep import METRICS, Range, local_cluster, read_rows, run_sweep, samples, write_rows

RANGES = [Range("Kr", 0.7, 1.3), Range("theta0", 0.7, 1.3), Range("Br", 0.7, 1.3)]
BASE = Scenario(stop_time=0.3, step=2e-4)


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    return {"plant": fmu_dir / "BallScrewPlant.fmu", "controller": fmu_dir / "BallScrewController.fmu"}


@pytest.fixture(scope="module")
def two_worker_client():
    from distributed import Client

    cluster = local_cluster(2)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_same_file_whatever_the_number_of_workers(fmus, two_worker_client, tmp_path):
    two = run_sweep(BASE, ["aff", "pi"], RANGES, 6, 7, fmus, client=two_worker_client)
    one = run_sweep(BASE, ["aff", "pi"], RANGES, 6, 7, fmus, workers=1)
    assert [(r["controller"], r["sample"]) for r in two] == [(c, i) for c in ("aff", "pi") for i in range(6)]
    for suffix in (".csv", ".parquet"):
        write_rows(two, tmp_path / f"two{suffix}")
        write_rows(one, tmp_path / f"one{suffix}")
        assert (tmp_path / f"two{suffix}").read_bytes() == (tmp_path / f"one{suffix}").read_bytes()
    assert read_rows(tmp_path / "two.parquet") == two
    assert all(r["error"] == "" for r in two)


def test_reused_instances_equal_fresh_runs(fmus, two_worker_client, plant_file, controller_file):
    rows = run_sweep(BASE, ["aff"], RANGES, 5, 3, fmus, client=two_worker_client)
    factors = samples(RANGES, 5, 3)
    for row, f in zip(rows, factors, strict=True):
        scale = {r.name: float(v) for r, v in zip(RANGES, f, strict=True)}
        assert [row[n] for n in scale] == list(scale.values())
        table, _ = run_scenario(Scenario(**{**BASE.__dict__, "plant_scale": scale}), plant_file, controller_file)
        m = metrics(table)
        assert (row["rms_error"], row["max_error"], row["switches"]) == (m.rms_error, m.max_error, m.switches)


def test_failed_samples_are_rows_with_their_error(fmus, two_worker_client):
    failing = Scenario(**{**BASE.__dict__, "overrides": {"controller.Kc": 1e306}})
    rows = run_sweep(failing, ["aff"], RANGES[:1], 3, 0, fmus, client=two_worker_client)
    assert len(rows) == 3
    for r in rows:
        assert r["error"].startswith("controller: fmi2DoStep failed at t = ") and "torque = -inf" in r["error"]
        # no metrics for a failed run (issue 11): those of the rows before the failure describe a
        # shorter run, and a failure at the first step gave an RMS error of 0.0
        assert all(math.isnan(r[m]) for m in METRICS)


def test_a_row_whose_fetch_fails_with_the_connection_is_lost_not_a_worker_failure(fmus, two_worker_client,
                                                                                 monkeypatch):
    """The fetch of a finished sample's row fails with the client's connection (``CommClosedError``, as
    when the scheduler is killed): that sample and those without a row are ``sweep.LOST``, the rows
    fetched before are kept (it was "worker failure: CommClosedError(...)", one run in six of a sweep
    whose scheduler was killed)."""
    from distributed import Future
    from distributed.comm.core import CommClosedError

    fetched = []
    result = Future.result

    def breaking_at_the_third(self, *args, **kwargs):
        fetched.append(self.key)
        if len(fetched) == 3:
            raise CommClosedError("in <TCP (closed) ConnectionPool.gather>: Stream is closed")
        return result(self, *args, **kwargs)

    monkeypatch.setattr(Future, "result", breaking_at_the_third)
    rows = run_sweep(BASE, ["aff"], RANGES[:1], 6, 0, fmus, client=two_worker_client)
    monkeypatch.undo()
    assert [r["error"] for r in rows].count("") == 2 and len(fetched) == 3
    assert all(r["error"] == sweep.LOST for r in rows if r["error"]), [r["error"] for r in rows]


def _forget_fmus(key: str) -> None:
    sweep._WORKER_BLOBS.pop(key, None)


def test_a_worker_without_the_fmus_hands_its_samples_back(fmus, tmp_path, monkeypatch):
    """A worker that missed the registration of the sweep's FMUs (stopped while the scheduler sent
    them, then resumed; here: the plugin registered, then taken off one worker) answers
    ``sweep.NO_FMUS``: its samples run on the other worker and every row has its result (each
    sample failed with a ``KeyError`` of the archives' digest on it, while it took most of the queue)."""
    from distributed import Client

    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the cluster's scratch space
    blobs = {name: path.read_bytes() for name, path in fmus.items()}
    plugin = sweep.WorkerFmus(blobs)
    cluster = local_cluster(2)
    client = Client(cluster)
    try:
        client.register_plugin(plugin)
        without = sorted(client.scheduler_info()["workers"])[1]
        client.run(_forget_fmus, plugin.key, workers=[without])
        assert client.submit(sweep.run_sample, plugin.key, BASE, 0, workers=[without], pure=False).result() == {
            "sample": 0, "error": sweep.NO_FMUS, "worker": without}
        rows = run_sweep(BASE, ["aff"], RANGES, 6, 7, fmus, client=client)
        reference = run_sweep(BASE, ["aff"], RANGES, 6, 7, fmus, workers=1)
    finally:
        client.close()
        cluster.close()
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows]
    assert [(r["sample"], r["rms_error"]) for r in rows] == [(r["sample"], r["rms_error"]) for r in reference]


def test_grid_and_bad_ranges():
    assert samples(RANGES[:2], 3, 0, "grid").shape == (9, 2)
    with pytest.raises(ValueError, match="expected NAME=LOW:HIGH"):
        Range.parse("Kr=0.7")
    with pytest.raises(ValueError, match="0 < LOW <= HIGH"):
        Range.parse("Kr=1.3:0.7")


def test_sweep_size_limits(monkeypatch, fmus):
    """The limits of :func:`check_sweep_size`, exactly, for 1 GB available (0.5 GB usable); a grid too
    large for them is refused by ``run_sweep`` before any sample or cluster exists."""
    monkeypatch.setattr(sweep, "available_memory", lambda: 1e9)
    runs, workers = int(0.5e9 // sweep.BYTES_PER_RUN), int(0.5e9 // sweep.BYTES_PER_WORKER)
    assert (runs, workers) == (122070, 2)
    sweep.check_sweep_size(runs, workers, "x")
    with pytest.raises(ValueError, match=r"^x: 122071 runs are more than the limit of 122070 \(0.5 GB, 50 % of the "
                                         r"available memory, at 4096 B a run of the result table\)$"):
        sweep.check_sweep_size(runs + 1, workers, "x")
    with pytest.raises(ValueError, match=r"^--workers 3: 3 local worker processes are more than the limit of 2 "):
        sweep.check_sweep_size(1, workers + 1, "x")
    assert sweep.sweep_size(2, 3, 10, "grid") == 2000 and sweep.sweep_size(2, 3, 10, "random") == 20
    monkeypatch.setattr(sweep, "samples", None)  # building the samples would fail with a TypeError
    monkeypatch.setattr(sweep, "local_cluster", None)
    with pytest.raises(ValueError,
                       match=r"^100000 samples \(grid\) on 2 ranges for 1 controller\(s\): 10000000000 runs"):
        run_sweep(BASE, ["aff"], RANGES[:2], 100000, 0, fmus, method="grid", workers=1)


@pytest.mark.parametrize("text,needle", [
    ("aff,0.5,1.0,1e-9,\n", "row 2, column 'sample': 0.5 is not an integer"),
    ("aff,1,1.0,abc,\n", "row 2, column 'rms_error': 'abc' is not a number"),
    ("aff,1,x,1e-9,\n", "row 2, column 'Kr': 'x' is not a number"),
    ("aff,1,1.0,1e-9,,extra\n", "row 2 has 6 fields (the header has 5)"),
    ("aff,1,1.0\n", "row 2 has 3 fields (the header has 5)"),
    ("aff,1,1.0,1e-9," + "x" * 200_000 + "\n", "row 2: not CSV (field larger than field limit (131072))"),
])
def test_read_rows_names_the_file_row_and_column_of_a_bad_cell(tmp_path, text, needle):
    path = tmp_path / "s.csv"
    path.write_text("controller,sample,Kr,rms_error,error\npi,0,1.0,2e-9,\n" + text)
    with pytest.raises(ValueError) as info:
        read_rows(path)
    assert str(info.value) == f"{path}: {needle}"


def test_read_rows_checks_parquet_cells_and_keeps_text_columns_text(tmp_path):
    rows = [{"controller": "aff", "sample": 0, "Kr": 1.0, "rms_error": 1e-9, "error": "7"}]
    write_rows(rows, tmp_path / "s.csv")
    assert read_rows(tmp_path / "s.csv") == rows  # an error message of digits stays text
    write_rows([{**rows[0], "controller": 3}], tmp_path / "s.parquet")
    with pytest.raises(ValueError, match=r"s.parquet: row 1, column 'controller': 3 is not text$"):
        read_rows(tmp_path / "s.parquet")
