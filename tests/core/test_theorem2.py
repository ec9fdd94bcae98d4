"""The synthetic Theorem-2 check (scripts/theorem2_check.py) on fewer trials than the script's 2000."""

import itertools

from theorem2_check import MixturePolicy, failure_pick_rates, format_table

NS = [2, 4, 8, 12, 24]


def test_failure_pick_rate_falls_with_n_and_beats_the_plain_sampler():
    rows = failure_pick_rates(MixturePolicy(), NS, trials=800, seed=1)
    sdn = [row.sdn for row in rows]
    assert all(later <= earlier for earlier, later in itertools.pairwise(sdn)), sdn
    assert sdn[-1] < sdn[0] / 5
    at_12 = rows[NS.index(12)]
    assert at_12.sdn < at_12.plain / 5
    for row in rows:
        # no selection avoids a failure when every candidate is one; and the plain sampler picks at p_fail
        assert row.sdn >= row.all_failures
        assert abs(row.plain - MixturePolicy().p_fail) < 0.06
        # the failure mode is the smoother one, so stage 2 alone would pick it more often than chance
        assert row.smoothness_only > row.plain
    assert "| 12 | 6 / 3 |" in format_table(rows, 800)
