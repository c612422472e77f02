"""Hostile input to the master and the FMU wrapper (issue 11): integer start values beyond fmi2Integer,
stop times the step does not divide, crafted serialized master states, calls after free or after a
session's close, the value reference 2**32-1, and crafted FMU archives (absolute paths, zip-slip,
too many entries, too large). Each is refused with one line and leaves what it was given to untouched.

Cases that crashed the process before their fix (a double free aborts, a call into a freed instance
segfaults, recorded rows beyond the buffers overwrite the heap, a malformed FMU state segfaulted the
embedded interpreter) run in a child process with a memory limit and a timeout.
"""
from __future__ import annotations

import json
import re
import resource
import struct
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.cosim.fmi import fmu as fmu_module
from ballscrew_cosim.cosim.fmi import saved_state
from ballscrew_cosim.cosim.fmi.errors import ConfigError, CosimError, FmuError
from ballscrew_cosim.cosim.fmi.fixed import Snapshot
from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.cosim.fmi.grid import Grid
from ballscrew_cosim.cosim.fmi.master import Component, Master
from ballscrew_cosim.cosim.loop.reference_loop import run_direct
from ballscrew_cosim.cosim.loop.scenario import CONNECTIONS, RECORD, Scenario, run_scenario
from tests.fmi_helpers import initialized

ROOT = Path(__file__).resolve().parents[1]
MEMORY_LIMIT = 4 * 2**30  # address space of a child: the embedded interpreter and numpy need about 1 GB


def _child(script: str, env: dict, timeout: float = 120.0, **paths) -> subprocess.CompletedProcess:
    """``script`` in a child process (``paths`` defined first) under :data:`MEMORY_LIMIT` and ``timeout``."""
    prelude = "from pathlib import Path\n" + "".join(f"{k} = Path({str(v)!r})\n" for k, v in paths.items())

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))

    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(script)], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT, preexec_fn=limit)


def _master(plant_file, controller_file, step=1e-3, **kwargs) -> Master:
    scenario = Scenario(stop_time=0.1, step=step)  # 400 nm, PI+AFF
    return Master([Component("plant", plant_file), Component("controller", controller_file)], CONNECTIONS,
                  scenario.step, scenario.algorithm, scenario.start_values(), RECORD, **kwargs)


# -- item 5: integer start values -------------------------------------------------------------------------
@pytest.mark.parametrize("value", [2**32, 2**32 + 1, 2**31, -2**31 - 1, 1e300])
def test_integer_start_value_beyond_fmi2integer_refused(plant_file, controller_file, value):
    """ctypes wraps a C int silently: 2**32 arrived as 0 (PI while the summary said PI+AFF), 2**32+1 as 1."""
    with pytest.raises(ConfigError) as info:
        Master([Component("plant", plant_file), Component("controller", controller_file)], CONNECTIONS, 1e-3,
               start_values={"controller.mode": value})
    assert str(info.value) == (f"controller.mode = {value!r} is out of range (must be an integer from "
                               f"-2147483648 to 2147483647, the range of fmi2Integer)")


def test_integer_start_value_at_the_int32_limits_reaches_the_fmu(plant_file, controller_file):
    """The limits themselves pass the master's check; the FMU then refuses the mode by its own range."""
    for value in (2**31 - 1, -2**31):
        master = Master([Component("plant", plant_file), Component("controller", controller_file)], CONNECTIONS,
                        1e-3, start_values={"controller.mode": value})
        with pytest.raises(CosimError, match=rf"mode = {value} is out of range \(must be one of"):
            master.run(0.01)


# -- item 11: the stop time ---------------------------------------------------------------------------------
@pytest.mark.parametrize("step,stop,times", [(0.6, 1.0, [0.0, 0.6, 1.0]), (3.0, 4.0, [0.0, 3.0, 4.0]),
                                             (0.3, 0.1, [0.0, 0.1])])
