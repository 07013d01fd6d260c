"""The design LP for one fixed horizon (paper §II, ../shared/DESIGN.md §§2-3).

With ``N`` input samples of step ``T`` (s), inputs ``u(1..N)`` (N·m) held by a
zero-order hold and the design model ``x(j+1) = Ad x(j) + Bd (u(j) - fc)``
from rest ``x(1) = 0``, the LP asks for

* terminal rest at the target: ``x(N+1) = [theta_f, theta_f, 0, 0]``, and,
  when robust, the vibration sensitivity states zero at ``N+1`` (see
  :class:`DesignProblem`);
* positive velocity ``omega1(j) >= eps`` for ``j = 2..N`` and ``u(1) >= fs``
  (eq. 7), so that friction is the known bias ``fc``;
* ``umin <= u(j) <= umax`` (eq. 8).

Two transcriptions of the same LP are provided:

``highs`` (fast path)
    States kept as variables, so the constraint matrix is banded (O(N)
    non-zeros) and the velocity and terminal conditions are plain bounds.
    Inputs are scaled by ``umax`` and states by their natural size, then
    the LP goes to HiGHS through :func:`scipy.optimize.linprog`.
``cvxpy`` (reference path)
    The same constraints written plainly in cvxpy, solved by any installed
    solver (Clarabel by default, an interior-point method independent of
    HiGHS).

Besides the design LP there is the *reach* LP: with the terminal angle free,
the largest rest-to-rest distance ``D(N, T)`` (rad) that the constraints
allow.  ``theta_f`` is reachable only if ``D >= theta_f``; the minimum-time
search uses ``D`` both to predict the horizon and to certify infeasibility.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from twomass.core import limits
from twomass.core.errors import SolverError
from twomass.core.threads import single_threaded
from twomass.plant.model import Parameters, sensitivity_system, state_names, state_space, zoh

__all__ = [
    "OBJECTIVES",
    "DesignProblem",
    "LPResult",
    "Check",
    "solve",
    "reach",
    "peak",
    "verify",
    "discrete_system",
    "simulate_discrete",
    "SubGrid",
    "sub_grid",
    "check_horizon",
    "velocity_floors",
    "landing_samples",
    "friction_response",
    "friction_error_bound",
]

#: Objectives of the design LP; every one is still an LP.
OBJECTIVES = ("feasibility", "fuel", "peak-spring", "smooth", "peak-torque")

#: Default numerical zero for the velocity constraint, rad/s.
DEFAULT_EPS = 1e-3

#: Default spacing of the between-samples velocity sub-grid, s.
DEFAULT_INTERSAMPLE_STEP = 5e-4

#: Tolerance of the re-check, in scaled units (fraction of theta_f, of umax, ...):
#: 1e-5 of theta_f is 10 µrad per rad, some 80 times finer than one encoder
#: count (7.7e-4 rad); the solvers typically land at 1e-9 to 1e-6.
CHECK_TOL = 1e-5


@dataclass(frozen=True)
class DesignProblem:
    """What a design must achieve, independent of the horizon.

    Parameters
    ----------
    params : Parameters
        Plant parameters.
    theta_f : float
        Target angle of both inertias, rad.
    umax : float
        Largest motor torque, N·m.
    umin : float, optional
        Smallest motor torque, N·m (default 0: torque only pushes forward).
    robust : tuple of str, optional
        Parameters (``J1``, ``J2``, ``k``) to be robust to; empty for the
        nominal design.  For each, the *vibration* sensitivities
        ``d(theta1-theta2)/dp`` and ``d(omega1-omega2)/dp`` must end at zero.
        For ``k`` this is the paper's ``xs(N+1) = 0``: the k-sensitivities of
        the mean angle and of the momentum vanish identically (its eq. 14).
        For an inertia the sensitivity of the final *mean* angle cannot be
        zero (more inertia, same torque: a shorter move), so only the
        vibration part is asked for.
    velocity_constraint : bool, optional
        Keep ``omega1 >= eps`` at samples 2..N and ``u(1) >= fs`` (default True).
        Switch off only for plants without friction or classic checks.
    eps : float, optional
        Velocity floor of inertia 1, rad/s (the paper's numerical zero; a
        larger floor is a margin against friction scatter).
    intersample_step : float, optional
        Spacing of the sub-grid, s, on which ``omega1 >= eps`` is also asked
        *between* samples (default 0.5 ms; 0: at the samples only, as the
        paper).  Within a held sample the motion is the exact ZOH flow, so the
        sub-grid rows are exact linear functions of the sample's state and
        input, still banded.  Between sub-grid points omega1 can dip below the
        floor by at most ``h**2/8 * max|omega1''|`` (``h`` the spacing); for
        Table I at 0.5 ms that is about 1.2e-4 rad/s, well below the default
        floor of 1e-3 rad/s, so inertia 1 cannot stop (the exact stick–slip
        check of every design counts stops: :attr:`twomass.design.search.Design.stops`).  In the last sample,
        where omega1 falls to zero at ``tf``, the sub-grid asks ``omega1 >= 0``.
    objective : str, optional
        One of :data:`OBJECTIVES`: ``feasibility`` (the paper: no cost of its
        own, ties broken canonically, see below), ``fuel`` (least
        ``sum |u| T``, N·m·s), ``peak-spring`` (least peak
        ``|k (theta1-theta2)|``, N·m), ``smooth`` (least total variation of
        ``u`` including the steps from and back to zero, N·m),
        ``peak-torque`` (least ``max u``, N·m).
    friction_range : float, optional
        Relative half-width ``delta`` of a friction band (default 0: the
        nominal friction only).  For every constant Coulomb friction in
        ``fc (1 +- delta)`` inertia 1 keeps ``omega1 >= eps`` (at the samples
        and on the sub-grid) until the *landing window*, the last
        ``ceil(delta N)`` samples, and every static friction up to ``fs (1 +
        delta)`` is broken at the first sample.  See *Friction band* below.

    Notes
    -----
    *Canonical profiles.*  At a fixed horizon the feasibility LP has many
    optimal vertices (17-21 saturated pulses from random objectives at Table
    I's minimum N), so "a feasible point" depends on the solver's path.
    ``feasibility`` therefore returns the feasible profile of least peak
    torque ``s* umax``.  At the minimum horizon ``s* <= 1`` and the profile
    is then exactly the time-optimal profile, at horizon ``N T``, of a motor
    of torque ``s* umax``: the problem sits on its feasibility boundary,
    where the solution is generically a single point (the paper's mode, "T
    shrunk to the boundary", sits on the same boundary in time instead of
    torque).  The slack between ``N T`` and the continuous optimum is spent
    lowering the torque uniformly (a few per cent at T = 1 ms), never on
    blips chosen by the solver; HiGHS simplex, HiGHS IPX, Clarabel and
    cvxpy return the same profile (tested).  ``objective_value`` stays 0.
    Well above the minimum horizon ``s*`` can fall to its floor ``fs /
    umax`` (``u(1) >= fs``); the profile is then no longer unique.
    """

    params: Parameters
    theta_f: float  # no default: the move is the user's (Table I's is theta_f = 1, umax = 3.8e-3)
    umax: float
    umin: float = 0.0
    robust: tuple[str, ...] = ()
    velocity_constraint: bool = True
    eps: float = DEFAULT_EPS
    objective: str = "feasibility"
    intersample_step: float = DEFAULT_INTERSAMPLE_STEP
    friction_range: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.params, Parameters):
            raise ValueError(f"params must be a Parameters object, got {type(self.params).__name__}")
        for name in ("theta_f", "umax", "umin", "eps", "intersample_step", "friction_range"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        if self.umax <= 0:
            raise ValueError(f"umax must be positive (N·m), got {self.umax!r}")
        if self.umin >= self.umax:
            raise ValueError(f"umin must be below umax: umin = {self.umin!r} >= umax = {self.umax!r} N·m")
        if self.eps < 0:
            raise ValueError(f"eps must be non-negative (rad/s), got {self.eps!r}")
        if self.intersample_step < 0:
            raise ValueError(
                f"intersample_step must be non-negative (s; 0 = off), got {self.intersample_step!r}"
            )
        if not (0 <= self.friction_range < 0.9):
            raise ValueError(
                f"friction_range must lie in [0, 0.9) (relative half-width), got {self.friction_range!r}"
            )
        if self.friction_range and not self.velocity_constraint:
            raise ValueError("friction_range needs the velocity constraint (it is a margin on omega1 >= eps)")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        robust = (self.robust,) if isinstance(self.robust, str) else tuple(self.robust)
        object.__setattr__(self, "robust", robust)
        sensitivity_system(self.params, robust)  # validates the names

    @property
    def nstates(self) -> int:
        """Number of states of the design model (4 per block)."""
        return 4 * (1 + len(self.robust))

    @property
    def fs_first(self) -> float:
        """Lower bound on ``u(1)`` (N·m): ``fs (1 + friction_range)`` with the velocity constraint."""
        if not self.velocity_constraint:
            return self.umin
        return max(self.umin, self.params.fs * (1 + self.friction_range))

    def target(self) -> np.ndarray:
        """Terminal physical state ``[theta_f, theta_f, 0, 0]``, rad and rad/s."""
        return np.array([self.theta_f, self.theta_f, 0.0, 0.0])

    def state_names(self) -> list[str]:
        return state_names(self.robust)

    def replace(self, **changes) -> DesignProblem:
        import dataclasses

        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class SubGrid:
    """omega1 at the sub-grid points inside one held sample (exact ZOH flow).

    ``omega1(t_j + tau[i]) = phi[i] @ x_j + gam[i] * (u_j - fc)`` for the
    physical state ``x_j`` (rad, rad/s) at the start of sample ``j`` and its
    torque ``u_j`` (N·m); ``tau`` in s, interior points only.
    """

    tau: np.ndarray
    phi: np.ndarray  # (m, 4)
    gam: np.ndarray  # (m,)
    dphi: np.ndarray  # d(phi)/dT at a fixed number of points, 1/s
    dgam: np.ndarray  # d(gam)/dT


def sub_grid(problem: DesignProblem, T: float) -> SubGrid:
    """The between-samples velocity sub-grid of ``problem`` for step ``T`` (s); empty when off.

    Cached per plant, spacing and step (a search asks for it several times per LP).
    """
    h = problem.intersample_step
    if h <= 0 or not problem.velocity_constraint:
        return _sub_grid(problem.params, 0, float(T))
    limits.check_sub_grid(h, T, T / h)  # before anything is allocated
    return _sub_grid(problem.params, max(1, math.ceil(T / h - 1e-9)) - 1, float(T))


def _frozen(*arrays):
    for a in arrays:
        a.setflags(write=False)
    return arrays


@lru_cache(maxsize=128)
def _sub_grid(params: Parameters, m: int, T: float) -> SubGrid:
    tau = np.arange(1, m + 1) * (T / (m + 1))
    A, B = state_space(params)
    phi, dphi = np.empty((m, 4)), np.empty((m, 4))
    gam, dgam = np.empty(m), np.empty(m)
    for i, t in enumerate(tau):
        Ad, Bd = zoh(A, B, float(t))
        phi[i], gam[i] = Ad[2], Bd[2, 0]
        # tau = i T / (m + 1): d/dT expm(A tau) = (tau / T) A expm(A tau)
        dphi[i], dgam[i] = (t / T) * (A @ Ad)[2], (t / T) * (Ad @ B)[2, 0]
    return SubGrid(*_frozen(tau, phi, gam, dphi, dgam))


def friction_response(params: Parameters, N: int, T: float) -> np.ndarray:
    """States at samples 1..N+1 under a unit constant torque from rest, shape (N+1, 4); rad/(N·m), rad/(s·N·m).

    A friction ``fc + d`` on a sliding inertia 1 moves every state by ``-d``
    times this, whatever the input (see :class:`DesignProblem`, *Friction band*).
    Cached (read-only array).
    """
    return _friction_response(params, int(N), float(T))


@lru_cache(maxsize=16)  # (N+1, 4) doubles each: bounded by MAX_DESIGN_SAMPLES
def _friction_response(params: Parameters, N: int, T: float) -> np.ndarray:
    A, B = state_space(params)
    Ad, Bd = zoh(A, B, T)
    G = np.zeros((N + 1, 4))
    b = Bd[:, 0]
    for j in range(N):
        G[j + 1] = Ad @ G[j] + b
    return _frozen(G)[0]


def landing_samples(problem: DesignProblem, N: int) -> int:
    """Samples at the end of the move without the friction margin: ``ceil(friction_range N)``.

    The margin holds on ``[0, (N - landing) T]``, that instant included.
    """
    return math.ceil(problem.friction_range * N - 1e-9) if problem.friction_range else 0


def velocity_floors(problem: DesignProblem, N: int, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Floors of omega1 (rad/s) at samples 2..N, shape (N-1,), and inside them on the sub-grid, (N-1, m).

    ``eps`` everywhere (0 inside the last sample, where omega1 reaches 0 at
    ``tf``), plus the friction band's margin ``delta fc |G_omega1|`` outside
    the landing window (:class:`DesignProblem`, *Friction band*).
    """
    g = sub_grid(problem, T)
    at = np.full(N - 1, problem.eps)
    inside = np.full((N - 1, g.tau.size), problem.eps)
    if N > 1:
        inside[-1] = 0.0
    d = problem.friction_range * problem.params.fc
    if d > 0 and N > 1:
        G = friction_response(problem.params, N, T)[1:N]  # x(2..N) per unit torque
        j = np.arange(2, N + 1)
        last = N - landing_samples(problem, N)  # the margin holds on [0, last*T]
        at += np.where(j <= last + 1, d * np.abs(G[:, 2]), 0.0)
        if g.tau.size:
            resp = G @ g.phi.T + g.gam[None, :]  # omega1 inside sample j per unit torque
            inside += np.where((j <= last)[:, None], d * np.abs(resp), 0.0)
    return at, inside


def friction_error_bound(problem: DesignProblem, N: int, T: float) -> float:
    """Final angle error of inertia 1 at the band's edge, rad: ``delta fc |G_theta1(tf)|``.

    The same for every input of ``N`` samples of ``T`` (s): the part of the
    friction scatter no open-loop design removes (0 without a band).
    """
    if not problem.friction_range:
        return 0.0
    G = friction_response(problem.params, N, T)
    return float(problem.friction_range * problem.params.fc * abs(G[-1, 0]))


def simulate_discrete(problem: DesignProblem, T: float, u: np.ndarray) -> np.ndarray:
    """States at the samples, shape (N+1, n), of the design model from rest.

    A plain recursion ``x(j+1) = Ad x(j) + Bd (u(j) - fc)``, independent of
    any LP matrix; used to re-check designs.
    """
    Ad, Bd = discrete_system(problem, T)
    u = np.asarray(u, dtype=float)
    x = np.zeros((len(u) + 1, Ad.shape[0]))
    b = Bd[:, 0]
    fc = problem.params.fc
    for j, uj in enumerate(u):
        x[j + 1] = Ad @ x[j] + b * (uj - fc)
    return x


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


def check_horizon(N, T) -> tuple[int, float]:
    """``(N, T)`` validated: a positive whole number of samples and a positive step, s."""
    if isinstance(N, bool) or int(N) != N or N < 1:
        raise ValueError(f"N must be a positive integer number of samples, got {N!r}")
    T = float(T)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"T must be a positive step in seconds, got {T!r}")
    return int(N), T


