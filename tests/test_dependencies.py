"""The direct-feedthrough graph (cosim/fmi/dependencies.py): dependencies read as FMI 2.0 defines them
(absent = every input, empty = none), loops of one, two and three FMUs found and named, chains and
our own FMUs loop-free, and the passes the initial exchange needs."""
from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest
from fmpy.model_description import ModelDescription, ModelExchange, ScalarVariable, Unknown

from ballscrew_cosim.cosim.fmi.dependencies import exchange_passes, feedthrough, find_loop
from ballscrew_cosim.cosim.fmi.errors import ConfigError, FmuError
from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.cosim.fmi.simulate import simulate_system
from ballscrew_cosim.fmu_build.build import PASSTHROUGH, build_fmu
from ballscrew_cosim.model.system import COMPONENTS, CONNECTIONS

ALL = object()  # an output Unknown without the dependencies attribute
UNLISTED = object()  # an output the ModelStructure does not list


def description(inputs=("u",), outputs=None, others=()) -> ModelDescription:
    """A modelDescription with Real ``inputs``, ``others`` (name -> causality) and ``outputs`` (name ->
    ALL, UNLISTED or the names of its dependencies); default: ``y`` depending on ``u``."""
    md = ModelDescription()
    variables = {}
    for name, causality in [*((n, "input") for n in inputs), *others,
                            *((n, "output") for n in (outputs or {"y": ["u"]}))]:
        variables[name] = ScalarVariable(name=name, valueReference=len(variables), type="Real", causality=causality)
        md.modelVariables.append(variables[name])
    for name, deps in (outputs or {"y": ["u"]}).items():
        if deps is not UNLISTED:
            md.outputs.append(Unknown(variable=variables[name],
                                      dependencies=None if deps is ALL else [variables[d] for d in deps]))
    return md


FEED = description()  # y depends on u
HOLD = description(outputs={"y": []})  # y does not depend on u (e.g. y(t_k+1) = u(t_k))


def test_feedthrough_absent_empty_listed_and_unlisted():
    """In an FMU that also supports Model Exchange, an output may depend on states and on time too
    (FMI 2.0, 2.2.8): no dependence in Co-Simulation."""
    md = description(inputs=("u1", "u2"), others=[("x", "local"), ("der(x)", "local"), ("t", "independent")],
                     outputs={"all": ALL, "none": [], "one": ["u2"], "unlisted": UNLISTED, "mixed": ["x", "u1", "t"]})
    md.modelExchange = ModelExchange(modelIdentifier="m")
    md.modelVariables[3].derivative = md.modelVariables[2]  # der(x) is the derivative of the state x
    assert feedthrough(md) == {"all": {"u1", "u2"}, "none": frozenset(), "one": {"u2"},
                               "unlisted": {"u1", "u2"}, "mixed": {"u1"}}
    assert list(feedthrough(md)) == ["all", "none", "one", "unlisted", "mixed"]  # modelDescription order


@pytest.mark.parametrize("others, deps, model_exchange, points_to", [
    ((), ["y"], False, "variable 2 'y' (causality output)"),  # itself: dropping it hid the loop y -> u
    ([("k", "parameter")], ["u", "k"], True, "variable 2 'k' (causality parameter)"),
    ([("x", "local")], ["x"], False, "variable 2 'x' (causality local)"),  # a state, but no Model Exchange
])
def test_dependency_that_is_no_input_refused(others, deps, model_exchange, points_to):
    md = description(others=others, outputs={"y": deps})
    md.modelName = "M"
    if model_exchange:
        md.modelExchange = ModelExchange(modelIdentifier="m")
    with pytest.raises(FmuError, match=rf"^M: output 'y' depends on {re.escape(points_to)}, not an input \(FMI "
                                       r"2\.0: a Co-Simulation output depends on inputs only\)$"):
        feedthrough(md)


