"""The paper's LP for a chain of n disks, and its least feasible horizon (DESIGN.md §6).

The design model is §2's: while disk 1 slides forward its friction is the bias ``fc1``, so the
chain is linear, ``x' = A x + B (u − fc1)``; exact zero-order hold at the step ``T``. Constraints on
a horizon of ``N`` samples, from rest (``x(0) = 0``):

* every disk at rest at θf at the last sample: ``x(N) = [θf … θf, 0 … 0]``;
* break-away at the first sample, ``u(0) ≥ fs1``, and ω1 ≥ ε at the samples 1 … N−1 and on a
  sub-grid between them (the exact flow inside each sample, intervals 1 … N−2);
* ``0 ≤ u ≤ Umax``;
* robust to a parameter ``p`` (a spring ``k_i`` or an inertia ``J_i``): the sensitivity states
  ``s = dx/dp`` (``s' = A s + (dA/dp) x + (dB/dp)(u − fc1)``) give every stretch
  ``θ_j − θ_(j+1)`` and every relative velocity ``ω_j − ω_(j+1)`` a zero derivative at tf — the
  n − 1 vibration modes, ``2(n − 1)`` rows per parameter. For two disks these are §3's rows; the
  rigid-body part of ``s`` is left free (for a spring it stays zero by itself, ``1ᵀK = 0``; for an
  inertia the final angle's sensitivity to it is the rigid body's and cannot vanish open loop).

The LP keeps the states as variables (banded, O(N)), scaled (u/Umax, angles/θf, velocities/(θf/tf)),
and is solved by Clarabel (a direct sparse interior point), HiGHS deciding what it leaves open.

Feasibility is not monotone in N (the floor ω1 ≥ ε forbids resting at the end), so the search does
not stop at "N feasible, N − 1 infeasible": it then solves every horizon below N down to a stated
window, or down to the rigid-body bound, where the answer is proved least.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from twomass.plant.chain import Chain, parameter_index
from twomass.plant.model import zoh

__all__ = ["ChainProblem", "ChainDesign", "ChainTrial", "solve_chain", "min_time_chain", "expand_robust", "polish",
           "band_margins", "friction_response", "landing_samples"]

#: Horizons below the first "N feasible, N − 1 infeasible" pair that the search solves as well.
DEFAULT_WINDOW = 64

#: The phase-one LP's least total violation of the final conditions (scaled: angles by θf,
#: velocities by θf/tf, sensitivities by the same over the parameter): at most this is a design
#: (then polished to round-off), above the other the horizon is infeasible, between undecided.
FEASIBLE_VIOLATION = 1e-7
INFEASIBLE_VIOLATION = 1e-5

#: HiGHS options: its default tolerances; a method that has not decided in this many seconds
#: leaves the horizon undecided (and the certificate says so).
TOLERANCES = {"time_limit": 30.0}

#: The search's ceiling unless given: this many times the rigid-body bound (as the two-mass
#: search's default ``tf_max``).
CEILING_FACTOR = 10.0

#: Time simulated after tf by the exact check, s: the chain must stay at rest at θf.
SETTLE = 0.5

#: Velocity floor ε (rad/s) and sub-grid step (s), as the two-mass design's defaults.
DEFAULT_EPS = 1e-3
DEFAULT_SUBSTEP = 5e-4


def expand_robust(names, n: int) -> tuple[str, ...]:
    """``("k",)`` → every spring ``k1 … k(n−1)``; ``k2``, ``J3`` checked against the chain's size."""
    out: list[str] = []
    for name in names:
        if name == "k":
            out += [f"k{i}" for i in range(1, n)]
        elif name == "J":
            out += [f"J{i}" for i in range(1, n + 1)]
        else:
            parameter_index(name, n)
            out.append(name)
    return tuple(dict.fromkeys(out))


