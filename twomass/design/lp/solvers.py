"""The assembled LP solved: HiGHS (dual simplex or interior point) or Clarabel, chosen by size;
the cvxpy reference path and the paper's condensed LP verbatim; the public :func:`solve`,
:func:`reach` and :func:`peak`."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from twomass.core.errors import SolverError
from twomass.core.threads import single_threaded
from twomass.design.lp.assembly import _LP, _assemble, _Coordinates, _scales
from twomass.design.lp.problem import (
    DesignProblem,
    check_horizon,
    discrete_system,
    simulate_discrete,
    sub_grid,
    velocity_floors,
)

__all__ = ["LPResult", "solve", "reach", "peak", "ENGINES", "solve_condensed"]


@dataclass
class LPResult:
    """Outcome of one LP solve.

    Attributes
    ----------
    feasible : bool
        The LP has a solution.
    status : str
        Solver status in words.
    N, T : int, float
        Horizon (samples) and step (s).
    u : ndarray or None
        Torques, N·m, shape (N,).
    x : ndarray or None
        Predicted states at samples 1..N+1 (shape (N+1, n)), rad and rad/s.
    objective_value : float or None
        Value of the objective in its physical unit (see :class:`DesignProblem`);
        for the reach LP the distance ``D`` in rad.
    seconds : float
        Wall time of build and solve, s.
    backend : str
    kind : str
        ``"design"`` or ``"reach"``.
    """

    feasible: bool
    status: str
    N: int
    T: float
    u: np.ndarray | None = None
    x: np.ndarray | None = None
    objective_value: float | None = None
    seconds: float = 0.0
    backend: str = "highs"
    kind: str = "design"
    extra: dict = field(default_factory=dict)


#: Solver engines of the fast path.
ENGINES = ("auto", "highs-ds", "highs-ipm", "clarabel")


#: ``auto`` solves reach LPs (search probes, only their optimal value is used)
#: and canonical designs (``feasibility``/``peak-torque``: a unique optimum, so
#: the interior point lands on the vertex) with Clarabel, a direct sparse
#: interior point whose cost grows linearly with the banded horizon; designs of
#: the other objectives, whose optimum may be a face, go to HiGHS IPX plus
#: crossover (a vertex) up to this many LP variables; beyond it IPX grows much
#: faster than linearly and Clarabel takes them too.
CLARABEL_ABOVE = 20_000


def _engine(engine: str, lp_: _LP, reach_mode: bool) -> str:
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine != "auto":
        return engine
    if reach_mode or lp_.c.size > CLARABEL_ABOVE or lp_.canonical:
        return "clarabel"
    return "highs-ipm"


def _run_highs(lp_: _LP, method: str):
    """HiGHS through scipy, without presolve (the scaled LP is already lean); a run that ends with
    status Unknown (dual simplex on some infeasible robust LPs) is repeated once with presolve,
    which then decides it."""
    for presolve in (False, True):
        res = linprog(
            lp_.c,
            A_ub=lp_.A_ub,
            b_ub=lp_.b_ub,
            A_eq=lp_.A_eq,
            b_eq=lp_.b_eq,
            bounds=np.column_stack([lp_.lo, lp_.hi]),
            method=method,
            options={
                "presolve": presolve,
                "primal_feasibility_tolerance": 1e-9,
                "dual_feasibility_tolerance": 1e-9,
            },
        )
        if res.status != 4:
            break
    if res.status == 0:
        ub = res.ineqlin.marginals if lp_.A_ub is not None else np.zeros(0)
        return True, "optimal", res.x, res.fun, (res.eqlin.marginals, ub)  # dV/db_eq, dV/db_ub
    if res.status == 2:
        return False, "infeasible", None, None, None
    raise SolverError(f"HiGHS ({method}) stopped with status {res.status}: {res.message}")


def _run_clarabel(lp_: _LP):
    """Clarabel on the LP in conic form.

    Iterative refinement of each KKT solve is off on the first attempt: on these banded LPs it
    takes 60 % of the time (robust, 7 677 samples: 0.56 s against 1.25 s, the same 28 iterations,
    the distance equal to 1e-9) and the interior point meets its 1e-8 tolerances without it.  Any
    outcome but "solved" or "infeasible" (an "almost", a numerical error, the iteration limit) is
    solved again with refinement on, which then decides.
    """
    import clarabel

    nv = lp_.c.size
    fixed = np.isfinite(lp_.lo) & (lp_.lo == lp_.hi)
    up = np.isfinite(lp_.hi) & ~fixed
    dn = np.isfinite(lp_.lo) & ~fixed
    eye = sp.eye_array(nv, format="csr")
    blocks = [lp_.A_eq, eye[fixed]]
    rhs = [lp_.b_eq, lp_.lo[fixed]]
    neq = lp_.A_eq.shape[0] + int(fixed.sum())
    nin = int(up.sum() + dn.sum())
    blocks += [eye[up], -eye[dn]]
    rhs += [lp_.hi[up], -lp_.lo[dn]]
    if lp_.A_ub is not None:
        blocks.append(lp_.A_ub)
        rhs.append(lp_.b_ub)
        nin += lp_.A_ub.shape[0]
    A = sp.vstack(blocks, format="csc")
    cones = [clarabel.ZeroConeT(neq), clarabel.NonnegativeConeT(nin)]
    c = lp_.c / max(1.0, np.abs(lp_.c).sum() / 100.0)  # keep the cost O(1)
    b = np.concatenate(rhs)
    for refine in (False, True):
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.iterative_refinement_enable = refine
        sol = clarabel.DefaultSolver(sp.csc_array((nv, nv)), c, A, b, cones, settings).solve()
        status = str(sol.status)
        if status in ("Solved", "PrimalInfeasible"):
            break
    if status in ("Solved", "AlmostSolved"):
        x = np.asarray(sol.x)
        scale = np.abs(lp_.c).sum() / max(np.abs(c).sum(), 1e-300)
        z = np.asarray(sol.z)
        duals = -z[: lp_.A_eq.shape[0]] * scale  # dV/db_eq
        n_ub = 0 if lp_.A_ub is None else lp_.A_ub.shape[0]
        ub = -z[z.size - n_ub :] * scale if n_ub else np.zeros(0)  # dV/db_ub (the last rows)
        return True, status.lower(), x, float(lp_.c @ x), (duals, ub)
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return False, "infeasible", None, None, None
    raise SolverError(f"Clarabel stopped with status {status}")


#: An LP with more between-samples floor rows than this is solved with the ones its answer needs:
#: first with none, then adding the rows the answer violates (with their samples' neighbours),
#: until every row holds (a subset infeasible is the whole infeasible; a subset's optimum that
#: meets every row is the whole's). Table I over 1e4 rad at 10 ms has 126 000 of them.
LAZY_ROWS = 50_000
#: Violation (scaled velocity, omega1 over its scale) under which a left-out row holds.
LAZY_TOL = 1e-9
#: Rounds of adding rows before the LP is solved with all of them.
LAZY_ROUNDS = 8
#: Samples on each side of a violated one whose rows come in with it.
LAZY_NEIGHBOURS = 2


def _run_lazy(lp_: _LP, engine: str, reach_mode: bool, N: int):
    """:func:`_run` with the between-samples rows added as they are needed (:data:`LAZY_ROWS`);
    the duals of the rows left out are zero (they hold, and are not binding)."""
    import dataclasses

    start, stop = lp_.sub_rows
    A, b = lp_.A_ub, lp_.b_ub
    keep = np.ones(A.shape[0], dtype=bool)
    keep[start:stop] = False
    n = max(N - 1, 1)
    for _ in range(LAZY_ROUNDS):
        trial = dataclasses.replace(lp_, A_ub=A[keep] if keep.any() else None, b_ub=b[keep] if keep.any() else None)
        used, ok, status, sol, fun, duals = _run(trial, engine, reach_mode)
        if not ok:
            return used, ok, status, sol, fun, duals
        bad = np.nonzero(((A @ sol - b) > LAZY_TOL) & ~keep)[0]
        if bad.size == 0:
            full = np.zeros(A.shape[0])
            full[keep] = duals[1] if duals[1].size else 0.0
            return used, ok, status, sol, fun, (duals[0], full)
        samples = np.unique((bad - start) % n)
        near = np.unique(np.clip(samples[:, None] + np.arange(-LAZY_NEIGHBOURS, LAZY_NEIGHBOURS + 1), 0, n - 1))
        points = (stop - start) // n
        keep[start + (np.arange(points)[:, None] * n + near[None, :]).ravel()] = True
    return _run(lp_, engine, reach_mode)


def _run(lp_: _LP, engine: str, reach_mode: bool):
    """``(engine used, feasible, status, x, value, duals)``. With ``auto``, an LP on which Clarabel
    stalls (InsufficientProgress: Table I robust to J2 at second order, 1 ms) goes to HiGHS's
    interior point with crossover, which decides it; a named engine's failure is raised."""
    chosen = _engine(engine, lp_, reach_mode)
    if chosen == "clarabel":
        try:
            return chosen, *_run_clarabel(lp_)
        except SolverError:
            if engine != "auto":
                raise
            chosen = "highs-ipm"
    return chosen, *_run_highs(lp_, chosen)


