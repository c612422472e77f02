"""The serialized FMU state of the native FMUs (issue 20 item 3): a versioned, bounded, checksummed
binary record (``fmu_build/native/framework/state_format.c``), refused with fmi2Error and one logged
line whenever it is not a well-formed state of this model, or names values fmi2Set* would refuse; a
refused state leaves the instance unchanged and stepping.

:func:`decode` and :func:`encode` are the format written anew in Python (little-endian fields,
zlib's CRC-32), so that the tests can craft states whose checksum is right and whose contents are not.
"""
from __future__ import annotations

import math
import struct
import zlib

import pytest
from fmpy.fmi1 import FMICallException

from tests.fmi_helpers import initialized, refused
from tests.test_hostile_state import HOSTILE_BLOBS

HEADER = struct.Struct("<4sHHIIId")  # magic, version, variables, model tag, size, phase, time


def decode(blob: bytes, n_state: int) -> dict:
    """The fields of a serialized state (``n_state`` doubles of model state)."""
    magic, version, n, tag, size, phase, time = HEADER.unpack_from(blob)
    offset = HEADER.size
    values = list(struct.unpack_from(f"<{n}d", blob, offset))
    offset += 8 * n
    (n_pending,) = struct.unpack_from("<I", blob, offset)
    offset += 4
    pending = [struct.unpack_from("<Id", blob, offset + 12 * i) for i in range(n)]
    offset += 12 * n
    state = list(struct.unpack_from(f"<{n_state}d", blob, offset))
    return {"magic": magic, "version": version, "n": n, "tag": tag, "size": size, "phase": phase, "time": time,
            "values": values, "n_pending": n_pending, "pending": pending, "state": state}


def encode(fields: dict) -> bytes:
    """The bytes of ``fields`` with a correct CRC-32."""
    f = fields
    body = HEADER.pack(f["magic"], f["version"], f["n"], f["tag"], f["size"], f["phase"], f["time"])
    body += struct.pack(f"<{f['n']}d", *f["values"]) + struct.pack("<I", f["n_pending"])
    body += b"".join(struct.pack("<Id", vr, value) for vr, value in f["pending"])
    body += struct.pack(f"<{len(f['state'])}d", *f["state"])
    return body + struct.pack("<I", zlib.crc32(body))


STATE_SIZES = {"BallScrewPlant": 4, "BallScrewController": 5}


@pytest.fixture(params=["plant", "controller"])
def native(request, native_plant_file, native_controller_file):
    return {"plant": native_plant_file, "controller": native_controller_file}[request.param]


def _state(inst) -> bytes:
    return bytes(inst.slave.serializeFMUstate(inst.slave.getFMUstate()))


def _restore(inst, blob: bytes) -> None:
    inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(blob))


def _stepped(fmu, name: str = "state"):
    inst = initialized(fmu, name)
    for k in range(3):
        inst.slave.doStep(k * 1e-3, 1e-3)
    return inst


def _end(inst) -> None:
    inst.slave.terminate()
    inst.free()


def test_format_round_trips_and_matches_its_description(native):
    """A real state decodes as documented (version 1, the model's variables, the phase stepping, the
    time) and re-encodes to the same bytes; restored into another instance it continues alike."""
    a, b = _stepped(native, "a"), initialized(native, "b")
    blob = _state(a)
    fields = decode(blob, STATE_SIZES[native.model_identifier])
    assert (fields["magic"], fields["version"], fields["n"], fields["size"]) == (
        b"BSST", 1, len(native.variables), len(blob))
    assert fields["phase"] == 2 and fields["time"] == 3e-3 and encode(fields) == blob
    _restore(b, blob)
    outputs = [v.name for v in native.variables.values() if v.causality == "output" and v.type == "Real"]
    for inst in (a, b):
        inst.slave.doStep(3e-3, 1e-3)
    assert a.slave.getReal([a.vr(n) for n in outputs]) == b.slave.getReal([b.vr(n) for n in outputs])
    for inst in (a, b):
        _end(inst)