@dataclass(frozen=True)
class ChainProblem:
    """What a chain move must achieve.

    Parameters
    ----------
    chain : Chain
    theta_f : float
        Target angle of every disk, rad (positive: the design moves forward).
    umax : float
        Torque limit on disk 1, N·m (above its static friction).
    robust : tuple of str
        Parameters the final state is made insensitive to (``k`` = every spring, ``k2``, ``J3``).
    robust_order : int
        1 (first-order sensitivities) or 2: the second derivatives' stretches vanish at tf too, so
        the residual grows as the cube of a parameter's error (the LP's analogue of ZVD).
    eps : float
        Velocity floor on disk 1, rad/s.
    substep : float
        Sub-grid step of the floor between samples, s (0: at the samples only).
    friction_range : float
        Friction band ``δ`` (relative, 0 ≤ δ < 0.5): disk 1 keeps sliding for every constant friction
        within ``fc1 (1 ± δ)`` until the landing window (the last ``δ`` of the move), and ``u(0)``
        breaks ``fs1 (1 + δ)``. While disk 1 slides, a friction ``fc1 + d`` moves every state by
        ``−d G(t)``, ``G`` the chain's response to a unit torque on disk 1 — the same for every
        input — so the band is the nominal LP with the floor raised by ``δ fc1 |G_ω1(t)|``
        (:func:`band_margins`), as the two-mass design's.

    Raises
    ------
    ValueError
        Friction on a disk other than disk 1 (the design model does not hold it), a torque limit
        not above fs1, a non-positive target, or an unknown robust name; naming the value.
    """

    chain: Chain
    theta_f: float
    umax: float
    robust: tuple = ()
    eps: float = DEFAULT_EPS
    substep: float = DEFAULT_SUBSTEP
    robust_order: int = 1
    friction_range: float = 0.0

    def __post_init__(self) -> None:
        ch = self.chain
        d = self.friction_range
        if isinstance(d, bool) or not isinstance(d, int | float) or not (math.isfinite(d) and 0 <= d < 0.5):
            raise ValueError(f"friction_range = {d!r}: a relative band 0 ≤ δ < 0.5 (0.1: fc1 within ±10 %)")
        for i in range(1, ch.n):
            if ch.fc[i] or ch.fs[i]:
                raise ValueError(
                    f"friction on disk {i + 1} (fc{i + 1} = {ch.fc[i]!r}, fs{i + 1} = {ch.fs[i]!r} N·m): the chain "
                    "design models friction on disk 1 only; it refuses rather than ignore it"
                )
        if not (math.isfinite(self.theta_f) and self.theta_f > 0):
            raise ValueError(f"theta_f = {self.theta_f!r} rad: a chain design moves forward; give a positive target")
        if not (math.isfinite(self.umax) and self.umax > ch.fs[0] * (1 + d)):
            raise ValueError(f"umax = {self.umax!r} N·m must be above fs1 (1 + δ) = {ch.fs[0] * (1 + d)!r} N·m: disk 1 "
                             "never breaks away")
        object.__setattr__(self, "robust", expand_robust(self.robust, ch.n))
        if isinstance(self.robust_order, bool) or self.robust_order not in (1, 2):
            raise ValueError(f"robust_order must be 1 or 2, got {self.robust_order!r}")
        if self.robust_order == 2 and not self.robust:
            raise ValueError("robust_order 2 needs robust parameters (robust=('k',), ...)")

    @property
    def blocks(self) -> tuple[tuple[str, int], ...]:
        """The sensitivity blocks ``(p, order)`` of the design model, in state order: every
        parameter's first derivative, then (order 2) every parameter's second."""
        return tuple((p, 1) for p in self.robust) + tuple((p, 2) for p in self.robust if self.robust_order == 2)


@dataclass(frozen=True)
class ChainTrial:
    """One LP of the search: horizon ``N``, its answer, the seconds it took, and whether it was the
    relaxation's (ω1 ≥ 0, no sub-grid rows; :func:`min_time_chain`)."""

    N: int
    feasible: bool
    status: str
    seconds: float
    relaxed: bool = False