def _unpack(co: _Coordinates, N: int, umax: float, sol: np.ndarray):
    r = co.Ad.shape[0]
    blocks = sol[: N * (r + 1)].reshape(N, r + 1)
    u = blocks[:, 0] * umax
    x = np.zeros((N + 1, co.S.size))
    x[1:] = (blocks[:, 1:] @ co.Q.T) * co.S
    return u, x


def _dV_dT(lp_: _LP, N: int, sol: np.ndarray, duals, problem: DesignProblem, T: float) -> float:
    """Envelope derivative of the LP optimum with respect to the step T (fixed N, fixed scaling).

    ``dV/dT = y . (db/dT - dA/dT x*)`` over the rows that depend on T: the
    dynamics (equality duals) and the between-samples velocity rows
    (inequality duals; there ``db/dT - dA/dT x`` is ``d omega1 / dT`` at the
    sub-grid point, scaled).
    """
    eq, ub = duals
    co = lp_.co
    r = co.Ad.shape[0]
    blocks = sol[: N * (r + 1)].reshape(N, r + 1)
    v = blocks[:, 0]
    xi = np.vstack([np.zeros(r), blocks[:-1, 1:]])  # xi(1..N)
    g = co.dbias[None, :] + xi @ co.dAd.T + v[:, None] * co.dBu[None, :]
    out = float(eq[: N * r] @ g.ravel())
    grid = sub_grid(problem, T)
    if grid.tau.size and N > 1 and ub.size and lp_.sub_rows[1] > lp_.sub_rows[0]:
        x = xi[1:, :4] * co.S[:4]  # physical x(2..N)
        du = v[1:] * problem.umax - problem.params.fc
        g_ub = (x @ grid.dphi.T + np.outer(du, grid.dgam)).T / co.S[2]  # (m, N-1), rows in order
        start, stop = lp_.sub_rows  # the spring torque cap's rows, if any, come after them
        out += float(ub[start:stop] @ g_ub.ravel())
    return out


