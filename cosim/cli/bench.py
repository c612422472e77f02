"""``ballscrew bench``: the cost of a communication step (``bench.md``, ``bench.json``,
``accuracy_cost.png`` in ``--out``)."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..files.paths import check_folder
from .argtypes import count, output_path, refused
from .common import FMU_FOLDERS


def add_parser(sub) -> None:
    bench = sub.add_parser("bench", help="measure the cost of a communication step (writes bench.md, bench.json)")
    bench.add_argument("--out", type=output_path, default=Path("results"))
    bench.add_argument("--repeats", type=count, default=5)
    bench.add_argument("--steps", type=count, default=20000)
    bench.add_argument("--fmus", choices=list(FMU_FOLDERS), default="python",
                       help="the pair of the sweep and accuracy-against-cost sections: python, the pythonfmu FMUs "
                            "(default), or native, the C FMUs; the step rows measure both pairs, which the targets "
                            "compare (the bench builds its own FMUs)")
    bench.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from ..studies.bench import run_bench

    with refused():
        check_folder(args.out, "--out")
    data = run_bench(args.out, repeats=args.repeats, steps=args.steps, fmus=args.fmus)
    print((args.out / "bench.md").read_text())
    return 0 if data else 1
