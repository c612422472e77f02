"""Outputs under the machine's limits (issue 21, items 7 and 9), each in a child process: the CSV
writer's working memory is bounded whatever the number of columns (it needed several times the table
and died with ``ArrowMemoryError`` after the run), and a write the machine refuses (a full disk, here
a file-size limit: ``File too large``) is one line naming the file, exit status 1, the previous file
kept, no temporary file left, and a failed plot says that the results were written."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from ballscrew_cosim.cosim.cli.main import main
from ballscrew_cosim.cosim.files import csv_text
from ballscrew_cosim.cosim.files.table import read_table, write_table
from ballscrew_cosim.cosim.fmi import memory

ROOT = Path(__file__).resolve().parents[1]

WRITE_UNDER_A_LIMIT = textwrap.dedent("""
    import json, resource, sys
    from pathlib import Path
    import numpy as np
    from ballscrew_cosim.cosim.files.table import write_table

    columns, rows, headroom, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
    data = np.empty(rows, dtype=[("time", "f8")] + [(f"a.x{i}", "f8") for i in range(columns)])
    rng = np.random.Generator(np.random.PCG64(1))
    for name in data.dtype.names:
        data[name] = rng.standard_normal(rows)  # 17 significant digits: the longest text a double has

    def status(key):
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith(key))

    size = status("VmSize:")
    resource.setrlimit(resource.RLIMIT_AS, (size + headroom, resource.RLIM_INFINITY))
    write_table(data, out)
    print(json.dumps({"peak": status("VmPeak:") - size, "data": data.nbytes}))
""")


def test_csv_writer_memory_is_bounded_under_an_address_space_limit(tmp_path):
    """500 columns x 8,000 rows (32 MB of doubles, 4e6 cells) written under an address-space limit of
    2 x :data:`~.csv_text.WRITE_BYTES` above the process: the address space grows by at most
    ``WRITE_BYTES`` (one block of 2^19 cells at a time; the whole table in one block took twice
    that), and the file reads back bit for bit."""
    out = tmp_path / "wide.csv"
    child = subprocess.run([sys.executable, "-c", WRITE_UNDER_A_LIMIT, "500", "8000", str(2 * csv_text.WRITE_BYTES),
                            str(out)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert child.returncode == 0, child.stderr[-3000:]
    measured = json.loads(child.stdout)
    assert 0 < measured["peak"] <= csv_text.WRITE_BYTES, measured
    back = read_table(out)
    rng = np.random.Generator(np.random.PCG64(1))
    for name in back.dtype.names:
        assert np.array_equal(back[name].view(np.uint64), rng.standard_normal(8000).view(np.uint64)), name


def test_a_write_out_of_memory_is_retried_in_small_blocks(tmp_path, monkeypatch):
    """A ``MemoryError`` of the first write starts the file again in blocks of
    :data:`~.csv_text.LOW_MEMORY_CELLS` cells: the same bytes as one normal write."""
    data = np.zeros(7, dtype=[("time", "f8"), ("a.x", "f8")])
    data["time"], data["a.x"] = np.arange(7) / 7, np.arange(7) ** 0.5
    write_table(data, tmp_path / "normal.csv", "note")
    write = csv_text.write
    calls = []

    def fails_once(f, *args):
        calls.append(args[4:])
        if len(calls) == 1:
            f.write(b"partial")
            raise MemoryError("no memory for a block")
        write(f, *args)

    monkeypatch.setattr(csv_text, "write", fails_once)
    write_table(data, tmp_path / "retried.csv", "note")
    assert calls == [(), (csv_text.LOW_MEMORY_CELLS,)]
    assert (tmp_path / "retried.csv").read_bytes() == (tmp_path / "normal.csv").read_bytes()


def test_the_command_line_sets_the_writers_memory_aside(native_plant_fmu, tmp_path, monkeypatch, capsys):
    """``ballscrew simulate`` checks the rows of a run against the memory left once the writer's
    working memory is set aside (the master's rule alone admitted runs whose CSV then died in the
    writer, every row lost): with 2 MB free beyond :data:`~.csv_text.WRITE_BYTES` the limit is 1 MB
    (without the set-aside it would be 85 MB), and a run of 1e5 rows is refused before it starts."""
    monkeypatch.setattr(memory, "free_memory", lambda: csv_text.WRITE_BYTES + 2_000_000)
    out = tmp_path / "rows.csv"
    status = main(["simulate", "--fmu", f"plant={native_plant_fmu}", "--stop-time", "10", "--step", "1e-4",
                   "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1, err
    assert "100001 recorded rows need" in err and "more than the limit of 0.001 GB" in err, err
    assert not out.exists()
    assert memory.available_memory() == memory.free_memory()  # nothing stays set aside after the command


# A file-size limit set only while a file of a given extension is written (the FMUs extract above it):
# the writes of the command are refused with EFBIG as a full disk refuses them with ENOSPC.
LIMITED_WRITES = textwrap.dedent("""
    import contextlib, io, json, resource, signal, sys, traceback
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # else the kernel ends the process
    from ballscrew_cosim.cosim.files import atomic

    limits = json.loads(sys.argv[1])
    real = atomic.replacing

    @contextlib.contextmanager
    def limited(target):
        limit = limits.get(str(target).rpartition(".")[2], resource.RLIM_INFINITY)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
        with real(target) as temporary:
            yield temporary

    atomic.replacing = limited
    from ballscrew_cosim.cosim.cli.main import main
    for module in list(sys.modules.values()):  # the writers imported before (the package's public API)
        if getattr(module, "__name__", "").startswith("ballscrew_cosim") and getattr(module, "replacing", None) is real:
            module.replacing = limited

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(sys.argv[2:])
        except BaseException:
            code = "traceback"
            traceback.print_exc()
    print(json.dumps([code, err.getvalue()]))
