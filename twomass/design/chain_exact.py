"""A chain's continuous minimum time: its LP design's pulse train refined to exact switch times
(``design --params CHAIN.toml --exact``).

The two-mass refinement's switch-time programme (:mod:`twomass.design.exact`: segment durations
only, SLSQP with exact Jacobians, the continuation in peak torque, collapsed segments dropped,
denser path points where ω1 dips) on the chain's flows:

* a pulse (u = Umax) or a coast (u = 0) holds a constant torque: the augmented chain (its
  sensitivity blocks when robust, :func:`twomass.design.chain._augmented`) flows as one affine
  LTI system per segment;
* on a creep arc the torque is whatever keeps ω1 constant, ``u = fc1 − (A[ω1] @ x) / B[ω1]`` — a
  state feedback on the chain's 2n states; the arc starts at ``ω1 = ε``;
* minimise ``tf = Σ d`` subject to every disk at rest at θf, every sensitivity's stretches and
  relative velocities zero at tf (the vibration modes), the creep entries, ``ω1 ≥ ε`` on pulses and
  coasts and ``0 ≤ u ≤ Umax`` on creep arcs.

Checked twice, as the two-mass answer: the chain LP (:func:`twomass.design.chain.solve_chain`) with
the start design's samples at ``tf* (1 − 1e-4)`` must be infeasible — a sampled input is a special
case of a continuous one, so no grid of that many samples beats ``tf*`` — and the exact stick–slip
simulation of the chain (creep arcs as 0.1 ms held pieces of the same impulse) must end at rest at
θf with disk 1 never stopping before tf.

Not modelled (refused): the friction band. The two-mass refinement's restarts from the designs at
twice and half the step are not tried for a chain (an uncertified answer says so).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from twomass.design import exact as _exact
from twomass.design.chain import ChainDesign, ChainProblem, _augmented, _scales, min_time_chain, solve_chain

__all__ = ["refine_chain", "canonical"]


class _View:
    """What the switch-time programme reads of a chain problem (the two-mass problem's names)."""

    def __init__(self, problem: ChainProblem):
        self.chain_problem = problem
        self.eps, self.umax, self.umin, self.velocity_constraint = problem.eps, problem.umax, 0.0, True
        self.blocks, self.theta_f = problem.blocks, problem.theta_f
        self.n = problem.chain.n

    def target(self) -> np.ndarray:
        return np.r_[np.full(self.n, self.theta_f), np.zeros(self.n)]


class _ChainFlows(_exact._Flows):
    """The chain's affine flows per segment kind (the two-mass :class:`~twomass.design.exact._Flows`'
    passes, path points and torques, on 2n states and their sensitivities)."""

    def __init__(self, view: _View, peak: float | None = None):  # the base class reads a two-mass plant: not called
        pr = view.chain_problem
        ch, d = pr.chain, pr.chain.n
        self.peak = view.umax if peak is None else float(peak)
        A4, B4 = ch.matrices()
        A, B = _augmented(pr)
        n = A.shape[0]
        self.n, self.problem = n, view
        self.w1, self.fc, self.disks = d, ch.fc[0], d
        b = B[:, 0]
        K = np.zeros(n)
        K[: 2 * d] = -A4[d] / B4[d, 0]  # creep: the net torque that keeps ω1 constant
        self._segments(A, b, K, view.umin)

    def scales(self, tf: float) -> np.ndarray:
        return _scales(self.problem.chain_problem, tf)

    def final_rows(self, z, value: bool, S: np.ndarray) -> list:
        """Every disk at rest at θf, and every sensitivity block's stretches and relative velocities
        zero at tf, scaled."""
        col = (slice(None),) if value else (slice(None), None)
        d = self.disks
        rows = [(z[: 2 * d] - (self.problem.target() if value else 0.0)) / S[: 2 * d][col]]
        for i in range(len(self.problem.blocks)):
            b = 2 * d * (i + 1)
            rows += [((z[b + j] - z[b + j + 1]) / S[b + j])[None] for j in range(d - 1)]
            rows += [((z[b + d + j] - z[b + d + j + 1]) / S[b + d + j])[None] for j in range(d - 1)]
        return rows


def canonical(design: ChainDesign) -> ChainDesign:
    """The design's horizon again, its torque the feasible profile of least peak ``s* Umax`` (the
    two-mass design's canonical tie-break: a unique optimum, plateaus at ``s* Umax`` where the
    search's answer is any feasible point): the structure the refinement reads.

    Raises
    ------
    ValueError
        The least-peak LP was not solved (the horizon is feasible: the design says so).
    """
    from scipy import sparse

    from twomass.design.chain import _clarabel, _recursion, phase_one_lp

    problem, T, N = design.problem, design.T, design.N
    cost, A_ub, b_ub, A_eq, b_eq, bounds, _ = phase_one_lp(problem, T, N)
    nv = cost.size
    bounds = bounds.copy()
    bounds[nv - (nv - N - N * 2 * problem.chain.n):, 1] = 0.0  # the slacks: the final conditions hold
    peak = sparse.hstack([sparse.eye(N, nv, format="csr"), -np.ones((N, 1))], format="csr")  # v_j − s ≤ 0
    A_ub = peak if A_ub is None else sparse.vstack([sparse.hstack([A_ub, np.zeros((A_ub.shape[0], 1))]), peak],
                                                   format="csr")
    b_ub = np.zeros(N) if b_ub is None else np.r_[b_ub, np.zeros(N)]
    A_eq = sparse.hstack([A_eq, np.zeros((A_eq.shape[0], 1))], format="csr")
    c = np.zeros(nv + 1)
    c[-1] = 1.0
    status, _, _, x = _clarabel(c, A_ub, b_ub, A_eq, b_eq, np.r_[bounds, [[0.0, 1.0]]])
    if status not in ("Solved", "AlmostSolved"):
        raise ValueError(f"the least-peak LP of the horizon N = {N} was not solved ({status})")
    u = np.clip(x[:N], 0.0, 1.0) * problem.umax  # not polished: a plateau's samples stay equal
    return dataclasses.replace(design, u=u, x=_recursion(problem.chain, T, u))


def _start_design(design: ChainDesign) -> ChainDesign:
    """The design the structure is read from: ``design``, or the chain's least horizon at its step
    over the least whole number that gives :data:`~twomass.design.exact.START_SAMPLES` samples or
    :data:`~twomass.design.exact.PERIOD_SAMPLES` a period of the fastest mode."""
    period = 2 * math.pi / float(design.problem.chain.natural_frequencies()[-1])
    factor = min(math.ceil(_exact.START_SAMPLES / design.N), math.ceil(_exact.PERIOD_SAMPLES * design.T / period))
    if factor <= 1:
        return design
    fine = min_time_chain(design.problem, design.T / factor)
    return fine if fine.feasible else design


def _certify(problem: ChainProblem, tf: float, N: int) -> str:
    """The chain LP with ``N`` samples at ``tf (1 − CERTIFY_MARGIN)`` must be infeasible."""
    short = tf * (1 - _exact.CERTIFY_MARGIN)
    status = solve_chain(problem, short / N, N, decision_only=True)[0]
    if status == "infeasible":
        return f"LP infeasible at tf*(1 - {_exact.CERTIFY_MARGIN:g}) = {short:.6g} s, N = {N}"
    return f"NOT certified: the chain LP at {short:.6g} s, N = {N}, is {status}"


def _verify(problem: ChainProblem, pieces, tf: float) -> tuple[float, int]:
    """Every disk's largest error at tf (rad or rad/s) and disk 1's stops before tf, by the exact
    stick–slip simulation of the held pieces."""
    from twomass.plant.chain_simulate import _Dynamics, _Run

    ch = problem.chain
    run = _Run(_Dynamics(ch, ch.fc, ch.fs), np.zeros(2 * ch.n), 0.0)
    for u, duration in pieces:
        run.hold(float(u), float(duration))
    target = np.r_[np.full(ch.n, problem.theta_f), np.zeros(ch.n)]
    stops = sum(1 for e in run.events if e.kind == "stick" and e.disk == 1 and e.t < tf * (1 - 1e-6))
    return float(np.abs(run.x - target).max()), stops


def _too_few(start: ChainDesign, kinds, conditions: int, seconds: float) -> _exact.ExactDesign:
    """The answer when the structure read has no more segments than conditions: the LP design's own
    time, not refined, saying why."""
    out = _exact.ExactDesign(start.tf, tuple(kinds), np.zeros(len(kinds)), start.tf, False, math.nan)
    out.certificate = (f"not refined: the structure read from the least-peak profile at {start.T:g} s has "
                       f"{len(kinds)} segments for {conditions} conditions at tf (a robust chain's time-optimal "
                       "profile switches more often than that profile shows); the LP's tf stands")
    out.start_T, out.start_N, out.seconds = start.T, start.N, seconds
    return out


def refine_chain(design: ChainDesign, tol: float = 1e-10, max_iter: int = 200, certify: bool = True,
                 time_limit: float | None = None, progress=None) -> _exact.ExactDesign:
    """Continuous minimum time from a chain's least-horizon design: the same
    :class:`~twomass.design.exact.ExactDesign` as the two-mass :func:`~twomass.design.exact.refine`.

    Raises
    ------
    ValueError
        No design, or a friction band (not modelled).
    """
    if not design.feasible:
        raise ValueError("refine_chain needs a feasible design")
    if design.problem.friction_range:
        raise ValueError(f"refine_chain does not model a friction band: friction_range = "
                         f"{design.problem.friction_range!r}, must be 0")
    t0 = time.perf_counter()
    start = canonical(_start_design(design))
    view = _View(start.problem)
    budget = _exact._Budget(time_limit, progress, 0)
    model = (view, lambda level: _ChainFlows(view, level),
             lambda d: _exact._initial(d, w1=view.n, problem=view))
    kinds = model[2](start)[0]
    conditions = 2 * view.n + 2 * (view.n - 1) * len(view.blocks) + kinds.count("creep")
    if len(kinds) <= conditions:  # SLSQP: more equalities than durations, nothing to refine
        return _too_few(start, kinds, conditions, time.perf_counter() - t0)
    out = _exact._solve(start, tol, max_iter, budget, _exact.CONTINUATION_TOL, _exact.CONTINUATION_ITER, model=model)
    if certify:
        out.certificate = _certify(start.problem, out.tf, start.N)
        out.final_error, out.stops = _verify(start.problem, out.pieces, out.tf)
    if out.stopped:
        out.certificate = f"stopped at the time limit ({time_limit:g} s): best so far; {out.certificate}"
    out.seconds = time.perf_counter() - t0
    return out


