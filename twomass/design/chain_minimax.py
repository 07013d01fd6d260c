"""A chain's design over a range of plants: one input, every sampled chain's dynamics, the worst
residual vibration at tf minimised (the multi-model LP of :mod:`twomass.design.minimax`, for n disks).

The sampled chains (:func:`chain_range_models`): ``per_axis`` relative errors per named range —
``k`` every spring by the same fraction, ``k2`` one spring, ``J`` every disk, ``J3`` one disk —
in every combination, the nominal chain first. The LP of one horizon, on the design model's
states of every chain (banded, scaled as :func:`twomass.design.chain.solve_chain`'s):

* one torque ``0 ≤ u ≤ Umax`` for all, breaking ``fs1`` at the first sample;
* every chain keeps ``ω1 ≥ ε`` at the samples and on the sub-grid between them (so friction stays
  the known bias on each);
* the nominal chain ends at rest at θf;
* every other chain's final stretches ``|θ_i − θ_(i+1)|`` and relative velocities
  ``|ω_i − ω_(i+1)| / ω_1`` (``ω_1`` its lowest vibration frequency: the larger of the two measures
  of a mode's amplitude) are at most ``β`` (rad), and ``β`` is minimised.

A horizon is decided in two steps: its feasibility by the chain search's phase one
(:func:`twomass.design.chain._phase_one`, the least violation of the nominal chain's final state
under every chain's floors), then the least ``β`` with the nominal final state held. The answer's
torque is polished so the nominal chain ends at rest to round-off, and its ``β`` is the worst
measured on that torque by each chain's recursion, not the LP's value.

:func:`min_time_chain_minimax` grows the horizon from the nominal chain's least one until a
horizon passes (feasible, and ``β`` within the bound when one is given), then closes the bracket:
the answer passes and the horizon one sample shorter does not. Feasibility is not monotone in N for
chains, so no shorter passing horizon is excluded; the result says so.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from twomass.design.chain import (
    ChainProblem,
    _floor_rows,
    _phase_one,
    _recursion,
    _scales,
    _zoh,
    min_time_chain,
    polish,
)
from twomass.plant.chain import Chain, parameter_index

__all__ = ["ChainMinimax", "chain_range_models", "chain_minimax", "min_time_chain_minimax", "parse_chain_range"]

#: Sampled errors per named range.
PER_AXIS = 5
#: First growth step of the search, a fraction of the nominal chain's least horizon.
GROWTH = 0.02


def parse_chain_range(text: str, n: int) -> dict:
    """``"k=0.3,J3=0.1"`` → ``{"k": 0.3, "J3": 0.1}``: relative half-widths in (0, 0.9) of ``k``
    (every spring), ``k1 …``, ``J`` (every disk), ``J1 …`` of a chain of ``n`` disks
    (:func:`twomass.design.minimax.parse_range` with the chain's names).

    Raises
    ------
    ValueError
        A name the chain does not have, a value outside (0, 0.9), a name given twice.
    """
    from twomass.design.minimax import parse_range

    names = ("k", *(f"k{i}" for i in range(1, n)), "J", *(f"J{i}" for i in range(1, n + 1)))
    return parse_range(text, names, f" (a chain of {n} disks)")


def _scaled(chain: Chain, name: str, error: float) -> Chain:
    """``chain`` with ``name`` (``k``, ``J``: every spring or disk) off by the relative ``error``."""
    J, k = list(chain.J), list(chain.k)
    if name in ("k", "J"):
        values = k if name == "k" else J
        values[:] = [v * (1 + error) for v in values]
    else:
        index = parameter_index(name, chain.n)
        (k if name[0] == "k" else J)[index] *= 1 + error
    return Chain(J=tuple(J), k=tuple(k), fc=chain.fc, fs=chain.fs, c=chain.c, b=chain.b)


def chain_range_models(chain: Chain, ranges: dict, per_axis: int = PER_AXIS) -> list[tuple[dict, Chain]]:
    """The sampled chains: every combination of ``per_axis`` relative errors per range; nominal first."""
    if per_axis < 2:
        raise ValueError(f"per_axis must be at least 2, got {per_axis!r}")
    out = [({name: 0.0 for name in ranges}, chain)]
    for combo in itertools.product(*(np.linspace(-r, r, per_axis) for r in ranges.values())):
        errors = dict(zip(ranges, (float(e) for e in combo), strict=True))
        if all(abs(e) < 1e-12 for e in errors.values()):
            continue
        model = chain
        for name, e in errors.items():
            model = _scaled(model, name, e)
        out.append((errors, model))
    return out


@dataclass
class ChainMinimax:
    """A chain design for a range of chains (:func:`min_time_chain_minimax`, :func:`chain_minimax`).

    Attributes
    ----------
    problem : ChainProblem
        The nominal problem.
    ranges : dict
        Relative half-widths per range name.
    N : int or None
        Samples of the answer (None: none found).
    T : float
        Step, s.
    u : ndarray or None
        Torque per sample, N·m.
    beta : float or None
        Worst final stretch (or relative velocity over ω_1) over the sampled chains, rad, measured
        on ``u`` by each chain's recursion.
    models : list of dict
        Each sampled chain's relative errors.
    status : str
        Why there is no answer, or "feasible".
    history : list of dict
        Every horizon solved: ``N``, ``feasible``, ``beta`` (rad), ``seconds``.
    bound : float or None
        The residual bound the search met, rad.
    """

    problem: ChainProblem
    ranges: dict
    N: int | None
    T: float
    u: np.ndarray | None = None
    beta: float | None = None
    models: list = field(default_factory=list)
    status: str = "feasible"
    history: list = field(default_factory=list)
    bound: float | None = None

    @property
    def feasible(self) -> bool:
        return self.N is not None and self.u is not None

    @property
    def tf(self) -> float:
        return self.N * self.T if self.feasible else math.nan

    def certificate(self) -> str:
        if not self.feasible:
            return self.status
        below = [h for h in self.history if h["N"] == self.N - 1]
        what = "within the bound" if self.bound is not None else "feasible for every sampled chain"
        if below:
            return (f"N = {self.N} is {what} and N = {self.N - 1} is not (grown from the nominal chain's least "
                    f"horizon, the bracket closed; feasibility is not monotone in N for chains, so a shorter "
                    f"horizon that passes is not excluded)")
        return f"N = {self.N} is {what}: the nominal chain's least horizon"

    def exact(self, settle: float = 1.0) -> list[dict]:
        """Every sampled chain under ``u`` by the exact stick–slip simulation to ``tf + settle``: its
        relative ``errors``, disk 1's stops before the last sample (in it, a chain off the nominal
        lands), the last disk's residual (θn peak to peak after tf, rad: about twice a mode's
        amplitude, where ``beta`` bounds the amplitude's measures) and every disk's largest final
        error (rad)."""
        if not self.feasible:
            return []
        from twomass.plant.chain_simulate import simulate_chain

        out = []
        for errors, chain in chain_range_models(self.problem.chain, self.ranges, PER_AXIS):
            tr = simulate_chain(chain, self.u, self.T, t_end=self.tf + settle)
            m = tr.measures(self.problem.theta_f, self.tf)
            out.append({"errors": errors, "stops": tr.sticks(1, before=self.tf - self.T - 1e-9),
                        "residual": m["residual_vibration"][f"theta{chain.n}_p2p"],
                        "final_error": max(abs(v) for v in m["final_error"].values())})
        return out

    def to_json(self) -> dict:
        exact = self.exact()
        return {"feasible": self.feasible, "n_disks": self.problem.chain.n, "tf": self.tf if self.feasible else None,
                "N": self.N, "T": self.T, "theta_f": self.problem.theta_f, "umax": self.problem.umax, "robust": [],
                "robust_range": self.ranges, "residual_bound": self.bound, "beta": self.beta,
                "models": len(self.models), "certificate": self.certificate(), "lp_solves": len(self.history),
                "seconds": sum(h["seconds"] for h in self.history), "history": self.history,
                "exact": exact, "exact_worst_residual": max((e["residual"] for e in exact), default=None),
                "exact_stops": max((e["stops"] for e in exact), default=None), "plant": self.problem.chain.arrays(),
                "u": None if self.u is None else [float(v) for v in self.u]}


def chain_minimax(problem: ChainProblem, N: int, T: float, ranges: dict, per_axis: int = PER_AXIS) -> ChainMinimax:
    """The input of ``N`` samples of ``T`` (s) whose worst residual over the sampled chains is least."""
    t0 = time.perf_counter()
    models = chain_range_models(problem.chain, ranges, per_axis)
    lp = _Blocks(problem, [c for _, c in models], N, T)
    result = ChainMinimax(problem, ranges, None, T, models=[e for e, _ in models])
    status, _ = _phase_one(*lp.phase_one())
    if status != "feasible":
        result.status = f"N = {N}: {status}"
        result.history.append({"N": N, "feasible": False, "beta": None, "seconds": time.perf_counter() - t0})
        return result
    u = lp.least_beta()
    if u is None:
        result.status = f"N = {N}: the least-residual LP was not solved (the horizon is feasible)"
        result.history.append({"N": N, "feasible": False, "beta": None, "seconds": time.perf_counter() - t0})
        return result
    u = polish(dataclasses.replace(problem, robust=(), robust_order=1), T, u)
    result.N, result.u, result.beta = N, u, worst_residual([c for _, c in models[1:]], u, T)
    result.history.append({"N": N, "feasible": True, "beta": result.beta, "seconds": time.perf_counter() - t0})
    return result


def worst_residual(chains: list, u: np.ndarray, T: float) -> float:
    """The largest final stretch or relative velocity over ``ω_1`` (rad) of ``chains`` under ``u``
    by the design model's recursion (0 for no chain)."""
    worst = 0.0
    for chain in chains:
        x = _recursion(chain, T, u)[-1]
        n, w1 = chain.n, float(chain.natural_frequencies()[0])
        worst = max(worst, float(np.abs(np.diff(x[:n])).max()), float(np.abs(np.diff(x[n:])).max()) / w1)
    return worst


