"""Velocity reversal allowed: the minimum-time design as a mixed-integer LP (the paper's ref. [14]).

The LP of :mod:`twomass.design.lp` keeps inertia 1 sliding forward so that friction
is the known bias ``fc``.  Here inertia 1 may also slide backward or stick,
one mode per held sample, chosen by binaries:

``forward`` (``s_j = 1``)
    the sliding flow with friction ``+fc``; ``omega1 >= 0`` at the start,
    on the between-samples sub-grid and at the end of the sample;
``backward`` (``b_j = 1``)
    the sliding flow with ``-fc``; ``omega1 <= 0`` there;
``stuck`` (``s_j = b_j = 0``)
    ``omega1 = 0``, inertia 1 held: the flow of inertia 2 on a fixed
    inertia 1, and the static friction holds, ``|u - k (theta1 - theta2)|
    <= fs`` at the start, the sub-grid and the end of the sample (with
    :data:`STICTION_MARGIN`, as the break-away below).

Mode changes fall on sample boundaries.  Entering a sliding mode from
another one is a break-away, ``+-(u - k (theta1 - theta2)) >= fs`` at the
start of the sample (inertia 1 is then at rest: the two sign conditions meet
at zero); staying in a sliding mode keeps ``|omega1| >= eps`` at the
boundary, so the exact simulation sees no stop there.  Every mode's dynamics
and conditions are imposed by big-M rows on the scaled states, whose boxes
(``STATE_BOX`` times theta_f and theta_f / tf) give the M.  The terminal
state is rest at the target, as in the LP.

Formulation: the disjunction of the three modes in its convex hull
(Balas): each sample carries one copy of its start state and torque per
mode, bounded by the mode's indicator times the state box
(:data:`STATE_BOX` times theta_f and theta_f / tf), the mode's dynamics
and conditions written on its copy, the state and torque the copies' sum.
Its relaxation is much tighter than big-M rows (measured: Table I at 50 ms
proved in 2.2 s against 16 s with big-M; at 20 ms big-M found nothing in
60 s).  Only the transitions between samples (break-away, ``|omega1| >= eps``)
use big-M.  Solved by HiGHS' branch and bound (through highspy), arrival
minimised over the positive-velocity design's horizon with that design as
its first solution; ``optimal`` means HiGHS proved it.  Every design is
re-checked by the exact stick–slip simulation
(:func:`twomass.plant.simulate.simulate`), and one whose simulated plant does not
end at the target (``exact["verified"]`` False) is reported as such.

Measured here (HiGHS 1.16, sub-grid 5 ms or 2.5 ms): a bidirectional motor
(``umin = -Umax``, Table I plant) — 50 ms: 0.35 s against 0.40 s with
positive velocity (proved, 0.3 s); 20 ms: 0.34 against 0.36 s (proved,
1.9 s, with three stuck samples); 10 ms: 0.32 against 0.36 s (proved,
11.6 s, three reversals); all verified.  Table I (``u >= 0``) — 50 ms: 0.75 s
= the positive-velocity design (proved, 2.2 s); 20 ms: 0.72 against 0.74 s
with four backward samples (proved in 31 s, verified); 10 ms: nothing
better than 0.73 s found in 120 s from the positive-velocity start.  From
the 20 ms answer's modes (``min_time_reversal(coarse=...)``): 0.72 s at 10 ms
and at the 5 ms hardware period (against 0.73 and 0.725 s), confirmed by the
exact simulation, not proved optimal.

The MILP sees each mode's conditions at the sub-grid points only; between
them omega1 may dip to zero (the exact plant then sticks).  An answer the
exact simulation does not confirm goes through :func:`repair`: the
conditions are imposed at the instants where the MILP's own model breaks its
mode (:func:`model_violations`), the modes are held and the move solved again.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.linalg import expm
from scipy.optimize import LinearConstraint

from twomass.core import limits
from twomass.core.errors import SizeLimitError
from twomass.core.threads import single_threaded
from twomass.design.lp import DesignProblem, check_horizon, sub_grid
from twomass.plant.model import rigid_body_time, state_space, zoh

__all__ = ["STATE_BOX", "ReversalResult", "solve_milp", "min_time_reversal", "model_violations", "repair"]

#: Box of the scaled states (angles in theta_f, velocities in theta_f / tf): each mode's copy lives
#: in it times the mode's indicator, and it sizes the big-M rows of the transitions.
STATE_BOX = 5.0

MODES = ("stuck", "forward", "backward")

#: Relative margin on the static friction: held while ``|usum| <= fs (1 - m)``, break-away at ``>= fs (1 + m)``.
STICTION_MARGIN = 0.01

#: A MILP design is verified when the exact stick–slip simulation ends within this fraction of theta_f.
VERIFY_TOL = 1e-3


@dataclass
class ReversalResult:
    """A design of the mixed-integer LP at one horizon, or the minimum-time one.

    Attributes
    ----------
    feasible : bool or None
        None when HiGHS stopped at its time limit without an answer.
    N, T : int, float
        Samples and step, s.
    u : ndarray or None
        Torques, N·m.
    x : ndarray or None
        States at the samples, (N+1, 4), rad and rad/s (the MILP's model).
    modes : list of str
        Friction mode of inertia 1 in each sample (:data:`MODES`).
    status : str
    seconds : float
        Wall time, s (all MILPs of a search).
    solves : int
        MILPs solved.
    certificate : str
        What HiGHS proved (optimal on this grid) or where it stopped.
    exact : dict
        The exact stick–slip simulation of ``u``: final error of inertia 1 and
        2 (rad), final velocities (rad/s), reversals and stops of inertia 1,
        ``verified``.
    optimal : bool
        HiGHS proved that no shorter move exists on this grid.
    lower_bound_N : int or None
        HiGHS' lower bound on the samples of the move.
    positive_velocity_tf : float or None
        The positive-velocity design's tf at the same step, s.
    box_active : bool
        A state of the answer sits on :data:`STATE_BOX` (the box may have cut
        off shorter moves: the optimality proof is then for the boxed problem).
    repaired_points : int
        Instants inside samples where :func:`repair` imposed the mode's
        conditions to make the exact simulation confirm the move (0: none).
    """

    feasible: bool | None
    N: int
    T: float
    u: np.ndarray | None = None
    x: np.ndarray | None = None
    modes: list = field(default_factory=list)
    status: str = ""
    seconds: float = 0.0
    solves: int = 1
    certificate: str = ""
    exact: dict = field(default_factory=dict)
    optimal: bool = False
    lower_bound_N: int | None = None
    positive_velocity_tf: float | None = None
    box_active: bool = False
    repaired_points: int = 0

    @property
    def tf(self) -> float:
        return self.N * self.T

    def plot(self, params, ax=None, title: str | None = None, path=None):
        """Torque with the modes shaded and the exact simulation's omega1 (:func:`twomass.analysis.plots.plot_reversal`).

        ``params`` is the plant to simulate (the design's own, or another one).
        """
        from twomass.analysis.plots import plot_reversal

        return plot_reversal(self, params, ax=ax, title=title, path=path)

    @property
    def reversed(self) -> bool:
        """True when the design drives inertia 1 backward in some sample."""
        return "backward" in self.modes

    def to_json(self) -> dict:
        return {
            "feasible": self.feasible,
            "tf": self.tf if self.feasible else None,
            "N": self.N,
            "T": self.T,
            "status": self.status,
            "milp_solves": self.solves,
            "seconds": self.seconds,
            "certificate": self.certificate,
            "optimal": self.optimal,
            "positive_velocity_tf": self.positive_velocity_tf,
            "state_box_active": self.box_active,
            "repaired_points": self.repaired_points,
            "lower_bound_tf": None if self.lower_bound_N is None else self.lower_bound_N * self.T,
            "modes": {m: self.modes.count(m) for m in MODES} if self.modes else None,
            "reversal": self.reversed if self.modes else None,
            "exact": self.exact or None,
            "u": None if self.u is None else [float(v) for v in self.u],
        }


def _stuck_matrix(params) -> np.ndarray:
    """Continuous state matrix with inertia 1 held (omega1 = 0, theta1 fixed), 1/s and 1/s²."""
    A, _ = state_space(params)
    A = A.copy()
    A[2, :] = 0.0
    A[0, :] = 0.0
    return A


@dataclass
class _Rows:
    """Accumulates sparse rows ``lo <= a @ z <= hi``."""

    n: int
    r: list = field(default_factory=list)
    c: list = field(default_factory=list)
    v: list = field(default_factory=list)
    lo: list = field(default_factory=list)
    hi: list = field(default_factory=list)

    def add(self, terms: dict, lo: float, hi: float) -> None:
        i = len(self.lo)
        for col, val in terms.items():
            if val != 0.0:
                self.r.append(i)
                self.c.append(col)
                self.v.append(val)
        self.lo.append(lo)
        self.hi.append(hi)

    def constraint(self) -> LinearConstraint:
        A = sp.csr_array((self.v, (self.r, self.c)), shape=(len(self.lo), self.n))
        return LinearConstraint(A, np.array(self.lo), np.array(self.hi))


def _merge(*parts) -> dict:
    out: dict = {}
    for part in parts:
        for k, v in part.items():
            out[k] = out.get(k, 0.0) + v
    return out


@single_threaded
def solve_milp(
    problem: DesignProblem,
    N: int,
    T: float,
    time_limit: float = 60.0,
    fix_modes=None,
    incumbent=None,
    extra_points=None,
    node_limit: int | None = None,
) -> ReversalResult:
    """The shortest move within ``N`` samples of ``T`` (s): the mixed-integer LP, arrival minimised.

    The move may end at any sample ``n <= N``: from then on the inertias rest
    at the target with no torque (binaries ``a_j``, minimised: the objective
    counts the samples before arrival).  The answer is cut to its ``n``
    samples.

    Parameters
    ----------
    problem : DesignProblem
        Plant, target, torque limits (``umin`` may be negative) and ``eps``
        (rad/s); ``robust``, ``objective`` and ``friction_range`` are not
        supported here.
    time_limit : float
        HiGHS' limit, s: at it, the best move found so far (not proved the
        shortest: ``optimal`` False, ``lower_bound_N`` HiGHS' dual bound).
    fix_modes : sequence of str, optional
        A given mode per sample (:data:`MODES`): the MILP becomes an LP.
    incumbent : (u, x) or (u, x, modes), optional
        A move of ``n <= N`` samples (N·m; states (n+1, 4), rad and rad/s; a
        mode per sample, default all forward — a positive-velocity design),
        given to HiGHS as its first solution; after it the inertias rest at the
        target, held, with no torque.
    extra_points : dict, optional
        Sample ``j`` (1-based) -> instants inside it (s from its start) where the
        mode's conditions are imposed too (:func:`repair`): a sliding mode keeps
        ``|omega1| >= eps`` there, the stuck mode its static friction.
    node_limit : int, optional
        HiGHS' limit on branch-and-bound nodes (``mip_max_nodes``): a limit of
        work, not of time, so the answer at it is the same on a fast and a slow
        machine.  Give it, with ``time_limit=math.inf``, wherever an answer
        must not depend on the machine's speed or load (the tests do).
    """
    _check_supported(problem, N)
    t0 = time.perf_counter()
    milp = _Milp(problem, N, T)
    for j in range(1, N + 1):
        milp.sample_rows(j)
    milp.repair_rows(extra_points or {})
    milp.arrival_rows()
    lo, hi, integrality, cost = milp.bounds(fix_modes)
    start = None if incumbent is None else _start(incumbent, problem, N, milp.nv, milp.S, milp.columns())
    x, status, feasible, bound = _highs(cost, milp.rows, lo, hi, integrality, time_limit, start, node_limit)
    out = ReversalResult(feasible, N, T, status=status)
    if x is not None:
        milp.unpack(x, out, status, bound)
        out.exact = exact_check(problem, T, out.u)
    out.seconds = time.perf_counter() - t0
    return out


def _check_supported(problem: DesignProblem, N: int) -> None:
    if (
        problem.robust
        or problem.friction_range
        or problem.spring_torque_max is not None
        or problem.objective != "feasibility"
    ):
        raise ValueError(
            "the reversal MILP supports the nominal feasibility design only (no robust, no band, "
            "no spring torque cap)"
        )
    if not problem.velocity_constraint:
        raise ValueError("the reversal MILP models friction by mode: velocity_constraint must stay True")
    if N > limits.MAX_MILP_SAMPLES:
        raise SizeLimitError(f"N = {N}: the reversal MILP is limited to {limits.MAX_MILP_SAMPLES} samples")


class _Milp:
    """The reversal MILP of ``N`` samples of ``T`` (s), built row by row (:class:`_Rows`).

    Variables per sample ``j = 1..N``: ``v_j = u_j/umax``, the mode indicators
    ``s_j`` (forward) and ``b_j`` (backward; stuck is ``1 - s_j - b_j``), the
    arrival indicator ``a(j+1)`` (at rest at the target from sample ``j+1`` on)
    and the scaled state ``z(j+1)`` (4); then, per sample, a copy of
    ``(x(j), v_j)`` per mode scaled by its indicator (the hull formulation).
    """

    W = 8  # variables per sample before the copies
    COPY = 15  # copy variables per sample: 3 modes x (4 states + 1 input)

    def __init__(self, problem: DesignProblem, N: int, T: float):
        self.problem, self.N, self.T = problem, N, T
        p = self.p = problem.params
        A, B = state_space(p)
        self.A, self.B = A, B
        self.Ad, self.Bd = zoh(A, B, T)
        self.Ast = expm(_stuck_matrix(p) * T)
        self.g = sub_grid(problem, T)
        self.stuck_grid = [expm(_stuck_matrix(p) * t) for t in self.g.tau]
        theta = self.theta = abs(problem.theta_f) or 1.0
        self.S = np.array([theta, theta, theta / (N * T), theta / (N * T)])
        self.umax, self.fc, self.fs, self.eps = problem.umax, p.fc, p.fs, problem.eps
        self.box = STATE_BOX
        self.nbase = N * self.W
        self.nv = self.nbase + N * self.COPY
        self.rows = _Rows(self.nv)
        self.e2 = np.eye(4)[2]
        self.dfl = np.array([1.0, -1.0, 0.0, 0.0])
        g, S, box, umax = self.g, self.S, self.box, self.umax
        self.Mw = 2 * box * S[2] + (umax + abs(problem.umin) + self.fc) * float(
            np.abs(g.gam).max(initial=0.0) + abs(self.Bd[2, 0])
        )
        self.Mw += box * float(np.max(np.abs(g.phi) @ S, initial=0.0) + np.abs(self.Ad[2]) @ S)
        self.Mu = umax + abs(problem.umin) + self.fs + p.k * 2 * box * theta
        # stiction with a margin either side, so that no design rests on the tie |usum| = fs
        self.hold, self.brk = self.fs * (1 - STICTION_MARGIN), self.fs * (1 + STICTION_MARGIN)

    # -- columns ---------------------------------------------------------------------
    def V(self, j):
        return (j - 1) * self.W

    def Sb(self, j):
        return (j - 1) * self.W + 1

    def Bb(self, j):
        return (j - 1) * self.W + 2

    def Ar(self, j):  # arrived by sample j, j = 2..N+1
        return (j - 2) * self.W + 3

    def Z(self, j, i):  # scaled state i of x(j), j = 2..N+1
        return (j - 2) * self.W + 4 + i

    def C(self, j, m, i):  # copy of mode m (0 forward, 1 backward, 2 stuck): states i = 0..3, input i = 4
        return self.nbase + (j - 1) * self.COPY + 5 * m + i

    def columns(self):
        return self.V, self.Sb, self.Bb, self.Ar, self.Z, self.C

    # -- terms -----------------------------------------------------------------------
    def state(self, j, row):
        """Terms of ``row @ x(j)`` (physical), as a dict over the scaled variables; x(1) = 0."""
        if j == 1:
            return {}
        return {self.Z(j, i): row[i] * self.S[i] for i in range(4) if row[i] != 0.0}

    def copy(self, j, m, row):
        """Terms of ``row @ x^m(j)`` (physical units) over the copy variables."""
        return {self.C(j, m, i): row[i] * self.S[i] for i in range(4) if row[i] != 0.0}

    def sliding_sign(self, j, m, phi, gam, margin=0.0):
        """omega1 of sliding copy ``m`` (0 forward, 1 backward) at one instant of sample ``j``,
        ``phi @ x + gam (u -+ fc)``: of the mode's sign, beyond ``margin`` (rad/s) times its indicator."""
        sign, ind, bias = ((1.0, self.Sb(j), -self.fc), (-1.0, self.Bb(j), self.fc))[m]
        terms = _merge(
            self.copy(j, m, phi), {self.C(j, m, 4): gam * self.umax, ind: gam * bias - sign * margin}
        )
        if sign > 0:
            self.rows.add(terms, 0.0, np.inf)
        else:
            self.rows.add(terms, -np.inf, 0.0)

    def held(self, j, F):
        """The stuck copy of sample ``j`` held by static friction where the flow is ``F`` (4x4):
        ``|u - k (theta1 - theta2)| <= hold`` times its indicator ``1 - s - b``."""
        hold = self.hold
        usum = _merge(
            {self.C(j, 2, 4): self.umax}, {k: -self.p.k * v for k, v in self.copy(j, 2, self.dfl @ F).items()}
        )
        self.rows.add(_merge(usum, {self.Sb(j): hold, self.Bb(j): hold}), -np.inf, hold)
        self.rows.add(_merge(usum, {self.Sb(j): -hold, self.Bb(j): -hold}), -hold, np.inf)

    # -- rows ------------------------------------------------------------------------
    def sample_rows(self, j) -> None:
        """Every row of sample ``j``: the hull, the flow, the modes' signs and holds, the transitions."""
        self._hull(j)
        self._flow(j)
        # forward / backward copies: the sign of omega1 at the start, the sub-grid and the end
        for m in (0, 1):
            self.sliding_sign(j, m, self.e2, 0.0)
            for k in range(self.g.tau.size):
                self.sliding_sign(j, m, self.g.phi[k], self.g.gam[k])
            self.sliding_sign(j, m, self.Ad[2], self.Bd[2, 0])
        # stuck copy: omega1 = 0, and |u - k (theta1 - theta2)| <= fs at start, sub-grid and end
        self.rows.add(self.copy(j, 2, self.e2), 0.0, 0.0)
        for F in [np.eye(4)] + self.stuck_grid + [self.Ast]:
            self.held(j, F)
        self._transitions(j)

    def _hull(self, j) -> None:
        """x(j) and v_j are the sums of their per-mode copies, each boxed by its indicator."""
        rows, box, C = self.rows, self.box, self.C
        sj, bj, vj = self.Sb(j), self.Bb(j), self.V(j)
        ind = ({sj: 1.0}, {bj: 1.0}, {sj: -1.0, bj: -1.0})  # indicator of each mode, minus 1 for stuck
        ind_c = (0.0, 0.0, 1.0)  # its constant part
        rows.add({sj: 1.0, bj: 1.0}, -np.inf, 1.0)  # at most one sliding mode
        for i in range(4):  # x(j) = sum of the copies (x(1) = 0)
            terms = {C(j, m, i): 1.0 for m in range(3)}
            if j > 1:
                terms[self.Z(j, i)] = -1.0
            rows.add(terms, 0.0, 0.0)
        rows.add(_merge({C(j, m, 4): 1.0 for m in range(3)}, {vj: -1.0}), 0.0, 0.0)
        lo_u = self.problem.umin / self.umax
        for m in range(3):  # boxes scaled by the indicator
            for i in range(4):
                rows.add(
                    _merge({C(j, m, i): 1.0}, {k: -box * v for k, v in ind[m].items()}),
                    -np.inf,
                    box * ind_c[m],
                )
                rows.add(
                    _merge({C(j, m, i): 1.0}, {k: box * v for k, v in ind[m].items()}),
                    -box * ind_c[m],
                    np.inf,
                )
            rows.add(_merge({C(j, m, 4): 1.0}, {k: -v for k, v in ind[m].items()}), -np.inf, ind_c[m])
            rows.add(
                _merge({C(j, m, 4): 1.0}, {k: -lo_u * v for k, v in ind[m].items()}), lo_u * ind_c[m], np.inf
            )

    def _flow(self, j) -> None:
        """x(j+1) = the sum over modes of the mode's flow of its copy."""
        sj, bj, Bd, fc = self.Sb(j), self.Bb(j), self.Bd, self.fc
        for i in range(4):
            terms = {self.Z(j + 1, i): self.S[i]}
            for m, (Am, bias) in enumerate(((self.Ad, -fc), (self.Ad, fc), (self.Ast, None))):
                terms = _merge(terms, {k: -v for k, v in self.copy(j, m, Am[i]).items()})
                if bias is not None:
                    terms = _merge(
                        terms,
                        {self.C(j, m, 4): -Bd[i, 0] * self.umax, (sj if m == 0 else bj): -Bd[i, 0] * bias},
                    )
            self.rows.add(terms, 0.0, 0.0)

    def _transitions(self, j) -> None:
        """Break-away on entering a sliding mode; ``|omega1| >= eps`` when staying in it."""
        rows, sj, bj, brk = self.rows, self.Sb(j), self.Bb(j), self.brk
        usum0 = _merge({self.V(j): self.umax}, {k: -self.p.k * v for k, v in self.state(j, self.dfl).items()})
        Mb = self.Mu + self.fs
        if j == 1:  # from rest: entering whatever slides
            rows.add(_merge(usum0, {sj: -Mb}), brk - Mb, np.inf)
            rows.add(_merge(usum0, {bj: Mb}), -np.inf, Mb - brk)
            return
        prev_s, prev_b, eps = self.Sb(j - 1), self.Bb(j - 1), self.eps
        rows.add(_merge(usum0, {sj: -Mb, prev_s: Mb}), brk - Mb, np.inf)
        rows.add(_merge(usum0, {bj: Mb, prev_b: -Mb}), -np.inf, Mb - brk)
        Me = self.Mw + eps
        rows.add(_merge(self.state(j, self.e2), {sj: -Me, prev_s: -Me}), eps - 2 * Me, np.inf)
        rows.add(_merge(self.state(j, self.e2), {bj: Me, prev_b: Me}), -np.inf, 2 * Me - eps)

    def repair_rows(self, extra_points: dict) -> None:
        """The mode's conditions at given instants inside samples (:func:`repair`)."""
        for j, taus in extra_points.items():
            for tau in taus:
                Adt, Bdt = zoh(self.A, self.B, float(tau))
                for m in (0, 1):
                    self.sliding_sign(j, m, Adt[2], Bdt[2, 0], margin=self.eps)
                self.held(j, expm(_stuck_matrix(self.p) * float(tau)))

    def arrival_rows(self) -> None:
        """Arrival: at the target, then no torque and held, for good."""
        rows, box, Ar, umin = self.rows, self.box, self.Ar, self.problem.umin / self.umax
        target = self.problem.target() / self.S
        for j in range(2, self.N + 1):
            rows.add({Ar(j): 1.0, Ar(j + 1): -1.0}, -np.inf, 0.0)
            for i in range(4):
                rows.add({self.Z(j, i): 1.0, Ar(j): 2 * box}, -np.inf, target[i] + 2 * box)
                rows.add({self.Z(j, i): 1.0, Ar(j): -2 * box}, target[i] - 2 * box, np.inf)
            rows.add({self.V(j): 1.0, Ar(j): 1.0}, -np.inf, 1.0)
            rows.add({self.V(j): 1.0, Ar(j): umin}, umin, np.inf)
            rows.add({self.Sb(j): 1.0, self.Bb(j): 1.0, Ar(j): 1.0}, -np.inf, 1.0)

    def bounds(self, fix_modes):
        """``(lo, hi, integrality, cost)``: the variables' bounds, the binaries, the samples before arrival."""
        N, nv, box = self.N, self.nv, self.box
        lo = np.full(nv, -box)
        hi = np.full(nv, box)
        integrality = np.zeros(nv)
        cost = np.zeros(nv)
        for j in range(1, N + 1):
            lo[self.V(j)], hi[self.V(j)] = self.problem.umin / self.umax, 1.0
            for c in (self.Sb(j), self.Bb(j), self.Ar(j + 1)):
                lo[c], hi[c], integrality[c] = 0.0, 1.0, 1
            cost[self.Ar(j + 1)] = -1.0  # minimise the samples before arrival
        lo[self.Ar(N + 1)] = 1.0
        if fix_modes is not None:  # a given mode sequence: the MILP becomes an LP (tests, warm starts)
            for j, m in enumerate(fix_modes, start=1):
                lo[self.Sb(j)] = hi[self.Sb(j)] = float(m == "forward")
                lo[self.Bb(j)] = hi[self.Bb(j)] = float(m == "backward")
        target = self.problem.target() / self.S
        for i in range(4):
            lo[self.Z(N + 1, i)] = hi[self.Z(N + 1, i)] = target[i]
        return lo, hi, integrality, cost

    def unpack(self, x, out: ReversalResult, status: str, bound) -> None:
        """The move cut at its arrival: inputs (N·m), states, modes, optimality, HiGHS' bound."""
        N, S, Z = self.N, self.S, self.Z
        arrived = next(j for j in range(2, N + 2) if x[self.Ar(j)] > 0.5)
        n = arrived - 1  # samples of the move
        out.N = n
        out.u = np.array([x[self.V(j)] for j in range(1, n + 1)]) * self.umax
        xs = np.zeros((n + 1, 4))
        for j in range(2, n + 2):
            xs[j - 1] = np.array([x[Z(j, i)] for i in range(4)]) * S
        out.x = xs
        out.modes = [
            "forward" if x[self.Sb(j)] > 0.5 else "backward" if x[self.Bb(j)] > 0.5 else "stuck"
            for j in range(1, n + 1)
        ]
        out.optimal = status == "Optimal"
        out.box_active = bool(
            np.abs(x[[Z(j, i) for j in range(2, n + 2) for i in range(4)]]).max() >= self.box * (1 - 1e-6)
        )
        out.lower_bound_N = None if bound is None else int(np.ceil(N + 1 + bound - 1e-6))


def _start(incumbent, problem: DesignProblem, N: int, nv: int, S, cols) -> np.ndarray:
    """The MILP's variables for a move of ``n <= N`` samples, then held at rest at the target."""
    V, Sb, Bb, Ar, Z, C = cols
    u0, x0 = incumbent[0], incumbent[1]
    n0 = len(u0)
    modes0 = list(incumbent[2]) if len(incumbent) > 2 else ["forward"] * n0
    rest = np.asarray(problem.target(), dtype=float)
    start = np.zeros(nv)
    for j in range(1, N + 1):
        moving = j <= n0
        mode = modes0[j - 1] if moving else "stuck"
        copy_ = {"forward": 0, "backward": 1, "stuck": 2}[mode]
        v = u0[j - 1] / problem.umax if moving else 0.0
        start[V(j)] = v
        start[Sb(j)], start[Bb(j)] = float(mode == "forward"), float(mode == "backward")
        start[Ar(j + 1)] = float(j >= n0)
        start[[Z(j + 1, i) for i in range(4)]] = (x0[j, :4] if moving else rest) / S
        start[[C(j, copy_, i) for i in range(4)]] = (x0[j - 1, :4] if moving else rest) / S  # the mode's copy
        start[C(j, copy_, 4)] = v
    return start


#: Instants per sample at which :func:`model_violations` looks at the MILP's own model.
CHECK_POINTS = 64

#: Rounds of :func:`repair` at most.
REPAIR_ROUNDS = 6


def model_violations(
    problem: DesignProblem, T: float, res: ReversalResult, points: int = CHECK_POINTS
) -> dict:
    """Per sample, the instant (s from its start) where the MILP's own model breaks its mode worst.

    The MILP imposes each mode's conditions at the sample boundaries and the
    sub-grid only.  Between them, a sliding sample's ``omega1`` may dip to
    zero or past it (the exact simulation then sticks or reverses there), and
    a stuck one's spring may pull past the static friction.  Looked at on
    ``points`` interior instants of each sample, from the answer's states and
    torques under the mode's flow: sliding samples with an interior minimum of
    ``|omega1|`` below ``eps``, stuck ones with ``|u - k (theta1 - theta2)|``
    above the held margin.  Returns ``{sample (1-based): instant}``.
    """
    p = problem.params
    A, B = state_space(p)
    taus = np.arange(1, points + 1) * (T / (points + 1))
    flows = [zoh(A, B, float(t)) for t in taus]
    phi = np.array([Ad[2] for Ad, _ in flows])  # (points, 4)
    gam = np.array([Bd[2, 0] for _, Bd in flows])
    dfl = np.array([1.0, -1.0, 0.0, 0.0])
    spring = np.array([dfl @ expm(_stuck_matrix(p) * float(t)) for t in taus])  # (points, 4)
    hold = p.fs * (1 - STICTION_MARGIN)
    out = {}
    for j, (u, mode) in enumerate(zip(res.u, res.modes, strict=True), start=1):
        x = res.x[j - 1]
        if mode == "stuck":
            usum = np.abs(u - p.k * (spring @ x))
            i = int(np.argmax(usum))
            if usum[i] > hold * (1 + 1e-9):
                out[j] = float(taus[i])
            continue
        bias = -p.fc if mode == "forward" else p.fc
        w = (phi @ x + gam * (u + bias)) * (1.0 if mode == "forward" else -1.0)  # >= 0 while the mode holds
        dips = [
            i for i in range(1, points - 1) if w[i] <= w[i - 1] and w[i] <= w[i + 1] and w[i] < problem.eps
        ]
        if w.min() < 0 and not dips:
            dips = [int(np.argmin(w))]
        if dips:
            out[j] = float(taus[min(dips, key=lambda i: w[i])])
    return out


def repair(
    problem: DesignProblem,
    T: float,
    res: ReversalResult,
    time_limit: float = 60.0,
    node_limit: int | None = None,
) -> ReversalResult:
    """A move the exact simulation confirms, from one it does not: its modes kept, conditions added inside.

    Where the exact stick–slip simulation of ``res`` does not end at rest at
    the target, the MILP's own model usually breaks the mode between the
    sub-grid points (:func:`model_violations`).  The mode's conditions are
    then imposed at those instants too, the modes held, and the move solved
    again (an LP but for the arrival binaries), for up to
    :data:`REPAIR_ROUNDS` rounds.  Returns the first confirmed move (its
    ``repaired_points`` counts the added instants, ``solves`` the repair's
    MILPs), else ``res`` unchanged.
    """
    extra: dict = {}
    current, rounds = res, 0
    for _ in range(REPAIR_ROUNDS):
        if current.u is None:
            break
        found = model_violations(problem, T, current)
        current.exact["model_holds"] = not found
        if current.exact.get("verified") and not found:
            break
        new = {j: t for j, t in found.items() if all(abs(t - s) > 1e-12 for s in extra.get(j, []))}
        if not new:
            break
        for j, t in new.items():
            extra.setdefault(j, []).append(t)
        again = solve_milp(
            problem,
            current.N,
            T,
            time_limit,
            fix_modes=current.modes,
            extra_points=extra,
            node_limit=node_limit,
        )
        rounds += 1
        if not again.feasible or again.u is None:
            break
        again.repaired_points = sum(len(v) for v in extra.values())
        current = again
    if current is res or not current.exact.get("verified"):
        return res
    current.exact["model_holds"] = not model_violations(problem, T, current)
    current.solves = rounds
    return current


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 to /dev/null for the duration (C code prints past ``sys.stdout``)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _highs(cost, rows: _Rows, lo, hi, integrality, time_limit: float, start=None, node_limit=None):
    """Solve with highspy (HiGHS' MIP), optionally from a start; returns x, status, feasible, bound."""
    import highspy

    A = rows.constraint().A.tocsc()
    with _quiet_stdout():  # highspy prints its banner on construction, before any option is set
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
    h.setOptionValue("time_limit", float(time_limit))
    if node_limit is not None:
        h.setOptionValue("mip_max_nodes", int(node_limit))
    lp_ = highspy.HighsLp()
    lp_.num_col_, lp_.num_row_ = A.shape[1], A.shape[0]
    lp_.col_cost_ = np.asarray(cost, dtype=float)
    lp_.col_lower_, lp_.col_upper_ = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    lp_.row_lower_, lp_.row_upper_ = np.array(rows.lo, dtype=float), np.array(rows.hi, dtype=float)
    lp_.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp_.a_matrix_.start_ = A.indptr.astype(np.int32)
    lp_.a_matrix_.index_ = A.indices.astype(np.int32)
    lp_.a_matrix_.value_ = A.data.astype(float)
    lp_.integrality_ = [
        highspy.HighsVarType.kInteger if i else highspy.HighsVarType.kContinuous for i in integrality
    ]
    h.passModel(lp_)
    if start is not None:
        sol = highspy.HighsSolution()
        sol.col_value = list(map(float, start))
        sol.value_valid = True
        h.setSolution(sol)
    h.run()
    status = h.modelStatusToString(h.getModelStatus())
    info = h.getInfo()
    has = info.primal_solution_status == 2  # kSolutionStatusFeasible
    if not has:
        return None, status, (False if status == "Infeasible" else None), None
    x = np.asarray(h.getSolution().col_value)
    bound = info.mip_dual_bound if np.isfinite(info.mip_dual_bound) else None
    return x, status, True, bound


def exact_check(problem: DesignProblem, T: float, u, settle: float = 1.0) -> dict:
    """The exact stick–slip simulation of ``u``: where the inertias end and what inertia 1 did."""
    from twomass.plant.simulate import simulate

    u = np.asarray(u, dtype=float)
    tf = len(u) * T
    tr = simulate(problem.params, u, T, t_end=tf + settle)
    at_tf = tr.at(np.array([tf]))[0]
    end = tr.x[-1]
    return {
        "final_error1": float(end[0] - problem.theta_f),
        "final_error2": float(end[1] - problem.theta_f),
        "error1_at_tf": float(at_tf[0] - problem.theta_f),
        "omega_at_tf": [float(at_tf[2]), float(at_tf[3])],
        "reversals": sum(1 for e in tr.events if e.kind == "reversal"),
        "stops_before_tf": tr.stops_before(tf - 0.5 * T),
        # the exact plant ends at rest at the target: within VERIFY_TOL of theta_f, both inertias
        "verified": bool(
            max(abs(end[0] - problem.theta_f), abs(end[1] - problem.theta_f))
            <= VERIFY_TOL * (abs(problem.theta_f) or 1.0)
        ),
    }


@single_threaded
def min_time_reversal(
    problem: DesignProblem,
    T: float,
    *,
    time_limit: float = 60.0,
    coarse: int | None = None,
    node_limit: int | None = None,
) -> ReversalResult:
    """Shortest move on the grid of ``T`` (s) with velocity reversal and sticking allowed.

    One MILP over the positive-velocity design's horizon ``N`` (that design,
    all forward, is HiGHS' first solution, so the answer is never longer),
    arrival minimised.  ``optimal`` True: HiGHS proved no shorter move exists
    on this grid; at the time limit the best found and HiGHS' lower bound.  An
    answer the exact simulation does not confirm goes through :func:`repair`
    (its modes kept, conditions added between the sub-grid points); the proof
    stands when the repaired move has the same length (the added rows only
    tighten the MILP).

    With ``coarse = m`` (an integer >= 2), first the same search on the grid of
    ``m T`` (with half of ``time_limit``); its modes, each held for ``m``
    samples of ``T``, fix the modes of a small MILP on the fine grid (only the
    samples after them are free), whose move, repaired if need be and if
    shorter than the positive-velocity one, is the fine MILP's first solution
    (the other half of ``time_limit``).  A coarse move's modes are modes on the
    fine grid too, so this finds reversal where the fine MILP alone meets
    nothing better in its time; it proves no more than the fine MILP does.
    """
    from twomass.design.search import min_time

    _, T = check_horizon(1, T)  # a positive, finite step, s
    if coarse is not None and not (isinstance(coarse, int) and not isinstance(coarse, bool) and coarse >= 2):
        raise ValueError(f"coarse must be an integer factor >= 2, got {coarse!r}")
    t0 = time.perf_counter()
    estimate = rigid_body_time(problem.params, abs(problem.theta_f), problem.umax, problem.umin) / T
    if not (estimate <= limits.MAX_MILP_SAMPLES):  # before any LP: the bound alone is too long
        raise SizeLimitError(
            f"T = {T!r} s: the move needs at least {estimate:.3g} samples (rigid-body bound); the reversal "
            f"MILP is limited to {limits.MAX_MILP_SAMPLES} samples"
        )
    base = min_time(problem, T=T)
    if not base.feasible:
        raise ValueError(f"no positive-velocity design to start from: {base.reason}")
    incumbent, solves, note = (base.u, base.x), 1, ""
    if coarse is not None:
        time_limit = time_limit / 2
        rough = min_time_reversal(problem, coarse * T, time_limit=time_limit, node_limit=node_limit)
        solves += rough.solves
        seeded = _seeded(problem, base.N, T, rough, coarse, time_limit, node_limit)
        if seeded is not None:
            solves += 1 + (seeded.solves if seeded.repaired_points else 0)
        if seeded is not None and seeded.exact.get("verified") and seeded.N < base.N:
            incumbent = (seeded.u, seeded.x, seeded.modes)
            note = f"; first solution from the grid of {coarse * T:g} s ({seeded.tf:.6g} s)"
        else:
            note = f"; the grid of {coarse * T:g} s gave no shorter confirmed move"
    out = solve_milp(problem, base.N, T, time_limit, incumbent=incumbent, node_limit=node_limit)
    if out.u is not None and not _sound(problem, T, out):
        fixed = repair(problem, T, out, time_limit, node_limit)
        if fixed is not out and fixed.N <= out.N:
            solves += fixed.solves
            fixed.status, fixed.lower_bound_N = out.status, out.lower_bound_N
            fixed.optimal = out.optimal and fixed.N == out.N
            out = fixed
            note += f"; repaired at {out.repaired_points} instants between sub-grid points"
    out.seconds = time.perf_counter() - t0
    out.solves = solves
    out.positive_velocity_tf = base.tf
    if out.optimal:
        out.certificate = "MILP optimal: no shorter move on this grid" + note
    else:
        lb = "none" if out.lower_bound_N is None else f"{out.lower_bound_N * T:.6g} s"
        where = f"{time_limit:g} s" if node_limit is None else f"{time_limit:g} s or {node_limit} nodes"
        out.certificate = f"MILP stopped at {where} ({out.status}): lower bound {lb}" + note
    return out


def _sound(problem: DesignProblem, T: float, res: ReversalResult) -> bool:
    """The exact simulation confirms ``res`` and the MILP's model holds between its sub-grid points.

    Records ``exact["model_holds"]``.  A move can be ``verified`` (within
    :data:`VERIFY_TOL`) while its model breaks between the points (a brief stick
    the MILP does not see: 4e-5 rad short at 50 ms on Table I's bidirectional
    motor); :func:`repair` then makes it exact.
    """
    res.exact["model_holds"] = not model_violations(problem, T, res)
    return bool(res.exact.get("verified") and res.exact["model_holds"])


def _seeded(
    problem, N: int, T: float, rough: ReversalResult, m: int, time_limit: float, node_limit: int | None = None
) -> ReversalResult | None:
    """The coarse move's modes held ``m`` samples each on the grid of ``T`` (s), the tail free; repaired."""
    if not rough.feasible or rough.u is None or set(rough.modes) == {"forward"}:  # nothing new
        return None
    modes = [mode for mode in rough.modes for _ in range(m)][:N]
    out = solve_milp(problem, N, T, time_limit, fix_modes=modes, node_limit=node_limit)
    if not out.feasible or out.u is None:
        return None
    return repair(problem, T, out, time_limit, node_limit)