@dataclass
class ChainDesign:
    """The least feasible horizon found for a :class:`ChainProblem` at step ``T``.

    Attributes
    ----------
    problem : ChainProblem
    T : float
        Step, s.
    N : int or None
        Samples of the least feasible horizon found (None: none up to the ceiling).
    u : ndarray
        Torque per sample, N·m (``N`` values).
    x : ndarray
        State at every sample, ``(N + 1, 2n)`` (rad, rad/s), by the plain recursion from ``u``.
    proved_least : bool
        Every horizon from the rigid-body bound to ``N − 1`` was solved and is infeasible.
    scanned : tuple of int
        The lowest and highest horizon below ``N`` solved and found infeasible.
    rigid_body_N : int
        Samples of the rigid-body bound (no horizon below it can be feasible).
    trials : list of ChainTrial
    undecided : tuple of int
        Horizons in the scanned range the solver could not decide (none: the range is proved).
    relaxed_N : int or None
        The relaxation's least feasible horizon, when the search used it: every horizon below it
        is infeasible.
    ceiling : int or None
        The longest horizon the search would solve, samples.
    """

    problem: ChainProblem
    T: float
    N: int | None
    u: np.ndarray
    x: np.ndarray
    proved_least: bool
    scanned: tuple
    rigid_body_N: int
    trials: list = field(default_factory=list)
    undecided: tuple = ()
    relaxed_N: int | None = None
    ceiling: int | None = None

    @property
    def feasible(self) -> bool:
        return self.N is not None

    @property
    def tf(self) -> float:
        """Move time, s (NaN when none was found)."""
        return self.N * self.T if self.N is not None else math.nan

    def certificate(self) -> str:
        """What the search proves, in words."""
        if self.N is None:
            return (f"no horizon up to the search's ceiling, {self.ceiling} samples ({self.ceiling * self.T:.4g} s; "
                    f"the rigid-body bound is {self.problem.chain.rigid_body_time(self.problem.theta_f, self.problem.umax):.4g} s), "
                    "is feasible; a finer step T may find one")
        if self.N == self.rigid_body_N and self.proved_least:
            return f"N = {self.N} is feasible at the rigid-body bound: no shorter horizon can be"
        if self.relaxed_N is not None and self.proved_least:
            below = (f"every N below {self.relaxed_N} is infeasible (the relaxation, ω₁ ≥ 0 with no sub-grid "
                     f"rows, is infeasible at {self.relaxed_N - 1}, and its feasibility only grows with N)")
            if self.N == self.relaxed_N:
                return f"N = {self.N} is feasible and {below}: {self.N} samples is the least"
            return (f"N = {self.N} is feasible, {below}, and every N from {self.relaxed_N} to {self.N - 1} "
                    f"is infeasible: {self.N} samples is the least")
        if not self.scanned:
            return f"N = {self.N} is feasible; no shorter horizon was solved (the scan's window ended at it)"
        low, high = self.scanned
        if self.undecided:
            return (f"N = {self.N} is feasible; from {low} to {high} every horizon is infeasible except "
                    f"{', '.join(map(str, self.undecided))}, which the solver could not decide")
        if self.proved_least:
            return (f"N = {self.N} is feasible and every N from the rigid-body bound ({self.rigid_body_N}) to "
                    f"{self.N - 1} is infeasible: {self.N} samples is the least")
        if low <= self.rigid_body_N:  # scanned to the bound, which viscous friction b makes no proof
            return (f"N = {self.N} is feasible and every N from the rigid-body bound ({self.rigid_body_N}) to {high} "
                    f"is infeasible; with viscous friction b on a disk that bound is no proof (b helps it brake), "
                    f"and shorter horizons were not solved")
        return (f"N = {self.N} is feasible and every N from {low} to {high} is infeasible (a window of "
                f"{high - low + 1} horizons); below {low}, down to the rigid-body bound {self.rigid_body_N}, not solved")

    def check(self) -> dict:
        """The profile apart from the LP: the plain recursion's final state against the target
        (``final_error``, relative: angles to θf, velocities to θf/tf), the least ω1 on a fine grid
        of the exact flow (16 points a sample) inside the move (disk 1 must not stop before tf), and
        the exact stick–slip simulation (:mod:`twomass.plant.chain_simulate`) to :data:`SETTLE`
        after tf: its final error (``exact_final_error``) and its friction events before tf other
        than the break-away (``exact_events_before_tf``, 0 when the design holds)."""
        if self.N is None:
            return {}
        n = self.problem.chain.n
        target = np.r_[np.full(n, self.problem.theta_f), np.zeros(n)]
        flow = _flow(self.problem.chain, self.T, np.linspace(0, 1, 17)[1:-1])
        fc = self.problem.chain.fc[0]
        inner = [(Ad[n] @ self.x[j] + Bd[n] * (self.u[j] - fc)) for j in range(1, self.N - 1) for Ad, Bd in flow]
        scale = np.r_[np.full(n, abs(self.problem.theta_f)), np.full(n, abs(self.problem.theta_f) / self.tf)]
        from twomass.plant.chain_simulate import simulate_chain

        exact = simulate_chain(self.problem.chain, self.u, self.T, t_end=self.tf + SETTLE)
        early = [e for e in exact.events if e.kind != "breakaway" and e.t < self.tf - 1e-9]
        return {
            "final_error": float(np.max(np.abs(self.x[-1] - target) / scale)),
            "omega1_min": float(min([*inner, *self.x[1:-1, n]])) if self.N > 2 else math.nan,
            "exact_final_error": float(np.max(np.abs(exact.x[-1] - target) / scale)),
            "exact_events_before_tf": len(early),
        }

    def band(self) -> list[dict]:
        """The exact stick–slip simulation at the band's four corners (``fc1 (1 ± δ)`` with
        ``fs1 (1 ± δ)``, fs ≥ fc kept): ``fc1``, ``fs1`` (N·m), ``stops`` (disk 1's before the landing
        window, which a band design promises are none), ``omega1_min`` (rad/s, there, 16 points a
        sample) and ``final_error`` (rad, the largest of every disk's at rest); [] without a band."""
        pr = self.problem
        d = pr.friction_range
        if not d or self.N is None:
            return []
        from twomass.plant.chain_simulate import simulate_chain

        ch, n = pr.chain, pr.chain.n
        end = (self.N - landing_samples(pr, self.N)) * self.T
        times = np.linspace(0.0, end, 16 * self.N + 1)[1:]
        out = []
        for a in (-1, 1):
            for b in (-1, 1):
                fc = ch.fc[0] * (1 + a * d)
                fs = max(ch.fs[0] * (1 + b * d), fc)
                tr = simulate_chain(ch, self.u, self.T, t_end=self.tf + SETTLE, fc=(fc, *ch.fc[1:]), fs=(fs, *ch.fs[1:]))
                out.append({"fc1": fc, "fs1": fs, "stops": tr.sticks(1, before=end - 1e-9),
                            "omega1_min": float(tr.at(times)[:, n].min()),
                            "final_error": float(np.abs(tr.x[-1, :n] - pr.theta_f).max())})
        return out

    def friction_error_bound(self) -> list[float] | None:
        """Every disk's final angle error at the band's edge, rad: ``δ fc1 |G_θi(tf)|``, the same for
        every input of this horizon (the part of the friction scatter no open-loop design removes);
        None without a band."""
        pr = self.problem
        if not pr.friction_range or self.N is None:
            return None
        G = friction_response(pr.chain, self.T, self.N)
        return [float(pr.friction_range * pr.chain.fc[0] * abs(v)) for v in G[-1, : pr.chain.n]]

    def plot(self, ax=None, title: str | None = None, path=None):
        """The profile, every disk's angle and every spring's torque at the samples
        (:func:`twomass.analysis.plots.plot_chain_design`); returns its ``Plot``."""
        from twomass.analysis.plots import plot_chain_design

        return plot_chain_design(self, ax=ax, title=title, path=path)

    def to_json(self) -> dict:
        """The design for ``--json``: every quantity in SI, what it was computed for."""
        ch, pr = self.problem.chain, self.problem
        check = self.check()
        return {
            "feasible": self.feasible, "n_disks": ch.n, "tf": self.tf if self.feasible else None, "N": self.N,
            "T": self.T, "theta_f": pr.theta_f, "umax": pr.umax, "robust": list(pr.robust),
            "robust_order": pr.robust_order, "eps": pr.eps, "friction_range": pr.friction_range,
            "substep": pr.substep, "certificate": self.certificate(), "proved_least": self.proved_least,
            "scanned_infeasible": list(self.scanned), "undecided": list(self.undecided),
            "rigid_body_N": self.rigid_body_N, "relaxed_N": self.relaxed_N, "ceiling_N": self.ceiling,
            "lp_solves": len(self.trials), "seconds": sum(t.seconds for t in self.trials),
            "check": check, "plant": ch.arrays(),
            **({"band": self.band(), "friction_error_bound": self.friction_error_bound(),
                "landing_samples": landing_samples(pr, self.N)} if pr.friction_range and self.feasible else {}),
            "u": [float(v) for v in self.u],
        }


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`twomass.plant.model.zoh` of a one-input system, its ``Bd`` as a vector."""
    Ad, Bd = zoh(A, B, T)
    return Ad, Bd[:, 0]


def _augmented(problem: ChainProblem) -> tuple[np.ndarray, np.ndarray]:
    """The plant and its sensitivity blocks (:attr:`ChainProblem.blocks`), one input:
    ``s' = A s + (dA/dp) x + (dB/dp) u`` and, order 2, ``s2' = A s2 + 2 (dA/dp) s + (d²A/dp²) x +
    (d²B/dp²) u`` (u the net torque ``u − fc1``)."""
    A, B = problem.chain.matrices()
    blocks = problem.blocks
    d, m = A.shape[0], len(blocks)
    Aa, Ba = np.zeros((d * (m + 1),) * 2), np.zeros((d * (m + 1), 1))
    Aa[:d, :d], Ba[:d] = A, B
    first = {name: i for i, (name, order) in enumerate(blocks, start=1) if order == 1}
    for i, (name, order) in enumerate(blocks, start=1):
        rows = slice(i * d, (i + 1) * d)
        Aa[rows, rows] = A
        if order == 1:
            dA, dB = problem.chain.derivative(name)
            Aa[rows, :d], Ba[rows] = dA, dB
        else:
            d2A, d2B = problem.chain.second_derivative(name)
            j = first[name]
            Aa[rows, j * d:(j + 1) * d] = 2.0 * problem.chain.derivative(name)[0]
            Aa[rows, :d], Ba[rows] = d2A, d2B
    return Aa, Ba


def _flow(chain: Chain, T: float, fractions) -> list:
    """The plant's exact flow over ``f · T`` for each fraction: ``(Ad, Bd)`` pairs."""
    A, B = chain.matrices()
    return [_zoh(A, B, f * T) for f in fractions]


