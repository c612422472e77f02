"""Rollback through the master: saving and restoring every FMU's state gives bit-identical runs."""
from __future__ import annotations

import random

import numpy as np

from ballscrew_cosim.cosim.master import Component, Master
from ballscrew_cosim.cosim.scenario import CONNECTIONS, RECORD, Scenario


def _master(plant_file, controller_file, algorithm="gauss-seidel"):
    scenario = Scenario(stop_time=1.0, step=1e-4, algorithm=algorithm)  # 400 nm: crosses stick/slip
    return Master([Component("plant", plant_file), Component("controller", controller_file)], CONNECTIONS,
                  scenario.step, scenario.algorithm, scenario.start_values(), RECORD)


def _identical(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and all(np.array_equal(a[n], b[n]) for n in a.dtype.names)


def test_roll_back_100_steps_at_a_random_point_is_bit_identical(plant_file, controller_file):
    for algorithm in ("gauss-seidel", "jacobi"):
        master = _master(plant_file, controller_file, algorithm)
        reference = master.run(1.0)
        point = random.Random(20261212).randrange(500, 9000)
        session = master.start(1.0)
        session.advance(point)
        snapshot = session.save()
        session.advance(100)
        session.restore(snapshot)
        session.free(snapshot)
        session.advance(session.total_steps)
        session.close()
        result = session.result()
        assert result.completed and _identical(result.data, reference.data), algorithm
        assert np.count_nonzero(np.diff(reference.data["plant.sticking"].astype(int))) >= 2


def test_serialized_state_on_disk_continues_in_a_fresh_session(plant_file, controller_file, tmp_path):
    master = _master(plant_file, controller_file)
    reference = master.run(1.0)
    first = master.start(1.0)
    first.advance(4000)
    snapshot = first.save()
    (tmp_path / "state.json").write_bytes(first.serialize(snapshot))
    first.free(snapshot)
    first.close()
    fresh = master.start(1.0)  # new instances
    restored = fresh.deserialize((tmp_path / "state.json").read_bytes())
    fresh.restore(restored)
    fresh.free(restored)
    fresh.advance(fresh.total_steps)
    fresh.close()
    continued = fresh.result().data[1:]  # row 0 is the fresh start; then the steps after 4000
    assert _identical(continued, reference.data[4001:])
