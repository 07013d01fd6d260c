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

With a friction band (``DesignProblem.friction_range``) every sampled plant gets
the band's margin on its velocity floors (:func:`twomass.design.lp.velocity_floors`,
with that plant's own friction response) and the first sample breaks the band's
highest static friction: inertia 1 keeps sliding until the landing window for
every sampled plant and every constant friction in the band.  :func:`band_corners`
checks it by exact simulation.  A spring torque cap
(``DesignProblem.spring_torque_max``) holds at the samples for every sampled plant.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from twomass.core.errors import SolverError
from twomass.core.threads import single_threaded
from twomass.design.lp import DesignProblem, sub_grid, velocity_floors
from twomass.plant.model import Parameters, natural_frequencies, rigid_body_time, state_space, zoh

__all__ = ["parse_range", "range_models", "MinimaxResult", "minimax", "min_time_minimax", "band_corners"]

RANGE_FIELDS = ("k", "J1", "J2")


def parse_range(text: str, fields: tuple = RANGE_FIELDS, what: str = "") -> dict:
    """``"k=0.3,J2=0.2"`` -> ``{"k": 0.3, "J2": 0.2}`` (relative half-widths) of ``fields``
    (a chain's: :func:`twomass.design.chain_minimax.parse_chain_range`); ``what`` follows the names
    in the message."""
    out = {}
    for item in str(text).split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in fields:
            raise ValueError(
                f"robust range must be NAME=FRACTION[,...] with NAME in {', '.join(fields)}{what}, got {item!r}"
            )
        try:
            r = float(value)
        except ValueError:
            raise ValueError(f"robust range {name}: {value!r} is not a number") from None
        if not (0 < r < 0.9):
            raise ValueError(f"robust range {name} = {r!r}: must lie in (0, 0.9)")
        if name in out:
            raise ValueError(f"robust range {name} given twice ({out[name]!r} and {r!r}): give each once")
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
        Wall time of every LP behind the result, s.
    status : str
    lp_solves : int
        LPs solved for it (1 for :func:`minimax`; the search's count for
        :func:`min_time_minimax`).
    history : list of dict
        The search's LPs in order: ``N``, ``feasible``, ``beta`` (rad or None), ``seconds``.
    friction_range : float
        The friction band every sampled plant was designed for (relative half-width; 0: none).
    band : list of dict or None
        With a friction band: the exact simulation of every sampled plant at the band's four
        corners (:func:`twomass.design.band.band_check`, each entry with the plant's ``errors``).
    """

    feasible: bool
    N: int
    T: float
    u: np.ndarray | None = None
    beta: float | None = None
    models: list = field(default_factory=list)
    seconds: float = 0.0
    status: str = ""
    lp_solves: int = 1
    history: list = field(default_factory=list)
    friction_range: float = 0.0
    band: list | None = None

    @property
    def band_stops(self) -> int | None:
        """Most stops before the landing window at any corner of any sampled plant (None: no band)."""
        return None if self.band is None else max(c["stops"] for c in self.band)

    @property
    def tf(self) -> float:
        return self.N * self.T


def _blocks(problem: DesignProblem, models, N: int, T: float):
    """Equality rows (dynamics of every model), bounds, and the inequality rows; scaled.

    Built as numpy arrays entry for entry in the order of the rows (sample by sample, state by
    state), so the sparse matrices are those the loops over samples built: the same LP."""
    M = len(models)
    theta = abs(problem.theta_f) or 1.0
    om = theta / (N * T)
    S = np.array([theta, theta, om, om])
    w = 4 * M  # states per sample, all models
    nv = N + N * w + 1  # v (N), states x(2..N+1) per model, beta
    fc = problem.params.fc
    eq = [_dynamics_rows(problem, plant, m, N, T, S, w) for m, (_, plant) in enumerate(models)]
    r = 4 * N * M
    rows = np.concatenate([e[0] + 4 * N * m for m, e in enumerate(eq)])
    A_eq = sp.csr_array((np.concatenate([e[2] for e in eq]), (rows, np.concatenate([e[1] for e in eq]))),
                        shape=(r, nv))
    b_eq = np.concatenate([np.tile(-e[3] * fc, N) for e in eq])
    lo = np.full(nv, -np.inf)
    hi = np.full(nv, np.inf)
    lo[:N] = problem.umin / problem.umax
    hi[:N] = 1.0
    lo[0] = problem.fs_first / problem.umax
    lo[-1] = 0.0
    target = problem.target() / S
    t0 = _col_x(N, w, N + 1, 0)
    lo[t0 : t0 + 4] = hi[t0 : t0 + 4] = target
    ub = _Rows()
    for m, (_, plant) in enumerate(models):
        if problem.velocity_constraint:
            _velocity_rows(ub, lo, problem.replace(params=plant), m, N, T, S, w)
        if problem.spring_torque_max is not None:  # +-(theta1 - theta2) <= cap / k at samples 2..N
            for j in range(2, N + 1):
                for sign in (1.0, -1.0):
                    ub.add([_col_x(N, w, j, m), _col_x(N, w, j, m) + 1], [sign, -sign],
                           problem.spring_torque_max / (plant.k * S[0]))
        if m == 0:
            continue
        wn = natural_frequencies(plant)[1]
        end = _col_x(N, w, N + 1, m)
        # +-(theta1 - theta2) <= beta, +-(omega1 - omega2) / wn <= beta  (rad; states scaled by S)
        for a, b, scale in ((0, 1, S[0]), (2, 3, S[2] / wn)):
            for sign in (1.0, -1.0):
                ub.add([end + a, end + b, nv - 1], [sign * scale, -sign * scale, -1.0], 0.0)
    A_ub = ub.matrix(nv)
    return A_eq, b_eq, A_ub, ub.rhs(), lo, hi


def _col_x(N: int, w: int, j, m: int):
    """Column of the state block of sample ``j`` (2..N+1) of model ``m``."""
    return N + (j - 2) * w + 4 * m


def _dynamics_rows(problem: DesignProblem, plant, m: int, N: int, T: float, S: np.ndarray, w: int):
    """``x(j+1) = Ad x(j) + Bd (umax v_j - fc)`` for j = 1..N of model ``m``, scaled: its entries
    ``(rows, cols, vals)`` (rows from 0) in row order, and the scaled ``Bd``."""
    A, B = state_space(plant)
    Ad, Bd = zoh(A, B, T)
    As = Ad * (S[None, :] / S[:, None])
    bs = Bd[:, 0] / S
    j = np.arange(1, N + 1)[:, None, None]  # sample, state i, entry slot
    i = np.arange(4)[None, :, None]
    row = np.broadcast_to(4 * (j - 1) + i, (N, 4, 6))
    col = np.empty((N, 4, 6), dtype=np.int64)
    val = np.empty((N, 4, 6))
    keep = np.ones((N, 4, 6), dtype=bool)
    col[:, :, 0], val[:, :, 0] = (_col_x(N, w, j + 1, m) + i)[:, :, 0], 1.0  # x(j+1)
    col[:, :, 1], val[:, :, 1] = j[:, :, 0] - 1, np.broadcast_to(-bs * problem.umax, (N, 4))  # v_j
    c = np.arange(4)
    col[:, :, 2:] = (_col_x(N, w, j, m) + c[None, None, :])  # - As x(j), from j = 2 on
    val[:, :, 2:] = -As[None, :, :]
    keep[:, :, 2:] = (As != 0.0)[None, :, :] & (j >= 2)
    return row[keep], col[keep], val[keep], bs


class _Rows:
    """Inequality rows gathered in order: entries and right-hand sides."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.b = [], [], [], []
        self.q = 0

    def add(self, cols, vals, b: float) -> None:
        self.rows.append(np.full(len(cols), self.q))
        self.cols.append(np.asarray(cols, dtype=np.int64))
        self.vals.append(np.asarray(vals, dtype=float))
        self.b.append(np.array([b]))
        self.q += 1

    def add_block(self, rows, cols, vals, b) -> None:
        """Rows numbered from 0 in ``rows`` (in order), appended after those so far."""
        self.rows.append(rows.ravel() + self.q)
        self.cols.append(cols.ravel())
        self.vals.append(vals.ravel())
        self.b.append(np.asarray(b).ravel())
        self.q += int(np.asarray(b).size)

    def matrix(self, nv: int):
        def cat(parts, dtype):
            return np.concatenate(parts) if parts else np.zeros(0, dtype)

        return sp.csr_array((cat(self.vals, float), (cat(self.rows, np.int64), cat(self.cols, np.int64))),
                            shape=(self.q, nv))

    def rhs(self) -> np.ndarray:
        return np.concatenate(self.b) if self.b else np.zeros(0)


def _velocity_rows(ub: _Rows, lo: np.ndarray, problem: DesignProblem, m: int, N: int, T: float, S, w: int) -> None:
    """omega1 at samples 2..N (bounds) and inside them on the sub-grid (rows), eps plus the friction
    band's margin for this plant outside the landing window."""
    at_floor, inside_floor = velocity_floors(problem, N, T)
    j = np.arange(2, N + 1)
    cols = _col_x(N, w, j, m) + 2
    lo[cols] = np.maximum(lo[cols], at_floor / S[2])
    g, fc, umax = sub_grid(problem, T), problem.params.fc, problem.umax
    if not g.tau.size or N < 2:
        return
    n_tau, n_j = g.tau.size, N - 1
    rows = np.broadcast_to((np.arange(n_tau)[:, None] * n_j + np.arange(n_j)[None, :])[:, :, None], (n_tau, n_j, 5))
    col = np.empty((n_tau, n_j, 5), dtype=np.int64)
    val = np.empty((n_tau, n_j, 5))
    col[:, :, :4] = (_col_x(N, w, j, m)[:, None] + np.arange(4)[None, :])[None, :, :]
    val[:, :, :4] = (-g.phi * S[None, :] / S[2])[:, None, :]
    col[:, :, 4] = (j - 1)[None, :]
    val[:, :, 4] = (-g.gam * umax / S[2])[:, None]
    b = (-inside_floor.T - g.gam[:, None] * fc) / S[2]  # (n_tau, n_j)
    ub.add_block(rows, col, val, b)


#: Solvers of :func:`minimax`: Clarabel (default; a direct sparse interior point, linear in the
#: horizon) or HiGHS' interior point with crossover (the first implementation; 1 ms, k +-30 %: 1.4 s
#: per LP against 0.2-0.4 s).
ENGINES = ("clarabel", "highs-ipm")


def minimax(
    problem: DesignProblem,
    N: int,
    T: float,
    ranges: dict,
    *,
    per_axis: int = 5,
    bound: float | None = None,
    engine: str = "clarabel",
) -> MinimaxResult:
    """The input of ``N`` samples of ``T`` (s) that minimises the worst residual vibration over the range.

    Parameters
    ----------
    problem : DesignProblem
        Nominal problem (its ``robust`` is ignored: the range replaces it; its
        ``friction_range`` applies to every sampled plant).
    ranges : dict
        Relative half-widths, e.g. ``{"k": 0.3}`` (see :func:`parse_range`).
    per_axis : int
        Sampled plants per field (5: errors -r, -r/2, 0, r/2, r).
    bound : float, optional
        Instead of minimising: find any input whose worst residual is at most
        ``bound`` (rad).  Which one depends on the solver; :func:`min_time_minimax`
        minimises instead and compares with the bound.
    engine : {"clarabel", "highs-ipm"}
        The LP solver (:data:`ENGINES`).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    t0 = time.perf_counter()
    models = range_models(problem.params, ranges, per_axis)
    A_eq, b_eq, A_ub, b_ub, lo, hi = _blocks(problem.replace(robust=()), models, N, T)
    c = np.zeros(A_eq.shape[1])
    if bound is None:
        c[-1] = 1.0
    elif math.isfinite(bound):
        hi[-1] = bound
    if engine == "clarabel":
        from twomass.design.lp.assembly import _LP
        from twomass.design.lp.solvers import _run_clarabel

        ok, status, x, _, _ = _run_clarabel(_LP(c, A_eq, b_eq, A_ub, b_ub, lo, hi, 1.0, None))
    else:
        res = linprog(
            c,
            A_ub=A_ub,
            b_ub=b_ub,
            A_eq=A_eq,
            b_eq=b_eq,
            bounds=np.column_stack([lo, hi]),
            method="highs-ipm",
            options={
                "presolve": True,
                "primal_feasibility_tolerance": 1e-9,
                "dual_feasibility_tolerance": 1e-9,
            },
        )
        ok, status, x = res.status == 0, res.message, res.x
    out = MinimaxResult(
        ok, N, T, models=[e for e, _ in models], status=status, friction_range=problem.friction_range
    )
    if ok:
        out.u = x[:N] * problem.umax
        out.beta = max(float(x[-1]), 0.0)
    out.seconds = time.perf_counter() - t0
    return out


@single_threaded
def min_time_minimax(
    problem: DesignProblem,
    T: float,
    ranges: dict,
    bound: float | None = None,
    *,
    per_axis: int = 5,
    start: int | None = None,
    engine: str = "clarabel",
) -> MinimaxResult:
    """Fewest samples of ``T`` (s) for which the worst residual over the range is at most ``bound`` (rad).

    With ``bound`` None: the fewest samples for which every sampled plant keeps
    ``omega1 >= eps`` and the nominal one ends at rest.  Every LP of the search
    minimises the worst residual ``beta`` at its horizon (:func:`minimax`), so a
    horizon passes when its LP is feasible with ``beta <= bound``, and the result
    is the input of least worst residual at the shortest passing horizon — the
    same for any solver up to the LP's tolerance (a feasibility LP would return
    whichever feasible input its solver meets first).

    The search starts just above the nominal minimum (``start``, default: the
    nominal minimum time, for which the nominal model alone needs that many
    samples), grows the horizon by doubling steps, then closes the bracket;
    where two horizons have a residual, ``log beta`` is interpolated (or
    extrapolated, at most a doubling step) linearly in the number of samples,
    else the bracket is halved.  The answer is certified by the horizon one
    sample shorter failing (infeasible, or ``beta > bound``).
    """
    from twomass.design.search import check_size, min_time

    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if bound is not None and not (bound > 0):
        raise ValueError(f"bound must be a positive residual (rad), got {bound!r}")
    if bound == math.inf:
        bound = None  # no bound: the shortest feasible horizon
    check_size(problem, T)
    search = _MinimaxSearch(problem, T, ranges, bound, per_axis, engine)
    if start is None:
        nominal = min_time(problem.replace(robust=()), T=T)
        if not nominal.feasible:  # no plant of the range is easier than none at all
            return search.failed(0, f"the nominal design is infeasible: {nominal.reason}")
        start = nominal.N
    lo = start - 1  # infeasible: below the nominal minimum
    ceiling = 10 * rigid_body_time(problem.params, abs(problem.theta_f), problem.umax, problem.umin)
    step, hi, n = max(1, math.ceil(GROWTH * (lo + 1))), None, lo
    try:
        while hi is None:
            n = search.grow_to(lo, step)
            if n * T > ceiling:
                return search.failed(
                    n,
                    f"no horizon up to {n * T:.3g} s keeps every plant's omega1 >= eps"
                    + ("" if bound is None else f" and the residual under {bound:g} rad"),
                )
            if search.passes(n):
                hi = n
            else:
                lo, step = n, step * 2
        while hi - lo > 1:
            n = search.close(lo, hi)
            if search.passes(n):
                hi = n
            else:
                lo = n
    except SolverError as exc:
        return search.failed(n, f"solver failure at N = {n} ({n * T:.6g} s): {exc}")
    out = search.result(hi)
    if problem.friction_range:
        out.band = band_corners(problem, T, out.u, ranges, per_axis)
    return out


def band_corners(problem: DesignProblem, T: float, u, ranges: dict, per_axis: int = 5) -> list[dict]:
    """The friction band's four corners (:func:`twomass.design.band.band_check`) for every plant
    sampled over ``ranges``: each corner's dict with the plant's relative ``errors``."""
    from twomass.design.band import band_check

    out = []
    for errors, plant in range_models(problem.params, ranges, per_axis):
        out += [{"errors": errors, **c} for c in band_check(problem.replace(params=plant), T, u)]
    return out


#: First growth step of :func:`min_time_minimax`, as a fraction of the nominal minimum's samples.
GROWTH = 0.01


class _MinimaxSearch:
    """The LPs of :func:`min_time_minimax` (least worst residual per horizon) and its next horizon."""

    def __init__(self, problem, T, ranges, bound, per_axis, engine):
        self.problem, self.T, self.ranges, self.bound = problem, T, ranges, bound
        self.per_axis, self.engine = per_axis, engine
        self.seen: dict[int, MinimaxResult] = {}
        self.history: list[dict] = []

    def passes(self, n: int) -> bool:
        """Solve the least-residual LP at ``n`` samples: feasible, and within the bound if there is one."""
        r = minimax(self.problem, n, self.T, self.ranges, per_axis=self.per_axis, engine=self.engine)
        self.seen[n] = r
        self.history.append({"N": n, "feasible": r.feasible, "beta": r.beta, "seconds": r.seconds})
        return r.feasible and (self.bound is None or r.beta <= self.bound)

    def _log_beta(self, n: int) -> float | None:
        r = self.seen.get(n)
        if r is None or not r.feasible or self.bound is None:
            return None
        return math.log(max(r.beta, 1e-300))

    def _crossing(self, a: int, b: int) -> float | None:
        """Where the line through ``log beta`` at ``a`` and ``b`` samples meets ``log bound``."""
        ya, yb = self._log_beta(a), self._log_beta(b)
        if ya is None or yb is None or ya == yb:
            return None
        return a + (math.log(self.bound) - ya) * (b - a) / (yb - ya)

    def grow_to(self, lo: int, step: int) -> int:
        """The next horizon above ``lo`` (failing): a doubling step, or shorter where two residuals say so."""
        n = lo + step
        below = sorted(k for k, r in self.seen.items() if r.feasible and k <= lo)
        if len(below) >= 2:
            x = self._crossing(below[-2], below[-1])
            if x is not None and x > lo:
                n = min(n, math.ceil(x - 1e-9))
        return max(n, lo + 1)

    def close(self, lo: int, hi: int) -> int:
        """The next horizon inside ``(lo, hi)``: where ``log beta`` between them meets the bound, else halfway."""
        x = self._crossing(lo, hi)
        if x is None:
            return (lo + hi) // 2
        n = math.ceil(x - 1e-9)
        return min(max(n, lo + 1), hi - 1)  # at hi the answer is known: then the sample below certifies it

    def result(self, n: int) -> MinimaxResult:
        """The answer at ``n`` samples, with the whole search's time and LPs."""
        return self._with_search(self.seen[n])

    def failed(self, n: int, why: str) -> MinimaxResult:
        """No answer: ``why``, with the whole search's time and LPs."""
        return self._with_search(
            MinimaxResult(False, n, self.T, status=why, friction_range=self.problem.friction_range)
        )

    def _with_search(self, out: MinimaxResult) -> MinimaxResult:
        out.seconds = sum(h["seconds"] for h in self.history)
        out.lp_solves, out.history = len(self.history), self.history
        return out
