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

Threads: what fmpy does to the process (loading a binary, its logger proxy, lxml's schema
validation, pythonfmu's imports) happens under one lock, :data:`FMPY_LOCK`; the FMI calls of separate
instances run concurrently. On POSIX fmpy's loader no longer changes the process's working folder
(:class:`_KeepWorkingFolder`): while a binary loaded, the relative paths of every other thread broke.

A system's files are opened by :func:`open_files`: at most :data:`MAX_COMPONENTS`, one extraction per
distinct file, at most :data:`MAX_EXTRACTED` bytes extracted in all. The extraction folders are
registered with :func:`.interrupt.temporary_folder`, so a second Ctrl-C or SIGTERM removes them too.
"""
from __future__ import annotations

import ast
import itertools
import os
import re
import sys
import threading
import weakref
import zipfile
from collections.abc import Mapping
from contextlib import ExitStack
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import fmpy.fmi1
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription, ScalarVariable

from .errors import FmuError, status_name
from .interrupt import remove_folder, temporary_folder

MAX_ENTRIES = 10_000  # entries of an FMU archive
MAX_UNCOMPRESSED = 2**30  # 1 GiB: the sum of the entries' uncompressed sizes
#: Held around everything fmpy does to the process: reading a modelDescription (lxml's schema
#: validation), extracting, loading a binary (fmpy changes the working folder to the binary's and
#: back), its printf logger proxy (one C global), fmi2Instantiate (pythonfmu imports the FMU's Python
#: code, editing ``sys.path``) and unloading. Six threads calling ``simulate_system`` without it left
#: the process in a deleted extraction folder. Re-entrant: :class:`FmuFile` holds it while it reads.
FMPY_LOCK = threading.RLock()
#: Characters of an FMU's logged message in a refusal (ours are below 700).
MAX_MESSAGE = 1000
#: Components of one system (ours have 2): 100,000 made 19,687 extractions, 4.6 GB, in 120 s.
MAX_COMPONENTS = 1000
#: [B] The extractions of one system together (:func:`open_files`; one FMU: :data:`MAX_UNCOMPRESSED`).
MAX_EXTRACTED = 4 * 2**30


class _KeepWorkingFolder:
    """``os`` as fmpy's binary loader (``fmpy.fmi1._FMU.__init__``) sees it on POSIX: ``chdir`` does
    nothing, everything else is ``os``. fmpy changes to the binary's folder to load it because Windows
    resolves a DLL's dependencies there; ``dlopen`` does not (it follows the binary's RPATH), and the
    working folder belongs to the whole process: another thread's relative paths broke meanwhile."""

    def __getattr__(self, name: str) -> Any:
        return getattr(os, name)

    @staticmethod
    def chdir(path: object) -> None:
        """Nothing (class docstring)."""


if os.name == "posix":
    fmpy.fmi1.os = _KeepWorkingFolder()


@dataclass(frozen=True)
class LogRecord:
    instance: str
    status: str
    category: str
    message: str


