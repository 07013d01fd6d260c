"""The one statistics procedure: estimates, intervals, verdicts and Holm (twomass.analysis.inference).

Checked against scipy's own tests and distributions, and on numbers whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from twomass.analysis import inference
from twomass.analysis.inference import (
    hodges_lehmann,
    holm,
    mann_whitney_cdf,
    paired_median,
    sign_test_rank,
    spread_difference,
)


@pytest.mark.parametrize("n,m", [(1, 1), (3, 4), (5, 5), (6, 9), (10, 10), (25, 25), (40, 7)])
def test_mann_whitney_distribution_is_scipys_exact_one(n, m):
    """P(U <= u) of the q-binomial product equals scipy's exact Mann–Whitney p-values (no ties)."""
    cdf = mann_whitney_cdf(n, m)
    assert cdf.size == n * m + 1 and cdf[-1] == pytest.approx(1.0)
    rng = np.random.default_rng(n * 100 + m)
    for shift in (0.0, 0.7, 2.0):
        a, b = rng.normal(size=n), rng.normal(size=m) + shift
        r = stats.mannwhitneyu(b, a, method="exact")
        u = min(r.statistic, n * m - r.statistic)
        assert min(1.0, 2 * cdf[int(u)]) == pytest.approx(r.pvalue, abs=1e-12)


def test_sign_test_rank_and_its_confidence():
    """The binomial order statistics: the textbook values at 95 %."""
    assert sign_test_rank(5) == (1, pytest.approx(0.9375))  # five pairs cannot reach 95 %
    assert sign_test_rank(6) == (1, pytest.approx(1 - 2 / 64))
    assert sign_test_rank(10) == (2, pytest.approx(1 - 2 * 11 / 1024))
    k, conf = sign_test_rank(25)
    assert k == 8 and conf == pytest.approx(1 - 2 * stats.binom.cdf(7, 25, 0.5)) and conf >= 0.95


def test_paired_verdict_is_exactly_the_interval_excluding_zero():
    """Over many random sets the sign-test p-value is at most 1 - confidence exactly when the
    interval excludes zero, and it is scipy's binomial test where no difference is zero."""
    rng = np.random.default_rng(4)
    for _ in range(300):
        n = int(rng.integers(6, 30))
        a = rng.normal(size=n)
        b = a + rng.normal(rng.normal(0, 0.5), 1.0, n)
        e = paired_median(a, b)
        assert (e.p_value <= 1 - e.confidence + 1e-12) == e.excludes_zero
        assert e.verdict == ("better" if e.high < 0 else "worse" if e.low > 0 else "no clear change")
        neg = int(np.sum(b - a < 0))
        assert e.p_value == pytest.approx(stats.binomtest(neg, n).pvalue)
        assert e.estimate == pytest.approx(np.median(b - a)) and e.low <= e.estimate <= e.high


def test_unpaired_verdict_is_exactly_the_interval_excluding_zero():
    """Below ten runs a side Mann–Whitney's exact interval (p = scipy's exact p); from ten,
    Brunner–Munzel's inverted over the shift (p = scipy's at zero shift). Either way the verdict is
    exactly p <= 1 - confidence."""
    import warnings

    rng = np.random.default_rng(5)
    for _ in range(200):
        n, m = (int(v) for v in rng.integers(6, 20, 2))
        a, b = rng.normal(size=n), rng.normal(rng.normal(0, 1), rng.uniform(0.3, 2.0), m)
        e = hodges_lehmann(a, b)
        assert (e.p_value <= 1 - e.confidence + 1e-12) == e.excludes_zero
        assert e.estimate == pytest.approx(np.median(np.subtract.outer(b, a))) and e.confidence >= 0.95
        if min(n, m) < inference.BRUNNER_MUNZEL_RUNS:
            assert e.p_value == pytest.approx(stats.mannwhitneyu(b, a, method="exact").pvalue, abs=1e-12)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                p = stats.brunnermunzel(a, b).pvalue
            assert e.p_value == (pytest.approx(p, rel=1e-12) if np.isfinite(p) else 0.0)  # full separation
            assert "Brunner–Munzel" in e.method


