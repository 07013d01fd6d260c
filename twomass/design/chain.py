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
and is solved by HiGHS through :func:`scipy.optimize.linprog`.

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

__all__ = ["ChainProblem", "ChainDesign", "ChainTrial", "solve_chain", "min_time_chain", "expand_robust", "polish"]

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
    eps : float
        Velocity floor on disk 1, rad/s.
    substep : float
        Sub-grid step of the floor between samples, s (0: at the samples only).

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

    def __post_init__(self) -> None:
        ch = self.chain
        for i in range(1, ch.n):
            if ch.fc[i] or ch.fs[i]:
                raise ValueError(
                    f"friction on disk {i + 1} (fc{i + 1} = {ch.fc[i]!r}, fs{i + 1} = {ch.fs[i]!r} N·m): the chain "
                    "design models friction on disk 1 only; it refuses rather than ignore it"
                )
        if not (math.isfinite(self.theta_f) and self.theta_f > 0):
            raise ValueError(f"theta_f = {self.theta_f!r} rad: a chain design moves forward; give a positive target")
        if not (math.isfinite(self.umax) and self.umax > ch.fs[0]):
            raise ValueError(f"umax = {self.umax!r} N·m must be above fs1 = {ch.fs[0]!r} N·m: disk 1 never breaks away")
        object.__setattr__(self, "robust", expand_robust(self.robust, ch.n))


@dataclass(frozen=True)
class ChainTrial:
    """One LP of the search: horizon ``N``, its answer, the seconds it took."""

    N: int
    feasible: bool
    status: str
    seconds: float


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
            return f"no horizon up to {self.trials[-1].N} samples is feasible"
        if self.N == self.rigid_body_N:
            return f"N = {self.N} is feasible at the rigid-body bound: no shorter horizon can be"
        if not self.scanned:
            return f"N = {self.N} is feasible; no shorter horizon was solved (the scan's window ended at it)"
        low, high = self.scanned
        if self.undecided:
            return (f"N = {self.N} is feasible; from {low} to {high} every horizon is infeasible except "
                    f"{', '.join(map(str, self.undecided))}, which the solver could not decide")
        if self.proved_least:
            return (f"N = {self.N} is feasible and every N from the rigid-body bound ({self.rigid_body_N}) to "
                    f"{self.N - 1} is infeasible: {self.N} samples is the least")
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

    def to_json(self) -> dict:
        """The design for ``--json``: every quantity in SI, what it was computed for."""
        ch, pr = self.problem.chain, self.problem
        check = self.check()
        return {
            "feasible": self.feasible, "n_disks": ch.n, "tf": self.tf if self.feasible else None, "N": self.N,
            "T": self.T, "theta_f": pr.theta_f, "umax": pr.umax, "robust": list(pr.robust), "eps": pr.eps,
            "substep": pr.substep, "certificate": self.certificate(), "proved_least": self.proved_least,
            "scanned_infeasible": list(self.scanned), "undecided": list(self.undecided),
            "rigid_body_N": self.rigid_body_N,
            "lp_solves": len(self.trials), "seconds": sum(t.seconds for t in self.trials),
            "check": check, "plant": {"J": list(ch.J), "k": list(ch.k), "fc": list(ch.fc), "fs": list(ch.fs),
                                      "c": list(ch.c), "b": list(ch.b)},
            "u": [float(v) for v in self.u],
        }


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm

    d = A.shape[0]
    M = np.zeros((d + 1, d + 1))
    M[:d, :d], M[:d, d:] = A * T, B * T
    E = expm(M)
    return E[:d, :d], E[:d, d]


def _augmented(problem: ChainProblem) -> tuple[np.ndarray, np.ndarray]:
    """The plant and one sensitivity block per robust parameter: ``[x, s_1, …]``, one input."""
    A, B = problem.chain.matrices()
    d, m = A.shape[0], len(problem.robust)
    Aa, Ba = np.zeros((d * (m + 1),) * 2), np.zeros((d * (m + 1), 1))
    Aa[:d, :d], Ba[:d] = A, B
    for i, name in enumerate(problem.robust, start=1):
        dA, dB = problem.chain.derivative(name)
        Aa[i * d:(i + 1) * d, i * d:(i + 1) * d] = A
        Aa[i * d:(i + 1) * d, :d] = dA
        Ba[i * d:(i + 1) * d] = dB
    return Aa, Ba


def _flow(chain: Chain, T: float, fractions) -> list:
    """The plant's exact flow over ``f · T`` for each fraction: ``(Ad, Bd)`` pairs."""
    A, B = chain.matrices()
    return [_zoh(A, B, f * T) for f in fractions]


def _scales(problem: ChainProblem, tf: float) -> np.ndarray:
    """State scales: angles θf, velocities θf/tf; sensitivities to p divided by p."""
    n = problem.chain.n
    base = np.r_[np.full(n, problem.theta_f), np.full(n, problem.theta_f / tf)]
    return np.concatenate([base] + [base / problem.chain.value(p) for p in problem.robust])


