"""The documentation: the guide builds, its links hold, and every command line it shows runs.

* ``mkdocs build --strict`` of ``mkdocs.yml`` into a temporary folder (removed): a warning (a broken
  link or anchor, a page missing from the navigation, a docstring the API reference cannot render)
  fails it.
* The README is the front door, at most :data:`README_LINES` lines, and its relative links name files
  (and headings) that exist: MkDocs checks the pages of ``docs/``, not the README.
* Every command line of the README and of ``docs/`` that starts with ``ballscrew`` or ``make``:
  each ``--option`` it uses must be one the command accepts (read from its ``--help``, so a renamed
  option fails here, in text and shell blocks alike); each ``ballscrew`` line of a shell block that
  runs in seconds is run, in a temporary folder holding a copy of the session's FMUs as ``dist/``,
  with the stop time shortened to :data:`SHORT_STOP` (and a sweep to 2 samples on 1 worker), and
  must exit 0; ``paper`` and ``bench`` (minutes) and lines with placeholders get the option check
  only; each ``make`` target must exist (``make -n``), and the ``ballscrew`` lines of its recipe
  get the option check.
* Every Python block of those pages that starts with an import runs (in the same temporary folder,
  a page's blocks one after the other in one interpreter, ``stop_time=`` shortened to
  :data:`SHORT_STOP`); the other Python blocks are fragments of a script shown beside them.
* The variable tables of ``docs/fmus.md`` are the built FMUs' modelDescriptions, and the README's
  summary of the statuses links to the guide's table and holds in each of its rows.
* The API reference renders every name of ``ballscrew_cosim.cosim.__all__``; each function and class
  it renders that takes parameters has a numpydoc ``Parameters`` section (read by griffe's numpy
  parser, the one the reference is rendered with) naming exactly its parameters, in order (a
  dataclass: its fields); so do the public methods of those classes that have a docstring.
"""
from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import json
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import griffe
import pytest
from markdown.extensions.toc import slugify

