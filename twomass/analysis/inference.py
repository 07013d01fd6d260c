"""One procedure per comparison: the estimate, its interval and its verdict from the same method.

Every comparison the package prints (``twomass analyze``, the report, the loop, the feedback
study) goes through this module. For one measure of set B against set A it gives an
:class:`Estimate`: what is estimated (``estimand``), the estimate, its interval at the stated
confidence, the p-value *of the same procedure* (the smallest level at which its interval would
exclude zero) and the verdict, which is exactly "the interval excludes zero".

The procedures are the classical distribution-free ones:

- paired runs, a location measure (a median): the median of the paired differences ``b_i - a_i``,
  with the sign test's interval (binomial order statistics);
- unpaired sets, a location measure: the Hodges–Lehmann shift, the median of all ``b_j - a_i``,
  with Brunner–Munzel's test inverted over the shift (no equal shapes assumed) from ten runs a side,
  Mann–Whitney's exact interval below;
- a spread, paired or not: ``std(B) - std(A)`` (ddof 1), with a BCa bootstrap interval
  (``scipy.stats.bootstrap``).

The sign-test interval holds its confidence for any distribution of the differences (no symmetry
assumed), the Mann–Whitney interval for a shift between two distributions of one shape; both are
closed intervals between order statistics, so ties (encoder counts) make them conservative, never
narrow. Their confidence moves in steps: the module takes the narrowest such interval whose
confidence is at least the one asked and reports the confidence it reaches (``confidence``). Five
pairs cannot reach 95 % (the widest sign-test interval, from the smallest to the largest
difference, is a 93.75 % interval): it is given with that confidence, and :data:`MIN_RUNS` keeps
its verdict at "too few runs".

Brunner–Munzel's test (``scipy.stats.brunnermunzel``) does not assume one shape: where the robust
design narrows the residual as well as moving it, Mann–Whitney's interval held the true shift in
92.4 % of replications, Brunner–Munzel's in 94.5–96 %.

A spread's bootstrap interval is given from :data:`SPREAD_MIN_RUNS` pairs only, and not at all for
unpaired sets (:data:`SPREAD_MIN_RUNS_UNPAIRED`): there it under-covers (measured), and the change
is printed without one. The bootstrap is seeded (:data:`BOOTSTRAP_SEED`): the same runs give the
same interval on any machine.

Several measures of one comparison are adjusted together by Holm's step-down method
(:func:`holm`): a change holds "family-wise" when its Holm-adjusted p-value is at most 5 %.

How often these intervals hold the value they estimate is measured, not claimed:
``benchmarks/bench_stat_coverage.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Estimate",
    "paired_median",
    "median_interval",
    "hodges_lehmann",
    "mann_whitney_shift",
    "spread_difference",
    "compare_location",
    "holm",
    "sign_test_rank",
    "mann_whitney_cdf",
    "ESTIMANDS",
    "MIN_RUNS",
    "SPREAD_MIN_RUNS",
    "SPREAD_MIN_RUNS_UNPAIRED",
    "LEVEL",
]

#: The confidence every comparison asks for.
LEVEL = 0.95
#: Fewest runs a side (pairs, when paired) for a verdict: five pairs cannot reach 95 %.
MIN_RUNS = 6
#: Fewest pairs for a spread's interval: below it the BCa interval of std(B) - std(A) held the
#: population value in 64-85 % of replications (5 and 10 pairs, the coverage benchmark), so none
#: is given; at 25 pairs it held it in 95.4 % ...
SPREAD_MIN_RUNS = 20
#: ... and unpaired sets get none at any size: their BCa interval held the population value in
#: 91.8 % (25 a side) and 91.5 % (50 a side) of 1000 replications, short of what "95 %" promises.
SPREAD_MIN_RUNS_UNPAIRED = math.inf
#: Resamples of the BCa bootstrap, and its seed (fixed: intervals are reproducible).
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_SEED = 20261224

#: key -> what the change is, in words (the ``estimand`` key of every change in ``--json``).
ESTIMANDS = {
    "median": "median of the runs",
    "median_paired_difference": "median of the paired differences B − A",
    "hodges_lehmann_shift": "Hodges–Lehmann shift B − A (median of all differences)",
    "std_difference": "std(B) − std(A)",
}


@dataclass(frozen=True)
class Estimate:
    """One change of B against A with its interval, from one procedure.

    Attributes
    ----------
    estimand : str
        Key of :data:`ESTIMANDS`: which quantity ``estimate`` is.
    estimate : float
        The change, in the unit of the data.
    low, high : float
        Its interval (NaN when the runs cannot give one), in the unit of the data.
    confidence : float
        The interval's confidence (at least :data:`LEVEL` where the runs allow it, see the module).
    p_value : float or None
        The smallest ``1 - confidence`` at which this procedure's interval excludes zero (None where
        no interval can be had).
    method : str
        The procedure, in words.
    n : int
        Pairs (paired) or the smaller set's runs (unpaired).
    """

    estimand: str
    estimate: float
    low: float
    high: float
    confidence: float
    p_value: float | None
    method: str
    n: int

    @property
    def excludes_zero(self) -> bool:
        """The interval lies wholly on one side of zero."""
        return bool(self.low > 0 or self.high < 0)

    @property
    def verdict(self) -> str:
        """``"better"`` (interval below zero: smaller is better), ``"worse"`` (above),
        ``"no clear change"`` (it holds zero), or ``"too few runs"`` (under :data:`MIN_RUNS`)."""
        if self.n < MIN_RUNS or not math.isfinite(self.low) or not math.isfinite(self.high):
            return "too few runs"
        if self.high < 0:
            return "better"
        if self.low > 0:
            return "worse"
        return "no clear change"


# --- paired: the sign-test interval of the median difference -----------------------------------


def sign_test_rank(n: int, level: float = LEVEL) -> tuple[int, float]:
    """The order statistic ``k`` (1-based) of the sign-test interval ``[d_(k), d_(n+1-k)]`` of ``n``
    differences, and its confidence ``1 - 2 P(Bin(n, 1/2) <= k - 1)``.

    ``k`` is the largest whose confidence is at least ``level``; where none is (n <= 5 at 95 %),
    ``k = 1``, the whole range, with the confidence it has.
    """
    from scipy import stats

    if n < 1:
        raise ValueError(f"sign_test_rank: n must be at least 1, got {n}")
    alpha = 1.0 - level
    ks = np.arange(1, (n + 1) // 2 + 1)
    ok = 2.0 * stats.binom.cdf(ks - 1, n, 0.5) <= alpha + 1e-12
    k = int(ks[ok][-1]) if ok.any() else 1
    return k, float(1.0 - 2.0 * stats.binom.cdf(k - 1, n, 0.5))


def paired_median(xa, xb, level: float = LEVEL) -> Estimate:
    """The median of the paired differences ``xb[i] - xa[i]`` with its sign-test interval.

    The p-value is the sign test's, counting a zero difference on both sides (so that it is
    exactly dual to the closed interval: ``p <= 1 - confidence`` when the interval excludes zero).
    """
    from scipy import stats

    d = np.sort(_finite(xb, "B") - _finite(xa, "A"))
    n = d.size
    if n == 0:
        return Estimate("median_paired_difference", math.nan, math.nan, math.nan, math.nan, None,
                        "sign test", 0)
    k, conf = sign_test_rank(n, level)
    low, high = float(d[k - 1]), float(d[n - k])
    fewest = int(min(np.sum(d >= 0), np.sum(d <= 0)))
    p = float(min(1.0, 2.0 * stats.binom.cdf(fewest, n, 0.5)))
    return Estimate("median_paired_difference", float(np.median(d)), low, high, conf, p,
                    "sign-test interval of the median of paired differences", n)


def median_interval(x, level: float = LEVEL) -> Estimate:
    """The median of one set's runs with the sign test's interval (binomial order statistics: it
    holds its confidence for any distribution); its p-value is the sign test's of a zero median."""
    from scipy import stats

    d = np.sort(_finite(x, "the runs"))
    n = d.size
    if n == 0:
        return Estimate("median", math.nan, math.nan, math.nan, math.nan, None, "sign test", 0)
    k, conf = sign_test_rank(n, level)
    fewest = int(min(np.sum(d >= 0), np.sum(d <= 0)))
    p = float(min(1.0, 2.0 * stats.binom.cdf(fewest, n, 0.5)))
    return Estimate("median", float(np.median(d)), float(d[k - 1]), float(d[n - k]), conf, p,
                    "sign-test interval of the median", n)


