"""Settings of the property-based (hypothesis) tests: deterministic in the default run, random in
the separate exploration run.

* ``ci`` (default, ``make test`` and CI): ``derandomize=True`` draws the same examples on every run
  from a seed fixed by each test's source, with no example database, so two runs run the same cases
  and give the same results. Failures found once are kept as explicit ``@example`` cases.
* ``explore`` (``make explore``, ``HYPOTHESIS_PROFILE=explore``; not in CI): random draws, 50 times
  as many examples per test, an example database under ``.hypothesis/`` so a counterexample found is
  replayed first on the next exploration run; hypothesis prints each falsifying example, to be
  pinned as an ``@example`` with a comment.
"""
from __future__ import annotations

import os

from hypothesis import settings
from hypothesis.database import DirectoryBasedExampleDatabase

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
EXPLORE_FACTOR = 50

settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("explore", derandomize=False, deadline=None, print_blob=True,
                          database=DirectoryBasedExampleDatabase(".hypothesis/examples"))
if PROFILE not in ("ci", "explore"):
    raise ValueError(f"HYPOTHESIS_PROFILE={PROFILE!r}: expected 'ci' or 'explore'")
settings.load_profile(PROFILE)


def examples(n: int) -> settings:
    """Settings for a property test that draws ``n`` examples in CI (x50 when exploring)."""
    return settings(max_examples=n * EXPLORE_FACTOR if PROFILE == "explore" else n)