""")


def _limited(limits: dict[str, int], args: list[str], env: dict) -> tuple[object, str]:
    child = subprocess.run([sys.executable, "-c", LIMITED_WRITES, json.dumps(limits), *args], capture_output=True,
                           text=True, timeout=300, cwd=ROOT, env=env)
    assert child.returncode == 0, child.stderr[-3000:]
    return tuple(json.loads(child.stdout))


def test_a_refused_write_is_one_line_exit_1_the_old_file_kept(fmu_dir, tmp_path, child_env):
    fmus = ["--plant", str(fmu_dir / "BallScrewPlant.fmu"),
            "--controller-fmu", str(fmu_dir / "BallScrewController.fmu")]
    run = ["run", "--stop-time", "0.05", *fmus]
    cases = [  # (limits by extension, the command, the file kept as it was, what the one line says)
        ({"csv": 1000}, [*run, "--out", "{}/r.csv"], "r.csv", "cannot write {}/r.csv: File too large (errno 27); "
                                                              "the previous file is kept"),
        ({"png": 1000}, [*run, "--out", "{}/r.csv", "--plot", "{}/r.png"], "r.png",
         "cannot write {}/r.png: File too large (errno 27); the previous file is kept (the results were written "
         "to {}/r.csv)"),
        ({"parquet": 1000}, ["simulate", str(fmu_dir / "BallScrewSystem.ssp"), "--stop-time", "0.05",
                             "--out", "{}/s.parquet"], "s.parquet",
         "cannot write {}/s.parquet: File too large (errno 27); the previous file is kept"),
        ({"json": 10}, [*run, "--tolerance", "1e-3", "--out", "{}/r.csv", "--summary", "{}/r.json"], "r.json",
         "cannot write {}/r.json: File too large (errno 27); the previous file is kept (the results were written "
         "to {}/r.csv)"),
    ]
    for i, (limits, args, kept, message) in enumerate(cases):
        folder = tmp_path / f"case{i}"
        folder.mkdir()
        (folder / kept).write_text("the previous file\n")
        code, stderr = _limited(limits, [a.replace("{}", str(folder)) for a in args], child_env)
        assert code == 1 and stderr == f"ballscrew: error: {message.replace('{}', str(folder))}\n", (i, stderr)
        assert (folder / kept).read_text() == "the previous file\n", i
        written = {"r.png": ["r.csv", "r.png"], "r.json": ["r.csv", "r.json"]}.get(kept, [kept])
        assert sorted(p.name for p in folder.iterdir()) == written, i  # no temporary file left
        if kept in ("r.png", "r.json"):
            assert read_table(folder / "r.csv", units=True).size >= (501 if kept == "r.png" else 2), i
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_a_refused_new_file_says_nothing_was_written(tmp_path, child_env):
    rows = [{"controller": "aff", "sample": 0, "Kr": 1.0, "rms_error": 1e-9, "error": ""}]
    from ballscrew_cosim.cosim.studies.sweep import write_rows

    write_rows(rows, tmp_path / "s.csv")
    code, stderr = _limited({"png": 1000}, ["sweep", "--plot-only", "--out", str(tmp_path / "s.csv"),
                                            "--plot", str(tmp_path / "s.png")], child_env)
    assert code == 1 and stderr == (f"ballscrew: error: cannot write {tmp_path}/s.png: File too large (errno 27); "
                                    "nothing was written\n"), stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["child_tmp", "s.csv"]


def test_an_output_that_is_a_symbolic_link_is_written_through(tmp_path):
    """``--out`` naming a symbolic link writes the file it points to and keeps the link (the atomic
    replacement used to replace the link by a plain file, the linked file unchanged); a dangling link
    creates its target."""
    data = np.zeros(3, dtype=[("time", "f8"), ("a.x", "f8")])
    real, link = tmp_path / "real.csv", tmp_path / "link.csv"
    real.write_text("old\n")
    link.symlink_to(real)
    write_table(data, link)
    assert link.is_symlink() and link.readlink() == real
    assert read_table(real)["time"].tolist() == [0.0, 0.0, 0.0]
    dangling, missing = tmp_path / "dangling.csv", tmp_path / "sub" / "new.csv"
    dangling.symlink_to(missing)
    write_table(data, dangling)
    assert dangling.is_symlink() and read_table(missing).dtype.names == ("time", "a.x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling.csv", "link.csv", "real.csv", "sub"]