class FmuFile:
    """An FMU file read (modelDescription) and extracted once; ``instantiate`` makes its instances.

    The archive is checked before anything is read from it (module docstring: :data:`MAX_ENTRIES`,
    :data:`MAX_UNCOMPRESSED`, the ModelStructure's indices). Close it (or use it as a context manager)
    after every instance is freed; else the extraction goes when it is garbage-collected.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.fmu`` file, an FMI 2.0 Co-Simulation FMU.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    label : str
        What the messages call it (the file, or the archive entry of a copy).
    model_description : fmpy.model_description.ModelDescription
        The model description, read by fmpy.
    model_identifier : str
        The Co-Simulation model identifier (the binary's name).
    guid : str
        The GUID of the model description.
    variables : dict[str, fmpy.model_description.ScalarVariable]
        The model variables by name.
    unzip_dir : pathlib.Path
        The extraction folder (``bscosim_fmu_*`` in the temporary folder).

    Raises
    ------
    FmuError
        For a missing file or a folder, an archive beyond the bounds, an invalid model description, a
        model without Co-Simulation, or an archive that cannot be extracted (one line naming it).
    """

    def __init__(self, path: str | Path) -> None:
        with FMPY_LOCK:  # a relative path is then relative to the process's folder, not a binary's
            self._open(Path(path))

    def _open(self, path: Path) -> None:
        """Check, read and extract ``path``."""
        self.path = path
        self.label = _LABELS.get(path.absolute(), str(path))  # what the messages call it (label_copy)
        if self.path.is_dir():
            raise FmuError(f"FMU file {str(self.path)!r} is a folder, not an FMU file (a zip archive)")
        if not self.path.is_file():
            raise FmuError(f"FMU file {str(self.path)!r} does not exist")
        check_archive(self.path, where=self.label)
        check_model_structure(self.path, self.label)
        try:
            self.model_description: ModelDescription = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises plain Exceptions for bad archives and XML (its schema
            # validation lists every problem on its own line: the first ones, on one line)
            raise FmuError(f"{self.label}: not a valid FMU ({_shortened(one_line(str(exc)))})") from None
        if self.model_description.coSimulation is None:
            raise FmuError(f"{self.label}: not a Co-Simulation FMU")
        self.model_identifier = self.model_description.coSimulation.modelIdentifier
        self.guid = self.model_description.guid
        self.variables: dict[str, ScalarVariable] = {v.name: v for v in self.model_description.modelVariables}
        self.unzip_dir = temporary_folder("bscosim_fmu_")
        self._remove_extraction = weakref.finalize(self, _remove_extraction, self.unzip_dir)
        try:
            extract(str(self.path), unzipdir=str(self.unzip_dir))
        except Exception as exc:  # fmpy raises plain Exceptions for illegal paths, zipfile its own
            self.close()
            raise FmuError(f"{self.label}: cannot be extracted ({one_line(str(exc))})") from None
        except BaseException:
            self.close()
            raise

    def variable(self, name: str) -> ScalarVariable:
        """The model variable ``name``.

        Parameters
        ----------
        name : str
            The variable's name in the model description.

        Returns
        -------
        fmpy.model_description.ScalarVariable
            Its type, causality, variability, value reference, start value and unit.

        Raises
        ------
        FmuError
            If the FMU has no such variable (the message lists the known ones).
        """
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.model_identifier} has no variable {name!r} "
                           f"(known: {', '.join(self.variables)})") from None

    def instantiate(self, instance_name: str, logging_on: bool = True) -> Instance:
        return Instance(self, instance_name, logging_on)

    def close(self) -> None:
        """Remove the extraction (once; later calls do nothing); call after every instance is freed."""
        self._remove_extraction()

    def __enter__(self) -> FmuFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _remove_extraction(folder: Path) -> None:
    """Remove the extraction ``folder`` and the entries under it on ``sys.path``: a pythonfmu FMU's C
    wrapper puts its ``resources`` folder first on ``sys.path`` and never takes it out, so every later
    import of the process searched a deleted folder first (and, while it existed, found the FMU's own
    copy of ``pythonfmu`` before the installed one)."""
    prefix = str(folder)
    sys.path[:] = [p for p in sys.path if not (p == prefix or p.startswith(prefix + os.sep))]
    remove_folder(folder)


def open_files(fmus: Mapping[str, str | Path | FmuFile], stack: ExitStack) -> dict[str, FmuFile]:
    """Instance name -> :class:`FmuFile` of ``fmus`` (paths or files), the files opened entered into
    ``stack`` (closed with it). At most :data:`MAX_COMPONENTS` components, checked before any file is
    read; one extraction per distinct file (the same file by device, inode, size and modification
    time: the components of one FMU share it), at most :data:`MAX_EXTRACTED` bytes unpacked in all,
    checked before each extraction."""
    if len(fmus) > MAX_COMPONENTS:
        raise FmuError(f"{len(fmus)} components are more than the limit of {MAX_COMPONENTS} FMU instances "
                       "in one system")
    opened: dict[tuple[int, ...], FmuFile] = {}
    files, total = {}, 0
    for name, fmu in fmus.items():
        if isinstance(fmu, FmuFile):
            files[name] = fmu
            continue
        path = Path(fmu)
        try:
            stat = path.stat()
        except (OSError, ValueError):
            stat = None  # FmuFile names the problem (a path that does not exist, say)
        key = (stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns) if stat is not None else None
        if key is None or key not in opened:
            size = check_archive(path) if path.is_file() else 0
            if total + size > MAX_EXTRACTED:
                raise FmuError(f"{path}: with it the system's FMUs unpack to {total + size} bytes (must be at "
                               f"most {MAX_EXTRACTED}, {MAX_EXTRACTED / 2**30:g} GiB, in all)")
            total += size
            files[name] = stack.enter_context(FmuFile(path))
            if key is not None:
                opened[key] = files[name]
        else:
            files[name] = opened[key]
    return files


