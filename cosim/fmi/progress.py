"""A progress bar (tqdm) for long runs: shown on a terminal only, and only after two seconds."""
from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm


@contextmanager
def progress_bar(total: int, description: str) -> Iterator[Callable[[int], None]]:
    """Yield ``advance(n)``; the bar appears after 2 s on a terminal, never when stderr is not a tty."""
    with tqdm(total=total, desc=description, unit="step", delay=2.0, disable=not sys.stderr.isatty(),
              leave=False, file=sys.stderr) as bar:
        yield bar.update