def _scales(problem: DesignProblem, N: int, T: float) -> np.ndarray:
    """Natural size of each state (rad, rad/s; divided by p for d/dp blocks)."""
    theta = abs(problem.theta_f) or 1.0
    omega = theta / (N * T)
    base = np.array([theta, theta, omega, omega])
    blocks = [base] + [base / getattr(problem.params, p) for p in problem.robust]
    return np.concatenate(blocks)


# -- fast path -----------------------------------------------------------------
@dataclass(frozen=True)
class _Coordinates:
    """LP coordinates: scaled states ``z = S^-1 x`` restricted to the reachable subspace.

    ``z = Q xi`` with ``Q = [[I4, 0], [M, K]]``: the first four LP states are
    the physical (scaled) states, the rest parametrise the sensitivity states
    that can actually be excited.  Sensitivity identities such as
    ``J1*theta1s + J2*theta2s = 0`` (paper eq. 14) are then built in, and the
    LP carries no redundant terminal rows.
    """

    S: np.ndarray  # (n,) state scales
    Q: np.ndarray  # (n, r)
    Ad: np.ndarray  # (r, r) reduced scaled dynamics
    Bu: np.ndarray  # (r,) per unit of v = u/umax
    bias: np.ndarray  # (r,) constant term (-fc)
    target: np.ndarray  # (4,) terminal physical states (scaled)
    vib: np.ndarray  # (2m, r) rows that must vanish at N+1: vibration sensitivities
    dAd: np.ndarray  # d(Ad)/dT, 1/s
    dBu: np.ndarray  # d(Bu)/dT
    dbias: np.ndarray  # d(bias)/dT