def _solve_fast(problem: DesignProblem, N: int, T: float, kind: str, engine: str) -> LPResult:
    t0 = time.perf_counter()
    reach_mode = kind == "reach"
    if kind == "peak":
        lp_ = _assemble(problem.replace(objective="peak-torque"), N, T, False)
        lp_.hi[np.arange(N) * (lp_.co.Ad.shape[0] + 1)] = np.inf  # torque unbounded above
    else:
        lp_ = _assemble(problem, N, T, reach_mode)
    start, stop = lp_.sub_rows
    run = _run_lazy if stop - start > LAZY_ROWS else (lambda lp_, e, r, N: _run(lp_, e, r))
    used, ok, status, sol, fun, duals = run(lp_, engine, kind != "design", N)
    out = LPResult(ok, status, N, T, backend=used, kind=kind)
    if ok:
        out.u, out.x = _unpack(lp_.co, N, problem.umax, sol)
        if kind == "peak":
            out.objective_value = float(fun) * problem.umax
            out.extra["dpeak_dT"] = float(_dV_dT(lp_, N, sol, duals, problem, T) * problem.umax)
        elif reach_mode:
            out.objective_value = float(sol[-1] * lp_.unit)
            sign = -lp_.c[-1]  # V = c.x = -sign*d, D = d*unit
            out.extra["dD_dT"] = float(-sign * _dV_dT(lp_, N, sol, duals, problem, T) * lp_.unit)
        else:
            out.objective_value = float(fun) * lp_.unit if lp_.unit else 0.0
    out.seconds = time.perf_counter() - t0
    return out