@pytest.mark.parametrize("name", list(HOSTILE_BLOBS))
def test_hostile_blobs_of_the_python_state_tests_are_refused(native, name):
    """Every hostile blob of test_hostile_state, twice: fmi2Error, one line, the instance unchanged."""
    blob, _ = HOSTILE_BLOBS[name]
    inst = _stepped(native)
    before = _state(inst)
    for _ in range(2):
        refused(_restore, inst, blob, status="error")
        message = inst.last_message()
        assert message.startswith("FMU state refused: not a valid serialized state (") and len(message) < 300
        assert f"{len(blob)} bytes, not the {len(before)} bytes of a {native.model_identifier} state" in message
    assert _state(inst) == before
    inst.slave.doStep(3e-3, 1e-3)
    _end(inst)


def test_every_single_byte_change_is_refused(native):
    """Each byte of a valid state flipped in turn, the state truncated and extended: all refused (the
    CRC-32 sees every single-byte change), never a crash, the instance unchanged."""
    inst = _stepped(native)
    before = _state(inst)
    for i in range(len(before)):
        bad = bytearray(before)
        bad[i] ^= 0x5A
        with pytest.raises(FMICallException):
            _restore(inst, bytes(bad))
        assert "FMU state refused: not a valid serialized state" in inst.last_message()
    for bad in (before[:-1], before + b"\0", b""):
        with pytest.raises(FMICallException):
            _restore(inst, bad)
    assert _state(inst) == before
    _end(inst)


def test_another_models_state_is_refused(native_plant_file, native_controller_file):
    plant, controller = _stepped(native_plant_file, "p"), _stepped(native_controller_file, "c")
    blob = _state(controller)
    fields = decode(blob, 5)
    fields.update(n=len(native_plant_file.variables), values=fields["values"][:16], pending=fields["pending"][:16],
                  state=fields["state"][:4])
    fields["size"] = len(encode(fields))
    refused(_restore, plant, encode(fields), status="error")  # the plant's layout, the controller's tag
    assert "not a BallScrewPlant state (model tag" in plant.last_message()
    refused(_restore, plant, blob, status="error")
    for inst in (plant, controller):
        _end(inst)


def _plant_changes(vr):
    return [
        (lambda f: f.update(version=2), "format version 2 with 16 variables, not version 1 with 16"),
        (lambda f: f.update(magic=b"JSON"), 'no state magic "BSST"'),
        (lambda f: f.update(phase=7), "_phase = 7 is not one of 0..3"),
        (lambda f: f.update(time=math.inf), "_time = inf is not a finite number"),
        (lambda f: f["state"].__setitem__(3, 5.0), "mode = 5.0 is not one of -1, 0, 1"),
        (lambda f: f["state"].__setitem__(2, 1.0), "|p| = 1.0 exceeds theta0 = 1e-07"),
        (lambda f: f["state"].__setitem__(1, math.nan), "omega = nan is not finite (must be a finite number)"),
        (lambda f: f["values"].__setitem__(vr["J"], -1.0), "J = -1.0 is out of range (must be > 0)"),
        (lambda f: f["values"].__setitem__(vr["lead"], 0.0), "lead = 0.0 is out of range (must be > 0)"),
        (lambda f: f.update(n_pending=1, pending=[(vr["J"], 1.0)] + f["pending"][1:]),
         "_pending sets J = 1.0, but J is a fixed parameter and cannot be set after initialization"),
        (lambda f: f.update(n_pending=1, pending=[(vr["theta"], 1.0)] + f["pending"][1:]),
         "_pending sets value reference 1, which is not a parameter of BallScrewPlant"),
        (lambda f: f.update(n_pending=1, pending=[(99, 1.0)] + f["pending"][1:]),
         "_pending sets value reference 99, which is not a parameter of BallScrewPlant"),
        (lambda f: f.update(n_pending=17), "17 pending values, more than the 16 variables"),
        (lambda f: f.update(pending=[(0, 0.0)] * 15 + [(3, 0.0)]), "an unused pending slot (15) is not zero"),
        (lambda f: f.update(phase=0, n_pending=1, pending=[(vr["B"], 1.0)] + f["pending"][1:]),
         "_pending holds 1 values in phase instantiated: parameters are deferred only after initialization"),
        (lambda f: f["values"].__setitem__(vr["Kr"], 1e300), "stick-mode rate (B+Br)/J + sqrt(Kr*(1+A)/J) = "),
    ]