def _scales(problem: ChainProblem, tf: float) -> np.ndarray:
    """State scales: angles θf, velocities θf/tf; sensitivities to p divided by p."""
    n = problem.chain.n
    base = np.r_[np.full(n, problem.theta_f), np.full(n, problem.theta_f / tf)]
    return np.concatenate([base] + [base / problem.chain.value(p) ** q for p, q in problem.blocks])


def solve_chain(problem: ChainProblem, T: float, N: int, decision_only: bool = False):
    """The LP of one horizon: ``(status, u N·m, x (N+1, 2n))``; status ``"feasible"``,
    ``"infeasible"`` or ``"undecided (…)"`` (u, x None unless feasible).

    ``decision_only``: the status alone (u, x None), a horizon also called feasible when the
    interior point almost solved it within :data:`FEASIBLE_VIOLATION` — for the relaxation of the
    search, whose "feasible" only lowers the floor it proves from (its "infeasible" is as strict).

    Solved as its phase one, which is always feasible (full torque keeps ω1 rising): the least
    total violation of the final conditions (every disk at rest at θf, every sensitivity's stretches
    zero; scaled) under every other constraint. An optimal violation of zero is a design; one above
    :data:`INFEASIBLE_VIOLATION` proves the horizon infeasible by an optimum, not by the solver's
    infeasibility detection (HiGHS's interior point called a feasible horizon infeasible).

    The plant's states are variables (banded rows); each sensitivity's final stretches are linear
    in the torques, ``Σ_j G_j (u_j − fc1)``, so they enter as ``2(n − 1)`` dense rows per parameter.
    """
    cost, A_ub, b_ub, A_eq, b_eq, bounds, final_map = phase_one_lp(problem, T, N)
    status, x = _phase_one(cost, A_ub, b_ub, A_eq, b_eq, bounds, decision_only)
    if status != "feasible" or decision_only:
        return status, None, None
    um = problem.umax
    u = polish(problem, T, x[:N] * um, final_map=final_map)
    return "feasible", u, _recursion(problem.chain, T, u)


