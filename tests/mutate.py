"""Mutation testing of ``model/`` and the FMI master with cosmic-ray (``make mutate``; not in CI).

One cosmic-ray session per module, against the test files that cover it, as configured in
``pyproject.toml`` under ``[tool.ballscrew-mutate]``: ``modules`` (module -> test files) and
``operators`` (regular expressions of the cosmic-ray operators used: a flipped or negated comparison,
a swapped arithmetic operator, a removed minus or ``not``, a negated condition, ``and``/``or``,
``True``/``False``, a nudged number, a loop that does not run, ``break``/``continue``).

cosmic-ray mutates the file in place, runs the tests (``-x``: the first failure kills) and puts the
file back; a run therefore needs the modules committed (refused otherwise), and whatever happens the
driver restores each module's text afterwards. Per module: the covering tests are run once unmutated
(they must pass; the per-mutant timeout is 4x their time, at least 60 s; a mutant that runs past it
counts as killed, as cosmic-ray counts it), then every mutant. Sessions live in ``build/mutation/``
and are resumed when the module is unchanged (``--fresh`` starts over; ``--retest-survivors`` runs
only the survivors again, after tests were added, and no pending mutant). The report,
``build/mutation/report.md``, gives per module the mutants, killed, survived and the score
``killed/(killed + survived)``, and lists every survivor with its file, line, operator and mutated line.

Usage: ``python -m tests.mutate [--fresh | --retest-survivors] [module ...]`` (default: every configured
module).
"""
from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "mutation"
MIN_TIMEOUT = 60.0  # [s] per mutant
TIMEOUT_FACTOR = 4.0  # x the unmutated run of the covering tests


@dataclass
class Outcome:
    """One module's session: counts and the survivors (``file:line``, operator, mutated line)."""

    module: str
    killed: int
    survived: int
    incompetent: int
    pending: int
    survivors: list[tuple[str, str, str]]

    @property
    def score(self) -> float:
        tried = self.killed + self.survived
        return self.killed / tried if tried else float("nan")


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


def run_module(module: str, tests: list[str], operators: list[str], fresh: bool, retest: bool) -> None:
    """Baseline, then the session of ``module`` (resumed if its text is unchanged), or with ``retest``
    its survivors again."""
    config, db, digest_file = _session_files(module)
    text = (ROOT / module).read_bytes()
    digest = hashlib.sha256(text).hexdigest()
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
            digest_file.write_text(digest)
        if resumed and retest:
            _retest_survivors(db, _pytest(tests), timeout)
        else:
            subprocess.run([_tool("cosmic-ray"), "exec", str(config), str(db)], cwd=ROOT, check=True)
    finally:
        if (ROOT / module).read_bytes() != text:  # an interrupted mutant: put the module back
            (ROOT / module).write_bytes(text)
            print(f"{module}: restored after an interrupted mutant", flush=True)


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
    killed = survived = incompetent = pending = 0
    survivors = []
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        done = {item.job_id for item, _ in work_db.completed_work_items}
        pending = sum(1 for item in work_db.work_items if item.job_id not in done)
        for item, result in work_db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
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
    return Outcome(module, killed, survived, incompetent, pending, survivors)


def report(outcomes: list[Outcome]) -> str:
    lines = ["# Mutation testing (cosmic-ray, `make mutate`)", "",
             "| module | mutants | killed | survived | incompetent | not run | score |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for o in outcomes:
        lines.append(f"| `{o.module}` | {o.killed + o.survived + o.incompetent + o.pending} | {o.killed} | "
                     f"{o.survived} | {o.incompetent} | {o.pending} | {100 * o.score:.1f} % |")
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
    args = parser.parse_args(argv)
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
        run_module(module, config["modules"][module], config["operators"], args.fresh, args.retest_survivors)
    text = report([outcome(m) for m in modules if _session_files(m)[1].exists()])
    (OUT / "report.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