# --- unpaired: the Hodges–Lehmann shift and Mann–Whitney's interval -----------------------------


def mann_whitney_cdf(n: int, m: int) -> np.ndarray:
    """The exact null distribution of Mann–Whitney's U for sets of ``n`` and ``m`` (no ties):
    ``P(U <= u)`` for every ``u`` from 0 to ``n m``.

    The counts of U are the coefficients of the Gaussian binomial ``[n + m choose n]_q``, built
    as ``prod_{i=1..n} (1 - q^(m+i)) / (1 - q^i)`` (exact in integers for these sizes).
    """
    if n < 1 or m < 1:
        raise ValueError(f"mann_whitney_cdf: set sizes must be at least 1, got {n} and {m}")
    if n > m:
        n, m = m, n
    poly = [1]  # coefficients, as Python integers: exact whatever the size
    for i in range(1, n + 1):
        shifted = [0] * (m + i) + poly  # poly * (1 - q^(m+i))
        grown = [a - b for a, b in zip(poly + [0] * (m + i), shifted, strict=True)]
        poly = _divide_by_one_minus_q_power(grown, i)
    total = sum(poly)
    counts = np.array([c / total for c in poly], dtype=float)
    return np.minimum(np.cumsum(counts), 1.0)


def _divide_by_one_minus_q_power(poly: list, i: int) -> list:
    """``poly / (1 - q^i)``, exact when it divides (synthetic division)."""
    out = list(poly)
    for j in range(i, len(out)):
        out[j] += out[j - i]
    return out[: len(out) - i]