def phase_one_lp(problem: ChainProblem, T: float, N: int):
    """The phase-one LP of one horizon (:func:`solve_chain`): ``(cost, A_ub, b_ub, A_eq, b_eq, bounds,
    final_map)`` on ``[v (u/Umax), z_1 … z_N (scaled states), s+, s−]``, the slacks ``s±`` of the
    final conditions last (:func:`_final_map` of the horizon beside)."""
    from scipy import sparse

    ch, n = problem.chain, problem.chain.n
    A, B = ch.matrices()
    Ad, Bd = _zoh(A, B, T)
    D = 2 * n
    sigma = _scales(problem, N * T)[:D]
    As, Bs = Ad * (1.0 / sigma)[:, None] * sigma[None, :], Bd / sigma
    fc, um = ch.fc[0], problem.umax
    final_map = _final_map(problem, T, N)
    G, g = _sensitivity_rows(problem, *final_map)
    r = D + len(G)  # final conditions, each with a slack pair
    nv = N + N * D + 2 * r  # v (u/Umax), z_1 … z_N (scaled states), s+, s-
    eye_N = sparse.eye(N, format="csr")
    dyn = sparse.hstack([-sparse.kron(eye_N, (Bs * um)[:, None]),
                         sparse.kron(eye_N, sparse.eye(D)) - sparse.kron(sparse.eye(N, k=-1), As),
                         sparse.csr_matrix((N * D, 2 * r))], format="csr")
    final = sparse.hstack([sparse.vstack([sparse.csr_matrix((D, N)), sparse.csr_matrix(G)]),
                           sparse.vstack([sparse.hstack([sparse.csr_matrix((D, (N - 1) * D)), sparse.eye(D)]),
                                          sparse.csr_matrix((len(G), N * D))]),
                           -sparse.eye(r), sparse.eye(r)], format="csr")
    A_eq = sparse.vstack([dyn, final], format="csr")
    b_eq = np.concatenate([np.tile(-Bs * fc, N), np.r_[np.ones(n), np.zeros(n)], g])
    A_ub, b_ub = _floor_rows(problem, T, N, D, sigma)
    if A_ub is not None:
        A_ub = sparse.hstack([A_ub, sparse.csr_matrix((A_ub.shape[0], 2 * r))], format="csr")
    lo, hi = np.full(nv, -np.inf), np.full(nv, np.inf)
    lo[:N], hi[:N] = 0.0, 1.0
    lo[0] = ch.fs[0] * (1 + problem.friction_range) / um  # break-away at the first sample (the band's top)
    at_samples, _ = band_margins(problem, T, N, 0)
    lo[N + n:N + (N - 1) * D:D] = (problem.eps + at_samples) / sigma[n]  # ω1 ≥ ε (+ band) at the samples 1 … N-1
    lo[N + N * D:] = 0.0
    cost = np.r_[np.zeros(N + N * D), np.ones(2 * r)]
    return cost, A_ub, b_ub, A_eq, b_eq, np.c_[lo, hi], final_map


def _phase_one(cost, A_ub, b_ub, A_eq, b_eq, bounds, decision_only=False) -> tuple[str, np.ndarray | None]:
    """``(status, solution)`` of the phase-one LP, decided by its least violation.

    Clarabel first (a direct sparse interior point: its cost grows linearly with the banded
    horizon, 5–10× faster here than HiGHS). It decides a horizon feasible when solved to its full
    accuracy with a violation of at most :data:`FEASIBLE_VIOLATION`, and infeasible when its primal
    and dual objectives (the dual bounds the least violation from below) both exceed
    :data:`INFEASIBLE_VIOLATION` (solved), or ten times it (almost solved). A horizon it leaves open goes to HiGHS's
    interior point with crossover, whose answer stands. (Round-off in the LP's data moves the
    interior point's last iterations, "solved" or "almost solved"; these rules keep the decision
    apart from it, so it does not depend on the BLAS threads.)"""
    status, primal, dual, x = _clarabel(cost, A_ub, b_ub, A_eq, b_eq, bounds)
    if primal <= FEASIBLE_VIOLATION and (status == "Solved" or decision_only and status == "AlmostSolved"):
        return "feasible", x
    margin = {"Solved": 1.0, "AlmostSolved": 10.0}.get(status)  # an almost-solved bound, ten times clear
    if margin is not None and min(primal, dual) > margin * INFEASIBLE_VIOLATION:
        return "infeasible", None
    from scipy.optimize import linprog

    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs-ipm",
                  options=TOLERANCES)
    if res.status != 0:
        return f"undecided (HiGHS status {res.status}: {res.message})", None
    if res.fun > INFEASIBLE_VIOLATION:
        return "infeasible", None
    if res.fun > FEASIBLE_VIOLATION:
        return f"undecided (least violation {res.fun:.1e}, between the thresholds)", None
    return "feasible", res.x