# -- reference path ------------------------------------------------------------
def _cvxpy_problem(problem: DesignProblem, N: int, T: float, kind: str):
    import cvxpy as cp

    reach_mode = kind == "reach"
    if kind == "peak":
        problem = problem.replace(objective="peak-torque")

    Ad, Bd = discrete_system(problem, T)
    p = problem.params
    n = Ad.shape[0]
    S = _scales(problem, N, T)
    v = cp.Variable(N, name="u_over_umax")  # u = umax * v
    z = cp.Variable((n, N + 1), name="x_scaled")  # x = S * z
    u = problem.umax * v
    x = cp.multiply(S[:, None], z)
    cons = [z[:, 0] == 0]
    cons += [x[:, 1:] == Ad @ x[:, :-1] + Bd @ cp.reshape(u - p.fc, (1, N), order="F")]
    cons += [v >= problem.umin / problem.umax, u[0] >= problem.fs_first]
    if kind != "peak":
        cons += [v <= 1]
    if problem.velocity_constraint and N > 1:
        at, floor = velocity_floors(problem, N, T)
        cons += [x[2, 1:N] >= at]
        g = sub_grid(problem, T)
        for i in range(g.tau.size):  # between samples: omega1 of sample j from x(j), u(j)
            cons += [g.phi[i] @ x[:4, 1:N] + g.gam[i] * (u[1:N] - p.fc) >= floor[:, i]]
    if problem.spring_torque_max is not None and N > 1:  # the spring torque cap at samples 2..N
        cons += [cp.abs(p.k * (x[0, 1:N] - x[1, 1:N])) <= problem.spring_torque_max]
    for i in range(len(problem.blocks)):  # vibration sensitivities vanish at the end
        b = 4 * (i + 1)
        cons += [x[b, N] == x[b + 1, N], x[b + 2, N] == x[b + 3, N]]
    if reach_mode:
        d = cp.Variable(name="distance")
        cons += [x[0, N] == d, x[1, N] == d, x[2:4, N] == 0]
        sign = 1.0 if problem.theta_f >= 0 else -1.0
        return cp.Problem(cp.Maximize(sign * d), cons), v, z, S, d
    cons += [x[:4, N] == problem.target()]
    obj = problem.objective
    if obj in ("feasibility", "peak-torque"):
        cost = cp.Minimize(cp.max(v))  # the canonical tie-break (see DesignProblem)
    elif obj == "fuel":
        cost = cp.Minimize(cp.sum(cp.abs(u)) * T)
    elif obj == "peak-spring":
        cost = cp.Minimize(cp.max(cp.abs(p.k * (x[0, 1:] - x[1, 1:]))))
    else:
        padded = cp.hstack([np.zeros(1), u, np.zeros(1)])
        cost = cp.Minimize(cp.sum(cp.abs(cp.diff(padded))))
    return cp.Problem(cost, cons), v, z, S, None


def _default_cvxpy_solver():
    import cvxpy as cp

    installed = cp.installed_solvers()
    for name in ("CLARABEL", "ECOS", "SCS"):
        if name in installed:
            return name
    return None


def _solve_cvxpy(problem: DesignProblem, N: int, T: float, kind: str, solver=None) -> LPResult:
    import cvxpy as cp

    t0 = time.perf_counter()
    reach_mode = kind == "reach"
    prob, v, z, S, d = _cvxpy_problem(problem, N, T, kind)
    solver = solver or _default_cvxpy_solver()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "may be inaccurate": status says it
            prob.solve(solver=solver)
    except Exception as exc:  # cvxpy raises several types for a solver that gave up
        raise SolverError(f"cvxpy/{solver} failed: {exc}") from None
    status = prob.status
    out = LPResult(False, status, N, T, backend=f"cvxpy/{solver}", kind=kind)
    if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        out.feasible = True
        out.u = np.asarray(v.value) * problem.umax
        out.x = (np.asarray(z.value) * S[:, None]).T
        if reach_mode:
            out.objective_value = float(d.value)
        elif kind == "peak" or problem.objective == "peak-torque":
            out.objective_value = float(prob.value) * problem.umax
        elif problem.objective == "feasibility":
            out.objective_value = 0.0
        else:
            out.objective_value = float(prob.value)
    elif status not in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise SolverError(f"cvxpy/{solver} returned status {status!r}")
    out.seconds = time.perf_counter() - t0
    return out


# -- public --------------------------------------------------------------------
def _dispatch(problem: DesignProblem, N, T, kind: str, backend: str, solver, engine: str) -> LPResult:
    """One LP of ``kind`` ("design", "reach", "peak") on the chosen path, after checking the horizon."""
    N, T = check_horizon(N, T)
    if backend == "highs":
        return _solve_fast(problem, N, T, kind, engine)
    if backend == "cvxpy":
        return _solve_cvxpy(problem, N, T, kind, solver)
    raise ValueError(f"backend must be 'highs' or 'cvxpy', got {backend!r}")


