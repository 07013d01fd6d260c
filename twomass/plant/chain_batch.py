"""Exact stick–slip simulation of many chains at once: the flows and events of
:func:`twomass.plant.chain_simulate.simulate_chain`, one held sample at a time across the batch.

>>> from twomass.plant.chain import Chain
>>> chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03)
>>> batch = ChainBatch.around(chain, k=[[2.7, 2.6], [2.97, 2.6]])     # two chains, spring 1 differs
>>> out = simulate_chain_batch(batch, [0.2] * 50, 2e-3, t_end=0.3)
>>> out.final.shape, [kind for _, kind, _ in out.events_of(0)][:1]
((2, 6), ['breakaway'])

B chains of the same length ``n`` see the same held torque on disk 1 from rest, each with its own
inertias, springs, dampers and friction per disk. One step advances every chain over one held
sample:

1. **Break-away at the sample's start**, as the one-chain simulator's ``_resolve``: a stuck disk
   whose torque (friction aside) reaches ``fs`` under the new torque slides, from zero velocity.
2. **The flow of its modes** over the sample, ``z(T) = exp(M T) z`` with ``z = [x, u, 1]``, computed
   per chain and mode from the Taylor series with scaling and squaring (the two-mass batch's, equal
   to :func:`scipy.linalg.expm` to rounding), kept while the modes repeat.
3. **The one-chain simulator's screen**: every friction disk's event function (``s ω_i`` sliding,
   ``fs_i ∓ τ_i`` stuck) on the same sub-grid (as many sub-steps as the chain's spectral radius
   asks), its values and slopes, the sign change and the Hermite cubic's dip.
4. **A flagged chain's sample is the reference's**: handed, for that chain and that sample only,
   to the one-chain simulator (``_Run.hold``), which locates its events by Brent's method.

So the sequence of modes is the one-chain simulator's and the states agree with it to rounding
(``tests/test_chain_batch.py``: within 1e-9 rad and rad/s relative to θf on 10^3 chains of wide
spreads, every event the same). Every product is written out as sums over B-long rows, so a chain's
numbers are the same to the bit whatever batch it is simulated in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twomass.plant.batch import _expm_columns
from twomass.plant.chain import Chain, laplacian
from twomass.plant.chain_simulate import (
    SCREEN_RADIUS,
    SLIDE_BACK,
    SLIDE_FWD,
    STUCK,
    _Dynamics,
    _pieces,
    _Run,
)

__all__ = ["ChainBatch", "ChainBatchResult", "simulate_chain_batch", "EVENT_KINDS"]

#: Event kinds, by their code in :attr:`ChainBatchResult.event_kind`.
EVENT_KINDS = ("stick", "breakaway", "reversal", "touch")
_CODE = {k: i for i, k in enumerate(EVENT_KINDS)}
#: Arrays of a batch, and whether each is per disk (else per spring).
PER_DISK = {"J": True, "k": False, "c": False, "b": True, "fc": True, "fs": True}


@dataclass(frozen=True)
class ChainBatch:
    """B chains of ``n`` disks as arrays, one row per chain (SI units).

    Attributes
    ----------
    J : ndarray, shape (B, n)
        Inertias, kg·m² (N·m·s²).
    k : ndarray, shape (B, n - 1)
        Spring stiffnesses, N·m/rad.
    c : ndarray, shape (B, n - 1)
        Spring damping, N·m·s/rad.
    b : ndarray, shape (B, n)
        Viscous friction of each disk, N·m·s/rad.
    fc, fs : ndarray, shape (B, n)
        Coulomb and static friction of each disk, N·m (a disk with neither has no friction).
    """

    J: np.ndarray
    k: np.ndarray
    c: np.ndarray
    b: np.ndarray
    fc: np.ndarray
    fs: np.ndarray

    def __post_init__(self):
        J = np.atleast_2d(np.asarray(self.J, dtype=float))
        if J.ndim != 2 or J.shape[1] < 2:
            raise ValueError(f"ChainBatch: J must have shape (B, n) with n >= 2 disks, got {J.shape}")
        size, n = J.shape
        for name, per_disk in PER_DISK.items():
            v = np.asarray(getattr(self, name), dtype=float)
            want = (size, n if per_disk else n - 1)
            v = np.broadcast_to(v, want).copy() if v.shape != want and v.size in (1, want[1]) else v
            if v.shape != want:
                raise ValueError(f"ChainBatch: {name} has shape {v.shape} where ({size}, {want[1]}) is wanted")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"ChainBatch: {name} must be finite")
            object.__setattr__(self, name, v)
        for name in ("J", "k"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"ChainBatch: {name} must be positive for every chain")
        for name in ("c", "b", "fc"):
            if np.any(getattr(self, name) < 0):
                raise ValueError(f"ChainBatch: {name} must be non-negative for every chain")
        if np.any(self.fs < self.fc):
            raise ValueError("ChainBatch: fs must be at least fc on every disk of every chain")

    @classmethod
    def around(cls, chain: Chain, size: int | None = None, **arrays) -> ChainBatch:
        """``chain`` for every row, with the arrays given (shape (B, n) or (B, n − 1), or one row for
        all) replacing its own; ``size`` rows when no array gives the size."""
        unknown = set(arrays) - set(PER_DISK)
        if unknown:
            raise ValueError(f"ChainBatch.around: unknown array(s) {sorted(unknown)}; choose from {tuple(PER_DISK)}")
        sizes = {np.atleast_2d(v).shape[0] for v in arrays.values() if np.ndim(v) == 2}
        if len(sizes) > 1:
            raise ValueError(f"ChainBatch.around: arrays of different sizes {sorted(sizes)}")
        rows = sizes.pop() if sizes else (1 if size is None else int(size))
        values = {name: np.asarray(arrays.get(name, getattr(chain, name)), dtype=float) for name in PER_DISK}
        return cls(**{name: np.broadcast_to(v, (rows, v.shape[-1])).copy() for name, v in values.items()})

    @property
    def n(self) -> int:
        """Disks per chain."""
        return int(self.J.shape[1])

    def __len__(self) -> int:
        return int(self.J.shape[0])

    def take(self, sel) -> ChainBatch:
        """The chains ``sel`` (a slice, indices or a mask)."""
        return ChainBatch(**{name: getattr(self, name)[sel] for name in PER_DISK})

    def chain(self, i: int, checked: bool = True) -> Chain:
        """Chain ``i`` as :class:`~twomass.plant.chain.Chain` (its friction levels included);
        ``checked=False`` skips the plant file's schema (the batch's own checks held every row)."""
        values = {name: tuple(float(v) for v in getattr(self, name)[i]) for name in PER_DISK}
        if checked:
            return Chain(**values)
        chain = object.__new__(Chain)
        for name, v in values.items():
            object.__setattr__(chain, name, v)
        return chain

    def friction(self) -> np.ndarray:
        """Per chain and disk: does the disk have friction (``fc`` or ``fs`` above zero)? Shape (B, n)."""
        return (self.fc > 0) | (self.fs > 0)


@dataclass
class ChainBatchResult:
    """What :func:`simulate_chain_batch` computed for B chains of ``n`` disks.

    Attributes
    ----------
    t : ndarray, shape (M + 1,)
        Instants of the held pieces' ends, s (0, T, 2T, …, t_end).
    x : ndarray, shape (B, M + 1, 2n) or None
        States at those instants (``theta1 … thetan`` rad, ``omega1 … omegan`` rad/s); None unless
        ``states=True``.
    final : ndarray, shape (B, 2n)
        States at ``t_end``.
    modes : ndarray of int, shape (B, n)
        Every disk's mode at ``t_end`` (1 sliding forward, 0 stuck, −1 sliding backward; a disk
        without friction is 1).
    event_chain, event_t, event_kind, event_disk : ndarray
        Every event of every chain: its chain index, time (s), kind code (:data:`EVENT_KINDS`) and
        disk (1-based), in time order per chain.
    reversed : ndarray of bool, shape (B, n)
        Did the disk ever slide backward (a friction disk's mode −1; a disk without friction, its
        velocity below zero at an instant or an event)?
    extra : dict
        With ``after`` given: ``theta_last_p2p`` (B,) the last disk's angle peak to peak at the
        instants from ``after`` on (rad), ``spring_p2p`` (B, n − 1) every spring's torque peak to
        peak there (N·m); always ``peak_spring`` (B, n − 1), every spring's largest ``|torque|`` (N·m).
    fallbacks : int
        Chain-samples handed to the one-chain simulator.
    failed : dict
        Chains the one-chain simulator gave up on, by index: why (a disk that chatters, fs close to
        fc at a standstill). Their states are NaN from that sample on; the other chains go on.
    """

    t: np.ndarray
    x: np.ndarray | None
    final: np.ndarray
    modes: np.ndarray
    event_chain: np.ndarray
    event_t: np.ndarray
    event_kind: np.ndarray
    event_disk: np.ndarray
    reversed: np.ndarray
    extra: dict = field(default_factory=dict)
    fallbacks: int = 0
    failed: dict = field(default_factory=dict)

    def events_of(self, i: int) -> list[tuple[float, str, int]]:
        """Chain ``i``'s events as ``(t, kind, disk)``, in time order."""
        sel = np.nonzero(self.event_chain == i)[0]
        order = sel[np.argsort(self.event_t[sel], kind="stable")]
        return [(float(self.event_t[j]), EVENT_KINDS[int(self.event_kind[j])], int(self.event_disk[j])) for j in order]

    def stops_before(self, t: float, disk: int = 1) -> np.ndarray:
        """Per chain, the times ``disk`` (1-based) sticks before ``t`` (s)."""
        hit = (self.event_kind == _CODE["stick"]) & (self.event_t < t) & (self.event_disk == disk)
        return np.bincount(self.event_chain[hit], minlength=self.final.shape[0])