class _Blocks:
    """The multi-model LP of one horizon: ``[v (N), z of chain 0 (N·2n), …, z of chain M−1, β]``."""

    def __init__(self, problem: ChainProblem, chains: list, N: int, T: float):
        from scipy import sparse

        self.problem, self.chains, self.N, self.T = problem, chains, N, T
        n = problem.chain.n
        self.D, M = 2 * n, len(chains)
        self.sigma = _scales(dataclasses.replace(problem, robust=(), robust_order=1), N * T)[: self.D]
        self.nv = N + M * N * self.D + 1
        um, fc = problem.umax, problem.chain.fc[0]
        eye_N = sparse.eye(N, format="csr")
        dyn, rhs, floors, floor_rhs = [], [], [], []
        for m, chain in enumerate(chains):
            A, B = chain.matrices()
            Ad, Bd = _zoh(A, B, T)
            As = Ad * (1.0 / self.sigma)[:, None] * self.sigma[None, :]
            Bs = Bd / self.sigma
            block = sparse.kron(eye_N, sparse.eye(self.D)) - sparse.kron(sparse.eye(N, k=-1), As)
            dyn.append(self._embed(-sparse.kron(eye_N, (Bs * um)[:, None]), m, block))
            rhs.append(np.tile(-Bs * fc, N))
            A_ub, b_ub = _floor_rows(dataclasses.replace(problem, chain=chain), T, N, self.D, self.sigma)
            if A_ub is not None:
                floors.append(self._embed(A_ub[:, :N], m, A_ub[:, N:]))
                floor_rhs.append(b_ub)
        self.A_eq, self.b_eq = sparse.vstack(dyn, format="csr"), np.concatenate(rhs)
        self.A_floor = sparse.vstack(floors, format="csr") if floors else None
        self.b_floor = np.concatenate(floor_rhs) if floors else None
        self.lo, self.hi = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        self.lo[:N], self.hi[:N] = 0.0, 1.0
        self.lo[0] = problem.chain.fs[0] / um
        for m in range(M):
            base = self._z(m)
            self.lo[base + n:base + (N - 1) * self.D:self.D] = problem.eps / self.sigma[n]  # ω1 ≥ ε at the samples
        self.lo[-1] = 0.0

    def _z(self, m: int) -> int:
        return self.N + m * self.N * self.D

    def _embed(self, v_cols, m: int, z_cols):
        """Rows on ``[v, z of chain m]`` placed in the LP's columns."""
        from scipy import sparse

        rows = v_cols.shape[0]
        before, after = self._z(m) - self.N, self.nv - self._z(m) - self.N * self.D
        return sparse.hstack([v_cols, sparse.csr_matrix((rows, before)), z_cols, sparse.csr_matrix((rows, after))],
                             format="csr")

    def _final(self):
        """The nominal chain's final state: rows on the LP's columns, and its scaled target."""
        from scipy import sparse

        n, end = self.problem.chain.n, self._z(0) + (self.N - 1) * self.D
        E = sparse.csr_matrix((np.ones(self.D), (np.arange(self.D), end + np.arange(self.D))), shape=(self.D, self.nv))
        return E, np.r_[np.ones(n), np.zeros(n)]

    def phase_one(self):
        """``(cost, A_ub, b_ub, A_eq, b_eq, bounds)`` of the least violation of the final state (β out)."""
        from scipy import sparse

        E, target = self._final()
        A_eq = sparse.vstack([sparse.hstack([self.A_eq, sparse.csr_matrix((self.A_eq.shape[0], 2 * self.D))]),
                              sparse.hstack([E, -sparse.eye(self.D), sparse.eye(self.D)])], format="csr")
        b_eq = np.r_[self.b_eq, target]
        A_ub = None if self.A_floor is None else sparse.hstack(
            [self.A_floor, sparse.csr_matrix((self.A_floor.shape[0], 2 * self.D))], format="csr")
        lo, hi = np.r_[self.lo, np.zeros(2 * self.D)], np.r_[self.hi, np.full(2 * self.D, np.inf)]
        lo[self.nv - 1], hi[self.nv - 1] = 0.0, 0.0  # β is not in this LP
        cost = np.r_[np.zeros(self.nv), np.ones(2 * self.D)]
        return cost, A_ub, self.b_floor, A_eq, b_eq, np.c_[lo, hi]

    def least_beta(self) -> np.ndarray | None:
        """The torque (N·m) of least β with the nominal final state held, or None when not solved."""
        from scipy import sparse

        from twomass.design.chain import _clarabel

        E, target = self._final()
        A_eq = sparse.vstack([self.A_eq, E], format="csr")
        b_eq = np.r_[self.b_eq, target]
        rows, rhs = self._residual_rows()
        A_ub = rows if self.A_floor is None else sparse.vstack([self.A_floor, rows], format="csr")
        b_ub = rhs if self.A_floor is None else np.r_[self.b_floor, rhs]
        cost = np.zeros(self.nv)
        cost[-1] = 1.0
        status, _, _, x = _clarabel(cost, A_ub, b_ub, A_eq, b_eq, np.c_[self.lo, self.hi])
        if status not in ("Solved", "AlmostSolved"):
            return None
        return np.clip(x[: self.N], 0.0, 1.0) * self.problem.umax

    def _residual_rows(self):
        """``±(stretch) − β ≤ 0`` and ``±(relative velocity)/ω_1 − β ≤ 0`` at tf of every chain but the nominal."""
        from scipy import sparse

        n, rows, cols, vals, r = self.problem.chain.n, [], [], [], 0
        for m, chain in enumerate(self.chains[1:], start=1):
            end, w1 = self._z(m) + (self.N - 1) * self.D, float(chain.natural_frequencies()[0])
            for i in range(n - 1):
                for a, scale in ((i, self.sigma[0]), (n + i, self.sigma[n] / w1)):
                    for sign in (1.0, -1.0):
                        rows += [r, r, r]
                        cols += [end + a, end + a + 1, self.nv - 1]
                        vals += [sign * scale, -sign * scale, -1.0]
                        r += 1
        return sparse.csr_matrix((vals, (rows, cols)), shape=(r, self.nv)), np.zeros(r)