import ballscrew_cosim.cosim as api

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
README_LINES = 250
SHORT_STOP = "0.05"  # [s] of a documented run
SHELL = ("sh", "bash", "shell", "console")
LONG = {"paper", "bench"}  # minutes even when shortened: the option check only
# A placeholder of a command line: an ellipsis, HOST, an <angle-bracketed> name, or a usage synopsis's
# optional part (`[--option ...]`, `[SYSTEM.ssp]`); other brackets (a file name, a glob) are literal.
PLACEHOLDER = re.compile(r"\.\.\.|\bHOST\b|<[^>]*>|\[(?:--?\w|[A-Z][A-Za-z0-9_.]*\])")
FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>```+|~~~+)[ \t]*(?P<info>[\w-]*)[^\n]*\n"
                   r"(?P<body>.*?)^(?P=indent)(?P=fence)[ \t]*$", re.M | re.S)


def fenced_blocks(path: Path) -> list[tuple[str, str]]:
    """``(info, body)`` of each fenced block of ``path``, dedented."""
    return [(b["info"], textwrap.dedent(b["body"])) for b in FENCE.finditer(path.read_text())]


def fenced_commands(path: Path) -> list[tuple[str, bool, list[str]]]:
    """``(line, in a shell block, argv)`` of each command starting with ``ballscrew`` or ``make`` in the
    fenced blocks of ``path`` (continuation lines joined, comments dropped)."""
    found = []
    for info, body in fenced_blocks(path):
        for line in body.replace("\\\n", " ").splitlines():
            argv = shlex.split(line, comments=True)
            if argv and argv[0] in ("ballscrew", "make"):
                found.append((line.strip(), info in SHELL, argv))
    return found


COMMANDS = [(path.relative_to(ROOT).as_posix(), *command) for path in PAGES for command in fenced_commands(path)]

_CHILD = textwrap.dedent("""
    import contextlib, io, json, runpy, sys, traceback
    results = []
    for argv in json.load(sys.stdin):
        out, err = io.StringIO(), io.StringIO()
        sys.argv = ["ballscrew", *argv]
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_module("ballscrew_cosim.cosim", run_name="__main__")
                code = 0
            except SystemExit as exc:
                code = exc.code or 0
            except BaseException:
                code = "traceback"
                traceback.print_exc(limit=5)
        results.append([code, out.getvalue()[-20000:], err.getvalue()[-3000:]])
    print(json.dumps(results))
""")


def ballscrew_batch(argvs: list[list[str]], cwd: Path, env: dict) -> list[tuple[object, str, str]]:
    """Each ``ballscrew`` command line of ``argvs`` in one child (``python -m ballscrew_cosim.cosim``,
    one interpreter start for all): exit code, standard output, standard error."""
    child = subprocess.run([sys.executable, "-c", _CHILD], input=json.dumps(argvs), capture_output=True, text=True,
                           timeout=600, cwd=cwd, env=env)
    assert child.returncode == 0, child.stderr[-3000:]
    return json.loads(child.stdout)


def options(argv: list[str]) -> list[str]:
    return [a.split("=")[0] for a in argv if a.startswith("--")]


def shortened(argv: list[str]) -> list[str]:
    """A documented ``ballscrew`` command made short: the stop time :data:`SHORT_STOP`, a sweep of 2
    samples on 1 local worker."""
    args = list(argv[1:])
    command = args[0]

    def put(option: str, value: str) -> None:
        if option in args:
            args[args.index(option) + 1] = value
        else:
            args.extend([option, value])
    if command in ("run", "simulate", "plant", "sweep") and "--plot-only" not in args:
        put("--stop-time", SHORT_STOP)
    if command == "sweep" and "--plot-only" not in args:
        put("--samples", "2")
        put("--workers", "1")
    return args


def runnable(line: str, shell: bool, argv: list[str]) -> bool:
    return shell and argv[0] == "ballscrew" and argv[1] not in LONG and not PLACEHOLDER.search(line)


@pytest.fixture(scope="module")
def help_texts(tmp_path_factory, child_env_module):
    """The options (``--name``) of ``ballscrew COMMAND --help`` of every command the pages name."""
    commands = sorted({argv[1] for *_, argv in COMMANDS if argv[0] == "ballscrew"} | {"run"})
    results = ballscrew_batch([[c, "--help"] for c in commands], tmp_path_factory.mktemp("help"), child_env_module)
    assert all(code == 0 for code, _, _ in results), results
    return {c: set(re.findall(r"--[\w-]+", out)) for c, (_, out, _) in zip(commands, results, strict=True)}


@pytest.fixture(scope="module")
def child_env_module(tmp_path_factory):
    import os

    folder = tmp_path_factory.mktemp("docs_child_tmp")
    yield {**os.environ, "TMPDIR": str(folder), "MPLBACKEND": "Agg"}
    leftovers = list(folder.iterdir())
    shutil.rmtree(folder, ignore_errors=True)
    assert not leftovers, leftovers


def test_the_guide_builds_strictly(tmp_path, child_env):
    site = tmp_path / "site"
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                            str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                           capture_output=True, text=True, timeout=300, env=child_env)
    assert build.returncode == 0, build.stderr[-5000:]
    assert "WARNING" not in build.stderr, build.stderr[-5000:]
    api = (site / "api" / "index.html").read_text()
    for name in ("simulate_system", "run_system", "read_ssp", "CosimError", "FmuError", "preset"):
        assert re.search(rf'id="ballscrew_cosim\.[\w.]*\.{name}"', api), name
    roles = re.findall(r":[a-z]+:<code>", api)  # a docstring's Sphinx role shown verbatim (docs/_hooks)
    assert not roles and "<code>run_system</code>" in api, roles[:5]
    assert not any(Path(child_env["TMPDIR"]).iterdir())  # the hook's link tree is gone
    shutil.rmtree(site)


def test_readme_is_the_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= README_LINES
    assert "docs/aff_400nm_dual-mode.png" in text


def _anchors(path: Path) -> set[str]:
    return {slugify(re.sub(r"[`*]", "", m.group(1)).strip(), "-")
            for m in re.finditer(r"^#+\s+(.*?)\s*#*$", path.read_text(), re.M)}


def test_readme_links_name_what_exists():
    text = re.sub(r"```.*?```", "", (ROOT / "README.md").read_text(), flags=re.S)
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links
    for link in links:
        if re.match(r"[a-z]+:", link):
            continue
        target, _, anchor = link.partition("#")
        path = ROOT / target if target else ROOT / "README.md"
        assert path.exists(), link
        if anchor:
            assert anchor in _anchors(path), link