def test_run_ends_exactly_at_the_stop_time(plant_file, controller_file, step, stop, times):
    """A step that does not divide the stop time: the last step is shorter (it ended at 1.2 and at 3)."""
    rows, result = run_scenario(Scenario(stop_time=stop, step=step), plant_file, controller_file)
    assert result.completed, result.error
    assert rows["time"].tolist() == times and result.steps == len(times) - 1


def test_grid_points_are_products_and_the_last_is_the_stop_time():
    grid = Grid.of(0.0, 1.0, 0.6)
    assert (grid.n, grid.last, grid.time(1), grid.time(2), grid.size(0), grid.size(1)) == (2, 0.4, 0.6, 1.0, 0.6, 0.4)
    uniform = Grid.of(0.0, 4.0, 1e-4)  # divides: every step h, t_k = k*h
    assert (uniform.n, uniform.last) == (40000, 1e-4)
    assert all(uniform.time(k) == k * 1e-4 for k in range(0, 40000, 997)) and uniform.time(40000) == 4.0
    rounded = Grid.of(0.0, 0.3, 0.1)  # 3*0.1 = 0.30000000000000004: divides to rounding
    assert (rounded.n, rounded.last, rounded.time(3)) == (3, 0.1, 0.3)
    shifted = Grid.of(1.0, 1.25, 0.1)
    assert shifted.n == 3 and shifted.time(2) == 1.0 + 2 * 0.1 and shifted.time(3) == 1.25
    assert 0.0 < shifted.last < 0.1 and shifted.time(2) + shifted.last == pytest.approx(1.25, abs=1e-15)


@pytest.mark.parametrize("start,stop,h", [(0.0, 0.0, 1e-3), (1.0, 0.5, 1e-3), (0.0, float("nan"), 1e-3),
                                          (0.0, float("inf"), 1e-3), (0.0, 1e6, 5e-324)])
def test_grid_without_steps_or_with_too_many_refused(start, stop, h):
    with pytest.raises(ValueError, match=r"gives .* steps \(must be a finite stop time after the start and fewer "
                                         r"than 2\*\*53"):
        Grid.of(start, stop, h)


def test_record_every_keeps_the_final_row(plant_file, controller_file):
    result = _master(plant_file, controller_file, record_every=30).run(0.1)  # 100 steps: rows 0, 30, 60, 90, 100
    full = _master(plant_file, controller_file).run(0.1)
    assert len(result.data) == 5 and result.data["time"][-1] == 0.1
    for name in full.data.dtype.names:
        assert np.array_equal(full.data[name][[0, 30, 60, 90, 100]], result.data[name]), name


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_direct_loop_has_the_masters_last_step(plant_file, controller_file, algorithm):
    """run_direct takes the same shorter last step (the criterion of test_cosim_convergence)."""
    scenario = Scenario(preset="dual-mode", amplitude=400e-9, stop_time=0.2051, step=1e-3, algorithm=algorithm)
    rows, result = run_scenario(scenario, plant_file, controller_file)
    direct = run_direct(scenario)
    assert result.completed and direct.shape[0] == len(rows) == 207
    np.testing.assert_array_equal(direct[:, 0], rows["time"])
    assert rows["time"][-1] == 0.2051
    for name, j in {"x": 2, "torque": 3, "w0": 5, "w1": 6, "w2": 7, "w3": 8}.items():
        scale = float(np.max(np.abs(direct[:, j])))
        assert np.all(np.abs(rows[name] - direct[:, j]) <= 1e-12 * scale), name
    np.testing.assert_array_equal(rows["sticking"], direct[:, 4])


# -- item 1: a serialized master state is untrusted input ----------------------------------------------------
@pytest.fixture()
def saved(plant_file, controller_file):
    """A serialized state at step 40 of a 100-step run (as a dict), and the reference run's rows."""
    master = _master(plant_file, controller_file)
    session = master.start(0.1)
    session.advance(40)
    snapshot = session.save()
    data = json.loads(session.serialize(snapshot))
    session.free(snapshot)
    session.close()
    return master, data, master.run(0.1).data


