"""The C core of the native FMUs (``fmu_build/native/core``) as a shared library driven through ctypes,
built once per session by the ``native_core`` fixture (tests/conftest.py) with the build's flags.

Mirrors of the core's plain structs (``core.h``); the stepper object ``bs_plant`` and the profile are
opaque buffers of :data:`OPAQUE_BYTES`, far above their size (the plant is 47 doubles, the profile 35).
"""
from __future__ import annotations

import ctypes
import zipfile
from pathlib import Path

from ballscrew_cosim.fmu_build.native_build import NATIVE, compile_library
from ballscrew_cosim.model.control import Reference
from ballscrew_cosim.model.params import PlantParams
from ballscrew_cosim.model.plant import Mode, PlantState

CORE_SOURCES = ("linear.c", "plant.c", "control.c", "checks.c")
OPAQUE_BYTES = 4096
_double = ctypes.c_double


class CPlantParams(ctypes.Structure):
    _fields_ = [(name, _double) for name in ("J", "B", "Br", "Kr", "theta0", "A", "lead")]


class CPlantState(ctypes.Structure):
    _fields_ = [("theta", _double), ("omega", _double), ("p", _double), ("mode", ctypes.c_int)]


class CReference(ctypes.Structure):
    _fields_ = [("theta", _double), ("dtheta", _double), ("ddtheta", _double)]


class CControllerParams(ctypes.Structure):
    _fields_ = [("mode", ctypes.c_int), ("Kc", _double), ("tau", _double), ("gamma", _double * 4), ("v_c", _double)]


class CControllerState(ctypes.Structure):
    _fields_ = [("integral", _double), ("psi", _double * 4)]


def build_core(out_dir: Path) -> Path:
    """``out_dir/libballscrew_core.so`` from the core's sources, with the FMUs' compiler flags (and its
    functions exported, which the FMUs hide)."""
    core = NATIVE / "core"
    target = Path(out_dir) / "libballscrew_core.so"
    compile_library(core, target, list(CORE_SOURCES), extra=("-fvisibility=default",))  # the core's functions
    return target


class Core:
    """The library's functions with their C signatures."""

    def __init__(self, path: Path) -> None:
        lib = self.lib = ctypes.CDLL(str(path))
        lib.bs_plant_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(CPlantParams)]
        lib.bs_plant_advance.argtypes = [ctypes.c_void_p, ctypes.POINTER(CPlantState), _double, _double]
        lib.bs_plant_settle.argtypes = [ctypes.c_void_p, CPlantState, _double]
        lib.bs_plant_settle.restype = CPlantState
        lib.bs_plant_friction_torque.argtypes = [ctypes.c_void_p, ctypes.POINTER(CPlantState)]
        lib.bs_plant_friction_torque.restype = _double
        lib.bs_repr.argtypes = [_double, ctypes.c_char_p]
        lib.bs_repr.restype = ctypes.c_char_p
        why = [ctypes.c_char_p, ctypes.c_ulong]
        lib.bs_check_plant_value.argtypes = [ctypes.c_char_p, _double, *why]
        lib.bs_check_plant_model.argtypes = [ctypes.POINTER(CPlantParams), *why]
        lib.bs_make_profile.argtypes = [ctypes.c_void_p, ctypes.c_int, _double, _double, _double, _double, *why]
        lib.bs_profile_evaluate.argtypes = [ctypes.c_void_p, _double, *(ctypes.POINTER(_double),) * 3]
        lib.bs_controller_torque.argtypes = [ctypes.POINTER(CControllerParams), ctypes.POINTER(CControllerState),
                                             CReference, _double]
        lib.bs_controller_torque.restype = _double
        lib.bs_controller_advance.argtypes = [ctypes.POINTER(CControllerParams), ctypes.POINTER(CControllerState),
                                              CReference, _double, _double]

    def repr(self, x: float) -> str:
        buffer = ctypes.create_string_buffer(32)
        return self.lib.bs_repr(x, buffer).decode()

    def check(self, function, *args) -> str | None:
        """The message of a check function, or ``None`` if the value passes."""
        why = ctypes.create_string_buffer(512)
        return why.value.decode() if function(*args, why, len(why)) else None


def c_params(P: PlantParams) -> CPlantParams:
    return CPlantParams(*P.as_dict().values())


class CPlant:
    """``model.plant.Plant``'s interface on the C stepper."""

    def __init__(self, core: Core, P: PlantParams) -> None:
        self.core, self.buffer = core, ctypes.create_string_buffer(OPAQUE_BYTES)
        core.lib.bs_plant_init(self.buffer, ctypes.byref(c_params(P)))

    def advance(self, state: PlantState, torque: float, h: float) -> PlantState:
        c = CPlantState(state.theta, state.omega, state.p, int(state.mode))
        assert self.core.lib.bs_plant_advance(self.buffer, ctypes.byref(c), torque, h) == 0
        return PlantState(c.theta, c.omega, c.p, Mode(c.mode))

    def settle(self, state: PlantState, torque: float) -> PlantState:
        c = self.core.lib.bs_plant_settle(self.buffer, CPlantState(state.theta, state.omega, state.p,
                                                                   int(state.mode)), torque)
        return PlantState(c.theta, c.omega, c.p, Mode(c.mode))

    def friction_torque(self, state: PlantState) -> float:
        c = CPlantState(state.theta, state.omega, state.p, int(state.mode))
        return self.core.lib.bs_plant_friction_torque(self.buffer, ctypes.byref(c))


class CProfile:
    """A reference move of ``model.trajectories.make_profile``'s parameters on the C profile."""

    def __init__(self, core: Core, kind: int, amplitude: float, time_scale: float, blend: float,
                 t_start: float) -> None:
        self.core, self.buffer = core, ctypes.create_string_buffer(OPAQUE_BYTES)
        self.error = core.check(core.lib.bs_make_profile, self.buffer, kind, amplitude, time_scale, blend, t_start)

    def evaluate(self, t: float) -> tuple[float, float, float]:
        out = [_double() for _ in range(3)]
        self.core.lib.bs_profile_evaluate(self.buffer, t, *(ctypes.byref(o) for o in out))
        return out[0].value, out[1].value, out[2].value


def c_reference(ref: Reference) -> CReference:
    return CReference(ref.theta, ref.dtheta, ref.ddtheta)


def unpacked_sources(fmu: Path, folder: Path) -> dict[str, bytes]:
    """The ``sources/`` of the native FMU ``fmu`` extracted into ``folder`` (as ``folder/sources``), and
    every entry of the archive by name, for :func:`repacked`."""
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            if name.startswith("sources/"):
                z.extract(name, folder)
        return {info.filename: z.read(info) for info in z.infolist()}


def repacked(entries: dict[str, bytes], identifier: str, library: Path, fmu: Path) -> Path:
    """The archive of ``entries`` written to ``fmu`` with ``library`` as its
    ``binaries/linux64/<identifier>.so``, which ``entries`` must have."""
    binary = f"binaries/linux64/{identifier}.so"
    assert binary in entries, sorted(entries)
    with zipfile.ZipFile(fmu, "w") as z:
        for name, data in {**entries, binary: library.read_bytes()}.items():
            z.writestr(name, data)
    return fmu