def test_the_pages_show_commands():
    """The extraction finds what the pages show (a broken fence pattern would test nothing)."""
    lines = {line for _, line, _, _ in COMMANDS}
    assert any(line.startswith("make run") for line in lines) and any(line.startswith("make test") for line in lines)
    assert sum(1 for _, line, shell, argv in COMMANDS if runnable(line, shell, argv)) >= 8
    assert {argv[1] for *_, argv in COMMANDS if argv[0] == "ballscrew"} >= {"run", "simulate", "sweep", "paper",
                                                                           "bench", "build", "plant", "ssp"}


def test_placeholders_are_what_they_look_like():
    """The placeholder pattern takes a synopsis's optional parts and names, not every bracket."""
    for line in ("ballscrew run [--preset NAME]", "ballscrew simulate [SYSTEM.ssp] --out FILE.csv",
                 "ballscrew sweep --scheduler tcp://HOST:8786", "ballscrew run --out <file>",
                 "ballscrew simulate --set NAME.VAR=... --out x.csv"):
        assert PLACEHOLDER.search(line), line
    for line in ("ballscrew run --out 'results/run[1].csv'", "ballscrew plant --out results/p.csv",
                 "ballscrew run --set controller.Kc=1800 --plot 'a [x].png'"):
        assert not PLACEHOLDER.search(line), line


def test_every_command_is_on_the_command_line_page(tmp_path, child_env_module):
    """Every subcommand ``ballscrew --help`` lists is shown on ``docs/command-line.md`` (as
    ``ballscrew NAME`` in a fenced block): a new command without its documentation fails here."""
    [(code, out, _)] = ballscrew_batch([["--help"]], tmp_path, child_env_module)
    assert code == 0
    commands = set(re.search(r"\{([\w,-]+)\}", out).group(1).split(","))
    assert {"run", "simulate", "interop"} <= commands
    shown = {argv[1] for *_, argv in (c for c in COMMANDS if c[0] == "docs/command-line.md")
             if argv[0] == "ballscrew" and len(argv) > 1}
    missing = sorted(commands - shown)
    assert not missing, f"`ballscrew {missing}` not on docs/command-line.md"


def test_every_documented_option_exists(help_texts):
    for page, line, _, argv in COMMANDS:
        if argv[0] == "ballscrew":
            unknown = [o for o in options(argv) if o not in help_texts[argv[1]]]
            assert not unknown, f"{page}: {line}: {unknown} not in `ballscrew {argv[1]} --help`"


def test_every_documented_make_target_exists(help_texts):
    targets = sorted({argv[1] if len(argv) > 1 else "" for _, _, _, argv in COMMANDS if argv[0] == "make"})
    assert targets and "" not in targets
    for target in targets:
        dry = subprocess.run(["make", "-n", "-C", str(ROOT), target], capture_output=True, text=True, timeout=60)
        assert dry.returncode == 0, (target, dry.stderr)
        for recipe in dry.stdout.replace("\\\n", " ").splitlines():
            argv = shlex.split(recipe)
            if argv and argv[0].endswith("/ballscrew"):
                unknown = [o for o in options(argv) if o not in help_texts[argv[1]]]
                assert not unknown, f"make {target}: {recipe}: {unknown}"


def test_every_documented_command_runs(fmu_dir, tmp_path, child_env_module):
    """The runnable lines in page order (a later line may read what an earlier one wrote, as a
    reader following the page would), batched in one child; ``build`` and ``ssp``, which rewrite
    ``dist/``, each in a child of its own: in a process that has loaded an FMU, ``import pythonfmu``
    finds the FMU's bundled copy, which has no binaries, and the build writes FMUs without them."""
    shutil.copytree(fmu_dir, tmp_path / "dist")
    chosen = [(page, line, argv) for page, line, shell, argv in COMMANDS if runnable(line, shell, argv)]
    batches: list[list[tuple[str, str, list[str]]]] = [[]]
    for item in chosen:
        alone = item[2][1] in ("build", "ssp")
        if alone and batches[-1]:
            batches.append([])
        batches[-1].append(item)
        if alone:
            batches.append([])
    failed = []
    for batch in filter(None, batches):
        results = ballscrew_batch([shortened(argv) for _, _, argv in batch], tmp_path, child_env_module)
        failed += [f"{page}: {line}\n  -> exit {code}: {err.strip()[-500:]}"
                   for (page, line, _), (code, _, err) in zip(batch, results, strict=True) if code != 0]
    assert not failed, "\n".join(failed)


_SCRIPTS = textwrap.dedent("""
    import json, sys, traceback
    failed = []
    for page, script in json.load(sys.stdin).items():
        try:
            exec(compile(script, page, "exec"), {"__name__": "__main__"})
        except BaseException:
            failed.append(page + ":\\n" + traceback.format_exc(limit=4))
    print(json.dumps(failed))
""")