def _clarabel(cost, A_ub, b_ub, A_eq, b_eq, bounds) -> tuple[str, float, float, np.ndarray]:
    """The phase-one LP by Clarabel: ``(status, primal objective, dual objective, solution)``."""
    import clarabel
    from scipy import sparse

    lo, hi = bounds[:, 0], bounds[:, 1]
    eye = sparse.eye_array(cost.size, format="csr")
    up, dn = np.isfinite(hi), np.isfinite(lo)
    blocks, rhs = [A_eq, eye[up], -eye[dn]], [b_eq, hi[up], -lo[dn]]
    if A_ub is not None:
        blocks.append(A_ub)
        rhs.append(b_ub)
    A = sparse.csc_array(sparse.vstack(blocks, format="csc"))
    cones = [clarabel.ZeroConeT(A_eq.shape[0]), clarabel.NonnegativeConeT(A.shape[0] - A_eq.shape[0])]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_threads = 1  # one thread: the factorisation's order of operations is fixed
    settings.iterative_refinement_enable = False  # most of the time on these banded LPs, and not needed
    solution = clarabel.DefaultSolver(sparse.csc_array((cost.size, cost.size)), cost, A, np.concatenate(rhs),
                                      cones, settings).solve()
    x = np.asarray(solution.x)
    return str(solution.status), float(cost @ x), float(solution.obj_val_dual), x


