"""Workarounds for three reference-counting bugs of pythonfmu 0.7.0's binary, each with the failure it
prevents (measured). Written for that version only: importing this module with another pythonfmu
raises ``ImportError`` (read from ``pythonfmu.__version__``, which the copy of pythonfmu that the
builder bundles into every FMU carries too; an FMU has no package metadata to ask).

1. Exceptions (:func:`entry`). The binary turns a Python exception into fmi2Fatal, and on the way
   (``handle_py_exception`` -> ``cleanPyObject``) drops one reference to the slave instance, to its
   class and to its log queue without owning them. The second exception in an instance then frees the
   log queue under the instance and the host crashes (segmentation fault, measured). Every entry point
   the binary calls is therefore wrapped by :func:`entry`, which gives those three objects back the
   reference the binary will drop before it lets an exception out, and turns any exception into a
   ``ValueError`` with a one-line message.

2. ``findClass`` (:func:`balance_find_class`), run by every ``fmi2Instantiate``: it takes the entry
   module's globals with ``PyModule_GetDict`` (a borrowed reference), re-executes the module's code in
   them and then ``Py_DECREF``s them. Each instantiation so drops one reference the binary never owned;
   after a few instances the module's dict is freed and the next ``fmi2Instantiate`` crashes or fails
   ("module 'fmi2CancelStep' has no attribute ...", measured). The generated entry module calls
   :func:`balance_find_class` with its globals at top level, which that re-execution repeats, so every
   instantiation adds the reference it takes away.

3. Teardown (:func:`remember_binary`). The binary's static ``std::shared_ptr<PyState> pyState`` is
   destroyed by the C++ exit handlers, and then the library's ``__attribute__((destructor))`` assigns
   ``nullptr`` to it again, releasing the freed control block a second time (valgrind: invalid read in
   ``finalizePythonInterpreter`` of a block freed by ``__run_exit_handlers``). Every copy of the binary
   still loaded at exit does this, so a process holding instances from many extractions aborts at exit
   ("corrupted double-linked list", measured in about 1 run in 10 with 40 extractions). In a Python host
   this module therefore registers an ``atexit`` hook that calls the binary's exported
   ``finalizePythonInterpreter`` while the interpreter is still alive; the handlers that run later then
   find an empty pointer. (In a C host pythonfmu's own thread finalizes Python from inside that
   teardown, so the hook is not registered there.)
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import os
import sys

import pythonfmu

WRITTEN_FOR = "0.7.0"
if pythonfmu.__version__ != WRITTEN_FOR:
    raise ImportError(f"pythonfmu {pythonfmu.__version__} is installed; the workarounds in {__name__} were "
                      f"written and measured for pythonfmu {WRITTEN_FOR} (check them before changing it)")

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


# -- 1. exceptions ----------------------------------------------------------------------------------
def balanced(slave, exc: Exception) -> ValueError:
    """Give back the references the binary's exception handler will drop, and the exception to raise:
    a ``ValueError`` with a one-line message."""
    for obj in (slave, type(slave), slave.log_queue):  # what cleanPyObject() will Py_XDECREF
        _incref(obj)
    return exc if isinstance(exc, ValueError) else ValueError(f"{type(exc).__name__}: {exc}")


_ENTRY = '''
def {name}(self, {params}):
    try:
        return method(self, {params})
    except Exception as exc:
        raise balanced(self, exc) from None
'''


def entry(method):
    """Wrap a method that pythonfmu's binary calls: balance its reference drop on exceptions (bug 1).

    The wrapper is compiled with the method's own positional parameters (as ``dataclasses`` compiles
    its methods), so calling it costs one plain Python call; a generic ``*args`` wrapper costs about
    7 times more (measured with timeit on CPython 3.11: +20 ns against +140 ns per call), which the hot
    calls (get_real, set_real, do_step) would pay at every communication step."""
    code = method.__code__
    params = ", ".join(code.co_varnames[1:code.co_argcount])
    namespace = {"method": method, "balanced": balanced}
    exec(_ENTRY.format(name=method.__name__, params=params), namespace)  # noqa: S102 (a fixed template)
    wrapper = namespace[method.__name__]
    wrapper.__defaults__ = method.__defaults__  # the same parameters, so the same trailing defaults
    return functools.wraps(method)(wrapper)


# -- 2. findClass -----------------------------------------------------------------------------------
def balance_find_class(module_globals: dict) -> None:
    """Give the entry module's globals the reference pythonfmu's ``findClass`` drops (bug 2)."""
    _incref(module_globals)


# -- 3. teardown ------------------------------------------------------------------------------------
_BINARIES: set[str] = set()  # every copy of the binary an instance of this package was created from


def remember_binary(resources: str | None, model_identifier: str) -> None:
    """Note the binary an instance was created from, for the exit hook (bug 3)."""
    if resources and sys.platform.startswith("linux"):
        _BINARIES.add(os.path.join(os.path.dirname(resources), "binaries", "linux64", f"{model_identifier}.so"))


def _reset_binaries_before_exit() -> None:
    """atexit: empty each still-loaded binary's static ``pyState`` before the C++ exit handlers run."""
    for path in sorted(_BINARIES):
        try:
            library = ctypes.CDLL(path, mode=os.RTLD_NOLOAD)  # only if it is still loaded
        except OSError:
            continue
        library.finalizePythonInterpreter()


if sys.platform.startswith("linux") and sys.orig_argv:  # a Python host (a C host has no argv here)
    atexit.register(_reset_binaries_before_exit)