@pytest.mark.parametrize("case", range(16))
def test_crafted_plant_state_refused_and_not_applied(native_plant_file, case):
    """A state with a correct checksum and contents fmi2Set* or the model refuses (each also carries a
    valid new theta and Kr): fmi2Error naming the field, value and limit; nothing of it applied."""
    inst = _stepped(native_plant_file)
    inst.slave.setReal([inst.vr("torque")], [1e-7])
    before = _state(inst)
    vr = {name: v.valueReference for name, v in native_plant_file.variables.items()}
    change, needle = _plant_changes(vr)[case]
    fields = decode(before, 4)
    fields["state"][0] += 1e-3
    fields["values"][vr["Kr"]] = 3.2
    change(fields)
    refused(_restore, inst, encode(fields), status="error")
    message = inst.last_message()
    assert message.startswith("FMU state refused: ") and needle in message, message
    assert _state(inst) == before and inst.slave.getReal([vr["Kr"]]) == [1.6]
    inst.slave.doStep(3e-3, 1e-3)
    _end(inst)


@pytest.mark.parametrize("variable,value,needle", [
    ("Kc", math.nan, "Kc = nan is not finite"), ("lead", 0.0, "lead = 0.0 is out of range"),
    ("trajectory", 9.0, "trajectory = 9 is out of range"), ("mode", 1.5, "mode = 1.5 is not an Integer"),
    ("w_from_model", 0.5, "w_from_model = 0.5 is not a Boolean"),
    ("time_scale", -1.0, "time_scale = -1.0 is out of range"), ("w3", math.inf, "w3 = inf is not finite"),
    ("blend", 0.75, "blend = 0.75 is out of range (must be < rise_time/2 = 0.5)"),
])
def test_crafted_controller_state_refused_and_not_applied(native_controller_file, variable, value, needle):
    inst = initialized(native_controller_file, "catomic", amplitude=400e-9)
    for k in range(3):
        inst.slave.setReal([inst.vr("theta")], [1e-6 * k])
        inst.slave.doStep(k * 1e-3, 1e-3)
    before = _state(inst)
    names = ("torque", "theta_ref", "w0", "w3")
    outputs = inst.slave.getReal([inst.vr(n) for n in names])
    fields = decode(before, 5)
    fields["state"] = [1.0, 1.0, 2.0, 3.0, 4.0]
    if variable.startswith("w") and variable[1:].isdigit():
        fields["state"][1 + int(variable[1:])] = value
    else:
        fields["values"][inst.vr(variable)] = value
    refused(_restore, inst, encode(fields), status="error")
    message = inst.last_message()
    assert message.startswith("FMU state refused: ") and needle in message, message
    assert _state(inst) == before and inst.slave.getReal([inst.vr(n) for n in names]) == outputs
    inst.slave.doStep(3e-3, 1e-3)
    _end(inst)


def test_in_memory_state_before_a_reset_is_refused_serialized_one_restores(native):
    """fmi2Reset starts a new instance (as pythonfmu's reset does): its older in-memory states are
    refused; the serialized form of the same state restores."""
    inst = _stepped(native)
    state = inst.slave.getFMUstate()
    blob = bytes(inst.slave.serializeFMUstate(state))
    inst.slave.reset()
    refused(inst.slave.setFMUstate, state, status="error")
    assert "before fmi2Reset" in inst.last_message()
    _restore(inst, blob)
    assert _state(inst) == blob
    inst.slave.doStep(3e-3, 1e-3)
    inst.slave.freeFMUstate(state)
    _end(inst)
