"""What a move must achieve (:class:`DesignProblem`), its horizon, its sub-grid between samples and
its friction margins: everything the LP is built from, in physical units."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from twomass.core import limits
from twomass.plant.model import (
    Parameters,
    sensitivity_blocks,
    sensitivity_system,
    state_names,
    state_space,
    zoh,
)

__all__ = [
    "OBJECTIVES",
    "DesignProblem",
    "SubGrid",
    "sub_grid",
    "friction_response",
    "landing_samples",
    "velocity_floors",
    "friction_error_bound",
    "simulate_discrete",
    "check_horizon",
    "discrete_system",
    "DEFAULT_EPS",
    "DEFAULT_INTERSAMPLE_STEP",
]


#: Objectives of the design LP; every one is still an LP.
OBJECTIVES = ("feasibility", "fuel", "peak-spring", "smooth", "peak-torque")


#: Default numerical zero for the velocity constraint, rad/s.
DEFAULT_EPS = 1e-3


#: Default spacing of the between-samples velocity sub-grid, s.
DEFAULT_INTERSAMPLE_STEP = 5e-4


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
    robust_order : int, optional
        1 (default: the paper's first-order sensitivities) or 2: the second-order vibration
        sensitivities ``d²(theta1-theta2)/dp²`` and ``d²(omega1-omega2)/dp²`` end at zero too, so
        the residual vibration grows as the cube of the error in p instead of its square (the LP's
        analogue of a ZVD shaper).  Needs ``robust``.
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
    spring_torque_max : float, optional
        Cap on the torsional spring torque ``|k (theta1 - theta2)|``, N·m, at
        every sample (default None: no cap).  The shaft's limit, or "no more
        than the last design put on it" (the loop's redesign); the minimum
        time grows where the cap binds.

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
    robust_order: int = 1
    velocity_constraint: bool = True
    eps: float = DEFAULT_EPS
    objective: str = "feasibility"
    intersample_step: float = DEFAULT_INTERSAMPLE_STEP
    friction_range: float = 0.0
    spring_torque_max: float | None = None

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
        if self.spring_torque_max is not None:
            cap = self.spring_torque_max
            if (
                isinstance(cap, bool)
                or not isinstance(cap, int | float)
                or not (math.isfinite(cap) and cap > 0)
            ):
                raise ValueError(f"spring_torque_max must be a positive torque (N·m) or None, got {cap!r}")
            object.__setattr__(self, "spring_torque_max", float(cap))
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        robust = (self.robust,) if isinstance(self.robust, str) else tuple(self.robust)
        object.__setattr__(self, "robust", robust)
        sensitivity_system(self.params, robust)  # validates the names
        if isinstance(self.robust_order, bool) or self.robust_order not in (1, 2):
            raise ValueError(f"robust_order must be 1 or 2, got {self.robust_order!r}")
        if self.robust_order == 2 and not robust:
            raise ValueError("robust_order 2 needs robust parameters (robust=('k',), ...)")

    @property
    def blocks(self) -> list[tuple[str, int]]:
        """Sensitivity blocks ``(p, order)`` of the design model, in state order (block ``i``,
        1-based, holds states ``4 i .. 4 i + 3``)."""
        return sensitivity_blocks(self.robust, self.robust_order)

    @property
    def nstates(self) -> int:
        """Number of states of the design model (4 per block)."""
        return 4 * (1 + len(self.blocks))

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
        return state_names(self.robust, self.robust_order)

    def replace(self, **changes) -> DesignProblem:
        """A copy with ``changes``; ``robust=()`` alone also drops the robust order to 1."""
        import dataclasses

        if "robust" in changes and not changes["robust"]:
            changes.setdefault("robust_order", 1)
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


def check_horizon(N, T) -> tuple[int, float]:
    """``(N, T)`` validated: a positive whole number of samples and a positive step, s."""
    if isinstance(N, bool) or int(N) != N or N < 1:
        raise ValueError(f"N must be a positive integer number of samples, got {N!r}")
    return int(N), limits.check_step(T)


def _continuous(problem: DesignProblem):
    if problem.robust:
        return sensitivity_system(problem.params, problem.robust, problem.robust_order)
    return state_space(problem.params)


def discrete_system(problem: DesignProblem, T: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH matrices of the (augmented) design model for step ``T`` (s); cached, read-only."""
    return _discrete(problem.params, problem.robust, problem.robust_order, float(T))


@lru_cache(maxsize=128)
def _discrete(params: Parameters, robust: tuple, order: int, T: float):
    Ac, Bc = sensitivity_system(params, robust, order) if robust else state_space(params)
    return _frozen(*zoh(Ac, Bc, T))
