"""Exact stick–slip simulation of many plants at once: the same flows and events as
:func:`twomass.plant.simulate.simulate`, one input sample at a time across the whole batch.

>>> plants = PlantBatch.around(preset("table1"), fc=fc_draws, fs=fs_draws)   # doctest: +SKIP
>>> out = simulate_batch(plants, u, T=5e-3, t_end=len(u) * 5e-3 + 1.0)        # doctest: +SKIP
>>> out.x[:, -1, 0]     # every plant's theta1 at t_end, rad                  # doctest: +SKIP

Every plant of a batch sees the same held input (one profile) from rest, each with its own
inertias, stiffness, damping, friction levels and warp. One step advances every plant over one
input sample with the exact zero-order-hold flow of its mode (sliding: ``x' = A x + B w``, ``w = u
- s fc``; stuck: inertia 1 held), computed once per plant from the Taylor series of the matrix
exponential with its velocities scaled by the plant's spectral radius and scaling and squaring
(equal to :func:`scipy.linalg.expm` to rounding). The checks that decide whether anything happens
inside a sample are the one-plant simulator's: the velocity of inertia 1 at both ends and its
Hermite cubic in between, ``|usum|`` against ``fs`` at the start, middle and end of a stuck sample.
Where something happens, the common events are located for all such plants at once on the same
Taylor series the one-plant simulator roots (:mod:`twomass.plant.taylor`), its first crossing on
the same 33-point grid polished by Newton's method inside the bracket: a sliding inertia 1 that
stops and stays stuck, or is pushed on (a reversal or a touch), for the rest of the sample; a stuck
one that breaks away and slides for the rest of it. Anything else inside one sample (a second
event, a series too long for its bound) is handed, for that plant and that sample only, to the
one-plant simulator itself (``_Run``). So the sequence of modes is the one-plant simulator's, and
the states agree with it to rounding (``tests/test_batch.py``: within 1e-9 rad and rad/s relative
to theta_f on 10^3 plants of wide spreads, every event the same).

Every product is written out entry by entry, so a plant's numbers are the same to the bit
whatever batch it is simulated in (its size, its other plants, on one process or a Dask worker).

Timing jitter is not batched (each plant's samples would have their own durations): simulate
such runs one by one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twomass.core.limits import check_step
from twomass.plant.model import Parameters
from twomass.plant.simulate import (
    SLIDE_BACK,
    SLIDE_FWD,
    STUCK,
    Friction,
    _Run,
    _Schedule,
    hermite_dip,
)
from twomass.plant.taylor import DEGREE, FINE, MAX_RADIUS, SUM_RADIUS

__all__ = ["PlantBatch", "BatchResult", "simulate_batch", "EVENT_KINDS"]

#: Event kinds, by their code in :attr:`BatchResult.event_kind`.
EVENT_KINDS = ("stick", "breakaway", "reversal", "touch")
_CODE = {k: i for i, k in enumerate(EVENT_KINDS)}
#: Fields of a plant that set its flows (the friction enters only as a bias).
DYNAMICS = ("J1", "J2", "k", "c", "b1")
FIELDS = (*DYNAMICS, "fc", "fs", "warp", "phase")
#: Steps that polish a root inside a sample from its bracket (a 32nd of the sample): Newton's,
#: kept inside the bracket and bisecting where they would leave it (a simple root converges
#: quadratically, to rounding in five or six).
NEWTON = 6


@dataclass(frozen=True)
class PlantBatch:
    """B plants as arrays, one entry per plant (SI units: kg·m², N·m/rad, N·m·s/rad, N·m, rad).

    Attributes
    ----------
    J1, J2, k, c, b1, fc, fs, warp, phase : ndarray, shape (B,)
        Inertias (kg·m²), stiffness (N·m/rad), spring damping and viscous friction of inertia 1
        (N·m·s/rad), Coulomb and static friction (N·m), the friction's once-per-revolution warp
        (relative) and its phase (rad), as :class:`twomass.plant.simulate.Friction`.
    """

    J1: np.ndarray
    J2: np.ndarray
    k: np.ndarray
    c: np.ndarray
    b1: np.ndarray
    fc: np.ndarray
    fs: np.ndarray
    warp: np.ndarray
    phase: np.ndarray

    def __post_init__(self):
        n = None
        for name in FIELDS:
            v = np.asarray(getattr(self, name), dtype=float).ravel()
            object.__setattr__(self, name, v)
            n = v.size if n is None else n
            if v.size != n:
                raise ValueError(f"PlantBatch: {name} has {v.size} values where J1 has {n}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"PlantBatch: {name} must be finite")
        for name in ("J1", "J2", "k"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"PlantBatch: {name} must be positive for every plant")
        for name in ("c", "b1", "fc", "warp"):
            if np.any(getattr(self, name) < 0):
                raise ValueError(f"PlantBatch: {name} must be non-negative for every plant")
        if np.any(self.fs < self.fc):
            raise ValueError("PlantBatch: fs must be at least fc for every plant")
        if np.any(self.warp >= 1):
            raise ValueError("PlantBatch: warp must be below 1 for every plant")

    @classmethod
    def around(cls, params: Parameters, n: int | None = None, **arrays) -> PlantBatch:
        """``params`` for every plant, with the fields given in ``arrays`` (one value per plant, or
        one for all) replacing its own; ``n`` plants when no array gives the size."""
        sizes = {np.size(v) for v in arrays.values() if np.size(v) != 1}
        if len(sizes) > 1:
            raise ValueError(f"PlantBatch.around: arrays of different sizes {sorted(sizes)}")
        size = sizes.pop() if sizes else (1 if n is None else int(n))
        unknown = set(arrays) - set(FIELDS)
        if unknown:
            raise ValueError(f"PlantBatch.around: unknown field(s) {sorted(unknown)}; choose from {FIELDS}")
        base = {**params.as_dict(), "warp": 0.0, "phase": 0.0}
        return cls(**{f: np.broadcast_to(np.asarray(arrays.get(f, base[f]), dtype=float), (size,)).copy()
                      for f in FIELDS})

    @classmethod
    def of(cls, plants, frictions=None) -> PlantBatch:
        """From :class:`Parameters` (and optional :class:`Friction`, one per plant)."""
        plants = list(plants)
        frictions = [Friction.of(p) for p in plants] if frictions is None else list(frictions)
        if len(frictions) != len(plants):
            raise ValueError(f"PlantBatch.of: {len(plants)} plants and {len(frictions)} frictions")
        return cls(**{f: np.array([getattr(p, f) for p in plants], dtype=float) for f in DYNAMICS},
                   fc=np.array([f.fc for f in frictions]), fs=np.array([f.fs for f in frictions]),
                   warp=np.array([f.warp for f in frictions]), phase=np.array([f.phase for f in frictions]))

    def __len__(self) -> int:
        return int(self.J1.size)

    def plant(self, i: int) -> Parameters:
        """Plant ``i`` as :class:`Parameters` (its nominal friction levels)."""
        return Parameters(**{f: float(getattr(self, f)[i]) for f in (*DYNAMICS, "fc", "fs")})

    def friction(self, i: int) -> Friction:
        return Friction(float(self.fc[i]), float(self.fs[i]), float(self.warp[i]), float(self.phase[i]))

    def take(self, sel) -> PlantBatch:
        """The plants ``sel`` (indices or a mask)."""
        return PlantBatch(**{f: getattr(self, f)[sel] for f in FIELDS})

    @property
    def shared_dynamics(self) -> bool:
        """Every plant has the same J1, J2, k, c and b1 (one set of flows serves all)."""
        return all(np.all(getattr(self, f) == getattr(self, f)[0]) for f in DYNAMICS) if len(self) else True


@dataclass
class BatchResult:
    """What :func:`simulate_batch` computed for B plants.

    Attributes
    ----------
    t : ndarray, shape (M + 1,)
        Sample instants, s (0, T, 2T, ..., t_end).
    x : ndarray, shape (B, M + 1, 4) or None
        States at the sample instants, rad and rad/s (None unless ``states=True``).
    final : ndarray, shape (B, 4)
        States at ``t_end``.
    mode : ndarray, shape (B,)
        Mode at ``t_end`` (1 sliding forward, 0 stuck, -1 sliding backward).
    event_plant, event_t, event_kind, event_mode : ndarray
        Every event of every plant: its plant index, time (s), kind code (:data:`EVENT_KINDS`) and
        the mode it enters, in time order per plant.
    fallbacks : int
        Plant-samples handed to the one-plant simulator.
    """

    t: np.ndarray
    x: np.ndarray | None
    final: np.ndarray
    mode: np.ndarray
    event_plant: np.ndarray
    event_t: np.ndarray
    event_kind: np.ndarray
    fallbacks: int = 0
    extra: dict = field(default_factory=dict)
    event_mode: np.ndarray | None = None

    def events_count(self) -> np.ndarray:
        """Per plant, its events."""
        return np.bincount(self.event_plant, minlength=self.final.shape[0])

    def reversed(self) -> np.ndarray:
        """Per plant: inertia 1 slid backward at some time (an event entered mode -1)."""
        back = self.event_plant[self.event_mode == SLIDE_BACK]
        return np.bincount(back, minlength=self.final.shape[0]) > 0

    def events_of(self, i: int) -> list[tuple[float, str]]:
        """Plant ``i``'s events as ``(t, kind)``, in time order."""
        sel = np.nonzero(self.event_plant == i)[0]
        order = sel[np.argsort(self.event_t[sel], kind="stable")]
        return [(float(self.event_t[j]), EVENT_KINDS[int(self.event_kind[j])]) for j in order]

    def stops_before(self, t: float) -> np.ndarray:
        """Per plant, the times inertia 1 sticks before ``t`` (s)."""
        hit = (self.event_kind == _CODE["stick"]) & (self.event_t < t)
        return np.bincount(self.event_plant[hit], minlength=self.final.shape[0])


