"""Hostile input, third round (issue 21 item 8): the number of components and their extractions.

``simulate_system`` with 100,000 components made 19,687 extractions (4.6 GB in the temporary folder) in
120 s. Now the count is bounded (:data:`.fmu.MAX_COMPONENTS`, checked before any file is read), the
components of one FMU file share one extraction, and the extractions of a system together are bounded
(:data:`.fmu.MAX_EXTRACTED`, checked before each extraction).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from contextlib import ExitStack

import pytest

from ballscrew_cosim.cosim.fmi import fmu as fmu_module
from ballscrew_cosim.cosim.fmi.errors import FmuError
from ballscrew_cosim.cosim.fmi.fmu import MAX_COMPONENTS, open_files
from ballscrew_cosim.cosim.fmi.simulate import simulate_system
from tests.cli_batch import ROOT, limit_memory

_MANY = textwrap.dedent("""
    import json, os, sys, tempfile, time
    from ballscrew_cosim.cosim.fmi.errors import FmuError
    from ballscrew_cosim.cosim.fmi.simulate import simulate_system

    path, n = sys.argv[1], int(sys.argv[2])
    start = time.monotonic()
    try:
        simulate_system({f"c{i}": path for i in range(n)}, stop_time=0.01, step=1e-3)
        message = None
    except FmuError as exc:
        message = str(exc)
    print(json.dumps({"message": message, "seconds": time.monotonic() - start,
                      "left": os.listdir(tempfile.gettempdir())}))
""")


def test_100000_components_are_refused_before_any_extraction(conformance_fmus, child_env):
    """In a child (timeout 120 s): one line naming the count and the limit, within 10 s (measured
    0.1 s; unbounded it extracted for minutes), nothing extracted."""
    child = subprocess.run([sys.executable, "-c", _MANY, str(conformance_fmus["Gain"]), "100000"], cwd=ROOT,
                           env=child_env, capture_output=True, text=True, timeout=120, preexec_fn=limit_memory)
    assert child.returncode == 0, child.stderr[-3000:]
    out = json.loads(child.stdout)
    assert out["message"] == (f"100000 components are more than the limit of {MAX_COMPONENTS} FMU instances "
                              "in one system")
    assert out["seconds"] < 10.0 and out["left"] == [], out


def test_components_of_one_file_share_one_extraction(conformance_fmus, tmp_path):
    gain, integrator = conformance_fmus["Gain"], conformance_fmus["Integrator"]
    alias = tmp_path / "gain_link.fmu"
    alias.symlink_to(gain)  # the same file by another name: shared too
    with ExitStack() as stack:
        files = open_files({"a": gain, "b": str(gain), "c": integrator, "d": alias, "e": gain}, stack)
        assert files["a"] is files["b"] is files["d"] is files["e"] and files["c"] is not files["a"]
        folders = [files["a"].unzip_dir, files["c"].unzip_dir]
        assert all(f.is_dir() for f in folders)
    assert not any(f.exists() for f in folders)  # closed with the stack


def test_a_system_of_many_instances_of_one_fmu_runs_with_one_extraction(conformance_fmus, child_env):
    """200 unconnected Gain instances each give the rows of one Gain alone, from one extraction."""
    child = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        import json, os, sys, tempfile
        from contextlib import ExitStack
        import numpy as np
        from ballscrew_cosim.cosim.fmi.fmu import open_files
        from ballscrew_cosim.cosim.fmi.simulate import simulate_system
        path = sys.argv[1]
        one = simulate_system({"g": path}, stop_time=0.01, step=1e-3)
        many = simulate_system({f"g{i}": path for i in range(200)}, stop_time=0.01, step=1e-3)
        same = all(np.array_equal(many[f"g{i}.y"], one["g.y"]) for i in range(200))
        with ExitStack() as stack:
            open_files({f"g{i}": path for i in range(200)}, stack)
            extractions = len(os.listdir(tempfile.gettempdir()))
        print(json.dumps([same, extractions, os.listdir(tempfile.gettempdir())]))
    """), str(conformance_fmus["Gain"])], cwd=ROOT, env=child_env, capture_output=True, text=True, timeout=300,
        preexec_fn=limit_memory)
    assert child.returncode == 0, child.stderr[-3000:]
    assert json.loads(child.stdout) == [True, 1, []]


def test_the_total_extracted_size_is_bounded(conformance_fmus, tmp_path, monkeypatch):
    """Two distinct files, the limit set between one and two of them: the second is refused naming it,
    before it is extracted, and the first extraction goes with the stack."""
    first, second = tmp_path / "first.fmu", tmp_path / "second.fmu"
    shutil.copy(conformance_fmus["Gain"], first)
    shutil.copy(conformance_fmus["Gain"], second)
    size = fmu_module.check_archive(first)
    monkeypatch.setattr(fmu_module, "MAX_EXTRACTED", size + size // 2)
    with pytest.raises(FmuError) as info, ExitStack() as stack:
        files = open_files({"a": first, "b": second}, stack)
    assert str(info.value) == (f"{second}: with it the system's FMUs unpack to {2 * size} bytes (must be at "
                               f"most {size + size // 2}, {(size + size // 2) / 2**30:g} GiB, in all)")
    with ExitStack() as stack:  # the same file twice is one extraction: within the limit
        files = open_files({"a": first, "b": first}, stack)
        assert files["a"] is files["b"]


def test_at_the_limit_the_components_are_accepted(conformance_fmus):
    with ExitStack() as stack:
        assert len(open_files({f"g{i}": conformance_fmus["Gain"] for i in range(MAX_COMPONENTS)}, stack)) == 1000
    with pytest.raises(FmuError, match=f"^{MAX_COMPONENTS + 1} components are more than the limit"):
        simulate_system({f"g{i}": conformance_fmus["Gain"] for i in range(MAX_COMPONENTS + 1)})