def _gain(conformance_fmus, tmp_path, old: str, new: str) -> Path:
    """The conformance FMU Gain (y = k*u + b; k, b, u, y: variables 1-4) with ``old`` of its
    modelDescription replaced by ``new``."""
    dest = tmp_path / "gain.fmu"
    with zipfile.ZipFile(conformance_fmus["Gain"]) as zin, zipfile.ZipFile(dest, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                assert old.encode() in data
                data = data.replace(old.encode(), new.encode())
            zout.writestr(info, data)
    return dest


@pytest.mark.parametrize("dependencies, problem", [
    ("0", "dependencies '0' is not a variable index"),  # fmpy: modelVariables[-1], the last variable, silently
    ("99", "dependencies '99' is not a variable index"),  # fmpy: "list index out of range"
    ("3 x", "dependencies 'x' is not a variable index"),
])
def test_dependency_index_that_is_no_variable_refused(conformance_fmus, tmp_path, dependencies, problem):
    path = _gain(conformance_fmus, tmp_path, '<Unknown index="4" dependencies="3"/>\n    </Outputs>',
                 f'<Unknown index="4" dependencies="{dependencies}"/>\n    </Outputs>')
    with pytest.raises(FmuError, match=rf"^{re.escape(str(path))}: ModelStructure/Outputs: Unknown index='4': "
                                       rf"{problem} \(must be an integer from 1 to 4, the number of "
                                       r"ScalarVariables\)$"):
        FmuFile(path)


def test_output_depending_on_itself_refused_not_run(conformance_fmus, tmp_path, child_env, monkeypatch):
    """Gain's y declared to depend on itself (index 4) and wired to its input: the master dropped the
    dependency and ran Gauss-Seidel (rows diverging) instead of refusing the loop."""
    monkeypatch.setattr("tempfile.tempdir", child_env["TMPDIR"])
    path = _gain(conformance_fmus, tmp_path, '<Unknown index="4" dependencies="3"/>',
                 '<Unknown index="4" dependencies="4"/>')
    with pytest.raises(FmuError, match=rf"^{re.escape(str(path))}: output 'y' depends on variable 4 'y' \(causality "
                                       r"output\), not an input"):
        simulate_system({"a": path}, connections=[("a.y", "a.u")], stop_time=0.2)
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_feedthrough_without_inputs_and_outputs():
    assert feedthrough(description(inputs=(), outputs={"y": ALL})) == {"y": frozenset()}
    assert feedthrough(description(outputs={})) == {"y": {"u"}}  # {} is the default: y(u)
    assert feedthrough(ModelDescription()) == {}


def test_chain_has_no_loop():
    components = {"a": FEED, "b": FEED, "c": FEED}
    assert find_loop(components, [("a.y", "b.u"), ("b.y", "c.u")]) is None
    assert find_loop(components, [("b.y", "c.u"), ("a.y", "b.u")]) is None
    assert find_loop(components, []) is None


def test_loop_of_one_fmu():
    assert find_loop({"a": FEED}, [("a.y", "a.u")]) == ["a.y", "a.u"]
    assert find_loop({"a": HOLD}, [("a.y", "a.u")]) is None
    assert find_loop({"a": description(outputs={"y": ALL})}, [("a.y", "a.u")]) == ["a.y", "a.u"]


def test_loop_of_two_fmus():
    connections = [("a.y", "b.u"), ("b.y", "a.u")]
    assert find_loop({"a": FEED, "b": FEED}, connections) == ["a.y", "b.u", "b.y", "a.u"]
    assert find_loop({"b": FEED, "a": FEED}, connections) == ["b.y", "a.u", "a.y", "b.u"]  # component order
    assert find_loop({"a": FEED, "b": HOLD}, connections) is None
    assert find_loop({"a": HOLD, "b": FEED}, connections) is None


def test_loop_of_three_fmus_behind_a_chain():
    """The loop b -> c -> d is reached from a; it is named from its first output in component order."""
    components = {"a": FEED, "b": FEED, "c": FEED, "d": FEED}
    connections = [("a.y", "c.u"), ("c.y", "d.u"), ("d.y", "b.u"), ("b.y", "c.u2")]
    components["c"] = description(inputs=("u", "u2"), outputs={"y": ["u", "u2"]})
    assert find_loop(components, connections) == ["b.y", "c.u2", "c.y", "d.u", "d.y", "b.u"]
    components["d"] = description(outputs={"y": ALL, "z": []})
    assert find_loop(components, connections) == ["b.y", "c.u2", "c.y", "d.u", "d.y", "b.u"]
    components["d"] = description(outputs={"z": ALL, "y": []})  # d.y held: no loop
    assert find_loop(components, connections) is None


def test_loop_through_the_right_output():
    """Two outputs of one FMU: only the one that feeds through closes the loop."""
    a = description(inputs=("u",), outputs={"held": [], "fed": ["u"]})
    assert find_loop({"a": a, "b": FEED}, [("a.held", "b.u"), ("b.y", "a.u")]) is None
    assert find_loop({"a": a, "b": FEED}, [("a.fed", "b.u"), ("b.y", "a.u")]) == ["a.fed", "b.u", "b.y", "a.u"]


def test_the_first_loop_in_component_order():
    components = {"a": FEED, "b": FEED, "c": FEED}
    loops = [("c.y", "c.u"), ("a.y", "b.u"), ("b.y", "a.u")]
    assert find_loop(components, loops) == ["a.y", "b.u", "b.y", "a.u"]
    assert find_loop(dict(reversed(components.items())), loops) == ["c.y", "c.u"]


def test_unknown_component_is_refused():
    with pytest.raises(ConfigError, match=r"^'x.y': no component 'x' \(known: a, b\)$"):
        find_loop({"a": FEED, "b": FEED}, [("x.y", "a.u")])
    with pytest.raises(ConfigError, match="no component 'z'"):
        find_loop({"a": FEED}, [("a.y", "z.u")])


def test_sources_and_targets_that_are_no_ports_close_no_loop():
    """A connection from a non-output or to a non-input (refused by the master) adds no feedthrough."""
    a = description(others=[("k", "parameter")], outputs={"y": ALL})
    assert find_loop({"a": a}, [("a.k", "a.u"), ("a.y", "a.k")]) is None


def test_exchange_passes():
    components = {"a": FEED, "b": FEED, "c": FEED}
    assert exchange_passes(components, []) == 1
    assert exchange_passes(components, [("a.y", "b.u"), ("b.y", "c.u")]) == 1  # along the order
    assert exchange_passes(components, [("c.y", "b.u"), ("b.y", "a.u")]) == 3  # against it
    assert exchange_passes({"a": HOLD}, [("a.y", "a.u")]) == 1
    own = description(inputs=("u",), outputs={"y1": [], "y2": ["u"]})
    assert exchange_passes({"a": own}, [("a.y1", "a.u")]) == 2  # its own output: read in the next pass
    with pytest.raises(ConfigError, match=r"^loop of direct feedthrough: a.y -> b.u -> b.y -> a.u$"):
        exchange_passes({"a": FEED, "b": FEED}, [("a.y", "b.u"), ("b.y", "a.u")])


def test_exchange_passes_back_and_forth_needs_more_passes_than_fmus():
    """a.y1 -> b.u1, b.y1 -> a.u2, a.y2 -> b.u2, b.y2 -> a.u3, a.y3: three passes for two FMUs."""
    a = description(inputs=("u2", "u3"), outputs={"y1": [], "y2": ["u2"], "y3": ["u3"]})
    b = description(inputs=("u1", "u2"), outputs={"y1": ["u1"], "y2": ["u2"]})
    connections = [("a.y1", "b.u1"), ("b.y1", "a.u2"), ("a.y2", "b.u2"), ("b.y2", "a.u3")]
    assert find_loop({"a": a, "b": b}, connections) is None
    assert exchange_passes({"a": a, "b": b}, connections) == 3
    assert exchange_passes({"b": b, "a": a}, connections) == 3


def test_closed_loop_of_our_fmus_has_no_loop(plant_file, controller_file):
    """The plant's outputs depend on no input (its torque acts through a step); the controller's torque
    on the measured angle: the ring plant <-> controller is no algebraic loop."""
    files = {"plant": plant_file, "controller": controller_file}
    assert all(deps == frozenset() for deps in feedthrough(plant_file).values())
    assert "theta" in feedthrough(controller_file)["torque"]
    components = {name: files[name] for name in COMPONENTS}
    assert find_loop(components, CONNECTIONS) is None
    assert exchange_passes(components, CONNECTIONS) == 1
    assert exchange_passes(dict(reversed(components.items())), CONNECTIONS) == 2  # torque(theta) read first


def test_passthrough_ring_is_no_loop(tmp_path):
    """The benchmark's passthrough sets y = u in its step: it declares no feedthrough, so a ring of two
    is no loop (pythonfmu's ModelStructure without dependencies made it one)."""
    with FmuFile(build_fmu(PASSTHROUGH, tmp_path)) as passthrough:
        assert feedthrough(passthrough) == {"y": frozenset()}
        ring = [("a.y", "b.u"), ("b.y", "a.u")]
        assert find_loop({"a": passthrough, "b": passthrough}, ring) is None
        assert find_loop({"a": passthrough}, [("a.y", "a.u")]) is None
