"""How much memory recorded rows may take: the one rule the master, the scenario and the sweep share.

A run whose rows need more than :data:`MEMORY_SHARE` of the available memory is refused before it
starts (the fixed mode preallocates them) or when they would grow past it (the controlled mode), so a
long run fails at once in one line instead of after hours in numpy's ``ArrayMemoryError``.
"""
from __future__ import annotations

import os
import resource
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

#: Share of the machine's available memory that one process's recorded rows may take.
MEMORY_SHARE = 0.5
#: What a refusal suggests by default.
REMEDY = "shorten the stop time or lengthen the step"


#: [B] Memory set aside by :func:`set_aside` in this context.
_SET_ASIDE: ContextVar[int] = ContextVar("set_aside", default=0)


def available_memory() -> int:
    """Available memory [B]: :func:`free_memory` less what :func:`set_aside` holds back."""
    return max(0, free_memory() - _SET_ASIDE.get())


@contextmanager
def set_aside(nbytes: int) -> Iterator[None]:
    """Within the block (this thread or task), :func:`available_memory` is ``nbytes`` [B] lower: the
    memory the caller needs after the run, so that every rule here leaves it free (the command line
    sets aside the table writer's working memory: a run the rule admitted then died in the CSV writer,
    every row lost)."""
    token = _SET_ASIDE.set(_SET_ASIDE.get() + nbytes)
    try:
        yield
    finally:
        _SET_ASIDE.reset(token)


def free_memory() -> int:
    """Free memory [B]: the smaller of the machine's (``MemAvailable`` of ``/proc/meminfo``, else the
    free physical pages) and what the process's address-space limit (``RLIMIT_AS``) leaves above its
    address space now (``VmSize`` of ``/proc/self/status``): a process under ``ulimit -v`` has less
    than the machine."""
    machine = _proc_kib("/proc/meminfo", "MemAvailable:")
    if machine is None:
        machine = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    if limit == resource.RLIM_INFINITY:
        return machine
    return max(0, min(machine, limit - (_proc_kib("/proc/self/status", "VmSize:") or 0)))


def _proc_kib(path: str, key: str) -> int | None:
    """The value [B] of the line ``key ... kB`` of the ``/proc`` file ``path`` (``None`` if absent)."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def refusal(rows: int, bytes_per_row: int, what: str, available: int, processes: int = 1,
            remedy: str = REMEDY) -> str | None:
    """``None`` if ``rows`` rows of ``bytes_per_row`` B in each of ``processes`` processes fit in
    :data:`MEMORY_SHARE` of ``available`` B, else the one-line refusal (rows, GB needed, the limit,
    ``remedy``)."""
    need = rows * bytes_per_row * processes
    limit = MEMORY_SHARE * available
    if need <= limit:
        return None
    return (f"{what}: {rows} recorded rows need {need / 1e9:.3g} GB of memory"
            f"{f' ({processes} processes)' if processes > 1 else ''}, more than the limit of "
            f"{limit / 1e9:.3g} GB ({100 * MEMORY_SHARE:g} % of the available memory): {remedy}")
