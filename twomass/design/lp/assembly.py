"""The LP of one horizon assembled: states kept as variables (a banded matrix, O(N) non-zeros),
scaled inputs and states, the velocity floors between samples, the terminal rows, the objectives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from twomass.design.lp.problem import (
    OBJECTIVES,
    DesignProblem,
    _continuous,
    discrete_system,
    sub_grid,
    velocity_floors,
)

__all__ = []


def _scales(problem: DesignProblem, N: int, T: float) -> np.ndarray:
    """Natural size of each state (rad, rad/s; divided by p for d/dp blocks)."""
    theta = abs(problem.theta_f) or 1.0
    omega = theta / (N * T)
    base = np.array([theta, theta, omega, omega])
    blocks = [base] + [base / getattr(problem.params, p) ** q for p, q in problem.blocks]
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
    m = len(problem.blocks)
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
    w = co.Ad.shape[0] + 1
    S, umax, fc = co.S, problem.umax, problem.params.fc
    # row (i, j) for sub-point i and sample j = 2..N: -phi_i . S z_j - gam_i umax v_j, in columns
    # 1..4 of block j-2 (z_j) and column 0 of block j-1 (v_j), which come in that order: the CSR
    # arrays are written directly (five entries a row), without a coordinate list to sort
    nrow = m * (N - 1)
    start = (np.arange(N - 1) * w)[None, :, None]  # block j-2
    cols = np.broadcast_to(start + np.array([1, 2, 3, 4, w])[None, None, :], (m, N - 1, 5))
    coef = np.hstack([-g.phi[:, :4] * S[:4] / S[2], -g.gam[:, None] * umax / S[2]])  # (m, 5)
    vals = np.broadcast_to(coef[:, None, :], (m, N - 1, 5))
    index = np.int32 if ncols < np.iinfo(np.int32).max else np.int64
    A = sp.csr_array(
        (vals.ravel(), cols.astype(index).ravel(), np.arange(0, 5 * nrow + 1, 5, dtype=index)),
        shape=(nrow, ncols),
    )
    rhs = ((-floor - np.outer(fc * np.ones(N - 1), g.gam)) / S[2]).T.ravel()  # sub-point by sub-point
    return A, rhs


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


def _spring_cap_rows(problem: DesignProblem, co: _Coordinates, N: int, nmain: int):
    """Rows ``+-(theta1 - theta2)(j) <= cap / (k S_theta)``, j = 2..N (scaled states; the rest at
    N+1 has no deflection): the spring torque cap at the samples.  ``(None, None)`` without one."""
    cap = problem.spring_torque_max
    if cap is None or N < 2:
        return None, None
    w = co.Ad.shape[0] + 1
    blocks = np.arange(N - 1) * w  # block j-2 holds xi(j), j = 2..N
    m = N - 1
    rows = np.concatenate([np.arange(m), np.arange(m), m + np.arange(m), m + np.arange(m)])
    cols = np.concatenate([blocks + 1, blocks + 2, blocks + 1, blocks + 2])
    vals = np.concatenate([np.ones(m), -np.ones(m), -np.ones(m), np.ones(m)])
    A = sp.csr_array((vals, (rows, cols)), shape=(2 * m, nmain))
    return A, np.full(2 * m, cap / (problem.params.k * co.S[0]))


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
    #: rows ``start:stop`` of ``A_ub`` are the between-samples floors, sub-point by sub-point, each
    #: over the samples 2..N (``stop - start`` a multiple of N - 1); (0, 0): none
    sub_rows: tuple = (0, 0)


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
    n_sub = 0 if sub_A is None else sub_A.shape[0]
    cap_A, cap_b = _spring_cap_rows(problem, co, N, nmain)
    if cap_A is not None:
        sub_A = cap_A if sub_A is None else sp.vstack([sub_A, cap_A], format="csr")
        sub_b = cap_b if sub_b is None else np.concatenate([sub_b, cap_b])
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
        return _LP(c, A_eq, b_eq, sub_A, sub_b, lo, hi, co.S[0], co, sub_rows=(0, n_sub))
    c_main, c_aux, A_ub, aux_hi, unit = _aux(problem, N, r, co.S, T)
    naux = c_aux.size
    b_ub = None if A_ub is None else np.zeros(A_ub.shape[0])
    if naux:
        A_eq = sp.hstack([A_eq, sp.csr_array((A_eq.shape[0], naux))], format="csr")
        lo = np.concatenate([lo, np.zeros(naux)])
        hi = np.concatenate([hi, aux_hi])
    first = 0 if A_ub is None else A_ub.shape[0]
    if sub_A is not None:
        if naux:
            sub_A = sp.hstack([sub_A, sp.csr_array((sub_A.shape[0], naux))], format="csr")
        A_ub = sub_A if A_ub is None else sp.vstack([A_ub, sub_A], format="csr")
        b_ub = sub_b if b_ub is None else np.concatenate([b_ub, sub_b])
    canonical = problem.objective in ("feasibility", "peak-torque")
    return _LP(np.concatenate([c_main, c_aux]), A_eq, b_eq, A_ub, b_ub, lo, hi, unit, co, canonical,
               sub_rows=(first, first + n_sub))