@single_threaded
def solve(
    problem: DesignProblem, N: int, T: float, backend: str = "highs", solver=None, engine: str = "auto"
) -> LPResult:
    """Solve the design LP for ``N`` samples of step ``T`` (s).

    Parameters
    ----------
    problem : DesignProblem
    N : int
        Number of input samples; ``tf = N*T``.
    T : float
        Sample time, s.
    backend : {"highs", "cvxpy"}
        Fast sparse path or the cvxpy reference.
    solver : str, optional
        cvxpy solver name (reference path only).
    engine : {"auto", "highs-ds", "highs-ipm", "clarabel"}
        Solver of the fast path; see :data:`CLARABEL_ABOVE` for ``auto``.
    """
    return _dispatch(problem, N, T, "design", backend, solver, engine)


@single_threaded
def reach(
    problem: DesignProblem, N: int, T: float, backend: str = "highs", solver=None, engine: str = "auto"
) -> LPResult:
    """Largest rest-to-rest distance the constraints allow in ``N`` samples.

    ``objective_value`` is the distance ``D`` (rad, signed like ``theta_f``);
    ``feasible`` is False when no rest-to-rest move at all satisfies the
    constraints (e.g. robust rest is impossible in so short a horizon).
    """
    return _dispatch(problem, N, T, "reach", backend, solver, engine)


def peak(
    problem: DesignProblem, N: int, T: float, backend: str = "highs", solver=None, engine: str = "auto"
) -> LPResult:
    """Least peak torque of a profile meeting every constraint but ``u <= umax`` in ``N`` samples.

    ``objective_value`` is that torque ``s* umax`` (N·m); ``extra["dpeak_dT"]``
    its derivative with respect to the step at fixed ``N`` (N·m/s, envelope
    theorem; fast path only).  When ``s* <= umax`` the profile is the
    canonical design of the horizon (see :class:`DesignProblem`), otherwise
    the horizon is infeasible; ``feasible`` is False only when no profile
    exists at any torque.  (The minimum-time search probes with :func:`reach`,
    not with this LP: see the README's benchmark notes.)
    """
    return _dispatch(problem, N, T, "peak", backend, solver, engine)


def solve_condensed(problem: DesignProblem, N: int, T: float, solver=None) -> LPResult:
    """The paper's LP written verbatim in condensed form (eqs. 4-8), in cvxpy.

    Only ``u`` is a variable; the terminal rows ``Gamma (u - fc) = x_f`` and
    the dense lower-triangular velocity rows of eq. 7 go straight to the
    solver, with ``u`` scaled by ``umax``.  O(N²) memory: kept as a third,
    independent transcription for tests and as the naive baseline of the
    benchmarks, not for use at fine steps.  Objective: feasibility only.
    Verbatim means the paper's constraints only: velocity at the samples, no
    between-samples rows (compare with ``intersample_step=0``).
    """
    import cvxpy as cp

    from twomass.plant.model import condensed

    N, T = check_horizon(N, T)
    t0 = time.perf_counter()
    Ad, Bd = discrete_system(problem, T)
    c = condensed(Ad, Bd, N)
    fc = problem.params.fc
    v = cp.Variable(N)
    u = problem.umax * v
    cons = [c.Gamma[:4] @ (u - fc) == problem.target()]
    for i in range(len(problem.blocks)):
        b = 4 * (i + 1)
        cons += [
            (c.Gamma[b] - c.Gamma[b + 1]) @ (u - fc) == 0,
            (c.Gamma[b + 2] - c.Gamma[b + 3]) @ (u - fc) == 0,
        ]
    cons += [v >= problem.umin / problem.umax, v <= 1, u[0] >= problem.fs_first]
    if problem.velocity_constraint and N > 1:
        cons += [c.V[1:] @ (u - fc) >= problem.eps]
    prob = cp.Problem(cp.Minimize(0), cons)
    solver = solver or _default_cvxpy_solver()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
    except Exception as exc:
        raise SolverError(f"cvxpy/{solver} failed: {exc}") from None
    out = LPResult(
        prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE), prob.status, N, T, backend=f"condensed/{solver}"
    )
    if out.feasible:
        out.u = np.asarray(v.value) * problem.umax
        out.x = simulate_discrete(problem, T, out.u)
        out.objective_value = 0.0
    elif prob.status not in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise SolverError(f"cvxpy/{solver} returned status {prob.status!r}")
    out.seconds = time.perf_counter() - t0
    return out