def solve_chain(problem: ChainProblem, T: float, N: int):
    """The LP of one horizon: ``(status, u N·m, x (N+1, 2n))``; status ``"feasible"``,
    ``"infeasible"`` or ``"undecided (…)"`` (u, x None unless feasible).

    Solved as its phase one, which is always feasible (full torque keeps ω1 rising): the least
    total violation of the final conditions (every disk at rest at θf, every sensitivity's stretches
    zero; scaled) under every other constraint. An optimal violation of zero is a design; one above
    :data:`INFEASIBLE_VIOLATION` proves the horizon infeasible by an optimum, not by the solver's
    infeasibility detection (HiGHS's interior point called a feasible horizon infeasible).

    The plant's states are variables (banded rows); each sensitivity's final stretches are linear
    in the torques, ``Σ_j G_j (u_j − fc1)``, so they enter as ``2(n − 1)`` dense rows per parameter.
    """
    from scipy import sparse
    from scipy.optimize import linprog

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
    lo[0] = ch.fs[0] / um  # break-away at the first sample
    lo[N + n:N + (N - 1) * D:D] = problem.eps / sigma[n]  # ω1 ≥ ε at the samples 1 … N-1
    lo[N + N * D:] = 0.0
    cost = np.r_[np.zeros(N + N * D), np.ones(2 * r)]
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=np.c_[lo, hi], method="highs-ipm",
                  options=TOLERANCES)
    if res.status != 0:
        return f"undecided (HiGHS status {res.status}: {res.message})", None, None
    if res.fun > INFEASIBLE_VIOLATION:
        return "infeasible", None, None
    if res.fun > FEASIBLE_VIOLATION:
        return f"undecided (least violation {res.fun:.1e}, between the thresholds)", None, None
    u = polish(problem, T, res.x[:N] * um, final_map=final_map)
    return "feasible", u, _recursion(ch, T, u)


def _final_map(problem: ChainProblem, T: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``M`` and ``m`` with ``M u − m`` = the final state's error and every sensitivity's final
    stretches (what the LP sets to zero), from rest: rows ``P Ad^(N−1−j) Bd`` of the augmented ZOH."""
    n = problem.chain.n
    Aa, Ba = _augmented(problem)
    Ad, Bd = _zoh(Aa, Ba, T)
    stretch = _stretch_rows(n)
    P = [np.eye(2 * n, Ad.shape[0])]
    for i in range(len(problem.robust)):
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
    data, ri, ci, rhs = [], [], [], []
    row = 0
    for j in range(1, N - 1):
        zj = N + (j - 1) * D
        for Ad, Bd in flow:
            coef = Ad[n] * sigma[: 2 * n]
            ri += [row] * (2 * n + 1)
            ci += list(range(zj, zj + 2 * n)) + [j]
            data += list(-coef) + [-Bd[n] * um]
            rhs.append(-(problem.eps + Bd[n] * fc))
            row += 1
    A = sparse.csr_matrix((data, (ri, ci)), shape=(row, N + N * D))
    return A, np.asarray(rhs)


def _recursion(chain: Chain, T: float, u: np.ndarray) -> np.ndarray:
    """States at every sample by ``x(j+1) = Ad x(j) + Bd (u(j) − fc1)`` from rest."""
    A, B = chain.matrices()
    Ad, Bd = _zoh(A, B, T)
    x = np.zeros((len(u) + 1, A.shape[0]))
    for j, uj in enumerate(u):
        x[j + 1] = Ad @ x[j] + Bd * (uj - chain.fc[0])
    return x


def min_time_chain(problem: ChainProblem, T: float, window: int = DEFAULT_WINDOW, n_max: int = 200_000) -> ChainDesign:
    """The least feasible horizon at step ``T`` (s): bisection to a pair "N feasible, N − 1
    infeasible", then every horizon below it down to ``window`` horizons, or to the rigid-body
    bound when that is nearer (the answer is then proved least)."""
    trials: list[ChainTrial] = []
    solved: dict[int, tuple] = {}

    def solve(N):
        if N not in solved:
            t0 = time.perf_counter()
            solved[N] = solve_chain(problem, T, N)
            trials.append(ChainTrial(N, solved[N][0] == "feasible", solved[N][0], time.perf_counter() - t0))
        return solved[N][0] == "feasible"

    bound = max(3, math.ceil(problem.chain.rigid_body_time(problem.theta_f, problem.umax) / T - 1e-9))
    low, high = bound - 1, max(bound, math.ceil(1.1 * bound))  # low: infeasible by the bound
    while not solve(high):
        low, high = high, math.ceil(1.3 * high)
        if high > n_max:
            return ChainDesign(problem, T, None, np.zeros(0), np.zeros((0, 2 * problem.chain.n)), False, (), bound, trials)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if solve(mid) else (mid, high)
    best, bottom = high, max(bound, high - window)
    for N in range(high - 1, bottom - 1, -1):
        if solve(N):
            best = N
    _, u, x = solved[best]
    undecided = tuple(N for N in range(bottom, best) if solved[N][0] != "infeasible")
    return ChainDesign(problem, T, best, u, x, bottom == bound and not undecided,
                       (bottom, best - 1) if best > bottom else (), bound, trials, undecided)
