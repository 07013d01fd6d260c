"""Taylor series of the exact linear flows, for locating events inside one held sample.

Under a held input every mode of the plant is ``z' = M z`` (the input and
friction as a constant state), so ``z(tau) = sum_j (M^j / j!) z0 tau^j``.  Over
a sub-step with ``|M| tau`` well under one the series converges fast; degree
:data:`DEGREE` leaves a truncation error far below rounding for Table I over
5 ms (``|omega tau| = 0.15``: ``0.15**15 / 15! ~ 4e-25``).  A scalar of the
state (omega1, or the torque on inertia 1) is then a polynomial in ``tau``
whose first root is found on a fine grid and polished by Brent's method —
with no matrix exponential per trial point.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "DEGREE",
    "MAX_RADIUS",
    "SUM_RADIUS",
    "scaled_powers",
    "series_sum",
    "first_root",
    "breakaway_root",
]

#: Degree of the series.
DEGREE = 14
#: Largest ``spectral radius x span`` for which the series is used (else callers fall back).
MAX_RADIUS = 0.6
#: Largest ``spectral radius x duration`` for which a flow is taken as the series' sum
#: (:func:`series_sum`; truncation ``0.35**15 / 15! ~ 1e-19``, far below rounding); longer ones take ``expm``.
SUM_RADIUS = 0.35
#: Fine grid of the root search (points), as the simulator's.
FINE = 33
_ORDERS = np.arange(DEGREE + 1)


def scaled_powers(M: np.ndarray, degree: int = DEGREE) -> np.ndarray:
    """Stacked ``M^j / j!`` for j = 0..degree."""
    out = np.empty((degree + 1, *M.shape))
    P = np.eye(M.shape[0])
    for j in range(degree + 1):
        out[j] = P
        P = P @ M / (j + 1)
    return out


def series_sum(flat: np.ndarray, tau) -> np.ndarray:
    """The flow over ``tau`` (s), flattened: ``sum_j (M^j / j!) tau^j`` from ``flat =
    scaled_powers(M).reshape(DEGREE + 1, -1)``; ``tau`` a number, or a column of them (one row each).

    About a tenth of a matrix exponential's cost, and equal to it to rounding within
    :data:`SUM_RADIUS`.
    """
    return tau**_ORDERS @ flat


def first_root(c: np.ndarray, h: float):
    """First tau in (0, h] where ``sum_j c_j tau^j`` reaches zero from above; 0.0 if not above at 0; None if never."""
    rev = c[::-1]
    grid = np.linspace(0.0, h, FINE)
    vals = np.polyval(rev, grid)
    hit = np.nonzero(vals[1:] <= 0)[0]
    if hit.size == 0:
        return None
    q = int(hit[0]) + 1
    if vals[q - 1] <= 0:
        return 0.0
    coef = rev.tolist()

    def poly(tau: float) -> float:  # Horner, as np.polyval does it, without its per-call overhead
        y = 0.0
        for a in coef:
            y = y * tau + a
        return y

    return brentq(poly, grid[q - 1], grid[q], xtol=1e-15, rtol=1e-14)


def breakaway_root(C: np.ndarray, u: float, fs: float, k: float, c: float, h: float):
    """First ``tau`` in (0, h] (s) at which ``|usum|`` reaches ``fs`` while inertia 1 is stuck, or None.

    ``C`` holds the Taylor coefficients of the stuck flow's state (rows ``j``:
    ``x(tau) = sum_j C[j] tau^j``); ``usum = u - k (theta1 - theta2) + c omega2`` (N·m)
    while omega1 = 0, so both margins ``fs - usum`` and ``fs + usum`` are polynomials.
    """
    cu = -k * (C[:, 0] - C[:, 1]) + c * C[:, 3]
    cu[0] += u
    roots = []
    for margin in (-cu, cu):  # fs - usum, fs + usum
        margin = margin.copy()
        margin[0] += fs
        r = first_root(margin, h)
        if r is not None:
            roots.append(r)
    return min(roots) if roots else None