#: Fewest runs a side for the Brunner–Munzel interval of the shift (its t approximation wants ten;
#: fewer take Mann–Whitney's exact interval).
BRUNNER_MUNZEL_RUNS = 10


def hodges_lehmann(xa, xb, level: float = LEVEL) -> Estimate:
    """The Hodges–Lehmann shift of B against A (the median of every ``b_j - a_i``; its population
    value is the median of B − A for independent draws) with its interval: Brunner–Munzel's test
    inverted over the shift from :data:`BRUNNER_MUNZEL_RUNS` runs a side (no equal shapes assumed:
    a design that narrows a distribution as well as moving it is covered), else Mann–Whitney's
    exact interval (:func:`mann_whitney_shift`)."""
    a, b = _finite(xa, "A"), _finite(xb, "B")
    if min(a.size, b.size) < BRUNNER_MUNZEL_RUNS:
        return mann_whitney_shift(a, b, level)
    return _brunner_munzel_shift(a, b, level)


def _brunner_munzel_shift(a, b, level: float) -> Estimate:
    """The shifts Brunner–Munzel's test does not reject at ``1 - level``: between two consecutive
    distinct differences the test's statistic is constant, so each such cell is tried at its
    midpoint, by bisection from the estimate outwards (the p-value falls away from it), and the
    interval is closed on the accepted cells' ends. The p-value is the test's at zero shift (the
    larger of the two cells beside zero when zero is itself a difference: the closed interval
    holds it then), so ``p <= 1 - level`` exactly when the interval excludes zero."""
    d = np.sort((b[None, :] - a[:, None]).ravel())
    u = np.unique(d)
    est = float(np.median(d))
    method = "Hodges–Lehmann shift, Brunner–Munzel interval"
    n = int(min(a.size, b.size))
    if u.size == 1:  # every difference the same: the shift is known exactly
        return Estimate("hodges_lehmann_shift", est, est, est, level, 1.0 if est == 0 else 0.0, method, n)
    alpha = 1.0 - level

    def p_at(delta: float) -> float:
        return _brunner_munzel_p(a, b - delta)

    def accepted(i: int) -> bool:  # the open cell (u[i-1], u[i])
        return p_at(0.5 * (u[i - 1] + u[i])) > alpha

    c = int(np.clip(np.searchsorted(u, est), 1, u.size - 1))
    low = u[0] if accepted(1) else u[_first_accepted(accepted, 1, c)]
    high = u[-1] if accepted(u.size - 1) else u[_last_accepted(accepted, c, u.size - 1)]
    p = _p_at_zero(u, p_at)
    return Estimate("hodges_lehmann_shift", est, float(low), float(high), level, p, method, n)


