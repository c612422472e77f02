"""Mutation testing of ``model/`` and the FMI master with cosmic-ray (``make mutate``; not in CI).

One cosmic-ray session per module, against the test files that cover it, as configured in
``pyproject.toml`` under ``[tool.ballscrew-mutate]``: ``modules`` (module -> test files) and
``operators`` (regular expressions of the cosmic-ray operators used: a flipped or negated comparison,
a swapped arithmetic operator, a removed minus or ``not``, a negated condition, ``and``/``or``,
``True``/``False``, a nudged number, a loop that does not run, ``break``/``continue``).

cosmic-ray mutates the file in place, runs the tests (``-x``: the first failure kills) and puts the
file back; a run therefore needs the modules committed (refused otherwise), and whatever happens the
driver restores each module's text afterwards. ``--sample N`` runs a seeded random sample of N mutants
of each module (the rest marked skipped, "sampled out"): the report then gives the score with its 95 %
Wilson interval, since a sample's score is an estimate (the master's modules have too many mutants
for every one to run in the time of a session). Per module: the covering tests are run once unmutated
(they must pass; the per-mutant timeout is 4x their time, at least 20 s; a mutant that runs past it
counts as killed, as cosmic-ray counts it), then every mutant. Sessions live in ``build/mutation/``
and are resumed when the module is unchanged (``--fresh`` starts over; ``--retest-survivors`` runs
only the survivors again, after tests were added, and no pending mutant). The report,
``build/mutation/report.md``, gives per module the mutants, killed, survived and the score
``killed/(killed + survived)``, and lists every survivor with its file, line, operator and mutated line.

Usage: ``python -m tests.mutate [--fresh | --retest-survivors] [--sample N [--seed S]] [module ...]``
(default: every configured module).
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "mutation"
MIN_TIMEOUT = 20.0  # [s] per mutant (a mutant that loops counts as killed at the timeout: each one costs it)
TIMEOUT_FACTOR = 4.0  # x the unmutated run of the covering tests
SAMPLED_OUT = "sampled out"  # the output of a mutant that --sample did not draw
Z95 = 1.959964  # the two-sided 95 % quantile of the normal distribution


@dataclass
class Outcome:
    """One module's session: counts and the survivors (``file:line``, operator, mutated line)."""

    module: str
    killed: int
    survived: int
    incompetent: int
    pending: int
    sampled_out: int
    survivors: list[tuple[str, str, str]]

    @property
    def score(self) -> float:
        tried = self.killed + self.survived
        return self.killed / tried if tried else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        """The 95 % Wilson interval of the score (of every mutant, when a sample ran)."""
        n = self.killed + self.survived
        if not n:
            return float("nan"), float("nan")
        p, z2 = self.score, Z95**2
        centre = (p + z2 / (2 * n)) / (1 + z2 / n)
        half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
        return centre - half, centre + half


def settings() -> dict:
    import toml  # cosmic-ray's own TOML reader (tomllib is Python >= 3.11)

    return toml.loads((ROOT / "pyproject.toml").read_text())["tool"]["ballscrew-mutate"]