def _edit(data: dict, **changes) -> bytes:
    out = json.loads(json.dumps(data))
    for key, value in changes.items():
        path = key.split("__")
        target = out
        for part in path[:-1]:
            target = target[part]
        target[path[-1]] = value
    return json.dumps(out).encode()


def _crafted(data: dict) -> dict[str, tuple[bytes, str]]:
    """Crafted states and the refusal each must give."""
    n = 100
    return {
        "deep": (b"[" * 100000, "the state's JSON nesting depth = 100000 is out of range (must be at most 3)"),
        "long int": (b'{"a": ' + b"9" * 5000 + b"}", "the state has a number of 5000 characters (must be at most 32)"),
        "huge": (b" " * (saved_state.MAX_BYTES + 1),
                 f"the state has {saved_state.MAX_BYTES + 1} bytes (must be at most"),
        "not bytes": ("{}", "the state is a str (must be bytes)"),
        "not json": (b"{'step': 1}", "the state is not JSON text"),
        "not utf-8": (b"\xff\xfe{}", "the state is not JSON text"),
        "nan output": (_edit(data, outputs__plant=[float("nan")] * len(data["outputs"]["plant"])),
                       "the state has the constant NaN (must be finite numbers)"),
        "repeated field": (b'{"step": 1, "step": 2}', "the state has a repeated field among ['step', 'step']"),
        "extra field": (_edit(data, extra=1),
                        "the state's fields are ['extra', 'h', 'outputs', 'states', 'step', 'time']"),
        "negative step": (_edit(data, step=-5), "step = -5 is out of range (must be an integer >= 0)"),
        "float step": (_edit(data, step=4.0), "step = 4.0 is out of range (must be an integer >= 0)"),
        "bool step": (_edit(data, step=True), "step = True is out of range (must be an integer >= 0)"),
        "step past the end": (_edit(data, step=n + 1),
                              f"step = {n + 1} is out of range (must be an integer from 0 to {n}"),
        "negative h": (_edit(data, h=-5.0), "h = -5.0 is out of range (must be > 0)"),
        "other h": (_edit(data, h=2e-3), "h = 0.002 differs from this session's step 0.001 s"),
        "negative time": (_edit(data, time=-5.0), "time = -5.0 at step 40 differs from this session's t_40 = 0.04 s"),
        "text time": (_edit(data, time="abc"), "time = 'abc' is not a number"),
        "missing component": (_edit(data, outputs={"plant": data["outputs"]["plant"]}),
                              "outputs has the components ['plant'] (this session has ['controller', 'plant'])"),
        "short outputs": (_edit(data, outputs__plant=[0.0]), "outputs['plant'] has 1 values (this session exchanges"),
        "text output": (_edit(data, outputs__plant=["x"] * len(data["outputs"]["plant"])),
                        "outputs['plant'][0] = 'x' is not a number"),
        "outputs list": (_edit(data, outputs=[1, 2]), "outputs = [1, 2] is not an object of lists of numbers"),
        "not base64": (_edit(data, states__plant="!!!!"), "states: a value is not base64"),
        "state number": (_edit(data, states__plant=5), "states = {'plant': 5, "),
    }


def test_crafted_master_states_refused_and_session_unchanged(saved, plant_file, controller_file):
    master, data, reference = saved
    session = master.start(0.1)
    session.advance(10)
    for label, (blob, needle) in _crafted(data).items():
        with pytest.raises(CosimError) as info:
            session.deserialize(blob)
        message = str(info.value)
        assert message.startswith("serialized master state refused: ") and needle in message, (label, message)
        assert "\n" not in message and len(message) < 400, label
        assert (session.k, session.rows) == (10, 11), label
    session.advance(session.total_steps)  # the session continues as if nothing had been tried
    session.close()
    result = session.result()
    for name in reference.dtype.names:
        assert np.array_equal(result.data[name], reference[name]), name


def test_the_genuine_state_still_restores(saved):
    master, data, reference = saved
    session = master.start(0.1)
    snapshot = session.deserialize(json.dumps(data).encode())
    session.restore(snapshot)
    session.free(snapshot)
    session.advance(session.total_steps)
    session.close()
    for name in reference.dtype.names:
        assert np.array_equal(session.result().data[name][1:], reference[name][41:]), name