def _first_accepted(accepted, lo: int, hi: int) -> int:
    """The start index (into the distinct differences) of the lowest accepted cell in [lo, hi]."""
    if not accepted(hi):
        return hi  # the estimate's own cell refused: the interval is that point
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if accepted(mid) else (mid, hi)
    return hi - 1


def _last_accepted(accepted, lo: int, hi: int) -> int:
    """The end index of the highest accepted cell in [lo, hi]."""
    if not accepted(lo):
        return lo - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if accepted(mid) else (lo, mid)
    return lo


def _p_at_zero(u: np.ndarray, p_at) -> float:
    """Brunner–Munzel's p-value at zero shift, on the cell that holds zero (both cells' larger
    when zero is one of the distinct differences ``u``)."""
    i = int(np.searchsorted(u, 0.0))
    if i < u.size and u[i] == 0.0:
        sides = [0.5 * (u[j - 1] + u[j]) for j in (i, i + 1) if 1 <= j < u.size]
        return max(p_at(x) for x in sides) if sides else 1.0
    return p_at(0.0)


def _brunner_munzel_p(a, b) -> float:
    """scipy's two-sided Brunner–Munzel p-value (a separation it cannot estimate counts as 0)."""
    import warnings

    from scipy import stats

    with warnings.catch_warnings():  # its small-sample note and a zero variance at full separation
        warnings.simplefilter("ignore")
        p = float(stats.brunnermunzel(a, b).pvalue)
    return p if math.isfinite(p) else 0.0