def _continuous(problem: DesignProblem):
    if problem.robust:
        return sensitivity_system(problem.params, problem.robust)
    return state_space(problem.params)


def discrete_system(problem: DesignProblem, T: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH matrices of the (augmented) design model for step ``T`` (s); cached, read-only."""
    return _discrete(problem.params, problem.robust, float(T))


@lru_cache(maxsize=128)
def _discrete(params: Parameters, robust: tuple, T: float):
    Ac, Bc = sensitivity_system(params, robust) if robust else state_space(params)
    return _frozen(*zoh(Ac, Bc, T))


def _coordinates(problem: DesignProblem, N: int, T: float) -> _Coordinates:
    Ac, Bc = _continuous(problem)
    Ad, Bd = discrete_system(problem, T)
    S = _scales(problem, N, T)
    n = Ad.shape[0]
    As = Ad * (S[None, :] / S[:, None])  # S^-1 Ad S
    bs = Bd[:, 0] / S
    if n == 4:
        Q = np.eye(4)
    else:
        # reachable subspace from the Krylov sequence over the horizon
        cols = np.empty((n, N))
        col = bs.copy()
        for j in range(N):
            cols[:, j] = col
            col = As @ col
        U, sv, _ = np.linalg.svd(cols, full_matrices=False)
        r = int(np.sum(sv > sv[0] * 1e-9))
        U = U[:, :r]
        top = U[:4]
        _, st, vt = np.linalg.svd(top)
        null = vt[4:].T  # (r, r-4): top @ null == 0
        G = np.hstack([np.linalg.pinv(top), null])
        Q = U @ G
        Q[:4] = np.hstack([np.eye(4), np.zeros((4, r - 4))])
    Qp = np.linalg.pinv(Q)
    zt = problem.target() / S[:4]
    # vibration sensitivities d(theta1-theta2)/dp and d(omega1-omega2)/dp, per block
    m = len(problem.robust)
    vib = np.zeros((2 * m, n))
    for i in range(m):
        b = 4 * (i + 1)
        vib[2 * i, [b, b + 1]] = 1.0, -1.0
        vib[2 * i + 1, [b + 2, b + 3]] = 1.0, -1.0
    # d/dT expm([[A, B], [0, 0]] T): dAd = A Ad, dBd = Ad B
    dAs = (Ac @ Ad) * (S[None, :] / S[:, None])
    dbs = (Ad @ Bc)[:, 0] / S
    return _Coordinates(
        S=S,
        Q=Q,
        Ad=Qp @ As @ Q,
        Bu=Qp @ bs * problem.umax,
        bias=-(Qp @ bs) * problem.params.fc,
        target=zt,
        vib=vib @ Q,
        dAd=Qp @ dAs @ Q,
        dBu=Qp @ dbs * problem.umax,
        dbias=-(Qp @ dbs) * problem.params.fc,
    )


def _banded(co: _Coordinates, N: int):
    """Equality rows of the scaled dynamics, variables ``[v1, xi2, v2, xi3, ..., vN, xiN+1]``."""
    As, Bs = co.Ad, co.Bu
    n = As.shape[0]
    w = n + 1
    base = np.arange(N) * w
    rows_I = np.arange(N * n)
    cols_I = (base[:, None] + 1 + np.arange(n)).ravel()
    cols_B = np.repeat(base, n)
    vals_B = np.tile(-Bs, N)
    # -As xi(j) in row block j for j = 2..N; xi(j) lives in block j-2
    rr, cc = np.nonzero(np.abs(As) > 1e-15 * np.abs(As).max())
    blk = np.arange(1, N)
    rows_A = (blk[:, None] * n + rr[None, :]).ravel()
    cols_A = ((blk - 1)[:, None] * w + 1 + cc[None, :]).ravel()
    vals_A = np.tile(-As[rr, cc], N - 1)
    rows = np.concatenate([rows_I, rows_I, rows_A])
    cols = np.concatenate([cols_I, cols_B, cols_A])
    vals = np.concatenate([np.ones(N * n), vals_B, vals_A])
    A_eq = sp.csr_array((vals, (rows, cols)), shape=(N * n, N * w))
    b_eq = np.tile(co.bias, N)
    return A_eq, b_eq


def _bounds(problem: DesignProblem, co: _Coordinates, N: int, at_floor: np.ndarray):
    """Variable bounds; ``at_floor`` (rad/s) is the omega1 floor at samples 2..N (:func:`velocity_floors`)."""
    r = co.Ad.shape[0]
    w = r + 1
    lo = np.full(N * w, -np.inf)
    hi = np.full(N * w, np.inf)
    v = np.arange(N) * w
    lo[v] = problem.umin / problem.umax
    hi[v] = 1.0
    lo[v[0]] = problem.fs_first / problem.umax
    if problem.velocity_constraint and N > 1:
        om = v[:-1] + 1 + 2  # omega1 of xi(2..N)
        lo[om] = at_floor / co.S[2]
    term = v[-1] + 1 + np.arange(4)
    lo[term] = hi[term] = co.target
    return lo, hi


def _intersample_rows(
    problem: DesignProblem, co: _Coordinates, N: int, T: float, ncols: int, floor: np.ndarray
):
    """``A_ub z <= b_ub`` rows for omega1 >= floor at the sub-grid of samples 2..N, or None.

    ``floor`` (rad/s, shape (N-1, m)) is :func:`velocity_floors`' second part.

    Sample ``j`` starts from ``xi(j)`` (block ``j-2``) under ``v_j`` (block ``j-1``);
    rows are scaled by the velocity scale.
    """
    g = sub_grid(problem, T)
    m = g.tau.size
    if m == 0 or N < 2:
        return None, None
    r = co.Ad.shape[0]
    w = r + 1
    S, umax, fc = co.S, problem.umax, problem.params.fc
    j = np.arange(2, N + 1)  # samples with a free starting state
    rows, cols, vals, rhs = [], [], [], []
    nrow = 0
    for i in range(m):
        row = nrow + np.arange(j.size)
        for c in range(4):  # -phi . S z_j
            rows.append(row)
            cols.append((j - 2) * w + 1 + c)
            vals.append(np.full(j.size, -g.phi[i, c] * S[c] / S[2]))
        rows.append(row)  # -gam * umax * v_j
        cols.append((j - 1) * w)
        vals.append(np.full(j.size, -g.gam[i] * umax / S[2]))
        rhs.append((-floor[:, i] - g.gam[i] * fc) / S[2])
        nrow += j.size
    A = sp.csr_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nrow, ncols)
    )
    return A, np.concatenate(rhs)


def _terminal_rows(co: _Coordinates, N: int, ncols: int):
    """Rows ``vib @ xi(N+1) = 0`` (robust designs), or None."""
    if co.vib.shape[0] == 0:
        return None
    r = co.Ad.shape[0]
    start = (N - 1) * (r + 1) + 1
    rows = sp.lil_array((co.vib.shape[0], ncols))
    rows[:, start : start + r] = co.vib
    return rows.tocsr()


def _aux(problem: DesignProblem, N: int, r: int, S: np.ndarray, T: float):
    """Auxiliary variables, costs and inequality rows of the objective.

    Returns ``(c_main, c_aux, A_ub, aux_hi, unit)``; the inequality rows are
    ``A_ub @ [main, aux] <= 0`` and the objective in physical units is
    ``unit * (c . vars)``.
    """
    w = r + 1
    nmain = N * w
    v = np.arange(N) * w
    c_main = np.zeros(nmain)
    obj = problem.objective
    none = np.zeros(0)
    if obj in ("feasibility", "peak-torque"):
        # v_j - s <= 0, j = 1..N: least peak torque s (the canonical tie-break of "feasibility")
        s = np.full(N, nmain)
        A = _pm_rows([v], s, nmain + 1)[:N]
        return c_main, np.ones(1), A, np.full(1, np.inf), (problem.umax if obj == "peak-torque" else 0.0)
    if obj == "fuel":
        unit = problem.umax * T  # N·m·s per scaled unit
        if problem.umin >= 0:
            c_main[v] = 1.0
            return c_main, none, None, none, unit
        # +-v_j - a_j <= 0
        aux = nmain + np.arange(N)
        A = _pm_rows([v], aux, nmain + N)
        return c_main, np.ones(N), A, np.full(N, np.inf), unit
    if obj == "peak-spring":
        # +-(theta1 - theta2)(j) - s <= 0, j = 2..N+1 (scaled by the angle scale)
        s = np.full(N, nmain)
        A = _pm_rows([v + 1, v + 2], s, nmain + 1, signs=(1.0, -1.0))
        return c_main, np.ones(1), A, np.full(1, np.inf), problem.params.k * S[0]
    if obj == "smooth":
        # +-(v_{j+1} - v_j) - t_j <= 0 over the N+1 steps 0 -> v1 -> ... -> vN -> 0
        m = N + 1
        t = nmain + np.arange(m)
        nxt = np.concatenate([v, [-1]])  # -1: the zero before/after the profile
        prv = np.concatenate([[-1], v])
        A = _pm_rows([nxt, prv], t, nmain + m, signs=(1.0, -1.0))
        return c_main, np.ones(m), A, np.full(m, np.inf), problem.umax
    raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {obj!r}")


def _pm_rows(terms, bound, ncols, signs=(1.0,)):
    """Rows ``+-(sum_i signs[i]*x[terms[i]]) - x[bound] <= 0`` (index -1 = absent)."""
    m = len(bound)
    r = np.arange(m)
    rows, cols, vals = [], [], []
    for pm, off in ((1.0, 0), (-1.0, m)):
        for idx, sg in zip(terms, signs, strict=True):
            keep = idx >= 0
            rows.append(off + r[keep])
            cols.append(idx[keep])
            vals.append(np.full(keep.sum(), pm * sg))
        rows.append(off + r)
        cols.append(bound)
        vals.append(-np.ones(m))
    return sp.csr_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * m, ncols)
    )


@dataclass
class _LP:
    """An assembled LP ``min c.x  s.t.  A_eq x = b_eq, A_ub x <= 0, lo <= x <= hi``."""

    c: np.ndarray
    A_eq: sp.csr_array
    b_eq: np.ndarray
    A_ub: sp.csr_array | None
    b_ub: np.ndarray | None
    lo: np.ndarray
    hi: np.ndarray
    unit: float
    co: _Coordinates
    canonical: bool = False  # least peak torque: a unique optimum, any solver lands on it


def _assemble(problem: DesignProblem, N: int, T: float, reach_mode: bool) -> _LP:
    co = _coordinates(problem, N, T)
    r = co.Ad.shape[0]
    A_eq, b_eq = _banded(co, N)
    at_floor, inside_floor = velocity_floors(problem, N, T)  # once for both uses
    lo, hi = _bounds(problem, co, N, at_floor)
    nmain = A_eq.shape[1]
    vib = _terminal_rows(co, N, nmain)
    if vib is not None:
        A_eq = sp.vstack([A_eq, vib], format="csr")
        b_eq = np.concatenate([b_eq, np.zeros(vib.shape[0])])
    sub_A, sub_b = _intersample_rows(problem, co, N, T, nmain, inside_floor)
    if reach_mode:
        term = (N - 1) * (r + 1) + 1
        lo[term : term + 2] = -np.inf
        hi[term : term + 2] = np.inf
        # theta1(N+1) = theta2(N+1) = d (scaled like theta); maximise d along theta_f
        extra = sp.csr_array(
            ([1.0, -1.0, 1.0, -1.0], ([0, 0, 1, 1], [term, nmain, term + 1, nmain])),
            shape=(2, nmain + 1),
        )
        A_eq = sp.vstack([sp.hstack([A_eq, sp.csr_array((A_eq.shape[0], 1))]), extra], format="csr")
        b_eq = np.concatenate([b_eq, [0.0, 0.0]])
        c = np.zeros(nmain + 1)
        c[-1] = -1.0 if problem.theta_f >= 0 else 1.0
        lo = np.append(lo, -np.inf)
        hi = np.append(hi, np.inf)
        if sub_A is not None:
            sub_A = sp.hstack([sub_A, sp.csr_array((sub_A.shape[0], 1))], format="csr")
        return _LP(c, A_eq, b_eq, sub_A, sub_b, lo, hi, co.S[0], co)
    c_main, c_aux, A_ub, aux_hi, unit = _aux(problem, N, r, co.S, T)
    naux = c_aux.size
    b_ub = None if A_ub is None else np.zeros(A_ub.shape[0])
    if naux:
        A_eq = sp.hstack([A_eq, sp.csr_array((A_eq.shape[0], naux))], format="csr")
        lo = np.concatenate([lo, np.zeros(naux)])
        hi = np.concatenate([hi, aux_hi])
    if sub_A is not None:
        if naux:
            sub_A = sp.hstack([sub_A, sp.csr_array((sub_A.shape[0], naux))], format="csr")
        A_ub = sub_A if A_ub is None else sp.vstack([A_ub, sub_A], format="csr")
        b_ub = sub_b if b_ub is None else np.concatenate([b_ub, sub_b])
    canonical = problem.objective in ("feasibility", "peak-torque")
    return _LP(np.concatenate([c_main, c_aux]), A_eq, b_eq, A_ub, b_ub, lo, hi, unit, co, canonical)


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


def _run(lp_: _LP, engine: str, reach_mode: bool):
    engine = _engine(engine, lp_, reach_mode)
    if engine == "clarabel":
        return engine, *_run_clarabel(lp_)
    return engine, *_run_highs(lp_, engine)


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
    if grid.tau.size and N > 1 and ub.size:
        x = xi[1:, :4] * co.S[:4]  # physical x(2..N)
        du = v[1:] * problem.umax - problem.params.fc
        g_ub = (x @ grid.dphi.T + np.outer(du, grid.dgam)).T / co.S[2]  # (m, N-1), rows in order
        out += float(ub[-g_ub.size :] @ g_ub.ravel())
    return out


def _solve_fast(problem: DesignProblem, N: int, T: float, kind: str, engine: str) -> LPResult:
    t0 = time.perf_counter()
    reach_mode = kind == "reach"
    if kind == "peak":
        lp_ = _assemble(problem.replace(objective="peak-torque"), N, T, False)
        lp_.hi[np.arange(N) * (lp_.co.Ad.shape[0] + 1)] = np.inf  # torque unbounded above
    else:
        lp_ = _assemble(problem, N, T, reach_mode)
    used, ok, status, sol, fun, duals = _run(lp_, engine, kind != "design")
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
    for i in range(len(problem.robust)):  # vibration sensitivities vanish at the end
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


@dataclass(frozen=True)
class Check:
    """Re-check of a design against every constraint of its LP.

    Attributes
    ----------
    violations : dict
        Worst violation of each constraint group, scaled: terminal error as a
        fraction of ``|theta_f|`` (angles) or of the velocity scale; torque
        bounds as a fraction of ``umax``; velocity as a fraction of the
        velocity scale.
    max_violation : float
        Largest of them.
    tol : float
        Tolerance the design must meet.
    x : ndarray
        Predicted states at the samples (discrete recursion), shape (N+1, n).
    """

    violations: dict
    max_violation: float
    tol: float
    x: np.ndarray

    @property
    def ok(self) -> bool:
        return self.max_violation <= self.tol


def verify(problem: DesignProblem, T: float, u: np.ndarray, tol: float = CHECK_TOL) -> Check:
    """Simulate the discrete model from ``u`` and measure every constraint.

    Independent of the LP: a plain recursion, then each constraint evaluated
    in its own units and scaled as described in :class:`Check`.
    """
    u = np.asarray(u, dtype=float)
    N = len(u)
    x = simulate_discrete(problem, T, u)
    S = _scales(problem, N, T)
    err = np.abs(x[-1, :4] - problem.target()) / S[:4]
    viol = {
        "terminal_angle": float(err[:2].max()),
        "terminal_velocity": float(err[2:4].max()),
        "umax": float(max(0.0, (u - problem.umax).max()) / problem.umax),
        "umin": float(max(0.0, (problem.umin - u).max()) / problem.umax),
        "u1>=fs": float(max(0.0, problem.fs_first - u[0]) / problem.umax),
    }
    for i, p in enumerate(problem.robust):
        b = 4 * (i + 1)
        dth = abs(x[-1, b] - x[-1, b + 1]) / S[b]
        dom = abs(x[-1, b + 2] - x[-1, b + 3]) / S[b + 2]
        viol[f"terminal_vibration_sensitivity_{p}"] = float(max(dth, dom))
    if problem.velocity_constraint and N > 1:
        at, floor = velocity_floors(problem, N, T)
        viol["omega1>=eps"] = float(max(0.0, (at - x[1:N, 2]).max()) / S[2])
        g = sub_grid(problem, T)
        if g.tau.size:
            inside = x[1:N, :4] @ g.phi.T + np.outer(u[1:N] - problem.params.fc, g.gam)
            short = floor - inside
            viol["omega1>=eps between samples"] = float(max(0.0, short.max()) / S[2])
    return Check(viol, max(viol.values()), tol, x)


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
    for i in range(len(problem.robust)):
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
