"""Sweeps on Dask: reproducible for a seed whatever the number of workers, reused instances equal
fresh runs, failed samples recorded."""
from __future__ import annotations

import math

import pytest

from ballscrew_cosim.cosim.scenario import Scenario, metrics, run_scenario
from ballscrew_cosim.cosim.sweep import METRICS, Range, local_cluster, read_rows, run_sweep, samples, write_rows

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
    for row, f in zip(rows, factors):
        scale = {r.name: float(v) for r, v in zip(RANGES, f)}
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


def test_grid_and_bad_ranges():
    assert samples(RANGES[:2], 3, 0, "grid").shape == (9, 2)
    with pytest.raises(ValueError, match="expected NAME=LOW:HIGH"):
        Range.parse("Kr=0.7")
    with pytest.raises(ValueError, match="0 < LOW <= HIGH"):
        Range.parse("Kr=1.3:0.7")
