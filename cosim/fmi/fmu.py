"""An FMU file read and extracted once, and instances of it with their log captured.

All instances of one :class:`FmuFile` share one extraction (and so one copy of the binary and the
bundled Python code): loading the same FMU from separate extractions in one process is what corrupts
pythonfmu's heap at exit, and it costs time for nothing.

The extraction (a ``bscosim_fmu_*`` folder in the temporary folder) is removed by :meth:`FmuFile.close`,
or else when the :class:`FmuFile` is garbage-collected or the process exits (``weakref.finalize``):
without that, every run, test and sweep worker left about 0.8 MB per extraction behind. Removing it
while an instance is still live is harmless on Linux (the loaded binary stays mapped, the bundled
Python code is already imported).

An FMU is an archive from anywhere: before anything is read from it, its central directory must
list at most :data:`MAX_ENTRIES` entries of at most :data:`MAX_UNCOMPRESSED` bytes in all (a 0.55 MB
zip can unpack to 300 MB, and one of 20,000 entries took 22 s to extract; our FMUs have 30 entries,
0.73 MB). Python's ``zipfile`` writes no more than each entry's declared size (a lying size fails its
CRC check) and only inside the extraction folder (``..`` and leading ``/`` are stripped, no links
are created); fmpy's ``extract`` also refuses absolute and drive paths. The ModelStructure's indices
are checked before fmpy resolves them (:func:`check_model_structure`). An instance whose binary is
missing or does not load, or whose ``fmi2Instantiate`` returns NULL (the library then stays loaded:
unloading an embedded interpreter is what pythonfmu does not survive), is refused naming the archive
entry and the FMU's last log message, and fmpy's change of the working folder is undone. Every
refusal is one ``FmuError`` line.
"""
from __future__ import annotations

import ast
import itertools
import os
import re
import shutil
import tempfile
import weakref
import zipfile
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription, ScalarVariable

from .errors import FmuError, status_name

MAX_ENTRIES = 10_000  # entries of an FMU archive
MAX_UNCOMPRESSED = 2**30  # 1 GiB: the sum of the entries' uncompressed sizes


@dataclass(frozen=True)
class LogRecord:
    instance: str
    status: str
    category: str
    message: str


class FmuFile:
    """``path`` read (modelDescription) and extracted once; ``instantiate`` makes instances."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise FmuError(f"FMU file {str(self.path)!r} is a folder, not an FMU file (a zip archive)")
        if not self.path.is_file():
            raise FmuError(f"FMU file {str(self.path)!r} does not exist")
        check_archive(self.path)
        check_model_structure(self.path)
        try:
            self.model_description: ModelDescription = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises plain Exceptions for bad archives and XML (its schema
            # validation lists every problem on its own line: the first ones, on one line)
            raise FmuError(f"{self.path}: not a valid FMU ({_shortened(one_line(str(exc)))})") from None
        if self.model_description.coSimulation is None:
            raise FmuError(f"{self.path}: not a Co-Simulation FMU")
        self.model_identifier = self.model_description.coSimulation.modelIdentifier
        self.guid = self.model_description.guid
        self.variables: dict[str, ScalarVariable] = {v.name: v for v in self.model_description.modelVariables}
        self.unzip_dir = Path(tempfile.mkdtemp(prefix="bscosim_fmu_"))
        self._remove_extraction = weakref.finalize(self, shutil.rmtree, self.unzip_dir, ignore_errors=True)
        try:
            extract(str(self.path), unzipdir=str(self.unzip_dir))
        except Exception as exc:  # fmpy raises plain Exceptions for illegal paths, zipfile its own
            self.close()
            raise FmuError(f"{self.path}: cannot be extracted ({one_line(str(exc))})") from None
        except BaseException:
            self.close()
            raise

    def variable(self, name: str) -> ScalarVariable:
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.model_identifier} has no variable {name!r} "
                           f"(known: {', '.join(self.variables)})") from None

    def instantiate(self, instance_name: str, logging_on: bool = True) -> "Instance":
        return Instance(self, instance_name, logging_on)

    def close(self) -> None:
        """Remove the extraction (once; later calls do nothing); call after every instance is freed."""
        self._remove_extraction()

    def __enter__(self) -> "FmuFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_archive(path: Path, kind: str = "FMU", where: str | None = None) -> None:
    """``FmuError`` unless ``path`` is a zip archive whose central directory lists at most
    :data:`MAX_ENTRIES` entries and :data:`MAX_UNCOMPRESSED` bytes uncompressed (read before extracting;
    ``kind`` names what it should be: an FMU, or the SSP of :mod:`.ssp_reader`; the message starts with
    ``where``, by default the path: an FMU extracted from an SSP is named by its archive entry)."""
    where = str(path) if where is None else where
    try:
        with zipfile.ZipFile(path) as archive:
            entries = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise FmuError(f"{where}: not a valid {kind} ({exc})") from None
    if len(entries) > MAX_ENTRIES:
        raise FmuError(f"{where}: the archive has {len(entries)} entries (must be at most {MAX_ENTRIES})")
    size = sum(e.file_size for e in entries)
    if size > MAX_UNCOMPRESSED:
        raise FmuError(f"{where}: the archive unpacks to {size} bytes (must be at most {MAX_UNCOMPRESSED}, 1 GiB)")


def check_model_structure(path: Path) -> None:
    """``FmuError`` unless every ``index`` and ``dependencies`` entry of the ModelStructure's
    ``Unknown`` elements is a variable index, an integer from 1 to the number of ScalarVariables.
    fmpy resolves ``i`` to ``modelVariables[i - 1]`` unchecked: 0 became the last variable, silently,
    and 99 of 4 variables "not a valid FMU (list index out of range)", naming neither. What the
    indices point to is checked where it matters (:func:`.dependencies.feedthrough`). A
    modelDescription that cannot be parsed is left to fmpy's reader, which names the problem."""
    from lxml import etree

    try:
        with zipfile.ZipFile(path) as archive:
            root = etree.fromstring(archive.read("modelDescription.xml"),
                                    etree.XMLParser(resolve_entities=False, no_network=True))
    except (KeyError, zipfile.BadZipFile, etree.XMLSyntaxError):  # no modelDescription, a bad CRC, not XML
        return
    count = len(root.findall("ModelVariables/ScalarVariable"))
    for unknown in root.iterfind("ModelStructure/*/Unknown"):
        for attribute in ("index", "dependencies"):
            for text in (unknown.get(attribute) or "").split():
                if not (text.isdecimal() and 1 <= int(text) <= count):
                    raise FmuError(f"{path}: ModelStructure/{unknown.getparent().tag}: Unknown index="
                                   f"{unknown.get('index')!r}: {attribute} {text!r} is not a variable index (must "
                                   f"be an integer from 1 to {count}, the number of ScalarVariables)")


