"""Robustness over a parameter range, beyond first order: a multi-model minimax LP.

The paper's robust design zeroes the *first-order* sensitivity of the residual
vibration to the stiffness; its residual grows quadratically away from the
design value.  Here the plant is sampled over a range instead — ``k`` (and
``J1``, ``J2``) at several relative errors, e.g. ±30 % — and one input drives
every model at once.  Each model has its own exact ZOH dynamics (a banded block
of the LP); the nominal model must end at rest at the target, every model must
keep ``omega1 >= eps`` at the samples and on the between-samples sub-grid, and
the residual vibration of every model at ``tf`` — the spring deflection
``theta1 - theta2`` (rad) and the relative velocity over the model's natural
frequency, ``(omega1 - omega2) / w_m`` (rad) — is bounded by ``beta``, which
the LP minimises (or which must stay under a given bound).  Still an LP, still
banded: the cost grows with the number of models.

The mean motion is left to the nominal model: a stiffness error does not change
it at all, and an inertia error changes it whatever the input does.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from .lp import DesignProblem, sub_grid
from .model import Parameters, natural_frequencies, rigid_body_time, state_space, zoh

__all__ = ["parse_range", "range_models", "MinimaxResult", "minimax", "min_time_minimax"]

RANGE_FIELDS = ("k", "J1", "J2")


def parse_range(text: str) -> dict:
    """``"k=0.3,J2=0.2"`` -> ``{"k": 0.3, "J2": 0.2}`` (relative half-widths)."""
    out = {}
    for item in str(text).split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in RANGE_FIELDS:
            raise ValueError(
                f"robust range must be NAME=FRACTION[,...] with NAME in {', '.join(RANGE_FIELDS)}, got {item!r}"
            )
        try:
            r = float(value)
        except ValueError:
            raise ValueError(f"robust range {name}: {value!r} is not a number") from None
        if not (0 < r < 0.9):
            raise ValueError(f"robust range {name} = {r!r}: must lie in (0, 0.9)")
        out[name] = r
    return out


def range_models(params: Parameters, ranges: dict, per_axis: int = 5) -> list[tuple[dict, Parameters]]:
    """The sampled plants: every combination of ``per_axis`` relative errors per field; nominal first."""
    if per_axis < 2:
        raise ValueError(f"per_axis must be at least 2, got {per_axis!r}")
    grids = [np.linspace(-r, r, per_axis) for r in ranges.values()]
    out = [({k: 0.0 for k in ranges}, params)]
    for combo in itertools.product(*grids):
        errors = dict(zip(ranges, (float(e) for e in combo), strict=True))
        if all(abs(e) < 1e-12 for e in errors.values()):
            continue
        out.append((errors, params.replace(**{k: getattr(params, k) * (1 + e) for k, e in errors.items()})))
    return out


@dataclass
class MinimaxResult:
    """A design for a range of plants.

    Attributes
    ----------
    feasible : bool
    N, T : int, float
        Samples and step, s.
    u : ndarray or None
        Torques, N·m.
    beta : float or None
        Worst residual vibration over the models at tf, rad (deflection, and
        relative velocity over the natural frequency).
    models : list of dict
        The relative errors of each sampled plant.
    seconds : float
    status : str
    """

    feasible: bool
    N: int
    T: float
    u: np.ndarray | None = None
    beta: float | None = None
    models: list = field(default_factory=list)
    seconds: float = 0.0
    status: str = ""

    @property
    def tf(self) -> float:
        return self.N * self.T


def _blocks(problem: DesignProblem, models, N: int, T: float):
    """Equality rows (dynamics of every model), bounds, and the inequality rows; scaled."""
    M = len(models)
    theta = abs(problem.theta_f) or 1.0
    om = theta / (N * T)
    S = np.array([theta, theta, om, om])
    w = 4 * M  # states per sample, all models
    nv = N + N * w + 1  # v (N), states x(2..N+1) per model, beta
    col_v = np.arange(N)

    def col_x(j, m):  # state block of sample j (2..N+1), model m
        return N + (j - 2) * w + 4 * m

    rows, cols, vals, b_eq = [], [], [], []
    ub_rows, ub_cols, ub_vals, b_ub = [], [], [], []
    r = 0
    fc = problem.params.fc
    grids = []
    for m, (_, plant) in enumerate(models):
        A, B = state_space(plant)
        Ad, Bd = zoh(A, B, T)
        As = Ad * (S[None, :] / S[:, None])
        bs = Bd[:, 0] / S
        grids.append(sub_grid(problem.replace(params=plant), T))
        for j in range(1, N + 1):  # x(j+1) = Ad x(j) + Bd (umax v_j - fc)
            for i in range(4):
                rows.append(r + i)
                cols.append(col_x(j + 1, m) + i)
                vals.append(1.0)
                rows.append(r + i)
                cols.append(col_v[j - 1])
                vals.append(-bs[i] * problem.umax)
                if j >= 2:
                    for c in range(4):
                        if As[i, c] != 0.0:
                            rows.append(r + i)
                            cols.append(col_x(j, m) + c)
                            vals.append(-As[i, c])
            b_eq.extend(-bs * fc)
            r += 4
    A_eq = sp.csr_array((vals, (rows, cols)), shape=(r, nv))
    lo = np.full(nv, -np.inf)
    hi = np.full(nv, np.inf)
    lo[col_v] = problem.umin / problem.umax
    hi[col_v] = 1.0
    lo[0] = problem.fs_first / problem.umax
    lo[-1] = 0.0
    target = problem.target() / S
    t0 = col_x(N + 1, 0)
    lo[t0 : t0 + 4] = hi[t0 : t0 + 4] = target
    q = 0
    for m, (_, plant) in enumerate(models):
        if problem.velocity_constraint:
            for j in range(2, N + 1):
                lo[col_x(j, m) + 2] = max(lo[col_x(j, m) + 2], problem.eps / S[2])
            g = grids[m]
            floor = np.full(N - 1, problem.eps)
            floor[-1] = 0.0
            for i in range(g.tau.size):  # omega1 inside sample j from x(j), v_j (j = 2..N)
                for jj, j in enumerate(range(2, N + 1)):
                    for c in range(4):
                        ub_rows.append(q)
                        ub_cols.append(col_x(j, m) + c)
                        ub_vals.append(-g.phi[i, c] * S[c] / S[2])
                    ub_rows.append(q)
                    ub_cols.append(col_v[j - 1])
                    ub_vals.append(-g.gam[i] * problem.umax / S[2])
                    b_ub.append((-floor[jj] - g.gam[i] * fc) / S[2])
                    q += 1
        if m == 0:
            continue
        wn = natural_frequencies(plant)[1]
        end = col_x(N + 1, m)
        # +-(theta1 - theta2) <= beta, +-(omega1 - omega2) / wn <= beta  (rad; states scaled by S)
        for a, b, scale in ((0, 1, S[0]), (2, 3, S[2] / wn)):
            for sign in (1.0, -1.0):
                ub_rows += [q, q, q]
                ub_cols += [end + a, end + b, nv - 1]
                ub_vals += [sign * scale, -sign * scale, -1.0]
                b_ub.append(0.0)
                q += 1
    A_ub = sp.csr_array((ub_vals, (ub_rows, ub_cols)), shape=(q, nv))
    return A_eq, np.asarray(b_eq), A_ub, np.asarray(b_ub), lo, hi


def minimax(
    problem: DesignProblem,
    N: int,
    T: float,
    ranges: dict,
    *,
    per_axis: int = 5,
    bound: float | None = None,
) -> MinimaxResult:
    """The input of ``N`` samples of ``T`` (s) that minimises the worst residual vibration over the range.

    Parameters
    ----------
    problem : DesignProblem
        Nominal problem (its ``robust`` is ignored: the range replaces it).
    ranges : dict
        Relative half-widths, e.g. ``{"k": 0.3}`` (see :func:`parse_range`).
    per_axis : int
        Sampled plants per field (5: errors -r, -r/2, 0, r/2, r).
    bound : float, optional
        Instead of minimising: find any input whose worst residual is at most
        ``bound`` (rad).
    """
    t0 = time.perf_counter()
    models = range_models(problem.params, ranges, per_axis)
    A_eq, b_eq, A_ub, b_ub, lo, hi = _blocks(problem.replace(robust=()), models, N, T)
    c = np.zeros(A_eq.shape[1])
    if bound is None:
        c[-1] = 1.0
    elif math.isfinite(bound):
        hi[-1] = bound
    res = linprog(
        c,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_eq,
        b_eq=b_eq,
        bounds=np.column_stack([lo, hi]),
        method="highs-ipm",
        options={"presolve": True, "primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9},
    )
    out = MinimaxResult(res.status == 0, N, T, models=[e for e, _ in models], status=res.message)
    if res.status == 0:
        out.u = res.x[:N] * problem.umax
        out.beta = float(res.x[-1])
    out.seconds = time.perf_counter() - t0
    return out


def min_time_minimax(
    problem: DesignProblem,
    T: float,
    ranges: dict,
    bound: float | None = None,
    *,
    per_axis: int = 5,
    start: int | None = None,
) -> MinimaxResult:
    """Fewest samples of ``T`` (s) for which the worst residual over the range is at most ``bound`` (rad).

    With ``bound`` None: the fewest samples for which every sampled plant keeps
    ``omega1 >= eps`` and the nominal one ends at rest, with the worst residual
    then minimised at that horizon.  Doubling from ``start`` (default: the
    nominal minimum), then bisection; the answer is certified by the LP being
    infeasible at one sample fewer.
    """
    if bound is None:
        found = min_time_minimax(problem, T, ranges, math.inf, per_axis=per_axis, start=start)
        if not found.feasible:
            return found
        best = minimax(problem, found.N, T, ranges, per_axis=per_axis)
        best.seconds += found.seconds
        return best
    from .search import check_size, min_time

    check_size(problem, T)
    lo = (start or min_time(problem.replace(robust=()), T=T).N) - 1  # infeasible: below the nominal minimum
    ceiling = 10 * rigid_body_time(problem.params, abs(problem.theta_f), problem.umax, problem.umin)
    step, hi_res, spent = 1, None, 0.0
    while hi_res is None:
        n = lo + step
        res = minimax(problem, n, T, ranges, per_axis=per_axis, bound=bound)
        spent += res.seconds
        if res.feasible:
            hi_res = res
        else:
            lo, step = n, step * 2
        if n * T > ceiling and hi_res is None:
            return MinimaxResult(
                False, n, T, status=f"no horizon up to {n * T:.3g} s keeps the residual under {bound:g} rad"
            )
    while hi_res.N - lo > 1:
        mid = (lo + hi_res.N) // 2
        res = minimax(problem, mid, T, ranges, per_axis=per_axis, bound=bound)
        spent += res.seconds
        if res.feasible:
            hi_res = res
        else:
            lo = mid
    hi_res.seconds = spent
    return hi_res