def test_snapshot_with_a_step_outside_the_run_refused(saved):
    """restore checks a snapshot's step and rows itself (a Snapshot need not come from deserialize)."""
    master, data, reference = saved
    session = master.start(0.1)
    good = session.save()
    for step, rows in ((-5, 1), (101, 1), (True, 1), (50, 0)):
        with pytest.raises(CosimError, match=r"^snapshot refused: (step = .* is out of range|.* recorded rows)"):
            session.restore(Snapshot(step, rows, good.states, good.outputs))
        assert (session.k, session.rows) == (0, 1)
    session.free(good)
    session.close()


CRASH_PRONE_STATES = """
    import base64, json
    from ballscrew_cosim.cosim.fmi.fmu import FmuFile
    from ballscrew_cosim.cosim.fmi.errors import CosimError
    from ballscrew_cosim.cosim.fmi.master import Component, Master
    from ballscrew_cosim.cosim.loop.scenario import CONNECTIONS, RECORD, Scenario

    scenario = Scenario(stop_time=0.1, step=1e-3)
    with FmuFile(PLANT) as plant, FmuFile(CONTROLLER) as controller:
        master = Master([Component("plant", plant), Component("controller", controller)], CONNECTIONS,
                        scenario.step, scenario.algorithm, scenario.start_values(), RECORD)
        reference = master.run(0.1).data
        session = master.start(0.1)
        session.advance(80)  # 81 rows recorded
        early = session.save()
        data = json.loads(session.serialize(early))
        session.free(early)
        if BLOBS:  # a fresh session at step 0: the plant's state, set first, must be set back
            session.close()
            session = master.start(0.1)
            bad = {}
            for label, blob in [("garbage", b"not a state"), ("deep", b"[" * 100000),
                                ("long int", b'{"a": ' + b"9" * 5000 + b"}")]:
                data["states"]["controller"] = base64.b64encode(blob).decode()  # the plant's blob is genuine
                bad[f"controller blob: {label}"] = json.dumps(data).encode()
        else:  # a state of step 10: its 90 more rows after the 81 recorded overrun the row buffers
            data["step"], data["time"] = 10, 0.01
            bad = {"rows beyond the buffers": json.dumps(data).encode()}
        for round in range(2):  # the second malformed blob segfaulted the host before the FMU-side fix
            for label, blob in bad.items():
                try:  # refused by deserialize, or (an FMU that checks its state when set) by restore
                    snapshot = session.deserialize(blob)
                    try:
                        session.restore(snapshot)
                    finally:
                        session.free(snapshot)
                except CosimError as exc:
                    print(label, "|", exc)
                else:
                    raise SystemExit(f"{label}: accepted")
        session.advance(session.total_steps)
        session.close()
        assert all((session.result().data[n] == reference[n]).all() for n in reference.dtype.names)
    print("done")
"""


def test_state_whose_rows_overrun_the_buffers_refused_in_a_child(plant_fmu, controller_fmu, child_env):
    """Restoring it would have recorded 171 rows into buffers of 101 (ctypes.memmove past their end)."""
    run = _child("BLOBS = False\n" + textwrap.dedent(CRASH_PRONE_STATES), child_env,
                 PLANT=plant_fmu, CONTROLLER=controller_fmu)
    assert run.returncode == 0, (run.returncode, run.stdout[-2000:], run.stderr[-2000:])
    line = ("rows beyond the buffers | serialized master state refused: 81 recorded rows and 90 more "
            "from step 10 exceed the 101 rows of this run")
    assert run.stdout.splitlines() == [line, line, "done"]


