"""An LP answer brought within the acceptance by a correction of its samples, or refused.

An LP solver meets its rows to a tolerance relative to the LP's scales. Over thousands of
samples, or where the velocity scale is large (theta_f = 1e4 rad over 67 s: 150 rad/s), the
states the plain recursion gives from the solver's torques can miss what the LP's own states
meet by more than the physical acceptance of :mod:`~twomass.design.lp.checks` (1e-5 rad at the
target, 1e-5 rad/s of the floor): the dynamics rows' small residuals add up over the samples.

The repair measures what the recursion says the profile misses. It then moves the samples (all
of them, up to :data:`CANDIDATES`) by the least change (sum of ``abs(du)``, N·m) that zeroes the
terminal errors (the robust sensitivities too) within the torque bounds, keeping omega1 on every
floor it passes near, at the samples and between them. That change is a small LP in the
correction alone (HiGHS dual simplex; its rows are the exact responses of the recursion, scaled by
the tolerances), so its own tolerance applies to the error, not to the move. It takes a few rounds,
each re-measured. Examples:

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

import numpy as np

from twomass.design.lp.checks import TORQUE_TOL, Check, sensitivity_groups, verify
from twomass.design.lp.problem import DesignProblem, discrete_system, sub_grid, velocity_floors

__all__ = ["repair", "accept", "REPAIR_ROUNDS", "REFUSED"]

#: How the status of an LP answer refused by the acceptance begins.
REFUSED = "the LP's answer misses the acceptance"

#: Rounds of correction, each measured again by the plain recursion.
REPAIR_ROUNDS = 4
#: Samples the correction may move: all of them up to this many (each round's rows then take
#: 8 bytes per sample and near floor: 160 MB at 1 000 such floors).
CANDIDATES = 20_000
#: Between the samples, only the floors omega1 passes within this of (rad/s) are rows of the repair.
NEAR_FLOOR = 0.5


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


def _floor_rows(problem: DesignProblem, T: float, u, check: Check, H: np.ndarray, free: np.ndarray):
    """The velocity floors omega1 passes within :data:`NEAR_FLOOR` of, as rows ``G du >= need`` over
    the free samples (rad/s per N·m, and what each floor lacks: negative where omega1 is above it),
    at the samples 1..N-1 and between them. A floor further off is out of the correction's reach
    this round; if a round brings omega1 near it, the next round has its row."""
    N = len(u)
    if not problem.velocity_constraint or N < 2:
        return np.zeros((0, free.size)), np.zeros(0)
    x = check.x
    at, inside = velocity_floors(problem, N, T)
    ns = np.flatnonzero(x[1:N, 2] - at < NEAR_FLOOR)  # row ns is sample ns + 1
    lag = ns[:, None] - free[None, :]  # periods from each free sample to the row's state
    rows = [np.where(lag >= 0, H[np.clip(lag, 0, None), 2], 0.0)]
    need = [at[ns] - x[ns + 1, 2]]
    g = sub_grid(problem, T)
    if g.tau.size:
        omega = x[1:N, :4] @ g.phi.T + np.outer(u[1:N] - problem.params.fc, g.gam)  # (N-1, m)
        ni, nt = np.nonzero(omega - inside < NEAR_FLOOR)
        lag = ni[:, None] - free[None, :]
        resp = np.einsum("rfk,rk->rf", H[np.clip(lag, 0, None), :4], g.phi[nt])
        resp = np.where(lag >= 0, resp, 0.0) + (lag == -1) * g.gam[nt][:, None]  # its own sample's torque
        rows.append(resp)
        need.append(inside[ni, nt] - omega[ni, nt])
    return np.vstack(rows), np.concatenate(need)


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
        G_eq, e_eq = _terminal_rows(problem, check, H, free)
        G_floor, need = _floor_rows(problem, T, u, check, H, free)
        step = _correction(problem, lo[free] - u[free], hi[free] - u[free], G_eq, e_eq, G_floor, need)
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