def test_every_python_block_that_is_a_script_runs(fmu_dir, tmp_path, child_env_module):
    """Each page's script blocks in a namespace of their own, all pages in one child."""
    shutil.copytree(fmu_dir, tmp_path / "dist")
    scripts = {}
    for path in PAGES:
        blocks = [body for info, body in fenced_blocks(path) if info == "python" and re.match(r"(from|import) ", body)]
        if blocks:
            scripts[path.relative_to(ROOT).as_posix()] = re.sub(r"stop_time=[0-9.e+-]+", f"stop_time={SHORT_STOP}",
                                                                "\n".join(blocks))
    assert "README.md" in scripts and "docs/master.md" in scripts
    child = subprocess.run([sys.executable, "-c", _SCRIPTS], input=json.dumps(scripts), cwd=tmp_path,
                           env=child_env_module, capture_output=True, text=True, timeout=300)
    assert child.returncode == 0, child.stderr[-3000:]
    failed = json.loads(child.stdout.splitlines()[-1])
    assert not failed, "\n".join(failed)


def _table(text: str, header: str) -> list[list[str]]:
    """The rows of the Markdown table that follows the line ``header`` (cells unescaped, code marks dropped)."""
    lines = text[text.index(header):].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = re.split(r"(?<!\\)\|", line.strip()[1:-1])
        rows.append([c.strip().replace("\\|", "|").strip("`") for c in cells])
    return rows


@pytest.mark.parametrize("model", ["BallScrewPlant", "BallScrewController"])
def test_the_variable_tables_are_the_model_descriptions(fmu_dir, model):
    from fmpy import read_model_description

    rows = _table((ROOT / "docs" / "fmus.md").read_text(), f"### {model}")
    described = read_model_description(str(fmu_dir / f"{model}.fmu"))
    expected = [[v.name, v.causality, v.variability, v.type, v.unit or "", "" if v.start is None else v.start,
                 v.description or ""] for v in described.modelVariables]
    assert [r[:4] + r[4:5] + r[6:] for r in rows] == [e[:5] + e[6:] for e in expected]
    for row, e in zip(rows, expected, strict=True):  # start values: numbers compared as numbers
        if e[3] == "Real" and e[5] != "":
            assert float(row[5]) == float(e[5]), row
        else:
            assert row[5] == e[5], row


def test_the_readme_statuses_are_the_guides():
    """The README's summary of the statuses links to the guide's table, and what it says holds in
    every row of that table: both columns (pythonfmu and native) are there, each row's pythonfmu
    fmi2Fatal is a native fmi2Error, and a pythonfmu fmi2Discard is a native fmi2Discard."""
    readme, guide = (ROOT / "README.md").read_text(), (ROOT / "docs" / "fmus.md").read_text()
    summary = readme[readme.index("## Bad input and statuses"):]
    summary = summary[:summary.index("](docs/fmus.md#bad-input-and-statuses)")]  # the link ends it
    assert "\n## " not in summary
    assert "bad-input-and-statuses" in _anchors(ROOT / "docs" / "fmus.md")
    assert all(f"**{status}**" in summary for status in ("fmi2Fatal", "fmi2Error", "fmi2Discard"))
    assert len(summary.splitlines()) <= 12 and "| misuse |" not in summary  # a summary, not the table again
    header = "| misuse | status | native FMUs |"
    assert header in guide
    rows = _table(guide, header)
    assert len(rows) >= 15
    for row in rows:
        python, native = row[1], row[2]
        assert python.startswith(("fmi2Fatal", "fmi2Discard")), row
        if python.startswith("fmi2Fatal"):
            assert native.startswith("fmi2Error"), row
        else:
            assert native == python, row


def test_the_source_paths_the_pages_name_exist():
    """A file or folder of the tree named in backquotes (``cosim/fmi/master.py``) exists: a moved or
    renamed module shows up here."""
    named = {m for path in PAGES for m in re.findall(r"`((?:cosim|model|fmu_build|tests|examples|docs)/[\w/.-]*)`",
                                                     path.read_text())}
    assert len(named) > 20
    missing = sorted(p for p in named if not (ROOT / p).exists())
    assert not missing, missing