def _final_map(problem: ChainProblem, T: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``M`` and ``m`` with ``M u − m`` = the final state's error and every sensitivity's final
    stretches (what the LP sets to zero), from rest: rows ``P Ad^(N−1−j) Bd`` of the augmented ZOH."""
    n = problem.chain.n
    Aa, Ba = _augmented(problem)
    Ad, Bd = _zoh(Aa, Ba, T)
    stretch = _stretch_rows(n)
    P = [np.eye(2 * n, Ad.shape[0])]
    for i in range(len(problem.blocks)):
        block = np.zeros((stretch.shape[0], Ad.shape[0]))
        block[:, (i + 1) * 2 * n:(i + 2) * 2 * n] = stretch
        P.append(block)
    R = np.vstack(P)
    M = np.empty((R.shape[0], N))
    for j in range(N - 1, -1, -1):
        M[:, j] = R @ Bd
        R = R @ Ad
    target = np.r_[np.full(n, problem.theta_f), np.zeros(M.shape[0] - n)]
    return M, target + M.sum(axis=1) * problem.chain.fc[0]


def polish(problem: ChainProblem, T: float, u: np.ndarray, rounds: int = 3, final_map=None) -> np.ndarray:
    """``u`` (N·m) moved by the least-norm change that puts the final state on the target and the
    sensitivities' stretches on zero to round-off (the LP meets them to its tolerance, ~1e-7);
    only samples inside their torque bounds move. The LP's other constraints move by as little.
    ``final_map``: :func:`_final_map` of this horizon, when the caller has it already."""
    M, m = final_map if final_map is not None else _final_map(problem, T, len(u))
    lo = np.zeros(len(u))
    lo[0] = problem.chain.fs[0]
    u = np.array(u, dtype=float)
    for _ in range(rounds):
        free = (u > lo + 1e-9 * problem.umax) & (u < problem.umax * (1 - 1e-9))
        error = M @ u - m
        if not free.any() or np.abs(error).max() == 0:
            break
        Mf = M[:, free]
        step = Mf.T @ np.linalg.lstsq(Mf @ Mf.T, error, rcond=None)[0]
        u[free] = np.clip(u[free] - step, lo[free], problem.umax)
    return u


def _sensitivity_rows(problem: ChainProblem, M: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows on ``v = u/Umax`` that zero every stretch of every sensitivity at tf: ``G v = g``, the
    sensitivity rows of the final map (:func:`_final_map`, below its 2n final-state rows), each
    scaled to unit largest coefficient."""
    n = problem.chain.n
    G, g = M[2 * n:] * problem.umax, m[2 * n:]
    scale = np.abs(G).max(axis=1) if len(G) else np.zeros(0)
    scale[scale == 0] = 1.0
    return G / scale[:, None], g / scale


def _stretch_rows(n: int) -> np.ndarray:
    """Rows of ``θ_j − θ_(j+1)`` and ``ω_j − ω_(j+1)`` on a 2n state: ``2(n − 1) × 2n``."""
    R = np.zeros((2 * (n - 1), 2 * n))
    for j in range(n - 1):
        R[j, j], R[j, j + 1] = 1.0, -1.0
        R[n - 1 + j, n + j], R[n - 1 + j, n + j + 1] = 1.0, -1.0
    return R


def _floor_rows(problem: ChainProblem, T: float, N: int, D: int, sigma: np.ndarray):
    """``ω1 ≥ ε`` inside the samples 1 … N−2 on the sub-grid: rows ``−(…) ≤ −ε``."""
    from scipy import sparse

    n, fc, um = problem.chain.n, problem.chain.fc[0], problem.umax
    points = max(int(round(T / problem.substep)) - 1, 0) if problem.substep > 0 else 0
    if points == 0 or N < 3:
        return None, None
    flow = _flow(problem.chain, T, np.arange(1, points + 1) / (points + 1))
    coef = np.array([Ad[n] * sigma[: 2 * n] for Ad, _ in flow])  # (points, 2n): ω1 inside from the state
    gain = np.array([Bd[n] for _, Bd in flow])  # (points,): ω1 inside from the torque
    samples = np.arange(1, N - 1)
    rows = samples.size * points
    state_cols = (N + (samples - 1) * D)[:, None, None] + np.arange(2 * n)[None, None, :]
    cols = np.concatenate([np.broadcast_to(state_cols, (samples.size, points, 2 * n)),
                           np.broadcast_to(samples[:, None, None], (samples.size, points, 1))], axis=2)
    data = np.concatenate([np.broadcast_to(-coef, (samples.size, points, 2 * n)),
                           np.broadcast_to(-gain[None, :, None] * um, (samples.size, points, 1))], axis=2)
    ri = np.repeat(np.arange(rows), 2 * n + 1)
    A = sparse.csr_matrix((data.ravel(), (ri, cols.ravel())), shape=(rows, N + N * D))
    _, inside = band_margins(problem, T, N, points)
    rhs = np.tile(-(problem.eps + gain * fc), samples.size) - inside.ravel()
    return A, rhs


def landing_samples(problem: ChainProblem, N: int) -> int:
    """Samples at the end of the move without the band's margin: ``ceil(δ N)`` (as the two-mass
    design's :func:`twomass.design.lp.landing_samples`)."""
    return math.ceil(problem.friction_range * N - 1e-9) if problem.friction_range else 0


def friction_response(chain: Chain, T: float, N: int) -> np.ndarray:
    """States at the samples 0 … N under a unit torque on disk 1 from rest, ``(N + 1, 2n)``
    (rad/(N·m), rad/(s·N·m)): a friction ``fc1 + d`` on a sliding disk 1 moves them by ``−d`` times this."""
    A, B = chain.matrices()
    Ad, Bd = _zoh(A, B, T)
    G = np.zeros((N + 1, A.shape[0]))
    for j in range(N):
        G[j + 1] = Ad @ G[j] + Bd
    return G


def band_margins(problem: ChainProblem, T: float, N: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    """The band's raise of the ω1 floor, rad/s: at the samples 1 … N−1, shape (N − 1,), and on the
    ``points`` sub-grid points inside the samples 1 … N−2, shape (N − 2, points); ``δ fc1 |G_ω1|``
    while the margin holds (to ``(N − landing) T``, that instant included), zero after and
    without a band."""
    n = problem.chain.n
    at, inside = np.zeros(max(N - 1, 0)), np.zeros((max(N - 2, 0), points))
    d = problem.friction_range * problem.chain.fc[0]
    if not d or N < 2:
        return at, inside
    G = friction_response(problem.chain, T, N)
    last = N - landing_samples(problem, N)
    j = np.arange(1, N)
    at = np.where(j <= last, d * np.abs(G[1:N, n]), 0.0)
    if points and N > 2:
        flow = _flow(problem.chain, T, np.arange(1, points + 1) / (points + 1))
        s = np.arange(1, N - 1)
        resp = np.stack([G[1 : N - 1] @ Ad[n] + Bd[n] for Ad, Bd in flow], axis=1)  # ω1 inside sample s
        inside = np.where((s < last)[:, None], d * np.abs(resp), 0.0)
    return at, inside


def _recursion(chain: Chain, T: float, u: np.ndarray) -> np.ndarray:
    """States at every sample by ``x(j+1) = Ad x(j) + Bd (u(j) − fc1)`` from rest."""
    A, B = chain.matrices()
    Ad, Bd = _zoh(A, B, T)
    x = np.zeros((len(u) + 1, A.shape[0]))
    for j, uj in enumerate(u):
        x[j + 1] = Ad @ x[j] + Bd * (uj - chain.fc[0])
    return x


def min_time_chain(
    problem: ChainProblem, T: float, window: int = DEFAULT_WINDOW, n_max: int | None = None, relax: bool = True
) -> ChainDesign:
    """The least feasible horizon at step ``T`` (s), proved where the search can; none above
    ``n_max`` samples (default :data:`CEILING_FACTOR` times the rigid-body bound, at most
    :data:`twomass.core.limits.MAX_DESIGN_SAMPLES`).

    With ``relax`` (and where it is monotone, :func:`relaxation_is_monotone`): bisection on the
    relaxation (ω1 ≥ 0 at the samples, no sub-grid rows) finds its least feasible horizon ``Nr``;
    every horizon below ``Nr`` is infeasible (the relaxation is, and it holds fewer constraints),
    so horizons ``Nr, Nr + 1, …`` are solved upward and the first feasible one is the least.
    Otherwise (or when the relaxation leaves a horizon undecided, or the upward scan passes
    ``window`` horizons): bisection to a pair "N feasible, N − 1 infeasible", then every horizon
    below it down to ``window`` horizons, or to the rigid-body bound when that is nearer (the answer
    is then proved least)."""
    from twomass.core import limits

    T = limits.check_step(T)
    rigid = problem.chain.rigid_body_time(problem.theta_f, problem.umax)
    limits.check_design_horizon("theta_f, T", (problem.theta_f, T), rigid / T,
                                f"rigid-body bound {rigid:.4g} s over the step")  # before any work
    search = _Search(problem, T)
    if n_max is None:
        n_max = min(max(search.bound, math.ceil(CEILING_FACTOR * search.bound)), limits.MAX_DESIGN_SAMPLES)
    search.ceiling = n_max
    if relax and relaxation_is_monotone(problem):
        floor = search.relaxed_floor(n_max)
        if floor is not None:
            found = search.scan_up(floor, window)
            if found is not None:
                return search.design(found, floor, floor, relaxed_N=floor)
    return search.bisect_and_scan_down(window, n_max)


def relaxation_is_monotone(problem: ChainProblem) -> bool:
    """Is the relaxation's feasibility monotone in N? A design of N samples ends at rest at θf,
    and ``u = fc1`` holds it there one more sample (``A x_f = 0``); its sensitivities' stretches
    stay zero through that sample when the rigid-body motion of a sensitivity does not decay, that
    is without viscous friction on the disks (``b = 0``; spring damping ``c`` keeps it). At order 2
    the same holds: at rest the second sensitivities are driven by ``2 (dA/dp) s``, which is zero
    when ``s``'s stretches are and ``b = 0``, and by ``(d²A/dp²) x``, zero at rest. Nominal designs:
    always."""
    return not problem.robust or not any(problem.chain.b)


class _Search:
    """The horizons solved so far (real LP and relaxation) and the trials they cost."""

    def __init__(self, problem: ChainProblem, T: float):
        import dataclasses

        from twomass.core import limits

        self.problem, self.T = problem, T
        # fewer constraints than the problem's: no floor, no sub-grid, no band (its break-away is fs1)
        self.relaxed = dataclasses.replace(problem, eps=0.0, substep=0.0, friction_range=0.0)
        self.trials: list[ChainTrial] = []
        self.solved: dict[tuple, tuple] = {}
        bound = problem.chain.rigid_body_time(problem.theta_f, problem.umax) / T
        self.bound = max(3, math.ceil(bound - 1e-9))
        # the rigid-body bound is a proof without viscous friction on the disks (b = 0): with it the
        # total momentum is not u − fc1 alone, so horizons below the bound are solved, not assumed
        self.bound_holds = not any(problem.chain.b)
        self.ceiling = limits.MAX_DESIGN_SAMPLES  # min_time_chain sets the search's own

    def status(self, N: int, relaxed: bool = False) -> str:
        key = (N, relaxed)
        if key not in self.solved:
            t0 = time.perf_counter()
            problem = self.relaxed if relaxed else self.problem
            self.solved[key] = solve_chain(problem, self.T, N, decision_only=relaxed)
            status = self.solved[key][0]
            self.trials.append(ChainTrial(N, status == "feasible", status, time.perf_counter() - t0, relaxed))
        return self.solved[key][0]

    def relaxed_floor(self, n_max: int) -> int | None:
        """The relaxation's least feasible horizon by bisection (monotone), or None when a horizon
        is left undecided or none is feasible up to ``n_max``."""
        low, high = self.bound - 1, max(self.bound, math.ceil(1.05 * self.bound))
        if not self.bound_holds and low >= 1 and self.status(low, relaxed=True) != "infeasible":
            return None  # the bound is no proof here, and the relaxation does not prove it either
        high = min(high, n_max)
        while True:
            status = self.status(high, relaxed=True)
            if status == "feasible":
                break
            if status != "infeasible" or high >= n_max:
                return None
            low, high = high, min(math.ceil(1.3 * high), n_max)
        while high - low > 1:
            mid = (low + high) // 2
            status = self.status(mid, relaxed=True)
            if status not in ("feasible", "infeasible"):
                return None
            low, high = (low, mid) if status == "feasible" else (mid, high)
        return high

    def scan_up(self, floor: int, window: int) -> int | None:
        """The first feasible horizon from ``floor`` up (None: undecided on the way, or past ``window``)."""
        for N in range(floor, min(floor + window, self.ceiling) + 1):
            status = self.status(N)
            if status == "feasible":
                return N
            if status != "infeasible":
                return None
        return None

    def bisect_and_scan_down(self, window: int, n_max: int) -> ChainDesign:
        low, high = self.bound - 1, min(max(self.bound, math.ceil(1.1 * self.bound)), n_max)  # low: by the bound
        while self.status(high) != "feasible":
            if high >= n_max:
                n = self.problem.chain.n
                return ChainDesign(self.problem, self.T, None, np.zeros(0), np.zeros((0, 2 * n)), False, (),
                                   self.bound, self.trials, ceiling=n_max)
            low, high = high, min(math.ceil(1.3 * high), n_max)
        while high - low > 1:
            mid = (low + high) // 2
            low, high = (low, mid) if self.status(mid) == "feasible" else (mid, high)
        best, bottom = high, max(self.bound, high - window)
        for N in range(high - 1, bottom - 1, -1):
            if self.status(N) == "feasible":
                best = N
        return self.design(best, bottom, self.bound)

    def design(self, best: int, bottom: int, proved_from: int, relaxed_N: int | None = None) -> ChainDesign:
        """The design of horizon ``best``; every horizon from ``bottom`` to ``best − 1`` was solved,
        and it is proved least when none of them is feasible or undecided and ``bottom`` is
        ``proved_from`` (the rigid-body bound, or the relaxation's least horizon)."""
        _, u, x = self.solved[(best, False)]
        undecided = tuple(N for N in range(bottom, best) if self.solved[(N, False)][0] != "infeasible")
        proved = bottom == proved_from and not undecided and (self.bound_holds or proved_from != self.bound or
                                                              relaxed_N is not None)
        scanned = (bottom, best - 1) if best > bottom else ()
        return ChainDesign(self.problem, self.T, best, u, x, proved, scanned, self.bound, self.trials, undecided,
                           relaxed_N, self.ceiling)