def test_malformed_fmu_blobs_refused_in_a_child(plant_fmu, controller_fmu, child_env):
    """The plant's blob is genuine, the controller's malformed: refused twice in a row (the second
    malformed state segfaulted the host), the plant set back, and the session runs on unchanged."""
    run = _child("BLOBS = True\n" + textwrap.dedent(CRASH_PRONE_STATES), child_env,
                 PLANT=plant_fmu, CONTROLLER=controller_fmu)
    assert run.returncode == 0, (run.returncode, run.stdout[-2000:], run.stderr[-2000:])
    lines = run.stdout.splitlines()
    assert lines[-1] == "done" and len(lines) == 7, lines
    for line in lines[:-1]:
        assert re.search(r"\| (serialized master state|snapshot) refused: controller: fmi2(DeSerialize|Set)"
                         r"FMUstate failed at t = 0 s \(status (error|fatal)\); log: \S", line), line


# -- item 12: the wrapper after free, a session after close ---------------------------------------------------
AFTER_FREE = """
    from ballscrew_cosim.cosim.fmi.errors import ConfigError, FmuError
    from ballscrew_cosim.cosim.fmi.fmu import FmuFile
    from ballscrew_cosim.cosim.fmi.master import Component, Master
    from ballscrew_cosim.cosim.loop.scenario import CONNECTIONS, Scenario
    from tests.fmi_helpers import initialized

    with FmuFile(PLANT) as plant, FmuFile(CONTROLLER) as controller:
        inst = initialized(plant, "freed")
        inst.free()
        inst.free()  # idempotent: aborted with a double free
        for call in (lambda: inst.slave.doStep(0.0, 1e-3), lambda: inst.slave.getReal([0]),
                     lambda: inst.slave.terminate(), lambda: inst.slave.getFMUstate()):
            try:
                call()
            except FmuError as exc:
                print(exc)
        session = Master([Component("plant", plant), Component("controller", controller)], CONNECTIONS,
                         1e-3).start(0.1)
        session.advance(5)
        snapshot = session.save()
        session.close()
        for call in (lambda: session.advance(5), lambda: session.save(), lambda: session.restore(snapshot),
                     lambda: session.serialize(snapshot), lambda: session.deserialize(b"{}")):
            try:
                call()
            except ConfigError as exc:
                print(exc)
        print(len(session.result().data))  # the results stay readable
    print("done")
"""


def test_calls_after_free_or_close_raise_instead_of_crashing(plant_fmu, controller_fmu, child_env):
    run = _child(AFTER_FREE, child_env, PLANT=plant_fmu, CONTROLLER=controller_fmu)
    assert run.returncode == 0, (run.returncode, run.stdout[-2000:], run.stderr[-2000:])
    assert run.stdout.splitlines() == [
        "freed: fmi2DoStep called after the instance was freed (fmi2FreeInstance)",
        "freed: fmi2GetReal called after the instance was freed (fmi2FreeInstance)",
        "freed: fmi2Terminate called after the instance was freed (fmi2FreeInstance)",
        "freed: fmi2GetFMUstate called after the instance was freed (fmi2FreeInstance)",
        *[f"Session.{call}: the session is closed (its FMU instances are terminated and freed)"
          for call in ("advance", "save", "restore", "serialize", "deserialize")],
        "6", "done"]


def test_value_reference_2_32_minus_1_reported_unsigned(plant_file):
    inst = initialized(plant_file, "vr")
    try:
        with pytest.raises(FMICallException):
            inst.slave.getReal([2**32 - 1])
        assert "value reference 4294967295 is unknown" in inst.last_message(), inst.last_message()
    finally:
        inst.free()