class FMU2FreeGuard(FMU2Slave):
    """fmpy's ``FMU2Slave``, refusing every call after ``fmi2FreeInstance``: fmpy would call into the
    freed instance and the unloaded library (a second ``freeInstance`` aborts the process with a double
    free, any other call segfaults). Every fmpy call goes through ``_call``; ``freeInstance`` is idempotent.
    The name starts with ``FMU2``: fmpy picks the FMI version of the functions it loads from it."""

    freed = False

    def _call(self, fname: str, *args):
        if self.freed:
            raise FmuError(f"{self.instanceName}: {fname} called after the instance was freed (fmi2FreeInstance)")
        return super()._call(fname, *args)

    def freeInstance(self) -> None:
        if not self.freed:
            try:
                super().freeInstance()  # fmi2FreeInstance, then the library is unloaded
            finally:
                self.freed = True


@dataclass
class Instance:
    """One instantiated FMU (``slave``, an fmpy ``FMU2Slave``) with the messages it logged."""

    fmu: FmuFile
    name: str
    logging_on: bool = True
    log: list[LogRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._env = next(_ENV_IDS)
        _LOG_TARGETS[self._env] = self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks.componentEnvironment = self._env
        addLoggerProxy(byref(self._callbacks))  # formats printf-style messages, then calls _LOGGER
        where = f"{self.fmu.path}: instance {self.name!r}"
        cwd = os.getcwd()
        try:
            self.slave = FMU2FreeGuard(guid=self.fmu.guid, unzipDirectory=str(self.fmu.unzip_dir),
                                       modelIdentifier=self.fmu.model_identifier, instanceName=self.name)
        except Exception as exc:  # fmpy raises plain Exceptions: no binary for this platform, one that does not load
            _LOG_TARGETS.pop(self._env, None)
            reason = one_line(str(exc)).replace(f"{self.fmu.unzip_dir}{os.sep}", "")  # the entry, not the extraction
            raise FmuError(f"{where}: cannot load the FMU's binary ({_shortened(reason)})") from None
        finally:
            os.chdir(cwd)  # fmpy changes to the binary's folder to load it and stays there when loading fails
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=self.logging_on)
        except Exception:  # fmpy: "Failed to instantiate model", fmi2Instantiate returned NULL
            _LOG_TARGETS.pop(self._env, None)
            logged = f": {_shortened(self.last_message())}" if self.log else " (the FMU logged nothing)"
            raise FmuError(f"{where}: fmi2Instantiate failed (returned NULL){logged}") from None

    def vr(self, name: str) -> int:
        return self.fmu.variable(name).valueReference

    def last_message(self) -> str:
        """The last logged message on one line (pythonfmu's exception wrapper removed)."""
        return one_line(self.log[-1].message) if self.log else ""

    def free(self) -> None:
        """fmi2FreeInstance (once: later calls do nothing; any FMI call afterwards raises ``FmuError``)."""
        self.slave.freeInstance()
        _LOG_TARGETS.pop(self._env, None)


def _dispatch(env, instance_name: bytes | None, status: int, category: bytes | None, message: bytes | None) -> None:
    """The one logger of the process. fmpy's printf proxy keeps a single global target, so messages
    of every instance arrive here and are routed by their componentEnvironment."""
    target = _LOG_TARGETS.get(env or 0)
    if target is not None:
        target.log.append(LogRecord(_text(instance_name),
                                    status_name(status),
                                    _text(category), _text(message)))


_ENV_IDS = itertools.count(1)
_LOG_TARGETS: "weakref.WeakValueDictionary[int, Instance]" = weakref.WeakValueDictionary()
_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)  # kept for the life of the process

_PYTHONFMU_FATAL = re.compile(r"^Fatal py exception encountered: \[[^\]]*\][^\n]*\n(\w+)\((.*)\)$", re.S)


def _shortened(message: str, limit: int = 300) -> str:
    return message if len(message) <= limit else message[:limit - 3] + "..."


def one_line(message: str) -> str:
    """``Fatal py exception encountered: [call] ...\nValueError('text')`` becomes ``text``."""
    match = _PYTHONFMU_FATAL.match(message.strip())
    if match:
        try:
            message = str(ast.literal_eval(match.group(2)))
        except (ValueError, SyntaxError):
            message = f"{match.group(1)}: {match.group(2)}"
    return " ".join(message.split())


def _text(raw: bytes | None) -> str:
    return "" if raw is None else raw.decode(errors="replace")
