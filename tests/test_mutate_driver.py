"""The mutation driver's arithmetic (``tests/mutate.py``; the driver itself runs in ``make mutate``, not
in CI): the score of a sampled run and its 95 % Wilson interval, against scipy's."""
from __future__ import annotations

import pytest
from scipy.stats import binomtest

from tests.mutate import Outcome


@pytest.mark.parametrize(("killed", "survived"), [(54, 6), (60, 0), (1, 0), (30, 30), (97, 3)])
def test_the_interval_of_a_sample_is_wilsons(killed, survived):
    outcome = Outcome("m.py", killed, survived, incompetent=2, pending=0, sampled_out=100, survivors=[])
    expected = binomtest(killed, killed + survived).proportion_ci(0.95, method="wilson")
    assert outcome.score == killed / (killed + survived)
    assert outcome.interval == pytest.approx((expected.low, expected.high), abs=1e-6)  # Z95 to 7 digits
