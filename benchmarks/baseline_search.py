"""Plain bisection on the number of samples: the baselines' search (no model, no predictor)."""

from __future__ import annotations


def bisect_samples(feasible, lo: int, hi: int) -> int:
    """Fewest samples in ``(lo, hi]`` for which ``feasible(n)`` holds; ``lo`` fails, ``hi`` passes."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi
