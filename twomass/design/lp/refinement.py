"""An LP answer brought within the acceptance by a correction of its samples, or refused.

An LP solver meets its rows to a tolerance relative to the LP's scales. Over thousands of
samples, or where the velocity scale is large (theta_f = 1e4 rad over 67 s: 150 rad/s), the
states the plain recursion gives from the solver's torques can miss what the LP's own states
meet by more than the physical acceptance of :mod:`~twomass.design.lp.checks` (1e-5 rad at the
target, 1e-5 rad/s of the floor): the dynamics rows' small residuals add up over the samples.

The repair measures what the recursion says the profile misses. It then moves the samples (all
of them, up to :data:`CANDIDATES`) by the least change (sum of ``abs(du)``, N·m) that zeroes the
terminal errors (the robust sensitivities too) within the torque bounds, keeping omega1 on every
floor, at the samples and between them. That change is a small LP in the correction alone (HiGHS
dual simplex; its rows are the exact responses of the recursion, scaled by the tolerances), so its
own tolerance applies to the error, not to the move. Its floor rows come in as it needs them: those
omega1 passes near, then those the correction would break, until it breaks none (Table I over
1e4 rad: 30 to 38 of its 133 000, where all those within 0.5 rad/s took 257 rows and 170 MB). It
takes a few rounds, each re-measured. Examples:

- Table I, theta_f = 1e4 rad, 10 ms: the answer at N = 6657 misses by 0.17 rad, and repaired
  meets the target to 2e-10 rad; at 6656, which an independent LP finds infeasible, the correction
  has no solution.
- The classic benchmark robust to k at 1 ms, N = 5866: its sensitivity goes from 2.8e-5 to 1e-14.

What it cannot bring within the acceptance stays refused. :func:`accept` then counts that
horizon infeasible, the search goes on to a longer horizon, and the certificate says that the
shorter one was refused, not shown infeasible.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from twomass.design.lp.checks import TORQUE_TOL, Check, sensitivity_groups, verify
from twomass.design.lp.problem import (
    DesignProblem,
    discrete_system,
    simulate_discrete,
    sub_grid,
    velocity_floors,
)

__all__ = ["repair", "accept", "REPAIR_ROUNDS", "REFUSED"]

#: How the status of an LP answer refused by the acceptance begins.
REFUSED = "the LP's answer misses the acceptance"

#: Rounds of correction, each measured again by the plain recursion.
REPAIR_ROUNDS = 4
#: Samples the correction may move: all of them up to this many (each round's rows then take
#: 8 bytes per sample and floor in the correction: 160 MB at 1 000 such floors).
CANDIDATES = 20_000
#: The velocity floors omega1 passes within this of (rad/s) are rows of each round's correction
#: from the start; the others come in only if the correction would push omega1 under them.
NEAR_FLOOR = 1e-2
#: Times a round's correction is solved again with the floors it would break added.
FLOOR_ROUNDS = 10
#: How far under a floor left out of the correction brings it in, as a fraction of the floor's
#: tolerance in the acceptance (:func:`~twomass.design.lp.checks.acceptance`: 1e-5 rad/s, or 1 % of
#: a smaller floor).
FLOOR_SLACK = 0.1


def _responses(problem: DesignProblem, T: float, N: int) -> np.ndarray:
    """``H[m] = Ad^m Bd``: the states ``m`` samples after a unit torque sample, shape (N, n)."""
    Ad, Bd = discrete_system(problem, T)
    H = np.empty((N, Ad.shape[0]))
    h = Bd[:, 0].copy()
    for m in range(N):
        H[m] = h
        h = Ad @ h
    return H


def _terminal_rows(problem: DesignProblem, check: Check, H: np.ndarray, free: np.ndarray):
    """Rows (per unit torque of each free sample) and errors of the terminal conditions, each
    divided by its tolerance."""
    N = H.shape[0]
    n = H.shape[1]
    tol = check.tolerances
    C, scale = [], []
    for i in range(4):  # theta1, theta2, omega1, omega2 at tf
        row = np.zeros(n)
        row[i] = 1.0
        C.append(row)
        scale.append(tol["terminal_angle"] if i < 2 else tol["terminal_velocity"])
    for b, v, angle, rate in sensitivity_groups(problem):
        for off, key in ((0, angle), (2, rate)):
            row = np.zeros(n)
            row[b + off], row[b + off + 1] = v, -v
            C.append(row)
            scale.append(tol[key])
    C, scale = np.array(C), np.array(scale)
    target = np.zeros(n)
    target[:4] = problem.target()
    G = (H[N - 1 - free] @ C.T).T / scale[:, None]
    err = C @ (check.x[-1] - target) / scale
    return G, err


@dataclass(frozen=True)
class _Floors:
    """How far omega1 stands above its floors, rad/s: at the samples 2..N (``at``, shape (N-1,))
    and at the sub-grid points between them (``inside``, shape (N-1, m)); negative under a floor."""

    at: np.ndarray
    inside: np.ndarray

    def below(self, eps: float) -> np.ndarray:
        """Which floors the margin falls under ``eps`` at (flat: the samples, then the points)."""
        return np.concatenate([self.at, self.inside.ravel()]) < eps


def _margins(problem: DesignProblem, T: float, u: np.ndarray, x: np.ndarray) -> _Floors:
    """omega1 above each of its floors (:class:`_Floors`) for torques ``u`` (N·m) and the states
    ``x`` they give at the samples (rad, rad/s)."""
    N = len(u)
    at, inside = velocity_floors(problem, N, T)
    g = sub_grid(problem, T)
    omega = x[1:N, :4] @ g.phi.T + np.outer(u[1:N] - problem.params.fc, g.gam)  # (N-1, m)
    return _Floors(x[1:N, 2] - at, omega - inside)


def _floor_rows(problem: DesignProblem, T: float, H: np.ndarray, free: np.ndarray, floors: _Floors, rows):
    """The floors ``rows`` (flat indices of :meth:`_Floors.below`) as rows ``G du >= need`` over the
    free samples: rad/s per N·m, and what each floor lacks (rad/s, negative where omega1 is above)."""
    n = floors.at.size
    at, pt = rows[rows < n], rows[rows >= n] - n
    lag = at[:, None] - free[None, :]  # periods from each free sample to the floor's state
    G = [np.where(lag >= 0, H[np.clip(lag, 0, None), 2], 0.0)]
    need = [-floors.at[at]]
    if pt.size:
        g = sub_grid(problem, T)
        ni, nt = np.divmod(pt, floors.inside.shape[1])
        lag = ni[:, None] - free[None, :]
        resp = (H[:, :4] @ g.phi.T)[np.clip(lag, 0, None), nt[:, None]]  # each point's omega1 response
        G.append(np.where(lag >= 0, resp, 0.0) + (lag == -1) * g.gam[nt][:, None])  # its own sample's torque
        need.append(-floors.inside[ni, nt])
    return np.vstack(G), np.concatenate(need)


def _step(problem: DesignProblem, T: float, u, check: Check, H: np.ndarray, free: np.ndarray, lo, hi):
    """One round's correction of the free samples (N·m), or None where there is none: the floors
    come in as the correction needs them. First those omega1 passes within :data:`NEAR_FLOOR` of;
    then, for up to :data:`FLOOR_ROUNDS`, those the correction so far would push omega1 under
    (the plain recursion of the corrected torques says which), until it pushes it under none."""
    G_eq, e_eq = _terminal_rows(problem, check, H, free)
    if not problem.velocity_constraint or len(u) < 2:
        return _correction(problem, lo, hi, G_eq, e_eq, np.zeros((0, free.size)), np.zeros(0))
    floors = _margins(problem, T, u, check.x)
    active = floors.below(NEAR_FLOOR)
    slack = FLOOR_SLACK * check.tolerances["omega1>=eps"]  # rad/s
    for _ in range(FLOOR_ROUNDS):
        G_floor, need = _floor_rows(problem, T, H, free, floors, np.flatnonzero(active))
        step = _correction(problem, lo, hi, G_eq, e_eq, G_floor, need)
        if step is None:
            return None
        trial = u.copy()
        trial[free] += step
        after = _margins(problem, T, trial, simulate_discrete(problem, T, trial)).below(-slack)
        if not (after & ~active).any():
            return step
        active |= after
    return step


def _bounds(problem: DesignProblem, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's torque bounds, N·m: ``umin..umax``, the first at fs or above."""
    lo = np.full(u.size, problem.umin)
    hi = np.full(u.size, problem.umax)
    if problem.velocity_constraint:
        lo[0] = max(lo[0], problem.fs_first)
    return lo, np.maximum(hi, lo)


def _candidates(u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The samples the correction may move: every one (the LP's bounds say which way each can go),
    or, past :data:`CANDIDATES`, that many, the furthest inside their bounds first."""
    if u.size <= CANDIDATES:
        return np.arange(u.size)
    room = np.maximum(np.minimum(u - lo, hi - u), 0.0)
    return np.sort(np.argsort(-room, kind="stable")[:CANDIDATES])


def _correction(problem: DesignProblem, lo, hi, G_eq, e_eq, G_floor, need) -> np.ndarray | None:
    """The least change (sum of ``abs(du)``, N·m) of the free samples, within ``lo..hi`` (the room each
    has, N·m), that zeroes the terminal errors (rows per tolerance) and keeps omega1 on or above
    every floor: a small LP (HiGHS dual simplex) over only the free samples; None when it has none."""
    import scipy.sparse as sp
    from scipy.optimize import linprog

    k, scale = lo.size, problem.umax  # unknowns du / umax, split into up and down parts
    up_room, down_room = np.maximum(hi, 0.0) / scale, np.maximum(-lo, 0.0) / scale
    # a part with no room (a sample on its bound, within the acceptance's 1e-6 of Umax, cannot go
    # further that way) is no column at all: at large N most samples sit on a bound
    ups, downs = np.flatnonzero(up_room > TORQUE_TOL), np.flatnonzero(down_room > TORQUE_TOL)
    if ups.size + downs.size == 0:
        return None

    def columns(G):
        return sp.csr_array(np.hstack([G[:, ups], -G[:, downs]]) * scale)

    A_ub = -columns(G_floor) if G_floor.size else None
    res = linprog(
        np.ones(ups.size + downs.size), A_ub=A_ub, b_ub=-need if G_floor.size else None,
        A_eq=columns(G_eq), b_eq=-e_eq, bounds=np.column_stack(
            [np.zeros(ups.size + downs.size), np.concatenate([up_room[ups], down_room[downs]])]),
        method="highs-ds",
    )
    if res.status != 0:
        return None
    du = np.zeros(k)
    du[ups] += res.x[: ups.size]
    du[downs] -= res.x[ups.size :]
    return du * scale


def repair(problem: DesignProblem, T: float, u) -> tuple[np.ndarray, Check, int]:
    """``(u, check, rounds)``: the profile (N·m) after at most :data:`REPAIR_ROUNDS` corrections of
    its free samples, its re-check, and the rounds taken (0: it passed as given, or it has a spring
    torque cap, which the correction does not model: such an answer stands or falls as given)."""
    u = np.array(u, dtype=float)
    check = verify(problem, T, u)
    if check.ok or problem.spring_torque_max is not None:
        return u, check, 0  # a capped spring torque has no rows here: such an answer is not moved
    lo, hi = _bounds(problem, u)
    free = _candidates(u, lo, hi)
    H = _responses(problem, T, len(u))
    rounds = 0
    while not check.ok and free.size and rounds < REPAIR_ROUNDS:
        rounds += 1
        step = _step(problem, T, u, check, H, free, lo[free] - u[free], hi[free] - u[free])
        if step is None:
            break
        u[free] = np.clip(u[free] + step, lo[free], hi[free])
        check = verify(problem, T, u)
    return u, check, rounds


def accept(problem: DesignProblem, res):
    """An LP result within the acceptance (repaired where needed, the rounds in ``extra``), or the
    same result marked infeasible with what it misses: the LP's answer is not taken on trust."""
    if not res.feasible or res.u is None:
        return res
    u, check, rounds = repair(problem, res.T, res.u)
    if check.ok:
        return dataclasses.replace(res, u=u, extra={**res.extra, "repair_rounds": rounds})
    worst = check.worst
    return dataclasses.replace(
        res,
        feasible=False,
        status=(
            f"{REFUSED} after {rounds} repair rounds: {worst} "
            f"{check.violations[worst]:.3g} against {check.tolerances[worst]:.3g}"
        ),
    )