def label_copy(path: Path, label: str | None) -> None:
    """Name the temporary copy ``path`` of an FMU ``label`` in the messages of the :class:`FmuFile`
    opened from it (the SSP reader's copies: the archive and its entry, not ``/tmp/bscosim_ssp_*/0_x.fmu``);
    ``None`` forgets the name."""
    if label is None:
        _LABELS.pop(path.absolute(), None)
    else:
        _LABELS[path.absolute()] = label


_LABELS: dict[Path, str] = {}


def check_archive(path: Path, kind: str = "FMU", where: str | None = None) -> int:
    """``FmuError`` unless ``path`` is a zip archive whose central directory lists at most
    :data:`MAX_ENTRIES` entries and :data:`MAX_UNCOMPRESSED` bytes uncompressed (read before extracting;
    ``kind`` names what it should be: an FMU, or the SSP of :mod:`.ssp_reader`; the message starts with
    ``where``, by default the path: an FMU extracted from an SSP is named by its archive entry); the
    uncompressed size [B]."""
    where = str(path) if where is None else where
    try:
        with zipfile.ZipFile(path) as archive:
            entries = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise FmuError(f"{where}: not a valid {kind} ({exc})") from None
    if len(entries) > MAX_ENTRIES:
        raise FmuError(f"{where}: the archive has {len(entries)} entries (must be at most {MAX_ENTRIES})")
    size = int(sum(e.file_size for e in entries))
    if size > MAX_UNCOMPRESSED:
        raise FmuError(f"{where}: the archive unpacks to {size} bytes (must be at most {MAX_UNCOMPRESSED}, 1 GiB)")
    return size


def check_model_structure(path: Path, where: str | None = None) -> None:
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
                    raise FmuError(f"{where or path}: ModelStructure/{unknown.getparent().tag}: Unknown index="
                                   f"{unknown.get('index')!r}: {attribute} {text!r} is not a variable index (must "
                                   f"be an integer from 1 to {count}, the number of ScalarVariables)")


class FMU2FreeGuard(FMU2Slave):  # type: ignore[misc]
    """fmpy's ``FMU2Slave``, refusing every call after ``fmi2FreeInstance``: fmpy would call into the
    freed instance and the unloaded library (a second ``freeInstance`` aborts the process with a double
    free, any other call segfaults). Every fmpy call goes through ``_call``; ``freeInstance`` is idempotent.
    The name starts with ``FMU2``: fmpy picks the FMI version of the functions it loads from it."""

    freed = False

    def _call(self, fname: str, *args: object) -> Any:
        if self.freed:
            raise FmuError(f"{self.instanceName}: {fname} called after the instance was freed (fmi2FreeInstance)")
        return super()._call(fname, *args)

    def freeInstance(self) -> None:
        if not self.freed:
            try:
                with FMPY_LOCK:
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
        with FMPY_LOCK:
            self._load()

    def _load(self) -> None:
        """Load the binary and instantiate (under :data:`FMPY_LOCK`)."""
        addLoggerProxy(byref(self._callbacks))  # formats printf-style messages, then calls _LOGGER
        where = f"{self.fmu.label}: instance {self.name!r}"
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
        return int(self.fmu.variable(name).valueReference)

    def last_message(self) -> str:
        """The last logged message on one line (pythonfmu's exception wrapper removed), cut to
        :data:`MAX_MESSAGE` characters (an FMU may repeat a long String value)."""
        return _shortened(one_line(self.log[-1].message), MAX_MESSAGE) if self.log else ""

    def free(self) -> None:
        """fmi2FreeInstance (once: later calls do nothing; any FMI call afterwards raises ``FmuError``)."""
        self.slave.freeInstance()
        _LOG_TARGETS.pop(self._env, None)


def _dispatch(env: int | None, instance_name: bytes | None, status: int, category: bytes | None,
              message: bytes | None) -> None:
    """The one logger of the process. fmpy's printf proxy keeps a single global target, so messages
    of every instance arrive here and are routed by their componentEnvironment."""
    target = _LOG_TARGETS.get(env or 0)
    if target is not None:
        target.log.append(LogRecord(_text(instance_name),
                                    status_name(status),
                                    _text(category), _text(message)))


_ENV_IDS = itertools.count(1)
_LOG_TARGETS: weakref.WeakValueDictionary[int, Instance] = weakref.WeakValueDictionary()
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