def simulate_chain_batch(
    batch: ChainBatch,
    u,
    T: float,
    t_end: float | None = None,
    *,
    states: bool = False,
    after: float | None = None,
) -> ChainBatchResult:
    """Simulate every chain of ``batch`` exactly from rest under one zero-order-hold torque on disk 1.

    Parameters
    ----------
    batch : ChainBatch
    u : array_like
        Input samples, N·m, each held for ``T``; zero afterwards.
    T : float
        Sample time, s.
    t_end : float, optional
        End of the simulation, s (default: end of the input).
    states : bool
        Keep every chain's state at every instant (memory ``B × M × 2n`` floats).
    after : float, optional
        Measure the residual vibration from this time on, s (the move's ``tf``).

    Returns
    -------
    ChainBatchResult
    """
    u = np.asarray(u, dtype=float).ravel()
    if not T > 0 or not np.all(np.isfinite(u)):
        raise ValueError(f"T must be positive (s) and u finite (N·m); got T = {T!r}")
    run = _BatchRun(batch, states, after)
    for duration, torque in _pieces(u, T, len(u) * T if t_end is None else t_end):
        run.hold(torque, duration)
    return run.result()


class _Flows:
    """Per mode code: every chain's ``M`` (columns layout, (m, m, B)), its spectral radius, and its
    flows per duration, computed for the chains that need them and kept."""

    def __init__(self, batch: ChainBatch):
        self.batch, self.n, self.size = batch, batch.n, len(batch)
        self.m = 2 * self.n + 2
        self.K, self.C = self._laplacians()
        self.base = self._base()
        self._M: dict = {}
        self._radius: dict = {}
        self._E: dict = {}

    def _laplacians(self) -> tuple[np.ndarray, np.ndarray]:
        """Every chain's stiffness ``K`` and damping ``C`` (springs' ``c`` and disks' ``b``), (B, n, n)."""
        b, n, size = self.batch, self.n, self.size
        K = np.stack([laplacian(row) for row in b.k]) if size else np.zeros((0, n, n))
        C = np.stack([laplacian(row) for row in b.c]) if size else np.zeros((0, n, n))
        return K, C + np.einsum("bi,ij->bij", b.b, np.eye(n))

    def _base(self) -> np.ndarray:
        """The sliding chain's augmented matrix without friction, (m, m, B)."""
        b, n, size, K, C = self.batch, self.n, self.size, self.K, self.C
        M = np.zeros((size, self.m, self.m))
        M[:, :n, n : 2 * n] = np.eye(n)
        M[:, n : 2 * n, :n] = -K / b.J[:, :, None]
        M[:, n : 2 * n, n : 2 * n] = -C / b.J[:, :, None]
        M[:, n, 2 * n] = 1.0 / b.J[:, 0]
        return np.moveaxis(M, 0, -1)

    def M(self, code: int, modes: np.ndarray) -> np.ndarray:
        """``M`` of mode code ``code`` (its disks' modes ``modes``, shape (n,)) for every chain."""
        hit = self._M.get(code)
        if hit is None:
            n, M = self.n, self.base.copy()
            for disk, mode in enumerate(modes):
                if mode == STUCK:
                    M[disk] = 0.0
                    M[n + disk] = 0.0
                else:
                    M[n + disk, 2 * n + 1] = -mode * self.batch.fc[:, disk] / self.batch.J[:, disk]
            hit = self._M[code] = M
        return hit

    def radius(self, code: int, modes: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """Spectral radius (1/s) of the chains ``sel`` in mode code ``code``, as the reference's."""
        have = self._radius.setdefault(code, np.full(self.size, np.nan))
        need = sel[np.isnan(have[sel])]
        if need.size:
            M = np.moveaxis(self.M(code, modes)[:, :, need], -1, 0)
            have[need] = np.abs(np.linalg.eigvals(M)).max(axis=-1)
        return have[sel]

    def flow(self, code: int, modes: np.ndarray, tau: float, sel: np.ndarray) -> np.ndarray:
        """``exp(M tau)`` of the chains ``sel`` in mode code ``code``, (m, m, len(sel))."""
        key = (code, round(tau, 15))
        entry = self._E.get(key)
        if entry is None:
            if len(self._E) > 64:
                self._E.clear()
            entry = self._E[key] = (np.empty((self.m, self.m, self.size)), np.zeros(self.size, bool))
        E, done = entry
        need = sel[~done[sel]]
        if need.size:
            radius = np.maximum(self.radius(code, modes, need), 1e-12)
            E[:, :, need] = _expm_columns(self.M(code, modes)[:, :, need], tau, radius, states=2 * self.n)
            done[need] = True
        return E if sel.size == self.size else E[:, :, sel]  # the whole batch: no copy


def _apply(E: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``E[:, :, b] @ z[:, b]`` for every b, summed in one order whatever the batch."""
    out = E[:, 0] * z[0]
    for j in range(1, z.shape[0]):
        out = out + E[:, j] * z[j]
    return out


class _BatchRun:
    """The batch's running state: time, states (columns layout), modes, the events so far."""

    def __init__(self, batch: ChainBatch, states: bool, after: float | None):
        self.batch, self.n, self.size = batch, batch.n, len(batch)
        self.flows = _Flows(batch)
        self.has_friction = batch.friction().T  # (n, B)
        self.x = np.zeros((2 * self.n, self.size))
        self.modes = np.where(self.has_friction, STUCK, SLIDE_FWD).astype(np.int8)  # (n, B); at rest
        self.K, self.C = self.flows.K, self.flows.C
        self.t, self.times = 0.0, [0.0]
        self.kept = [self.x.T.copy()] if states else None
        self.after = after
        self.events: list = []
        self.reversed = np.zeros((self.n, self.size), bool)
        self.fallbacks = 0
        self.failed: dict = {}
        self._dyn: dict = {}
        self._watch = _Watch(self, after)
        self._watch.see(self.t, self.x)

    def _moved_back(self) -> None:
        """A disk without friction moved back if its velocity is below zero at an instant."""
        self.reversed |= ~self.has_friction & (self.x[self.n :] < 0)

    # -- one held sample ---------------------------------------------------------------------------
    def hold(self, torque: float, duration: float) -> None:
        """Every chain over one held torque (N·m) for ``duration`` (s)."""
        z = np.vstack([self.x, np.full(self.size, torque), np.ones(self.size)])
        self._break_away(z)
        flagged = np.zeros(self.size, bool)
        if duration > 1e-15:
            codes = self._codes()
            for code in np.unique(codes):
                sel = np.nonzero(codes == code)[0]
                modes = self.modes[:, sel[0]]
                end, hit = self._advance(code, modes, sel, z[:, sel], duration)
                self.x[:, sel[~hit]] = end[: 2 * self.n, ~hit]
                flagged[sel[hit]] = True
        for i in np.nonzero(flagged)[0]:
            self._reference(int(i), torque, duration)
        self.t += duration
        self.times.append(self.t)
        self._moved_back()
        if self.kept is not None:
            self.kept.append(self.x.T.copy())
        self._watch.see(self.t, self.x)

    def _codes(self) -> np.ndarray:
        """Each chain's modes as one integer (base 3)."""
        return ((self.modes.astype(np.int64) + 1) * (3 ** np.arange(self.n))[:, None]).sum(axis=0)

    def _break_away(self, z: np.ndarray) -> None:
        """The reference's ``_resolve`` for every chain at once: a stuck disk whose ``|τ|`` reaches
        ``fs`` slides from zero velocity (an event at the sample's start)."""
        n = self.n
        for disk in range(n):
            stuck = np.nonzero((self.modes[disk] == STUCK) & self.has_friction[disk])[0]
            if not stuck.size:
                continue
            tau = self._torque_of(z[:, stuck], disk, stuck)
            go = np.abs(tau) >= self.batch.fs[stuck, disk]
            for i, direction in zip(stuck[go], np.where(tau[go] > 0, SLIDE_FWD, SLIDE_BACK), strict=True):
                self.modes[disk, i] = direction
                self.x[n + disk, i] = 0.0
                z[n + disk, i] = 0.0
                self.reversed[disk, i] |= direction == SLIDE_BACK
                self.events.append((int(i), self.t, _CODE["breakaway"], disk + 1))

    def _advance(self, code: int, modes: np.ndarray, sel: np.ndarray, z: np.ndarray, span: float):
        """The end state of the chains ``sel`` (one mode code) and which of them the screen flags."""
        end = _apply(self.flows.flow(code, modes, span, sel), z)
        disks = [d for d in range(self.n) if np.any(self.has_friction[d, sel])]
        if not disks:
            return end, np.zeros(sel.size, bool)
        radius = np.maximum(self.flows.radius(code, modes, sel), 1e-12)
        counts = np.maximum(1, np.ceil(span * radius / SCREEN_RADIUS)).astype(int)
        hit = np.zeros(sel.size, bool)
        M = self.flows.M(code, modes)
        M = M if sel.size == self.size else M[:, :, sel]
        for J in np.unique(counts):
            part = np.nonzero(counts == J)[0]
            if part.size == sel.size:
                hit = self._screen(code, modes, sel, M, z, span / J, int(J), disks)
            else:
                hit[part] = self._screen(code, modes, sel[part], M[:, :, part], z[:, part], span / J, int(J), disks)
        return end, hit

    def _screen(self, code, modes, sel, M, z, h: float, J: int, disks) -> np.ndarray:
        """Does any friction disk's event function reach zero, or its cubic dip, on the sub-grid? The
        reference's test (its start clamped at zero, as after an event just handled); a flagged
        chain's sample is the reference's own, so a flag it would not raise costs time, not truth."""
        step = self.flows.flow(code, modes, h, sel)
        grid = [z]
        for _ in range(J):
            grid.append(_apply(step, grid[-1]))
        values = [self._events(modes, sel, g, M, disks) for g in grid]
        values[0] = ([np.maximum(v, 0.0) for v in values[0][0]], values[0][1])  # as the reference's
        hit = np.zeros(sel.size, bool)
        for (v0, a0), (v1, a1) in zip(values[:-1], values[1:], strict=True):
            for r in range(len(v0)):
                hit |= (v1[r] <= 0) | _dips(v0[r], v1[r], a0[r], a1[r], h)
        return hit

    def _events(self, modes, sel, z, M, disks) -> tuple[list, list]:
        """Values and slopes of every friction disk's event functions at states ``z``."""
        n, dz = self.n, _apply(M, z)
        values, slopes = [], []
        for disk in disks:
            off = ~self.has_friction[disk, sel]  # a disk without friction in this chain: no event
            if modes[disk] != STUCK:
                values.append(np.where(off, np.inf, modes[disk] * z[n + disk]))
                slopes.append(modes[disk] * dz[n + disk])
                continue
            tau, dtau = self._torque_of(z, disk, sel), self._torque_of(dz, disk, sel)
            fs = self.batch.fs[sel, disk]
            values += [np.where(off, np.inf, fs - tau), np.where(off, np.inf, fs + tau)]
            slopes += [-dtau, dtau]
        return values, slopes

    def _torque_of(self, z: np.ndarray, disk: int, sel: np.ndarray) -> np.ndarray:
        """``τ_i`` of the chains ``sel``: the torque on ``disk`` other than its friction, N·m (the
        input's on disk 1; at rates ``z' `` the input's row is zero)."""
        n = self.n
        tau = np.zeros(z.shape[1])
        for j in range(n):
            tau = tau - self.K[sel, disk, j] * z[j] - self.C[sel, disk, j] * z[n + j]
        return tau + z[2 * n] if disk == 0 else tau

    # -- the reference, for one chain and one sample ------------------------------------------------
    def _reference(self, i: int, torque: float, duration: float) -> None:
        """Chain ``i``'s sample by the one-chain simulator: its events, its new state and modes."""
        self.fallbacks += 1
        dyn = self._dynamics(i)
        run = _Run(dyn, self.x[:, i].copy(), self.t)
        run.modes = tuple(int(self.modes[d, i]) for d in dyn.disks)
        try:
            run.hold(float(torque), float(duration))
        except RuntimeError as exc:  # the reference's own refusal (a chattering disk): this chain stops here
            self.failed[i] = str(exc)
            self.x[:, i] = np.nan
            return
        self.x[:, i] = run.x
        for d, mode in zip(dyn.disks, run.modes, strict=True):
            self.modes[d, i] = mode
        for knot in run.knots:
            for d, mode in zip(dyn.disks, knot[2], strict=True):
                self.reversed[d, i] |= mode == SLIDE_BACK
            self.reversed[:, i] |= ~self.has_friction[:, i] & (knot[1][self.n :] < 0)
        for e in run.events:
            self.events.append((i, e.t, _CODE[e.kind], e.disk))

    def _dynamics(self, i: int) -> _Dynamics:
        hit = self._dyn.get(i)
        if hit is None:
            chain = self.batch.chain(i, checked=False)
            hit = self._dyn[i] = _Dynamics(chain, chain.fc, chain.fs)
        return hit

    def result(self) -> ChainBatchResult:
        events = sorted(self.events, key=lambda e: (e[0], e[1]))
        cols = np.array(events, dtype=float).reshape(-1, 4)
        return ChainBatchResult(
            t=np.array(self.times),
            x=None if self.kept is None else np.stack(self.kept, axis=1),
            final=self.x.T.copy(),
            modes=self.modes.T.astype(int),
            event_chain=cols[:, 0].astype(int),
            event_t=cols[:, 1],
            event_kind=cols[:, 2].astype(int),
            event_disk=cols[:, 3].astype(int),
            reversed=self.reversed.T.copy(),
            extra=self._watch.extra(),
            fallbacks=self.fallbacks,
            failed=dict(self.failed),
        )


class _Watch:
    """Running extremes at the instants: every spring's peak ``|torque|``, and from ``after`` on the
    last disk's angle and every spring's torque (their peak to peak)."""

    def __init__(self, run: _BatchRun, after: float | None):
        self.run, self.after = run, after
        n, size = run.n, run.size
        self.k = run.batch.k.T  # (n - 1, B)
        self.peak = np.zeros((n - 1, size))
        self.lo = self.hi = None

    def see(self, t: float, x: np.ndarray) -> None:
        n = self.run.n
        springs = self.k * (x[: n - 1] - x[1:n])
        self.peak = np.maximum(self.peak, np.abs(springs))
        if self.after is None or t < self.after - 1e-12:
            return
        now = np.vstack([x[n - 1 : n], springs])
        if self.lo is None:
            self.lo, self.hi = now.copy(), now.copy()
        else:
            self.lo, self.hi = np.minimum(self.lo, now), np.maximum(self.hi, now)

    def extra(self) -> dict:
        out = {"peak_spring": self.peak.T.copy()}
        if self.after is not None:
            if self.lo is None:
                raise ValueError(f"after = {self.after!r} s is past the simulation's end ({self.run.t!r} s)")
            p2p = (self.hi - self.lo).T
            out |= {"theta_last_p2p": p2p[:, 0].copy(), "spring_p2p": p2p[:, 1:].copy()}
        return out


def _dips(v0, v1, a0, a1, h: float) -> np.ndarray:
    """Per chain: does the cubic through ``(v0, a0)`` and ``(v1, a1)`` over ``[0, h]`` dip to ≤ 0
    inside? (:func:`twomass.plant.chain_simulate._dips` on arrays.)"""
    easy = (v0 > 0) & (a0 >= 0) & (a1 <= 0)
    with np.errstate(invalid="ignore"):
        s = np.linspace(0.0, 1.0, 9)[1:-1][:, None]
        cubic = ((2 * s**3 - 3 * s**2 + 1) * v0 + (s**3 - 2 * s**2 + s) * h * a0
                 + (-2 * s**3 + 3 * s**2) * v1 + (s**3 - s**2) * h * a1)
    return ~easy & np.any(cubic <= 0, axis=0)