def documented_parameters(obj: object) -> list[str] | None:
    """The names of the numpydoc ``Parameters`` section of ``obj``'s docstring, in order (``x, y : float``
    is two), ``None`` if it has none: griffe's numpy parser, as mkdocstrings reads it."""
    docstring = griffe.Docstring(inspect.getdoc(obj) or "", parser="numpy")
    sections = [s for s in docstring.parse(warnings=False) if s.kind is griffe.DocstringSectionKind.parameters]
    return [p.name.lstrip("*") for section in sections for p in section.value] if sections else None


def signature_parameters(obj: object) -> list[str]:
    """The parameters of a function (``self`` left out) or of a class's constructor, a dataclass's
    fields; none for an enumeration (its members are its values) or a class whose constructor is a
    builtin's (``CosimError`` is ``Exception(*args)``)."""
    if inspect.isclass(obj) and issubclass(obj, enum.Enum):
        return []
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj) if f.init]
    try:
        signature = inspect.signature(obj)
    except ValueError:
        return []
    return [name for name in signature.parameters if name != "self"]


def _api_page() -> tuple[dict[str, object], list[str]]:
    """Every object the API reference renders (the ``members`` of the ``::: module`` blocks of
    ``docs/api.md``), by the name it renders, and the names of ``ballscrew_cosim.cosim.__all__`` it
    does not render (whatever they are: a constant such as ``PRESETS`` too)."""
    found: dict[str, object] = {}
    for block in (ROOT / "docs" / "api.md").read_text().split("\n::: ")[1:]:
        module = importlib.import_module(block.split()[0])
        members = re.search(r"^ +members: \[([^\]]*)\]", block, re.M)
        assert members, block[:200]
        for name in (m.strip() for m in members.group(1).split(",")):
            found[f"{module.__name__}.{name}"] = getattr(module, name)
    shown = {id(obj) for obj in found.values()}
    return found, sorted(name for name in api.__all__ if id(getattr(api, name)) not in shown)


SHOWN, UNRENDERED = _api_page()
#: The functions and classes the page renders, and those of ``__all__`` it does not (their check fails
#: below, and their parameters are checked all the same)
RENDERED = {name: obj for name, obj in sorted({**SHOWN, **{f"ballscrew_cosim.cosim.{n}": getattr(api, n)
                                                            for n in UNRENDERED}}.items())
            if inspect.isclass(obj) or inspect.isfunction(obj)}


def test_the_api_reference_renders_every_public_name():
    assert not UNRENDERED, UNRENDERED
    assert "PRESETS" in api.__all__ and any(name.endswith(".PRESETS") for name in SHOWN)  # a constant counts


@pytest.mark.parametrize("name", sorted(RENDERED))
def test_each_public_name_documents_its_parameters(name):
    obj = RENDERED[name]
    expected, documented = signature_parameters(obj), documented_parameters(obj)
    if expected:
        assert documented is not None, f"{name}: no numpydoc Parameters section for {expected}"
    assert (documented or []) == expected, f"{name}: documented {documented}, signature {expected}"


def test_the_parameter_check_sees_the_public_names():
    """Not vacuous: most public names take parameters, and the parser reads a section."""
    taking = [name.rsplit(".", 1)[1] for name, obj in RENDERED.items() if signature_parameters(obj)]
    assert len(taking) >= 20
    assert {"simulate_system", "SystemSpec", "PlantParams", "Master", "FmiCallError"} <= set(taking)
    assert documented_parameters(api.preset) == ["name"]
    assert documented_parameters(api.run_system) == signature_parameters(api.SystemSpec) == \
        [f.name for f in dataclasses.fields(api.SystemSpec)]


METHODS = sorted({(f"{name}.{method}", member) for name, obj in RENDERED.items() if inspect.isclass(obj)
                  for method, member in vars(obj).items()
                  if inspect.isfunction(member) and not method.startswith("_") and member.__doc__}, key=lambda m: m[0])


def test_the_method_check_sees_the_methods():
    assert len(METHODS) >= 20 and "ballscrew_cosim.cosim.fmi.fixed.FixedStepping.restore" in dict(METHODS)


@pytest.mark.parametrize(("name", "method"), METHODS, ids=[name for name, _ in METHODS])
def test_each_documented_public_method_documents_its_parameters(name, method):
    expected, documented = signature_parameters(method), documented_parameters(method)
    if expected:
        assert documented is not None, f"{name}: no numpydoc Parameters section for {expected}"
    assert (documented or []) == expected, f"{name}: documented {documented}, signature {expected}"
