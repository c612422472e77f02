"""Build the native FMUs (``native/BallScrewPlant.fmu``, ``native/BallScrewController.fmu``): the plant and
the controller in C (``fmu_build/native/``), with the modelDescription of the pythonfmu FMUs.

One variable table for both kinds: the slaves' ``VARIABLES`` (``slaves/plant.py``, ``slaves/controller.py``)
give the C table (``variables.h``/``variables.c``, generated here: value reference = position, as
pythonfmu registers them) and, through the slave's own ``to_xml`` (units, ModelStructure), the
modelDescription; only the attributes of the implementation differ (no execution tool, FMU state
provided, ``SourceFiles``).

Each archive holds ``binaries/linux64/<id>.so``, compiled by the system ``cc`` with :data:`CFLAGS`
(C99, warnings as errors, no fast-math, no contraction of multiply-adds: the arithmetic of the Python
reference) and linked against libm only, and ``sources/`` (every C file and header, the FMI 2.0 headers
fmpy ships, the generated table and ``buildDescription.xml``): ``cc -shared -fPIC sources/*.c -lm``
builds it on any platform. The archive is reproducible: sorted entries, fixed timestamps, a GUID derived
from the sources. The native folder is an FMU folder like ``dist/``: the two FMUs, the SSP of the pair
and its own ``manifest.json`` (written by ``build.build_all``), which the runtime's manifest check
reads unchanged.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy

from ..model.system import PROJECT
from .slaves.slave import ModelSlave
from .slaves.variables import Var

NATIVE = Path(__file__).resolve().parent / "native"
FOLDER = "native"  # the native FMUs' folder in the build's output
CC = os.environ.get("CC", "cc")  # the system C compiler, or $CC
#: ``-fvisibility=hidden``: the binary exports the fmi2 functions only (FMI2_Export), so that two native FMUs
#: in one process never bind each other's model functions (a host loading with RTLD_GLOBAL would).
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fno-fast-math", "-ffp-contract=off", "-fPIC",
          "-fvisibility=hidden")
COMPILE_TIMEOUT = 300  # s
ZIP_TIME = (1980, 1, 1, 0, 0, 0)
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
CORE = ("core/core.h", "core/linear.c", "core/plant.c", "core/control.c", "core/checks.c")
FRAMEWORK = ("framework/framework.h", "framework/framework.c", "framework/state_format.h",
             "framework/state_format.c")
_TYPES = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Boolean": "TYPE_BOOLEAN"}
_CAUSALITIES = {"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT"}


class BuildError(RuntimeError):
    """A native FMU that does not compile (the compiler's output in the message)."""


@dataclass(frozen=True)
class NativeSpec:
    """One native FMU: its model identifier, its model folder in ``native/`` and its slave class;
    ``framework``: built on ``core/`` and ``framework/`` (false: a standalone ``model.c``, the benchmark's
    passthrough, with no FMU state)."""

    model_identifier: str
    folder: str
    slave_module: str
    slave_class: str
    framework: bool = True

    def slave(self) -> type[ModelSlave]:
        from importlib import import_module

        module = import_module(f"{__package__}.slaves.{self.slave_module}")
        slave: type[ModelSlave] = getattr(module, self.slave_class)
        return slave

    def variables(self) -> tuple[Var, ...]:
        """The slave's variable table (a standalone slave's variables as pythonfmu registers them, Real,
        start 0)."""
        if self.framework:
            return self.slave().VARIABLES
        from pythonfmu import Real

        registered = self.slave()(instance_name="variables").vars.values()
        return tuple(Var(v.name, Real, v.causality.name, v.variability.name, 0.0, v.description or "")
                     for v in registered)

    def sources(self) -> dict[str, bytes]:
        """The hand-written C files of this FMU: archive name in ``sources/`` -> content."""
        shared = (*CORE, *FRAMEWORK, f"{self.folder}/model.h") if self.framework else ()
        names = (*shared, f"{self.folder}/model.c")
        return {Path(name).name: (NATIVE / name).read_bytes() for name in names}


NATIVE_FMUS: dict[str, NativeSpec] = {
    "plant": NativeSpec("BallScrewPlant", "plant", "plant", "BallScrewPlantSlave"),
    "controller": NativeSpec("BallScrewController", "controller", "controller", "BallScrewControllerSlave"),
}
#: The benchmark's native floor, ``y = u`` (built on demand: ``native-passthrough`` of the build's command line).
NATIVE_PASSTHROUGH = NativeSpec("Passthrough", "passthrough", "passthrough", "PassthroughSlave", framework=False)


def fmi_headers() -> Path:
    """The FMI 2.0 headers fmpy ships."""
    return Path(fmpy.__file__).resolve().parent / "c-code"


def _c_double(value: float | int | bool) -> str:
    return repr(float(value))


def variable_table(spec: NativeSpec, variables: tuple[Var, ...], guid: str) -> dict[str, bytes]:
    """``variables.h`` and ``variables.c`` of the slave's table (value reference = position); without the
    framework, ``variables.h`` alone, without the table (its ``Variable`` type is the framework's)."""
    banner = f"/* Generated by fmu_build/native_build.py from the {spec.slave_class} variable table. */\n"
    header = (banner + f'#define MODEL_IDENTIFIER "{spec.model_identifier}"\n#define MODEL_GUID "{guid}"\n'
              f"#define NUMBER_OF_VARIABLES {len(variables)}\nenum {{\n"
              + "".join(f"    VR_{v.name} = {i},\n" for i, v in enumerate(variables))
              + "};\n" + ("extern const Variable VARIABLES[NUMBER_OF_VARIABLES];\n" if spec.framework else ""))
    if not spec.framework:
        return {"variables.h": header.encode()}
    rows = "".join(f'    {{"{v.name}", {_TYPES[v.type.__name__]}, {_CAUSALITIES[v.causality]}, '
                   f'{int(v.variability == "tunable")}, {_c_double(v.start)}}},\n' for v in variables)
    source = banner + '#include "framework.h"\n\nconst Variable VARIABLES[NUMBER_OF_VARIABLES] = {\n' + rows + "};\n"
    return {"variables.h": header.encode(), "variables.c": source.encode()}


def fingerprint(spec: NativeSpec, variables: tuple[Var, ...]) -> str:
    """SHA-256 over the C sources and the variable table (what the binary is made of)."""
    digest = hashlib.sha256(" ".join(CFLAGS).encode())
    for name, data in sorted(spec.sources().items()):
        digest.update(f"\0{name}\0{len(data)}\0".encode())
        digest.update(data)
    digest.update(repr([(v.name, v.type.__name__, v.causality, v.variability, v.start) for v in variables]).encode())
    return digest.hexdigest()


def build_description(spec: NativeSpec, c_files: list[str]) -> bytes:
    """``sources/buildDescription.xml`` (the FMI 3.0 build description, which FMI 2.0 tools read too)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=spec.model_identifier,
                           description="cc -std=c99 -shared -fPIC -ffp-contract=off *.c -lm")
    files = ET.SubElement(config, "SourceFileSet", language="C99", compiler="cc",
                          compilerOptions="-std=c99 -O2 -fno-fast-math -ffp-contract=off -fvisibility=hidden")
    for name in c_files:
        ET.SubElement(files, "SourceFile", name=name)
    ET.SubElement(files, "IncludeDirectory", name=".")
    ET.SubElement(config, "Library", name="m")
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root) + b"\n"


def model_description(spec: NativeSpec, guid: str, version: str, c_files: list[str]) -> bytes:
    """The pythonfmu slave's modelDescription (the same table through the same ``to_xml``) with the
    attributes of the native implementation."""
    slave = spec.slave()(instance_name="modelDescription")
    root = slave.to_xml()
    root.set("modelName", spec.model_identifier)
    root.set("guid", guid)
    root.set("generationTool", f"{PROJECT} {version} fmu_build.native_build")
    root.attrib.pop("generationDateAndTime", None)  # reproducible archives
    cs = root.find("CoSimulation")
    if cs is None:
        raise BuildError(f"{spec.slave_class}.to_xml() wrote no CoSimulation element")
    states = "true" if spec.framework else "false"
    cs.attrib.update({"modelIdentifier": spec.model_identifier, "needsExecutionTool": "false",
                      "canGetAndSetFMUstate": states, "canSerializeFMUstate": states,
                      "canNotUseMemoryManagementFunctions": "false", "canBeInstantiatedOnlyOncePerProcess": "false"})
    for child in list(cs):
        cs.remove(child)
    files = ET.SubElement(cs, "SourceFiles")
    for name in c_files:
        ET.SubElement(files, "File", name=name)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root) + b"\n"


def compile_library(source_dir: Path, target: Path, c_files: list[str], extra: tuple[str, ...] = (),
                    cc: str = CC) -> None:
    """``cc -shared`` of ``c_files`` in ``source_dir`` into ``target`` (``BuildError`` with the output)."""
    cmd = [cc, *CFLAGS, *extra, "-shared", f"-I{source_dir}", "-o", str(target),
           *(str(source_dir / name) for name in c_files), "-lm"]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT)
    except FileNotFoundError as error:
        raise BuildError(f"no C compiler {cc!r} on PATH ({error})") from error
    if run.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} exited {run.returncode}:\n{run.stderr}")


def sources_of(spec: NativeSpec, guid: str) -> dict[str, bytes]:
    """Every file of ``sources/``: the C files, the generated table and the FMI headers (not the build
    description, which lists them)."""
    files = {**spec.sources(), **variable_table(spec, spec.variables(), guid)}
    files.update({name: (fmi_headers() / name).read_bytes() for name in FMI_HEADERS})
    return files


def build_native_fmu(spec: NativeSpec, out_dir: Path, version: str) -> tuple[Path, dict[str, str]]:
    """``out_dir/<model_identifier>.fmu`` (``out_dir`` is a stage: written in place) and its manifest entry."""
    variables = spec.variables()
    source_fingerprint = fingerprint(spec, variables)
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"{PROJECT}/native/{spec.model_identifier}/{version}/"
                                              f"{source_fingerprint}"))
    files = sources_of(spec, guid)
    c_files = sorted(name for name in files if name.endswith(".c"))
    members = {f"sources/{name}": data for name, data in files.items()}
    members["sources/buildDescription.xml"] = build_description(spec, c_files)
    members["modelDescription.xml"] = model_description(spec, guid, version, c_files)
    with tempfile.TemporaryDirectory(prefix="native_build_") as tmp:
        stage = Path(tmp)
        for name, data in files.items():
            (stage / name).write_bytes(data)
        library = stage / f"{spec.model_identifier}.so"
        compile_library(stage, library, c_files)
        members[f"binaries/linux64/{library.name}"] = library.read_bytes()
    target = Path(out_dir) / f"{spec.model_identifier}.fmu"
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(members):
            info = zipfile.ZipInfo(name, ZIP_TIME)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, members[name])
    entry = {"file": target.name, "model_identifier": spec.model_identifier, "guid": guid,
             "fingerprint": source_fingerprint, "sha256": hashlib.sha256(target.read_bytes()).hexdigest()}
    return target, entry


def build_native(stage: Path, version: str) -> tuple[list[Path], dict[str, dict[str, str]]]:
    """Both native FMUs and the SSP of the pair in ``stage/native/``; the staged files and the entries of
    that folder's manifest (``plant``, ``controller``: the native folder is an FMU folder like ``dist/``,
    which the runtime's manifest check reads unchanged)."""
    from .ssp import write_ssp

    folder = Path(stage) / FOLDER
    folder.mkdir(exist_ok=True)
    built = {name: build_native_fmu(spec, folder, version) for name, spec in NATIVE_FMUS.items()}
    ssp = write_ssp(folder, built["plant"][0], built["controller"][0])
    return [built["plant"][0], built["controller"][0], ssp], {name: entry for name, (_, entry) in built.items()}

