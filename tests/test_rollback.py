"""Rollback through the master: saving and restoring every FMU's state gives bit-identical runs; a
snapshot fits exactly the rows left to record; a failing FMU call in save, restore or the set-up is one
CosimError and leaves no FMU state allocated."""
from __future__ import annotations

import random

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.cosim.fmi.errors import CosimError
from ballscrew_cosim.cosim.fmi.fixed import Snapshot
from ballscrew_cosim.cosim.fmi.master import Component, Master
from ballscrew_cosim.cosim.loop.scenario import CONNECTIONS, RECORD, Scenario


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


# -- the rows a snapshot leaves room for ------------------------------------------------------------------
H = 1 / 64  # [s] a step the stop times below are exact multiples of


@pytest.mark.parametrize("n,every", [(10, 3), (10, 5), (10, 1), (9, 3), (7, 10), (1, 1), (1, 2), (12, 4)])
def test_a_snapshot_fits_exactly_the_rows_left_to_record(plant_file, controller_file, n, every):
    """At every step that matters (0, 1, around a multiple of ``every``, the last two), the rows that
    advancing to the end records are counted exactly: a snapshot with as many rows as then fit restores,
    one row more is refused. A snapshot saved at the end (``n = 10``, ``every = 3``) was refused: its
    final row was counted again ("5 recorded rows and 1 more from step 10 exceed the 5 rows")."""
    master = Master([Component("plant", plant_file), Component("controller", controller_file)], CONNECTIONS, H,
                    start_values=Scenario().start_values(), record=RECORD, record_every=every)
    reference = master.run(n * H)
    room = len(reference.data)
    assert reference.steps == n and room == -(-n // every) + 1
    for step in sorted({0, 1, every - 1, every, every + 1, n - 1, n} & set(range(n + 1))):
        session = master.start(n * H)
        session.advance(step)
        rows = session.rows
        snapshot = session.save()
        session.advance(n)
        more = session.rows - rows  # what the recording rule recorded from step to the end
        session.restore(snapshot)
        assert (session.k, session.rows) == (step, rows)
        session.advance(n)
        assert _identical(session.result().data, reference.data), (step, rows)
        session.restore(Snapshot(step, room - more, snapshot.states, snapshot.outputs))
        with pytest.raises(CosimError, match=rf"^snapshot refused: {room - more + 1} recorded rows and {more} more "
                                             rf"from step {step} exceed the {room} rows of this run$"):
            session.restore(Snapshot(step, room - more + 1, snapshot.states, snapshot.outputs))
        session.free(snapshot)
        session.close()


# -- a failing FMU call in save, restore and the set-up ---------------------------------------------------
def _refuse(call: str):
    def refused(*args, **kwargs):
        raise FMICallException(call, 3)
    return refused


def _live_states(monkeypatch, session) -> dict[str, int]:
    """Per instance, the FMU states taken (fmi2GetFMUstate) minus those freed, counted from now."""
    live = dict.fromkeys(session.instances, 0)
    for name, inst in session.instances.items():
        get, free = inst.slave.getFMUstate, inst.slave.freeFMUstate

        def counted_get(name=name, get=get):
            state = get()
            live[name] += 1
            return state

        def counted_free(state, name=name, free=free):
            free(state)
            live[name] -= 1

        monkeypatch.setattr(inst.slave, "getFMUstate", counted_get)
        monkeypatch.setattr(inst.slave, "freeFMUstate", counted_free)
    return live


def _session(plant_file, controller_file, steps: int = 50):
    session = _master(plant_file, controller_file).start(0.01)
    session.advance(steps)
    return session


def test_save_frees_the_states_taken_when_a_later_one_fails(monkeypatch, plant_file, controller_file):
    session = _session(plant_file, controller_file)
    live = _live_states(monkeypatch, session)
    monkeypatch.setattr(session.instances["controller"].slave, "getFMUstate", _refuse("fmi2GetFMUstate"))
    with pytest.raises(CosimError, match=r"^controller: fmi2GetFMUstate failed at t = 0.005 s \(status error\)$"):
        session.save()
    assert live == {"plant": 0, "controller": 0}  # the plant's state was leaked
    session.close()


def test_restore_frees_its_states_when_taking_them_fails(monkeypatch, plant_file, controller_file):
    session = _session(plant_file, controller_file)
    snapshot = session.save()
    live = _live_states(monkeypatch, session)
    monkeypatch.setattr(session.instances["controller"].slave, "getFMUstate", _refuse("fmi2GetFMUstate"))
    with pytest.raises(CosimError, match=r"^controller: fmi2GetFMUstate failed at t = 0.005 s"):
        session.restore(snapshot)
    assert live == {"plant": 0, "controller": 0} and session.k == 50
    monkeypatch.undo()
    session.free(snapshot)
    session.close()


def test_restore_with_a_failing_set_back_gives_one_error(monkeypatch, plant_file, controller_file):
    """The controller refuses the snapshot and the plant then refuses its set-back: one CosimError
    naming both (a raw FMICallException before), every state taken freed, and the session, whose FMUs
    are now at different times, takes no more steps."""
    session = _session(plant_file, controller_file)
    snapshot = session.save()
    session.advance(20)
    live = _live_states(monkeypatch, session)
    plant = session.instances["plant"].slave
    set_plant = plant.setFMUstate
    calls = []

    def plant_set(state):
        calls.append(state)
        if len(calls) > 1:  # the set-back
            raise FMICallException("fmi2SetFMUstate", 4)
        set_plant(state)

    monkeypatch.setattr(plant, "setFMUstate", plant_set)
    monkeypatch.setattr(session.instances["controller"].slave, "setFMUstate", _refuse("fmi2SetFMUstate"))
    with pytest.raises(CosimError) as info:
        session.restore(snapshot)
    assert str(info.value) == ("snapshot refused: controller: fmi2SetFMUstate failed at t = 0.007 s (status error); "
                               "then setting it back failed: plant: fmi2SetFMUstate failed at t = 0.007 s "
                               "(status fatal)")
    assert live == {"plant": 0, "controller": 0} and len(calls) == 2
    assert not session.advance(1) and session.k == 70
    assert session.error.startswith("the FMUs are at different times after a failed restore; then setting it back")
    monkeypatch.undo()
    session.free(snapshot)
    session.close()


@pytest.mark.parametrize("method,call", [("setupExperiment", "fmi2SetupExperiment"),
                                         ("enterInitializationMode", "fmi2EnterInitializationMode"),
                                         ("reset", "fmi2Reset")])
def test_a_failing_set_up_call_is_one_cosim_error(monkeypatch, plant_file, controller_file, method, call):
    """fmi2Reset (reused instances), fmi2SetupExperiment and fmi2EnterInitializationMode let fmpy's
    FMICallException out of ``Session.__init__``; now CosimError names the FMU, the call and the time."""
    reuse = {name: fmu.instantiate(name) for name, fmu in (("plant", plant_file), ("controller", controller_file))}
    try:
        monkeypatch.setattr(reuse["controller"].slave, method, _refuse(call))
        with pytest.raises(CosimError, match=rf"^controller: {call} failed at t = 0 s \(status error\)$"):
            _master(plant_file, controller_file).start(0.01, reuse=reuse)
        monkeypatch.undo()
        session = _master(plant_file, controller_file).start(0.01, reuse=reuse)  # the instances still work
        session.advance(session.total_steps)
        session.close()
        assert session.result().completed
    finally:
        for inst in reuse.values():
            inst.free()