def min_time_chain_minimax(problem: ChainProblem, T: float, ranges: dict, bound: float | None = None,
                           per_axis: int = PER_AXIS) -> ChainMinimax:
    """The fewest samples of ``T`` (s) for which every sampled chain keeps ``ω1 ≥ ε``, the nominal one
    ends at rest and (with ``bound``, rad) the worst residual is at most ``bound``: grown from the
    nominal chain's least horizon, the bracket then closed; at that horizon, the least worst residual."""
    if problem.robust:
        raise ValueError("a design over a range replaces the sensitivity rows: give robust=() with ranges")
    if bound is not None and not (math.isfinite(bound) and bound > 0):
        raise ValueError(f"bound must be a positive residual (rad), got {bound!r}")
    nominal = min_time_chain(problem, T)
    history: list = []
    if not nominal.feasible:
        return ChainMinimax(problem, ranges, None, T, status=f"the nominal chain has no design: {nominal.certificate()}",
                            bound=bound)
    seen: dict = {}

    def passes(N: int) -> bool:
        seen[N] = chain_minimax(problem, N, T, ranges, per_axis)
        history.extend(seen[N].history)
        return seen[N].feasible and (bound is None or seen[N].beta <= bound)

    lo, step, ceiling = nominal.N - 1, max(1, math.ceil(GROWTH * nominal.N)), 10 * nominal.N
    hi = None
    while hi is None:
        N = lo + step
        if N > ceiling:
            out = ChainMinimax(problem, ranges, None, T, status=f"no horizon up to {ceiling} samples passes", bound=bound)
            out.history = history
            return out
        if passes(N):
            hi = N
        else:
            lo, step = N, step * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if passes(mid) else (mid, hi)
    out = seen[hi]
    out.history, out.bound = history, bound
    return out