def _tool(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def _pytest(tests: list[str]) -> str:
    return f"{sys.executable} -m pytest -x -q -p no:cacheprovider " + " ".join(tests)


def _session_files(module: str) -> tuple[Path, Path, Path]:
    stem = module.replace("/", "_").removesuffix(".py")
    return OUT / f"{stem}.toml", OUT / f"{stem}.sqlite", OUT / f"{stem}.sha256"


def _config(module: str, tests: list[str], timeout: float, operators: list[str]) -> str:
    excluded = f"^(?!(?:{'|'.join(operators)})$)"  # every operator that none of the patterns matches
    return "\n".join([
        "[cosmic-ray]",
        f"module-path = {module!r}",
        f"timeout = {timeout:.1f}",
        "excluded-modules = []",
        f"test-command = {_pytest(tests)!r}",
        "",
        "[cosmic-ray.distributor]",
        'name = "local"',
        "",
        "[cosmic-ray.filters.operators-filter]",
        f"exclude-operators = [{excluded!r}]",
        "",
    ])


def _committed(module: str) -> bool:
    return subprocess.run(["git", "diff", "--quiet", "HEAD", "--", module], cwd=ROOT).returncode == 0


def run_module(module: str, tests: list[str], operators: list[str], fresh: bool, retest: bool,
               sample: tuple[int, int] | None = None) -> None:
    """Baseline, then the session of ``module`` (resumed if its text and ``sample`` are unchanged), or
    with ``retest`` its survivors again; ``sample`` (count, seed) draws the mutants that run."""
    with _own_temporary_folder():
        _run_session(module, tests, operators, fresh, retest, sample)


@contextmanager
def _own_temporary_folder() -> Iterator[None]:
    """``TMPDIR`` of the covering tests and the mutants: a folder in ``build/mutation/``, removed after
    the module (a mutant's tests killed at its timeout cannot clean up: their FMU extractions and
    pytest folders were left in the machine's temporary folder)."""
    folder = tempfile.mkdtemp(prefix="tmp_", dir=OUT)
    previous = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = folder
    try:
        yield
    finally:
        if previous is None:
            del os.environ["TMPDIR"]
        else:
            os.environ["TMPDIR"] = previous
        shutil.rmtree(folder, ignore_errors=True)


def _run_session(module: str, tests: list[str], operators: list[str], fresh: bool, retest: bool,
                 sample: tuple[int, int] | None) -> None:
    config, db, digest_file = _session_files(module)
    text = (ROOT / module).read_bytes()
    digest = hashlib.sha256(text + f"\nsample={sample}".encode()).hexdigest()
    start = time.monotonic()
    baseline = subprocess.run(_pytest(tests).split(), cwd=ROOT, capture_output=True, text=True)
    if baseline.returncode != 0:
        raise SystemExit(f"{module}: the covering tests fail unmutated:\n{baseline.stdout[-3000:]}")
    timeout = max(MIN_TIMEOUT, TIMEOUT_FACTOR * (time.monotonic() - start))
    config.write_text(_config(module, tests, timeout, operators))
    resumed = not fresh and db.exists() and digest_file.exists() and digest_file.read_text() == digest
    print(f"{module}: baseline {time.monotonic() - start:.0f} s, timeout {timeout:.0f} s per mutant"
          f"{', resumed' if resumed else ''}", flush=True)
    try:
        if not resumed:
            db.unlink(missing_ok=True)
            subprocess.run([_tool("cosmic-ray"), "init", str(config), str(db)], cwd=ROOT, check=True)
            subprocess.run([_tool("cr-filter-operators"), str(db), str(config)], cwd=ROOT, check=True)
            if sample is not None:
                _sample(db, *sample)
            digest_file.write_text(digest)
        if resumed and retest:
            _retest_survivors(db, _pytest(tests), timeout)
        else:
            _run_group([_tool("cosmic-ray"), "exec", str(config), str(db)])
    finally:
        if (ROOT / module).read_bytes() != text:  # an interrupted mutant: put the module back
            (ROOT / module).write_bytes(text)
            print(f"{module}: restored after an interrupted mutant", flush=True)


def _run_group(command: list[str]) -> None:
    """Run ``command`` in a process group of its own; if the driver is interrupted (Ctrl-C, SIGTERM),
    the whole group is killed before the module is restored (a cosmic-ray left running went on
    mutating the module after it was put back)."""
    child = subprocess.Popen(command, cwd=ROOT, start_new_session=True)
    try:
        if child.wait() != 0:
            raise subprocess.CalledProcessError(child.returncode, command)
    except BaseException:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
        raise


def _sample(db: Path, count: int, seed: int) -> None:
    """Keep ``count`` of the pending mutants in ``db``, drawn with ``seed``; the others are skipped."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(db), WorkDB.Mode.open) as work_db:
        pending = sorted(item.job_id for item in work_db.pending_work_items)
        drawn = set(random.Random(seed).sample(pending, min(count, len(pending))))
        out = [job for job in pending if job not in drawn]
        if out:
            work_db.set_multiple_results(out, WorkResult(worker_outcome=WorkerOutcome.SKIPPED, output=SAMPLED_OUT))
        print(f"{len(drawn)} of {len(pending)} mutants drawn (seed {seed})", flush=True)


def _retest_survivors(db: Path, test_command: str, timeout: float) -> None:
    """Each survivor of the session in ``db`` mutated and tested again (cosmic-ray's own worker), its
    result replaced."""
    from cosmic_ray.mutating import mutate_and_test
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome

    with use_db(str(db), WorkDB.Mode.open) as work_db:
        survivors = [item for item, result in work_db.completed_work_items
                     if result.test_outcome == TestOutcome.SURVIVED]
        for item in survivors:
            work_db.set_result(item.job_id, mutate_and_test(item.mutations, test_command, timeout))
        print(f"{len(survivors)} survivors tested again", flush=True)


def outcome(module: str) -> Outcome:
    """The counts and survivors of ``module``'s session."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    _, db, _ = _session_files(module)
    killed = survived = incompetent = pending = sampled_out = 0
    survivors = []
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        done = {item.job_id for item, _ in work_db.completed_work_items}
        pending = sum(1 for item in work_db.work_items if item.job_id not in done)
        for item, result in work_db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:  # by the operator filter or not drawn
                sampled_out += result.output == SAMPLED_OUT
                continue
            if result.worker_outcome != WorkerOutcome.NORMAL or result.test_outcome == TestOutcome.INCOMPETENT:
                incompetent += 1
            elif result.test_outcome == TestOutcome.KILLED:
                killed += 1
            else:
                survived += 1
                mutation = item.mutations[0]
                line = mutation.start_pos[0]
                changed = [d[1:].strip() for d in (result.diff or "").splitlines()
                           if d.startswith("+") and not d.startswith("+++")]
                survivors.append((f"{module}:{line}", mutation.operator_name.removeprefix("core/"),
                                  changed[0] if changed else ""))
    survivors.sort(key=lambda s: (int(s[0].rsplit(":", 1)[1]), s[1]))
    return Outcome(module, killed, survived, incompetent, pending, sampled_out, survivors)


def report(outcomes: list[Outcome]) -> str:
    lines = ["# Mutation testing (cosmic-ray, `make mutate`)", "",
             "| module | mutants | sampled out | killed | survived | incompetent | not run | "
             "score (95 % interval of a sample) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for o in outcomes:
        low, high = o.interval
        estimate = f" ({100 * low:.1f} to {100 * high:.1f} %)" if o.sampled_out else ""
        lines.append(f"| `{o.module}` | {o.killed + o.survived + o.incompetent + o.pending + o.sampled_out} | "
                     f"{o.sampled_out} | {o.killed} | {o.survived} | {o.incompetent} | {o.pending} | "
                     f"{100 * o.score:.1f} %{estimate} |")
    lines += ["", "## Survivors", "", "| where | operator | mutated line |", "| --- | --- | --- |"]
    for o in outcomes:
        lines += [f"| `{where}` | {operator} | `{_cell(text)}` |" for where, operator, text in o.survivors]
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.mutate", description=__doc__.split("\n\n")[0])
    parser.add_argument("modules", nargs="*", help="modules to mutate (default: every configured one)")
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument("--fresh", action="store_true", help="start every session over")
    choice.add_argument("--retest-survivors", action="store_true", help="run the survivors again (new tests)")
    parser.add_argument("--sample", type=int, metavar="N", help="run N mutants of each module, drawn at random")
    parser.add_argument("--seed", type=int, default=0, help="the draw of --sample (default 0)")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))  # unwind: restore the module
    if args.sample is not None and args.sample < 1:
        parser.error(f"--sample {args.sample}: must be at least 1")
    config = settings()
    modules = args.modules or list(config["modules"])
    unknown = [m for m in modules if m not in config["modules"]]
    if unknown:
        parser.error(f"module {unknown[0]!r} is not configured (configured: {', '.join(config['modules'])})")
    dirty = [m for m in modules if not _committed(m)]
    if dirty:
        parser.error(f"{dirty[0]} has uncommitted changes: the mutants are applied in place, commit it first")
    OUT.mkdir(parents=True, exist_ok=True)
    for module in modules:
        run_module(module, config["modules"][module], config["operators"], args.fresh, args.retest_survivors,
                   None if args.sample is None else (args.sample, args.seed))
    text = report([outcome(m) for m in modules if _session_files(m)[1].exists()])
    (OUT / "report.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