# -- flows of the batch -------------------------------------------------------------------------
def _expm_columns(M: np.ndarray, t: float, radius: np.ndarray, states: int = 4) -> np.ndarray:
    """``exp(M t)`` for matrices stored as columns, ``M`` of shape (n, n, B), whose first ``states``
    rows are angles then velocities (a chain's ``2n``; the rest are held inputs): the Taylor series of
    degree :data:`DEGREE` with scaling and squaring, each small product written as sums over
    B-long rows (fast for many plants, and the same sums for every plant).

    The velocities are scaled by each plant's spectral radius ``r`` (``D = diag(1, 1, 1/r, 1/r,
    ...)``, ``exp(M t) = D^-1 exp(D M D^-1 t) D``), so that the scaled matrix's norm is about ``2
    r`` whatever the units, and the squarings few."""
    n = M.shape[0]
    d = np.ones((n, M.shape[2]))
    d[states // 2 : states] = 1.0 / np.maximum(radius, 1e-300)
    Mb = M * d[:, None, :] / d[None, :, :]
    # each plant's own number of squarings (its norm, the input column aside): a plant's flows do
    # not depend on the plants it is batched with
    norm = np.abs(Mb[:, :states]).sum(axis=1).max(axis=0) * t
    squarings = np.where(norm > SUM_RADIUS, np.ceil(np.log2(np.maximum(norm, 1e-300) / SUM_RADIUS)), 0).astype(int)
    E = np.empty_like(M)
    for s in np.unique(squarings):
        sel = squarings == s
        X = Mb[:, :, sel] * (t / 2.0**s)
        eye = np.eye(n)[:, :, None]
        Es = np.broadcast_to(eye, X.shape).copy()
        for j in range(DEGREE, 0, -1):
            Es = eye + _matmul_columns(X, Es) / j
        for _ in range(s):
            Es = _matmul_columns(Es, Es)
        E[:, :, sel] = Es
    return E / d[:, None, :] * d[None, :, :]


def _matmul_columns(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``X[:, :, b] @ Y[:, :, b]`` for every b (columns layout), skipping X's zero entries."""
    n = X.shape[0]
    nonzero = np.any(X != 0, axis=2)  # the flows' matrices are sparse
    out = np.zeros((n, Y.shape[1], X.shape[2]))
    for i in range(n):
        for m in np.nonzero(nonzero[i])[0]:
            out[i] += X[i, m] * Y[m]
    return out


def _radius(dyn: PlantBatch, A: np.ndarray, As: np.ndarray) -> np.ndarray:
    """Per plant, the larger spectral radius of the sliding and the stuck dynamics (1/s): in
    closed form without damping (the modes' frequencies), else from the eigenvalues."""
    if not (np.any(dyn.c) or np.any(dyn.b1)):
        return np.sqrt(dyn.k / dyn.J1 + dyn.k / dyn.J2)  # >= sqrt(k / J2), the stuck mode's
    return np.maximum(np.abs(np.linalg.eigvals(A)).max(axis=-1), np.abs(np.linalg.eigvals(As)).max(axis=-1))


class _BatchFlows:
    """Per plant (or one for all, when the dynamics are shared): the sliding and stuck flows over
    one sample, and the Taylor series of the plants an event is located for, as the one-plant
    simulator's ``_Flows``."""

    def __init__(self, plants: PlantBatch, T: float):
        self.shared = plants.shared_dynamics
        dyn = plants.take(slice(0, 1)) if self.shared else plants
        b = len(dyn)
        J1, J2, k, c, b1 = (getattr(dyn, f) for f in DYNAMICS)
        A = np.zeros((b, 4, 4))
        A[:, 0, 2] = A[:, 1, 3] = 1.0
        A[:, 2, 0], A[:, 2, 1] = -k / J1, k / J1
        A[:, 2, 2], A[:, 2, 3] = -(c + b1) / J1, c / J1
        A[:, 3, 0], A[:, 3, 1] = k / J2, -k / J2
        A[:, 3, 2], A[:, 3, 3] = c / J2, -c / J2
        As = A.copy()
        As[:, 0, :] = 0.0
        As[:, 2, :] = 0.0
        M = np.zeros((b, 5, 5))
        M[:, :4, :4] = A
        M[:, 2, 4] = 1.0 / J1
        self.A, self.As, self.M, self.k, self.c = A, As, M, k, c
        self.radius = _radius(dyn, A, As)
        # the entries that are not zero for some plant: the products the Taylor terms need
        self._patterns = {stuck: [tuple(ij) for ij in np.argwhere(np.any(m != 0, axis=0))]
                          for stuck, m in ((False, M), (True, As))}
        self.step = {}
        self.for_step(T)

    def for_step(self, T: float):
        """``(Ad, bd, Es)`` over ``T`` s (cached), as columns: shapes (4, 4, b), (4, b), (4, 4, b),
        ``b`` 1 when the dynamics are shared (it broadcasts over the plants). The same series for
        every plant, shared or not: a plant's numbers do not depend on the plants beside it."""
        key = round(T, 15)
        if key not in self.step:
            E = _expm_columns(np.moveaxis(self.M, 0, -1), T, self.radius)
            Es = _expm_columns(np.moveaxis(self.As, 0, -1), T, self.radius)
            self.step[key] = (np.ascontiguousarray(E[:4, :4]), np.ascontiguousarray(E[:4, 4]), Es)
        return self.step[key]

    def _matrix(self, stuck: bool, who):
        M = self.As if stuck else self.M
        return M[0] if self.shared else M[who]

    def _times(self, M, v, pattern):
        """``M v`` per plant (``M`` one matrix when shared, else one per row of ``v``), written out
        entry by entry over the nonzero ``pattern``: the same sums in the same order whatever the
        number of plants."""
        out = np.zeros_like(v)
        for i, j in pattern:
            out[:, i] += (M[i, j] if M.ndim == 2 else M[:, i, j]) * v[:, j]
        return out

    def terms(self, who: np.ndarray, z: np.ndarray, stuck: bool) -> np.ndarray:
        """The Taylor terms ``M^j z / j!``, j = 0..DEGREE, of the plants ``who`` (rows of ``z``):
        shape (b, DEGREE + 1, n); the flow's state at ``tau`` is ``sum_j terms_j tau^j``."""
        M = self._matrix(stuck, who)
        pattern = self._patterns[stuck]
        out = np.empty((z.shape[0], DEGREE + 1, z.shape[1]))
        v = z
        for j in range(DEGREE + 1):
            out[:, j] = v
            v = self._times(M, v, pattern) / (j + 1)
        return out

    def omega1_coefficients(self, who: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Taylor coefficients of omega1 while sliding, from ``z = [x, w]`` (rows: plants ``who``)."""
        return self.terms(who, z, stuck=False)[:, :, 2]

    def usum_coefficients(self, who: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Taylor coefficients of ``usum - u`` while stuck (``-k (theta1 - theta2) + c omega2``)."""
        C = self.terms(who, x, stuck=True)
        rows = self.rows(who)
        return -self.k[rows, None] * (C[:, :, 0] - C[:, :, 1]) + self.c[rows, None] * C[:, :, 3]

    def rows(self, sel):
        """Index of each selected plant's flows (all 0 when shared)."""
        return np.zeros(np.size(sel), dtype=int) if self.shared else np.asarray(sel)

    def flow(self, who, tau: np.ndarray, z: np.ndarray, stuck: bool) -> np.ndarray:
        """The state after ``tau`` s per plant ``who`` from ``z`` (rows; sliding: ``[x, w]``,
        stuck: ``x``): the Taylor sum where ``radius tau`` is within :data:`SUM_RADIUS` (as the
        one-plant simulator's ``slide_once``/``stuck_once``), else scaled and squared."""
        terms = self.terms(who, z, stuck)
        out = np.zeros((z.shape[0], z.shape[1]))
        power = np.ones_like(tau)
        for j in range(DEGREE + 1):  # written out: the same sums for every plant, any batch
            out += power[:, None] * terms[:, j]
            power = power * tau
        rows = self.rows(who)
        M = self.As if stuck else self.M
        far = np.nonzero(self.radius[rows] * tau > SUM_RADIUS)[0]
        if far.size:  # a long stretch on a stiff plant: scipy's expm, as the one-plant simulator
            from scipy.linalg import expm

            for i in far:
                out[i] = expm(M[rows[i]] * float(tau[i])) @ z[i]
        return out


# -- roots inside one sample, for many plants -----------------------------------------------------
def _first_roots(C: np.ndarray, h: np.ndarray):
    """Per row: the first tau in (0, h] where ``sum_j C[:, j] tau^j`` reaches zero from above, as
    :func:`twomass.plant.taylor.first_root` (NaN: never; 0: not above zero at 0)."""
    B = C.shape[0]
    grid = h[:, None] * np.linspace(0.0, 1.0, FINE)[None, :]
    vals = _horner(C, grid)
    hit = vals[:, 1:] <= 0
    some = hit.any(axis=1)
    q = np.where(some, np.argmax(hit, axis=1) + 1, 0)
    out = np.full(B, np.nan)
    rows = np.nonzero(some)[0]
    at_zero = rows[vals[rows, q[rows] - 1] <= 0]
    out[at_zero] = 0.0
    rows = rows[vals[rows, q[rows] - 1] > 0]
    lo, hi = grid[rows, q[rows] - 1], grid[rows, q[rows]]
    Cr = C[rows]
    dC = Cr[:, 1:] * np.arange(1, Cr.shape[1])  # the derivative's coefficients
    tau = 0.5 * (lo + hi)
    for _ in range(NEWTON):  # Newton kept inside the bracket, which every step narrows
        f, df = _horner(Cr, tau[:, None])[:, 0], _horner(dC, tau[:, None])[:, 0]
        above = f > 0
        lo, hi = np.where(above, tau, lo), np.where(above, hi, tau)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = tau - f / df
        inside = np.isfinite(new) & (new >= lo) & (new <= hi)
        tau = np.where(f == 0, tau, np.where(inside, new, 0.5 * (lo + hi)))  # a zero found stays
    out[rows] = tau
    return out


def _horner(C: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``sum_j C[:, j] tau^j`` at every column of ``tau`` (rows matched)."""
    y = np.zeros_like(tau)
    for j in range(C.shape[1] - 1, -1, -1):
        y = y * tau + C[:, j : j + 1]
    return y


# -- the simulation -------------------------------------------------------------------------------
class _Step:
    """The batch's state between samples, and the named steps that advance it.

    States are kept as columns, ``x`` of shape (4, B): each of theta1, theta2, omega1, omega2
    contiguous over the plants (every function here takes states that way; a few plants' states
    are ``x[:, who]``)."""

    def __init__(self, plants: PlantBatch, u: np.ndarray, T: float, durations: np.ndarray, keep_states: bool):
        self.p, self.u, self.T, self.dd = plants, u, T, durations
        self.B = len(plants)
        self.flows = _BatchFlows(plants, T)
        self.x = np.zeros((4, self.B))
        self.mode = np.full(self.B, STUCK, dtype=np.int8)
        self.fc, self.fs = plants.fc.copy(), plants.fs.copy()
        self.warped = bool(np.any(plants.warp != 0))
        self._seen = np.full(self.B, np.nan)  # theta1 where fc, fs were last evaluated (NaN: never)
        self.ev_plant, self.ev_t, self.ev_kind, self.ev_mode = [], [], [], []
        self.fallbacks = 0
        self.keep = np.empty((self.B, len(durations) + 1, 4)) if keep_states else None
        if keep_states:
            self.keep[:, 0] = 0.0

    # bookkeeping
    def event(self, plants, t, kind, mode=None) -> None:
        """Record events of ``kind`` at ``t`` (s); ``mode``: the mode each enters (default the
        plants' mode now: call it once that is set)."""
        plants = np.atleast_1d(np.asarray(plants))
        if plants.size:
            self.ev_plant.append(plants.astype(np.int64))
            self.ev_t.append(np.broadcast_to(np.asarray(t, dtype=float), plants.shape).copy())
            self.ev_kind.append(np.full(plants.size, _CODE[kind], dtype=np.int8))
            entered = self.mode[plants] if mode is None else np.broadcast_to(mode, plants.shape)
            self.ev_mode.append(np.asarray(entered, dtype=np.int8).copy())

    def usum(self, u, x, sel=slice(None)):
        """Torque on inertia 1 other than friction, N·m (``x``: columns of the plants ``sel``)."""
        p = self.p
        return u - p.k[sel] * (x[0] - x[1]) - p.c[sel] * (x[2] - x[3]) - p.b1[sel] * x[2]

    # the steps
    def start(self) -> None:
        """At rest with |usum| >= fs already: break away at t = 0 (as ``_Run.start``)."""
        if not len(self.u):
            return
        self._friction_here()
        us = self.usum(self.u[0], self.x)
        go = np.abs(us) >= self.fs
        self.mode[go] = np.where(us[go] > 0, SLIDE_FWD, SLIDE_BACK)
        self.event(np.nonzero(go)[0], 0.0, "breakaway")

    def sample(self, j: int, t0: float) -> None:
        """Every plant over sample ``j`` (from ``t0`` s)."""
        uj, h = float(self.u[j]), float(self.dd[j])
        if abs(h - self.T) <= 1e-12 * self.T:  # the same sample, whatever rounding its end had
            h = self.T
        Ad, bd, Es = self.flows.for_step(h)
        self._friction_here()
        self._break_at_start(uj, t0)
        sliding = self.mode != STUCK
        s = self.mode.astype(float)
        w = uj - s * self.fc
        X = self._advance(Ad, bd, Es, w, sliding)
        every = slice(None)
        if sliding.all():
            bad = self._slide_alarm(self.x, X, w, s, h, every)
        elif not sliding.any():
            bad = self._stuck_alarm(self.x, X, uj, every)
        else:
            bad = np.where(sliding, self._slide_alarm(self.x, X, w, s, h, every, sliding),
                           self._stuck_alarm(self.x, X, uj, every))
        todo = np.nonzero(bad)[0]
        if todo.size:
            X[:, todo] = self._events(todo, uj, h, t0, X[:, todo], w[todo])
        self.x = X

    def _friction_here(self) -> None:
        """Each plant's fc and fs at its angle now, held for the sample (a warped disk); only
        where inertia 1 has moved since they were last evaluated (a stuck disk keeps its own)."""
        if not self.warped:
            return
        moved = self.x[0] != self._seen
        if moved.all():
            g = 1.0 + self.p.warp * np.sin(self.x[0] + self.p.phase)
            self.fc, self.fs = self.p.fc * g, self.p.fs * g
        elif moved.any():
            i = np.nonzero(moved)[0]
            g = 1.0 + self.p.warp[i] * np.sin(self.x[0, i] + self.p.phase[i])
            self.fc[i], self.fs[i] = self.p.fc[i] * g, self.p.fs[i] * g
        self._seen = self.x[0].copy()

    def _break_at_start(self, uj: float, t0: float) -> None:
        """Stuck plants whose |usum| is at fs or more when the input changes: they break away
        now (``stuck_chunk``'s first case, then ``_after_zero_velocity``: omega1 is 0, so usum is
        the same sum), and this sample is a sliding one for them."""
        stuck = self.mode == STUCK
        if not stuck.any():
            return
        x, p = self.x, self.p
        us0 = uj - p.k * (x[0] - x[1]) + p.c * x[3]
        go = stuck & (np.abs(us0) >= self.fs)
        if not go.any():
            return
        who = np.nonzero(go)[0]
        self.mode[who] = np.where(us0[who] > 0, SLIDE_FWD, SLIDE_BACK)
        self.x[2, who] = 0.0
        self.event(who, t0, "breakaway")

    def _advance(self, Ad, bd, Es, w, sliding) -> np.ndarray:
        """Every plant over the whole sample in its present mode (products written out entry by
        entry, :func:`_apply`: the same sums in the same order for every plant)."""
        x = self.x
        if sliding.all():
            return _apply(Ad, x) + bd * w
        if not sliding.any():
            return _apply(Es, x)
        return np.where(sliding, _apply(Ad, x) + bd * w, _apply(Es, x))

    def _acc(self, w, Y, sel):
        p = self.p
        return (w - p.k[sel] * (Y[0] - Y[1]) - p.c[sel] * (Y[2] - Y[3]) - p.b1[sel] * Y[2]) / p.J1[sel]

    def _slide_alarm(self, x0, X, w, s, h, sel, rows=None) -> np.ndarray:
        """``slide_chunk``'s test: inertia 1's velocity may reach zero inside the sample of ``h``
        s (a number, or one per plant); ``rows``: a mask of the plants that slide (default all)."""
        w0, w1 = s * x0[2], s * X[2]
        a0, a1 = s * self._acc(w, x0, sel), s * self._acc(w, X, sel)
        bad = w1 <= 0
        # the Hermite cubic stays above min(w0, w1) - h (4/27) (|a0| + |a1|): only the plants where
        # that bound reaches zero can dip, and only those are tested the one-plant way
        maybe = ~bad & (np.minimum(w0, w1) - h * (4.0 / 27.0) * (np.abs(a0) + np.abs(a1))
                        <= 1e-9 * (np.abs(w0) + np.abs(w1)))
        if rows is not None:
            maybe &= rows
        if maybe.any():
            hh = np.broadcast_to(np.asarray(h, dtype=float), w0.shape)[maybe]
            bad[maybe] = hermite_dip(w0[maybe], w1[maybe], a0[maybe], a1[maybe], hh)
        return bad

    def _stuck_alarm(self, x0, X, uj, sel) -> np.ndarray:
        """``stuck_chunk``'s test: |usum| may reach fs inside the sample (start, middle, end)."""
        p, fs = self.p, self.fs[sel]
        us0 = uj - p.k[sel] * (x0[0] - x0[1]) + p.c[sel] * x0[3]
        us1 = uj - p.k[sel] * (X[0] - X[1]) + p.c[sel] * X[3]
        usm = uj - p.k[sel] * 0.5 * (x0[0] + X[0] - x0[1] - X[1])
        return (np.abs(us0) >= fs) | (np.abs(us1) >= fs) | (np.abs(usm) >= fs)

    # events inside a sample
    def _events(self, todo, uj, h, t0, X, w) -> np.ndarray:
        """The plants ``todo`` over a sample in which something may happen: a stop (then stuck,
        or pushed on) and a break-away that keeps sliding are located here for all of them; every
        other case is the one-plant simulator's, for that plant and sample."""
        out = X.copy()
        handled = np.zeros(todo.size, dtype=bool)
        series_ok = self.flows.radius[self.flows.rows(todo)] * h <= MAX_RADIUS
        sliding = self.mode[todo] != STUCK
        a = np.nonzero(sliding & series_ok)[0]
        if a.size:
            done, xa = self._stops(todo[a], uj, h, t0, w[a], out[:, a])
            out[:, a[done]] = xa[:, done]
            handled[a] = done
        b = np.nonzero(~sliding & series_ok)[0]
        if b.size:
            done, xb = self._breakaways(todo[b], uj, h, t0, out[:, b])
            out[:, b[done]] = xb[:, done]
            handled[b] = done
        for i in np.nonzero(~handled)[0]:
            out[:, i] = self._one_plant(int(todo[i]), uj, h, t0)
        return out

    def _stops(self, who, uj, h, t0, w, X):
        """Sliding plants: the stop inside the sample, then the rest of it stuck or sliding on (or
        a false alarm). Returns which were handled, and their states at the sample's end."""
        fl = self.flows
        s = self.mode[who].astype(float)
        z = np.vstack([self.x[:, who], w[None, :]]).T
        coef = s[:, None] * fl.omega1_coefficients(who, z)
        tau = _first_roots(coef, np.full(who.size, h))
        handled = np.isnan(tau)  # the cubic test was cautious: the whole sample slides
        stop = np.nonzero(~handled & (tau > 0))[0]
        X = X.copy()
        if not stop.size:
            return handled, X
        xs = fl.flow(who[stop], tau[stop], z[stop], stuck=False)[:, :4].T
        xs[2] = 0.0
        us = self.usum(uj, xs, who[stop])
        sticks = np.abs(us) < self.fs[who[stop]]
        self._stop_then_stuck(who, stop[sticks], xs[:, sticks], tau[stop[sticks]], uj, h, t0, X, handled)
        self._stop_then_slide(who, stop[~sticks], xs[:, ~sticks], tau[stop[~sticks]], us[~sticks], uj, h, t0,
                              X, handled)
        return handled, X

    def _stop_then_stuck(self, who, st, xs, tst, uj, h, t0, X, handled) -> None:
        """Stopped and stuck: held for the rest of the sample, unless |usum| may reach fs there."""
        if not st.size:
            return
        fl = self.flows
        Xr = fl.flow(who[st], h - tst, xs.T, stuck=True).T
        ok = ~self._stuck_alarm(xs, Xr, uj, who[st])
        st, Xr, tst = st[ok], Xr[:, ok], tst[ok]
        self.mode[who[st]] = STUCK
        self.event(who[st], t0 + tst, "stick")
        X[:, st] = Xr
        handled[st] = True

    def _stop_then_slide(self, who, st, xs, tst, us, uj, h, t0, X, handled) -> None:
        """Stopped and pushed on (a reversal, or a touch that keeps the direction): sliding for
        the rest of the sample, unless its velocity may reach zero again there."""
        if not st.size:
            return
        fl = self.flows
        old = self.mode[who[st]]
        new = np.where(us > 0, SLIDE_FWD, SLIDE_BACK).astype(float)
        wv = uj - new * self.fc[who[st]]
        rest = h - tst
        Xr = fl.flow(who[st], rest, np.vstack([xs, wv[None, :]]).T, stuck=False)[:, :4].T
        ok = ~self._slide_alarm(xs, Xr, wv, new, rest, who[st])
        for kind, same in (("touch", True), ("reversal", False)):
            sel = ok & ((new == old) == same)
            self.event(who[st[sel]], t0 + tst[sel], kind, mode=new[sel])
        st, Xr, new = st[ok], Xr[:, ok], new[ok]
        self.mode[who[st]] = new.astype(np.int8)
        X[:, st] = Xr
        handled[st] = True

    def _breakaways(self, who, uj, h, t0, X):
        """Stuck plants: the break-away inside the sample, then sliding to its end (no second event)."""
        fl = self.flows
        cu = fl.usum_coefficients(who, self.x[:, who].T)  # usum's series, less u
        cu[:, 0] += uj
        taus = []
        for margin in (-cu, cu):  # fs - usum and fs + usum, as breakaway_root
            m = margin.copy()
            m[:, 0] += self.fs[who]
            taus.append(_first_roots(m, np.full(who.size, h)))
        tau = np.fmin(taus[0], taus[1])
        handled = np.zeros(who.size, dtype=bool)
        X = X.copy()
        found = np.nonzero(np.isfinite(tau) & (tau > 0))[0]
        if not found.size:
            return handled, X
        xs = fl.flow(who[found], tau[found], self.x[:, who[found]].T, stuck=True).T
        us = self.usum(uj, xs, who[found])
        sgn = np.where(us > 0, SLIDE_FWD, SLIDE_BACK).astype(float)
        xs[2] = 0.0
        wv = uj - sgn * self.fc[who[found]]
        rest = h - tau[found]
        Xr = fl.flow(who[found], rest, np.vstack([xs, wv[None, :]]).T, stuck=False)[:, :4].T
        ok = ~self._slide_alarm(xs, Xr, wv, sgn, rest, who[found])
        f = found[ok]
        self.mode[who[f]] = sgn[ok].astype(np.int8)
        self.event(who[f], t0 + tau[f], "breakaway")
        X[:, f] = Xr[:, ok]
        handled[f] = True
        return handled, X

    def _one_plant(self, i: int, uj: float, h: float, t0: float) -> np.ndarray:
        """Plant ``i`` over this sample by the one-plant simulator, with its own friction (which
        it evaluates at the sample's start, and again where a second event falls inside one
        sample, as it does in a whole run); its events are recorded."""
        self.fallbacks += 1
        sched = _Schedule(np.array([uj]), np.array([h]), np.array([0.0, h]), h, False)
        run = _Run(self.p.plant(i), self.p.friction(i), sched, self.x[:, i], 1)
        run.mode = int(self.mode[i])
        run.integrate()
        for e in run.events:
            self.event(np.array([i]), t0 + e.t, e.kind, mode=e.mode)
        self.mode[i] = run.mode
        return run.x.copy()


def simulate_batch(
    plants: PlantBatch, u, T: float, t_end: float | None = None, states: bool = True, after: float | None = None
) -> BatchResult:
    """Simulate every plant of ``plants`` from rest under the held input ``u`` (N·m, step ``T`` s)
    to ``t_end`` (s, default the end of the input; zeros after it), exactly.

    Parameters
    ----------
    plants : PlantBatch
    u : array_like
        Input samples, N·m.
    T : float
        Sample time, s.
    t_end : float, optional
        End, s; the input is zero after its last sample, in steps of T (a last shorter one ends
        on ``t_end``), as :func:`twomass.plant.simulate.simulate`.
    states : bool
        Keep every plant's state at every sample instant (``B (M + 1) 4`` floats); False keeps
        only the final states and the events (memory bounded by the batch).
    after : float, optional
        From this time on (s; the move's end ``tf``), follow at the sample instants each plant's
        peak-to-peak theta2 (rad) and spring torque ``k (theta1 - theta2)`` (N·m), and over all
        samples its peak spring torque magnitude (N·m): ``extra["theta2_p2p"]``,
        ``extra["spring_p2p"]``, ``extra["peak_spring"]`` (without keeping the states).

    Returns
    -------
    BatchResult
    """
    u = np.asarray(u, dtype=float).ravel()
    T = check_step(T)
    sched = _Schedule.of(u, T, t_end, None)
    dd = np.diff(np.minimum(sched.edges, sched.t_end))  # the samples up to t_end, the last one cut there
    dd = dd[: int(np.count_nonzero(dd > 1e-15))]
    step = _Step(plants, sched.uu[: dd.size], T, dd, states)
    step.start()
    watch = _Watch(plants.k, after) if after is not None else None
    if watch is not None:
        watch.see(step.x, 0.0)
    t0 = 0.0
    for j in range(dd.size):
        step.sample(j, t0)
        t0 += dd[j]
        if step.keep is not None:
            step.keep[:, j + 1] = step.x.T
        if watch is not None:
            watch.see(step.x, t0)
    t = np.concatenate([[0.0], np.cumsum(dd)])
    ev_plant, ev_t, ev_kind, ev_mode = (_joined(step.ev_plant, np.int64), _joined(step.ev_t, float),
                                        _joined(step.ev_kind, np.int8), _joined(step.ev_mode, np.int8))
    order = np.lexsort((ev_t, ev_plant))
    return BatchResult(t, step.keep, step.x.T.copy(), step.mode.copy(), ev_plant[order], ev_t[order],
                       ev_kind[order], step.fallbacks, watch.result() if watch is not None else {},
                       ev_mode[order])


class _Watch:
    """Running extremes at the sample instants: theta2 and the spring torque from ``after`` on,
    the spring torque's magnitude throughout."""

    def __init__(self, k: np.ndarray, after: float):
        self.k, self.after = k, float(after)
        n = k.size
        self.lo2, self.hi2 = np.full(n, np.inf), np.full(n, -np.inf)
        self.lo_s, self.hi_s = np.full(n, np.inf), np.full(n, -np.inf)
        self.peak = np.zeros(n)

    def see(self, x: np.ndarray, t: float) -> None:
        spring = self.k * (x[0] - x[1])
        np.maximum(self.peak, np.abs(spring), out=self.peak)
        if t >= self.after - 1e-12:
            np.minimum(self.lo2, x[1], out=self.lo2)
            np.maximum(self.hi2, x[1], out=self.hi2)
            np.minimum(self.lo_s, spring, out=self.lo_s)
            np.maximum(self.hi_s, spring, out=self.hi_s)

    def result(self) -> dict:
        return {"theta2_p2p": self.hi2 - self.lo2, "spring_p2p": self.hi_s - self.lo_s, "peak_spring": self.peak}


def _joined(parts: list, dtype) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


def _apply(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M[:, :, b] @ x[:, b]`` for every plant: ``M`` as (4, 4, B) (or (4, 4, 1), one for all)
    columns, ``x`` as (4, B)."""
    out = np.empty_like(x)
    for i in range(4):
        out[i] = M[i, 0] * x[0] + M[i, 1] * x[1] + M[i, 2] * x[2] + M[i, 3] * x[3]
    return out
