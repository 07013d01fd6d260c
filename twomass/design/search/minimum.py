"""The minimum-time search (:func:`min_time`): fixed ``T`` (certified ``N``) or fixed ``N``
(``T`` to a tolerance), long fine grids started from a coarse answer."""

from __future__ import annotations

import math
import time
from dataclasses import replace

from twomass.core import limits
from twomass.core.threads import single_threaded
from twomass.design import lp as _lp
from twomass.design.lp import DesignProblem
from twomass.design.search.certificate import _finish, check_size, explain_infeasible
from twomass.design.search.pair import PARALLEL, _Search
from twomass.design.search.probe import _coarse_step, _Grid, first_probe
from twomass.design.search.results import Design
from twomass.plant.model import natural_frequencies, rigid_body_time

__all__ = ["min_time", "CASCADE_SAMPLES"]


@single_threaded
def min_time(
    problem: DesignProblem,
    T: float | None = None,
    N: int | None = None,
    *,
    backend: str = "highs",
    engine: str = "auto",
    solver: str | None = None,
    tf_max: float | None = None,
    rtol: float = 1e-4,
    max_solves: int = 60,
    tf_hint: float | None = None,
    parallel: bool | None = None,
) -> Design:
    """Shortest feasible maneuver.

    Parameters
    ----------
    problem : DesignProblem
    T : float, optional
        Fixed sample time, s: search the integer ``N``.  Default 1e-3 s when
        neither ``T`` nor ``N`` is given.
    N : int, optional
        Fixed number of samples: shrink ``T`` (the paper's mode) to ``rtol``.
    backend : {"highs", "cvxpy"}
        LP path (see :mod:`twomass.design.lp`).
    engine : str
        Fast-path solver (see :func:`twomass.design.lp.solve`).
    solver : str, optional
        cvxpy solver for the reference path.
    tf_max : float, optional
        Search ceiling, s (default 10 times the rigid-body bound).
    rtol : float
        Relative tolerance on ``tf`` in fixed-N mode.
    max_solves : int
        Give up after this many LP solves.
    tf_hint : float, optional
        A guess of the answer, s (e.g. the previous design of an explorer):
        the first probe goes there instead of to the rigid-body bound.  It
        changes the path, never the answer (every answer is certified).
    parallel : bool, optional
        Solve the certifying pair — the reach just below the predicted
        answer and the design at it — at the same time in two threads
        (default :data:`PARALLEL`).  The same LPs, recorded in the same
        order, so the same answer; only the wall time changes.  Off where the
        caller already keeps every core busy (a sweep's workers).

    Returns
    -------
    Design
        ``feasible`` False with a ``reason`` when no design exists.
    """
    if T is not None and N is not None:
        raise ValueError("give T (search N) or N (search T), not both")
    if N is not None:
        N, _ = _lp.check_horizon(N, 1.0)
        mode = "fixed-N"
    else:
        T = 1e-3 if T is None else T
        _, T = _lp.check_horizon(1, T)
        mode = "fixed-T"
    if not (rtol > 0):
        raise ValueError(f"rtol must be positive, got {rtol!r}")
    t_start = time.perf_counter()
    tf_lb = rigid_body_time(problem.params, abs(problem.theta_f), problem.umax, problem.umin)
    check_size(problem, T, N, tf_max, tf_lb)
    design = Design(problem, False, lower_bound_tf=tf_lb, mode=mode)
    design.reason = explain_infeasible(problem)
    if design.reason is None:
        ceiling = tf_max if tf_max is not None else 10.0 * tf_lb
        if T is not None:  # the search never builds an LP longer than the limit
            ceiling = min(ceiling, limits.MAX_DESIGN_SAMPLES * T)
        parallel = PARALLEL if parallel is None else bool(parallel)
        solver_args = (backend, engine, solver)
        parallel = parallel and backend == "highs"
        if tf_hint is None and T is not None:
            tf_hint = _coarse_hint(problem, T, design, tf_lb, ceiling, max_solves, solver_args, parallel)
        search = _Search(
            problem, _Grid(T, N, rtol), design, tf_lb, ceiling, max_solves, solver_args, parallel=parallel
        )
        search.loop(tf_hint)
        if search.certified():
            _finish(design, search.best, search.lo_why)
        elif search.best is not None and design.reason:
            design.reason += (
                f"; a design exists at tf = {search.best_tf:.6g} s, but no shorter horizon was shown "
                "infeasible next to it"
            )
        elif search.reach_ok_designs_failed and design.reason:
            design.reason += (
                "; the largest reachable distance exceeded theta_f but the design LP was infeasible: "
                "theta_f is below the least rest-to-rest distance the constraints allow"
            )
    design.seconds = time.perf_counter() - t_start
    return design


#: A fixed-T search whose first probe would have this many samples or more first finds the
#: minimum on a grid of about :data:`COARSE_SAMPLES` samples (a step that is a multiple of T) and
#: starts from its answer (0.1 ms, same run: nominal 1.0 s against 1.3 s with one coarse probe
#: only, robust 1.9 s either way; benchmarks/bench_design.py).
CASCADE_SAMPLES = 1500
#: ... unless that coarse step is over this fraction of the flexible period: Table I over 1e4 rad
#: at 10 ms would take steps of 0.44 s (two periods), 880 sub-grid points each, and its 20 LPs
#: took 2/3 of the search without a certified answer to hint with.
COARSE_PERIODS = 0.5


def _coarse_hint(problem, T, design, tf_lb, ceiling, max_solves, solver_args, parallel) -> float | None:
    """The minimum time on a coarser grid, s, as the fine search's first probe; None when not worth it.

    Its LPs are logged in ``design.history`` as kind ``"coarse"``; its answer bounds nothing on
    the fine grid (the certificate is always the fine search's).
    """
    first = first_probe(problem, tf_lb)
    if first / T < CASCADE_SAMPLES:
        return None
    step = _coarse_step(T, first)
    if step is None or step > COARSE_PERIODS * 2 * math.pi / natural_frequencies(problem.params)[1]:
        return None  # a grid that cannot follow the flexible mode is no hint (and its sub-grid is huge)
    scratch = Design(problem, False)
    coarse = _Search(
        problem, _Grid(step, None, 0.0), scratch, tf_lb, ceiling, max_solves, solver_args, parallel
    )
    coarse.loop()
    design.history.extend(replace(t, kind="coarse") for t in scratch.history)
    return coarse.best_tf if coarse.certified() else None