def mann_whitney_shift(xa, xb, level: float = LEVEL) -> Estimate:
    """The Hodges–Lehmann shift of B against A (median of every ``b_j - a_i``) with the interval
    from Mann–Whitney's exact distribution: ``[D_(c+1), D_(nm-c)]`` (1-based order statistics of
    the ``nm`` differences), ``c`` the largest with ``2 P(U <= c) <= 1 - level`` (where none is,
    ``c = 0``: the whole range of the differences, with the confidence it has). It assumes the two
    distributions differ by a shift: with ten runs a side or more :func:`hodges_lehmann` takes
    Brunner–Munzel's interval, which does not."""
    a, b = _finite(xa, "A"), _finite(xb, "B")
    if a.size == 0 or b.size == 0:
        return Estimate("hodges_lehmann_shift", math.nan, math.nan, math.nan, math.nan, None,
                        "Mann–Whitney", 0)
    d = np.sort((b[None, :] - a[:, None]).ravel())
    cdf = mann_whitney_cdf(a.size, b.size)
    alpha = 1.0 - level
    ok = np.nonzero(2.0 * cdf[: d.size // 2 + 1] <= alpha + 1e-12)[0]
    c = int(ok[-1]) if ok.size else 0  # U <= c has probability at most alpha / 2 (else the range)
    tail = float(cdf[c])
    lo_i, hi_i = c, d.size - c - 1  # D_(c+1) and D_(nm-c), 1-based
    fewest = int(min(np.sum(d >= 0), np.sum(d <= 0)))
    p = float(min(1.0, 2.0 * cdf[min(fewest, d.size)]))
    return Estimate("hodges_lehmann_shift", float(np.median(d)), float(d[lo_i]), float(d[hi_i]),
                    1.0 - 2.0 * tail, p, "Hodges–Lehmann shift, Mann–Whitney interval",
                    int(min(a.size, b.size)))


def compare_location(xa, xb, paired: bool, level: float = LEVEL) -> Estimate:
    """The change of a location measure (a median): :func:`paired_median` on paired runs, else
    :func:`hodges_lehmann`."""
    return paired_median(xa, xb, level) if paired else hodges_lehmann(xa, xb, level)


# --- a spread: BCa bootstrap --------------------------------------------------------------------


def _std_difference(a, b, axis=-1):
    return np.std(b, ddof=1, axis=axis) - np.std(a, ddof=1, axis=axis)


def spread_difference(xa, xb, paired: bool, level: float = LEVEL, with_p: bool = True) -> Estimate:
    """``std(B) - std(A)`` with its BCa bootstrap interval (``scipy.stats.bootstrap``; pairs
    resampled together when ``paired``), seeded. Its p-value is the smallest ``1 - confidence``
    whose BCa interval excludes zero (found by bisection on the same resamples; ``with_p=False``
    skips it and gives None)."""
    a, b = _finite(xa, "A"), _finite(xb, "B")
    n = int(a.size if paired else min(a.size, b.size))
    est = float(_std_difference(a, b)) if min(a.size, b.size) >= 2 else math.nan
    method = "BCa bootstrap of std(B) − std(A)" + (", pairs resampled together" if paired else "")
    fewest = SPREAD_MIN_RUNS if paired else SPREAD_MIN_RUNS_UNPAIRED
    if min(a.size, b.size) < fewest or not math.isfinite(est):  # no calibrated interval
        return Estimate("std_difference", est, math.nan, math.nan, math.nan, None, method, n)
    boot = _Bootstrap(a, b, paired)
    low, high = boot.interval(level)
    if not (math.isfinite(low) and math.isfinite(high)):  # a degenerate resample: no BCa interval
        return Estimate("std_difference", est, math.nan, math.nan, math.nan, None, method, n)
    p = boot.p_value() if with_p else None
    return Estimate("std_difference", est, low, high, level, p, method, n)


class _Bootstrap:
    """One seeded set of resamples of ``std(B) - std(A)``, its BCa intervals at any level."""

    def __init__(self, a, b, paired: bool):
        from scipy import stats

        self._stats = stats
        self.data, self.paired = (a, b), paired
        self.first = self._run(LEVEL, None)

    def _run(self, level, reuse):
        import warnings

        with warnings.catch_warnings():  # a degenerate resample is reported as NaN, handled above
            warnings.simplefilter("ignore")
            return self._stats.bootstrap(
                self.data, _std_difference, paired=self.paired, vectorized=True, confidence_level=level,
                n_resamples=0 if reuse is not None else BOOTSTRAP_RESAMPLES, method="BCa",
                random_state=np.random.default_rng(BOOTSTRAP_SEED), bootstrap_result=reuse,
            )

    def interval(self, level: float) -> tuple[float, float]:
        res = self.first if level == LEVEL else self._run(level, self.first)
        return float(res.confidence_interval.low), float(res.confidence_interval.high)

    def _excludes(self, alpha: float) -> bool:
        low, high = self.interval(1.0 - alpha)
        return bool(low > 0 or high < 0)

    def p_value(self) -> float:
        """The smallest alpha whose interval excludes zero, to 1e-4 (1 when even a 0.01 %
        interval holds zero)."""
        lo, hi = 1e-4, 1.0 - 1e-4
        if self._excludes(lo):
            return lo
        if not self._excludes(hi):
            return 1.0
        for _ in range(14):  # bisection on log alpha
            mid = math.sqrt(lo * hi)
            lo, hi = (lo, mid) if self._excludes(mid) else (mid, hi)
        return float(hi)


# --- many measures ------------------------------------------------------------------------------


def holm(p_values) -> list[float | None]:
    """Holm's step-down adjusted p-values of one family (None stays None and does not count).

    ``p_adj(i) = max_{j <= i} min(1, (m - j + 1) p_(j))`` over the ``m`` p-values sorted
    ascending; a change holds family-wise at 5 % when its adjusted p-value is at most 0.05.
    """
    given = [(i, p) for i, p in enumerate(p_values) if p is not None]
    m = len(given)
    out: list[float | None] = [None] * len(p_values)
    running = 0.0
    for j, (i, p) in enumerate(sorted(given, key=lambda t: t[1])):
        running = max(running, min(1.0, (m - j) * p))
        out[i] = running
    return out


def _finite(x, which: str) -> np.ndarray:
    v = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(v)):
        raise ValueError(f"set {which}: every value of a measure must be finite, got {v[~np.isfinite(v)][:3]}")
    return v
