"""Where the search looks: the first probe's physical prior, the prediction of the minimum time
from reach points (``sqrt(D)`` interpolated), and coarse grids that only locate."""

from __future__ import annotations

import math

from twomass.design.lp import DesignProblem
from twomass.plant.model import natural_frequencies

__all__ = ["FIRST_PROBE_PERIODS", "COARSE_SAMPLES"]


class _Grid:
    """Final times that can be tried: multiples of T (fixed-T) or any (fixed-N)."""

    def __init__(self, T: float | None, N: int | None, rtol: float):
        self.T, self.N, self.rtol = T, N, rtol

    def horizon(self, tf: float) -> tuple[int, float]:
        if self.T is not None:
            return int(round(tf / self.T)), self.T
        return self.N, tf / self.N

    def up(self, r: float) -> float:
        if self.T is not None:
            return math.ceil(r / self.T - 1e-9) * self.T
        return r * (1 + self.rtol / 2)

    def below(self, a: float) -> float:
        """The horizon just under ``a`` whose infeasibility would make ``a`` the answer."""
        if self.T is not None:
            return a - self.T
        return a / (1 + self.rtol)

    def next_above(self, lo: float) -> float:
        """The shortest horizon that would be the answer if feasible, given infeasible ``lo``."""
        if self.T is not None:
            return lo + self.T
        return lo * (1 + self.rtol)

    def converged(self, lo: float, hi: float) -> bool:
        if self.T is not None:
            return round((hi - lo) / self.T) <= 1
        return hi - lo <= self.rtol * hi * (1 + 1e-9)

    def same(self, a: float, b: float) -> bool:
        return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-12)


def _curved(valid, i, y_star, newton):
    """Newton step from point ``i`` corrected by the curvature another point shows.

    Fits ``y(t) = y_i + s_i d + c d**2`` (``d = t - t_i``, ``y = sqrt(D)``) with ``c``
    from the next nearest point, and returns its root nearest ``t_i``.
    """
    t1, y1, s1 = valid[i]
    others = [p for j, p in enumerate(valid) if j != i and p[0] != t1]
    if not others:
        return newton
    t2, y2, _ = others[0]
    g = s1 / (2 * y1)  # d sqrt(D) / dt
    h = t2 - t1
    c = (y2 - y1 - g * h) / h**2
    disc = g * g + 4 * c * (y_star - y1)
    if abs(c) < 1e-300 or disc < 0:
        return newton
    roots = [(-g + sg * math.sqrt(disc)) / (2 * c) for sg in (1.0, -1.0)]
    return t1 + min(roots, key=abs)


def _predict(points, target, lo, hi, ceiling) -> float:
    """Predict the final time where the reachable distance equals ``target``.

    ``points`` holds ``(tf, D, dD/dtf)``; ``sqrt(D)`` is nearly linear in
    ``tf``, so Newton steps on it are taken from the points nearest the
    target when the slope is known (envelope theorem, see
    :func:`twomass.design.lp.reach`); the first one that lands inside the bracket
    ``(lo, hi)`` is used, else a secant across the bracket, else bisection
    (or, without an upper end, growth by half).
    """
    y_star = math.sqrt(target)
    top = hi if hi is not None else ceiling

    def inside(r):
        return r is not None and math.isfinite(r) and lo < r <= top

    valid = [(t, math.sqrt(D), s) for t, D, s in points if D is not None and D > 0]
    valid.sort(key=lambda p: abs(p[1] - y_star))
    below = [(t, y) for t, y, _ in valid if y < y_star and t <= lo * (1 + 1e-9)]
    above = [(t, y) for t, y, _ in valid if y >= y_star and hi is not None and t >= hi * (1 - 1e-9)]
    secant = None
    if below and above:
        (t1, y1), (t2, y2) = max(below), min(above)
        if y2 > y1:
            secant = t1 + (y_star - y1) * (t2 - t1) / (y2 - y1)
    for i, (t, y, s) in enumerate(valid):
        if s is not None and s > 0:
            r = t + (y_star - y) * 2 * y / s
            r = _curved(valid, i, y_star, r)
            if len(valid) == 1 and y < y_star:
                r = min(r, t * y_star / y)  # first step: no longer than D ~ tf**2 says
            if inside(r):
                return r
    if secant is None and valid and all(s is None for _, _, s in valid):  # no slopes (the cvxpy path)
        t, y, _ = valid[0]
        r = t * y_star / y  # D ~ tf**2 from the point nearest the target
        if inside(r):
            return r
    if inside(secant):
        return secant
    if hi is not None:
        return 0.5 * (lo + hi)
    return min(lo * 1.5, ceiling)


#: Where the first probe goes: the rigid-body bound plus this many periods of the flexible mode,
#: twice as many for a robust design (a prior: the time-optimal move pays part of a period over the
#: rigid body to leave no vibration, and more to leave none under a parameter error — 0.08-0.29
#: periods nominal and 0.32-0.48 robust over the benchmark spread; the frictionless classic 0.31 and
#: 0.68).  Chosen on the benchmark spread and checked on two others it was not chosen on: LP solves
#: per design 3.49 -> 3.37, 4.02 -> 3.46 and 4.17 -> 3.77 against 1.08 times the bound.  It
#: changes the path, never the answer.
FIRST_PROBE_PERIODS = 0.2


#: Without a hint, a search whose first probe would have this many samples times two or more
#: takes that probe on a grid of about this many samples instead (a step that is a multiple of
#: ``T``): it only locates the answer for the first prediction — it bounds nothing, the certificate
#: is always on the fine grid — and costs a fraction of a fine LP (0.1 ms steps: 8 ms against 0.5 s).
COARSE_SAMPLES = 150


def _coarse_step(T: float, tf: float) -> float | None:
    """A multiple of ``T`` (s) giving about :data:`COARSE_SAMPLES` samples over ``tf`` (s); None below two."""
    m = int(tf / T) // COARSE_SAMPLES
    return m * T if m >= 2 else None


def first_probe(problem: DesignProblem, tf_lb: float) -> float:
    """Where the search probes first without a hint, s (see :data:`FIRST_PROBE_PERIODS`).

    ``tf_lb`` is the rigid-body bound, s.
    """
    period = 2 * math.pi / natural_frequencies(problem.params)[1]
    return tf_lb + FIRST_PROBE_PERIODS * period * (1 + problem.robust_order if problem.robust else 1)