def test_the_brunner_munzel_interval_is_every_shift_the_test_keeps():
    """The bisection finds what trying every cell between distinct differences finds, on tied data."""
    import warnings

    rng = np.random.default_rng(8)
    for _ in range(40):
        n, m = (int(v) for v in rng.integers(10, 25, 2))
        a = np.round(rng.normal(0, 1, n), 1)
        b = np.round(rng.normal(rng.normal(0, 1), rng.uniform(0.3, 2.0), m), 1)
        u = np.unique(np.subtract.outer(b, a))
        kept = []
        for i in range(1, u.size):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                p = stats.brunnermunzel(a, b - 0.5 * (u[i - 1] + u[i])).pvalue
            if np.isfinite(p) and p > 0.05:
                kept.append(i)
        e = hodges_lehmann(a, b)
        assert (e.low, e.high) == (u[min(kept) - 1], u[max(kept)])


def test_hodges_lehmann_interval_of_a_known_shift():
    """B = A + 3 exactly: every difference of the same run is 3, the shift estimate is near 3 and
    the interval holds it; a large shift is a clear change."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=15)
    e = hodges_lehmann(a, rng.normal(size=15) + 3.0)
    assert e.low < 3.0 < e.high and e.verdict == "worse" and e.estimand == "hodges_lehmann_shift"


def test_ties_make_intervals_conservative_not_narrow():
    """Encoder counts tie: pairs that all differ by exactly one count give that count, a zero-width
    interval and a clear verdict; a set equal to itself gives zero and no clear change."""
    q = 2 * math.pi / 8192
    a = np.round(np.random.default_rng(1).normal(0, 20, 12)) * q
    e = paired_median(a, a + q)
    assert e.estimate == pytest.approx(q) and e.low == pytest.approx(q) and e.high == pytest.approx(q)
    assert e.verdict == "worse"
    same = paired_median(a, a)
    assert same.estimate == same.low == same.high == 0 and same.verdict == "no clear change" and same.p_value == 1


def test_spread_interval_and_its_p_value_agree():
    rng = np.random.default_rng(2)
    a = rng.normal(0, 1, 25)
    wide = spread_difference(a, 3 * a + rng.normal(0, 0.1, 25), paired=True)
    assert wide.low > 0 and wide.verdict == "worse" and wide.p_value <= 0.05 and wide.estimand == "std_difference"
    same = spread_difference(a, a + rng.normal(0, 0.01, 25), paired=True)
    assert same.low < 0 < same.high and same.verdict == "no clear change" and same.p_value > 0.05
    first = spread_difference(a, 2 * a, paired=True)  # seeded: the same interval twice
    assert first == spread_difference(a, 2 * a, paired=True)


def test_spread_of_few_runs_has_no_interval():
    """Below SPREAD_MIN_RUNS pairs, and for unpaired sets of any size, the bootstrap under-covers
    (the coverage benchmark): no interval, the change alone."""
    rng = np.random.default_rng(3)
    for paired, n in ((True, inference.SPREAD_MIN_RUNS - 1), (False, 200)):  # unpaired: never (measured)
        e = spread_difference(rng.normal(size=n), rng.normal(0, 5, n), paired=paired)
        assert math.isnan(e.low) and math.isnan(e.high) and e.p_value is None and e.verdict == "too few runs"
        assert e.estimate > 0
    assert math.isfinite(spread_difference(rng.normal(size=20), rng.normal(0, 5, 20), paired=True).low)


def test_holm_matches_the_textbook_adjustment():
    """Holm's step-down on a family of four, None left out of the family."""
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.01, None, 0.5]) == [pytest.approx(0.02), None, pytest.approx(0.5)]
    assert holm([]) == []
    assert holm([0.9, 0.8]) == [1.0, 1.0]  # 2 x 0.8 capped at 1; monotone


def test_a_change_holm_takes_back_is_marked():
    """Five measures, one barely clear: its verdict reads its own interval, the holm column says
    the family-wise adjustment does not keep it."""
    from twomass.analysis.paired import Change, with_holm

    def row(p, verdict):
        return Change("m", "rad", 1.0, 0.9, -0.1, -0.2, -0.01 if verdict == "better" else 0.1, p, verdict)

    rows = with_holm([row(0.03, "better"), row(0.5, "no clear change"), row(0.6, "no clear change"),
                      row(0.001, "better"), row(0.7, "no clear change")])
    assert rows[0].verdict == "better" and rows[0].holm == "does not hold" and rows[0].holm_p == pytest.approx(0.12)
    assert rows[3].holm == "holds" and rows[1].holm == "–"


def test_non_finite_values_are_refused_by_name():
    with pytest.raises(ValueError, match="set B: every value of a measure must be finite"):
        paired_median([1.0, 2.0], [1.0, math.nan])