# -- item 12: crafted FMU archives ------------------------------------------------------------------------
def _copy_with(src: Path, dest: Path, extra: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(info, zin.read(info))
        for name, data in extra.items():
            zout.writestr(zipfile.ZipInfo(name), data)
    return dest


def _declare_size(path: Path, entry: str, size: int) -> None:
    """Overwrite ``entry``'s uncompressed size in the central directory (a lying archive)."""
    raw, name = bytearray(path.read_bytes()), entry.encode()
    at = raw.index(b"PK\x01\x02")  # central file headers: size at offset 24, name length 28, name 46
    while struct.unpack_from("<H", raw, at + 28)[0] != len(name) or raw[at + 46:at + 46 + len(name)] != name:
        at = raw.index(b"PK\x01\x02", at + 4)
    raw[at + 24:at + 28] = struct.pack("<I", size)
    path.write_bytes(bytes(raw))


def _extractions(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("bscosim_fmu_"))


def test_our_fmus_are_far_inside_the_archive_limits(plant_fmu, controller_fmu):
    for path in (plant_fmu, controller_fmu):
        with zipfile.ZipFile(path) as z:
            entries = z.infolist()
        assert len(entries) * 100 < fmu_module.MAX_ENTRIES
        assert sum(e.file_size for e in entries) * 1000 < fmu_module.MAX_UNCOMPRESSED


def test_absolute_entry_refused_in_one_line(plant_fmu, tmp_path, child_env, monkeypatch):
    target = tmp_path / "abs_target.txt"
    bad = _copy_with(plant_fmu, tmp_path / "abs.fmu", {str(target): b"written outside"})
    monkeypatch.setattr("tempfile.tempdir", child_env["TMPDIR"])
    with pytest.raises(FmuError) as info:
        FmuFile(bad)
    assert str(info.value) == (f"{bad}: cannot be extracted (Illegal path {target} found in {bad}. The path must "
                               f"not contain a drive or device letter, or a leading slash.)")
    assert not target.exists() and _extractions(Path(child_env["TMPDIR"])) == []


def test_zip_slip_entry_stays_inside_the_extraction(plant_fmu, tmp_path, child_env, monkeypatch):
    folder = Path(child_env["TMPDIR"])
    bad = _copy_with(plant_fmu, tmp_path / "slip.fmu", {"../../slip_probe.txt": b"x", "resources/../../up.txt": b"y"})
    monkeypatch.setattr("tempfile.tempdir", str(folder))
    with FmuFile(bad) as fmu:
        inside = sorted(p.name for p in fmu.unzip_dir.rglob("*.txt") if p.name in ("slip_probe.txt", "up.txt"))
        assert inside == ["slip_probe.txt", "up.txt"]
        assert [p.name for p in folder.iterdir()] == [fmu.unzip_dir.name]
    assert not (tmp_path.parent / "slip_probe.txt").exists() and not list(tmp_path.rglob("up.txt"))
    assert list(folder.iterdir()) == []


def test_archive_with_too_many_entries_refused_before_extracting(plant_fmu, tmp_path, child_env, monkeypatch):
    n = fmu_module.MAX_ENTRIES + 1
    with zipfile.ZipFile(plant_fmu) as z:
        own = len(z.infolist())
    bad = _copy_with(plant_fmu, tmp_path / "many.fmu", {f"resources/many/{i}.txt": b"" for i in range(n - own)})
    monkeypatch.setattr("tempfile.tempdir", child_env["TMPDIR"])
    t0 = time.perf_counter()
    with pytest.raises(FmuError) as info:
        FmuFile(bad)
    assert time.perf_counter() - t0 < 2.0
    assert str(info.value) == f"{bad}: the archive has {n} entries (must be at most 10000)"
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


@pytest.mark.parametrize("declared", [[2**30 + 1], [2**29, 2**29 + 1]], ids=["one entry", "in all"])
def test_archive_unpacking_beyond_1_gib_refused_before_extracting(plant_fmu, tmp_path, child_env, monkeypatch,
                                                                   declared):
    names = [f"resources/big{i}.bin" for i in range(len(declared))]
    bad = _copy_with(plant_fmu, tmp_path / "big.fmu", {name: b"\0" * 10 for name in names})
    for name, size in zip(names, declared, strict=False):
        _declare_size(bad, name, size)
    with zipfile.ZipFile(bad) as z:
        total = sum(e.file_size for e in z.infolist())
    assert total > 2**30
    monkeypatch.setattr("tempfile.tempdir", child_env["TMPDIR"])
    with pytest.raises(FmuError) as info:
        FmuFile(bad)
    assert str(info.value) == f"{bad}: the archive unpacks to {total} bytes (must be at most 1073741824, 1 GiB)"
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []
