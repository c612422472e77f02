"""The direct-feedthrough graph of a system of FMUs: its loops, and how many ordered passes of the
initial exchange make every output consistent (issue 12, item 5).

An output ``y`` of an FMU *feeds through* from an input ``u`` when a change of ``u`` changes ``y`` at
the same time instant, without a step in between. FMI 2.0 declares it in ``ModelStructure/Outputs``
(section 2.2.8): each output's ``Unknown`` lists its ``dependencies`` (indices of inputs, and in Model
Exchange also of states); ``dependenciesKind`` only says how it depends (``fixed``, ``tunable``,
``discrete``, ...), and every kind is a dependence in Co-Simulation. The attribute absent means the
output may depend on every input (FMI 2.0: "if not present, it must be assumed that the unknown
depends on all knowns"), empty means on none. fmpy reads these as ``Unknown.dependencies``: ``None``
and ``[]``; a dependency that is no input (nor a Model Exchange known) is refused. An output the
ModelStructure does not list (FMI 2.0 requires every output to be listed,
pythonfmu lists them all) is treated like one without the attribute: depends on every input.

The graph's nodes are the outputs ``inst.y``; there is an edge ``a.y -> b.y2`` for every connection
``a.y -> b.u`` with ``b.y2`` feeding through from ``u`` (``a`` and ``b`` may be the same FMU). A cycle
is an algebraic loop: with Gauss-Seidel no order of the FMUs computes it, so the master refuses it
(or iterates), naming it as ``a.y -> b.u -> b.y -> a.u``.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, TypeAlias

from fmpy.model_description import ModelDescription

from .errors import ConfigError, FmuError
from .fmu import FmuFile

Described: TypeAlias = "FmuFile | ModelDescription"  # an FMU file or its modelDescription


def feedthrough(fmu: Described) -> dict[str, frozenset[str]]:
    """Each output of ``fmu`` (modelDescription order) -> the inputs it depends on directly.

    A dependency that is neither an input nor, in an FMU that also supports Model Exchange, a
    continuous state or the independent variable (the knowns of FMI 2.0, 2.2.8) is refused
    (``FmuError`` naming the output, the index and what it points to): fmpy resolves index ``i`` to
    ``modelVariables[i - 1]`` unchecked, and dropping such a dependency hid a loop (an output declared
    to depend on itself, wired to its input, ran Gauss-Seidel without the refusal). The indices
    themselves (0, beyond the variables) are checked by :class:`.fmu.FmuFile` before fmpy reads them."""
    md: Any = getattr(fmu, "model_description", fmu)
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    every = frozenset(v.name for v in inputs)
    declared = {id(u.variable): u.dependencies for u in md.outputs}  # by identity: names may repeat in bad XML
    index = {id(v): i for i, v in enumerate(md.modelVariables, 1)}
    model_exchange = set()  # the knowns of Model Exchange only: no dependence in Co-Simulation
    if md.modelExchange is not None:
        model_exchange = {id(v.derivative) for v in md.modelVariables if v.derivative is not None}
        model_exchange |= {id(v) for v in md.modelVariables if v.causality == "independent"}
    out = {}
    for v in md.modelVariables:
        if v.causality == "output":
            deps = declared.get(id(v))
            for d in deps or ():
                if d.causality != "input" and id(d) not in model_exchange:
                    raise FmuError(f"{getattr(fmu, 'path', md.modelName)}: output {v.name!r} depends on variable "
                                   f"{index.get(id(d))} {d.name!r} (causality {d.causality}), not an input (FMI "
                                   "2.0: a Co-Simulation output depends on inputs only)")
            out[v.name] = every if deps is None else frozenset(d.name for d in deps if d.causality == "input")
    return out


def _graph(components: Mapping[str, Described],
           connections: Iterable[tuple[str, str]]) -> dict[str, list[tuple[str, str]]]:
    """Each output ``inst.y`` (component order, then modelDescription order) -> its edges
    ``(input, output)``: ``y`` is connected to ``input``, on which ``output`` depends directly
    (connection order, then the output's modelDescription order)."""
    users: dict[str, list[str]] = {}  # "b.u" -> the outputs "b.y" that feed through from it
    graph: dict[str, list[tuple[str, str]]] = {}
    for name, fmu in components.items():
        for output, inputs in feedthrough(fmu).items():
            graph[f"{name}.{output}"] = []
            for u in inputs:
                users.setdefault(f"{name}.{u}", []).append(f"{name}.{output}")
    for src, dst in connections:
        for path in (src, dst):
            instance = path.partition(".")[0]
            if instance not in components:
                raise ConfigError(f"{path!r}: no component {instance!r} (known: {', '.join(components)})",
                                  "connections")
        if src in graph:  # a source that is no output cannot be on a loop
            graph[src].extend((dst, output) for output in users.get(dst, ()))
    return graph


def find_loop(components: Mapping[str, Described], connections: Iterable[tuple[str, str]]) -> list[str] | None:
    """The first loop of direct feedthrough, or ``None``: ``["a.y", "b.u", "b.y", "a.u"]`` (``a.y``
    is wired to ``b.u``, on which ``b.y`` depends, wired to ``a.u``, on which ``a.y`` depends), found
    by a depth-first search from the outputs in component order and then modelDescription order, and
    started at its first output in that order. An output wired to an input of its own FMU that it
    depends on is the loop ``["a.y", "a.u"]``."""
    graph = _graph(components, connections)
    rank = {output: i for i, output in enumerate(graph)}
    done: set[str] = set()
    for start in graph:
        if start in done:
            continue
        via: list[str] = []
        path, edges = [start], [iter(graph[start])]  # via[j]: the input from path[j] to path[j+1]
        on_path = {start}
        while edges:
            for dst, output in edges[-1]:
                if output in on_path:
                    i = path.index(output)
                    loop = [node for pair in zip(path[i:], [*via[i:], dst], strict=False) for node in pair]
                    first = 2 * min(range(len(loop) // 2), key=lambda j: rank[loop[2 * j]])
                    return loop[first:] + loop[:first]
                if output not in done:
                    path.append(output)
                    via.append(dst)
                    on_path.add(output)
                    edges.append(iter(graph[output]))
                    break
            else:
                finished = path.pop()
                on_path.discard(finished)
                done.add(finished)
                edges.pop()
                if via:
                    via.pop()
    return None


def exchange_passes(components: Mapping[str, Described], connections: Iterable[tuple[str, str]]) -> int:
    """How many passes of the initial exchange in component order (each FMU in turn: set its inputs
    from the outputs read so far, then read its outputs) make every output consistent, for a system
    without loops (``ConfigError`` naming the loop otherwise). An output is final in the first pass in
    which its FMU reads it after every output it depends on through a connection is final: in the same
    pass if that source FMU comes earlier in the order, in the next one if it is the same FMU or a
    later one. So a chain ordered like the components needs 1 pass, ordered against them 1 per link,
    and outputs of two FMUs feeding each other back and forth (no loop, ``a.y1 -> b.u1``, ``b.y1 ->
    a.u2``, ``a.y2 -> b.u2``, ...) one per round trip: more passes than there are FMUs."""
    names, connections = list(components), list(connections)
    graph = _graph(components, connections)
    position = {output: names.index(output.partition(".")[0]) for output in graph}
    waiting = dict.fromkeys(graph, 0)  # edges into each output from outputs not yet final (Kahn's order)
    for edges in graph.values():
        for _, output in edges:
            waiting[output] += 1
    passes = dict.fromkeys(graph, 1)
    ready = [output for output, n in waiting.items() if n == 0]
    while ready:
        source = ready.pop()
        for _, output in graph[source]:
            passes[output] = max(passes[output], passes[source] + (position[source] >= position[output]))
            waiting[output] -= 1
            if waiting[output] == 0:
                ready.append(output)
    if any(waiting.values()):
        loop = find_loop(components, connections) or []
        raise ConfigError(f"loop of direct feedthrough: {' -> '.join(loop)}", "connections")
    return max(passes.values(), default=1)
