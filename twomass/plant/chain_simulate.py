"""Exact stick–slip simulation of a chain of n disks, with friction on any disk (DESIGN.md §6).

Each disk with friction (``fc`` or ``fs`` above zero) is in one of three modes: sliding forward
(friction ``−fc``), sliding backward (``+fc``) or stuck (``θ`` held, ``ω = 0``, while the torque on
it other than friction, ``τ_i``, stays within ``±fs``). The disks' inertias are not coupled (springs
and dampers only), so each disk's mode is decided from the state alone. Under a held torque every
combination of modes is linear with constant forcing: a segment is integrated exactly with one
matrix exponential of the augmented state ``z = [x, u, 1]``, and the events — a sliding disk's
velocity reaching zero, a stuck disk's ``|τ_i|`` reaching ``fs`` — are roots of the exact solution:
screened on a sub-grid (values and slopes, a cubic's dip) and located by Brent's method.

Two disks with friction on disk 1 are the paper's plant: :func:`twomass.plant.simulate.simulate`
is its fast specialised twin, and the tests hold the two to the same trajectory.

>>> from twomass.plant.chain import Chain
>>> chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03)
>>> tr = simulate_chain(chain, [0.2] * 50, 2e-3, t_end=0.3)
>>> [e.kind for e in tr.events][:1], tr.x.shape[1]
(['breakaway'], 6)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from twomass.plant.chain import Chain, laplacian

__all__ = ["ChainEvent", "ChainTrajectory", "ChainStepper", "simulate_chain", "MAX_EVENTS_PER_SAMPLE"]

SLIDE_FWD, STUCK, SLIDE_BACK = 1, 0, -1
MODE_NAMES = {SLIDE_FWD: "sliding+", STUCK: "stuck", SLIDE_BACK: "sliding-"}

#: Largest ``spectral radius × sub-step`` of the event screen (the cubic through values and slopes
#: follows the event function closely below it).
SCREEN_RADIUS = 0.25

#: A sample with more events than this is refused (a chattering plant: fs ≈ fc at a standstill).
MAX_EVENTS_PER_SAMPLE = 1000


@dataclass(frozen=True)
class ChainEvent:
    """A mode change of one disk at time ``t`` (s): ``stick``, ``breakaway``, ``reversal``, ``touch``."""

    t: float
    kind: str
    disk: int  # 1-based
    x: tuple


class _Dynamics:
    """The chain's flows per mode combination, cached by mode and duration.

    The augmented state is ``z = [x (2n), u, 1]``: ``z' = M z`` with the input column on disk 1's
    velocity and the Coulomb bias of every sliding disk in the last column; a stuck disk's rows are
    zero.
    """

    def __init__(self, chain: Chain, fc: tuple, fs: tuple):
        self.chain, self.n = chain, chain.n
        self.fc, self.fs = np.asarray(fc, float), np.asarray(fs, float)
        self.disks = tuple(i for i in range(self.n) if self.fc[i] > 0 or self.fs[i] > 0)
        A, B = chain.matrices()
        self.A, self.B = A, B[:, 0]
        self.K, self.C = laplacian(chain.k), laplacian(chain.c) + np.diag(chain.b)
        self._M: dict = {}
        self._E: dict = {}

    def M(self, modes: tuple) -> np.ndarray:
        hit = self._M.get(modes)
        if hit is None:
            n = self.n
            M = np.zeros((2 * n + 2, 2 * n + 2))
            M[: 2 * n, : 2 * n] = self.A
            M[: 2 * n, 2 * n] = self.B
            for disk, mode in zip(self.disks, modes, strict=True):
                if mode == STUCK:
                    M[disk, :] = 0.0
                    M[n + disk, :] = 0.0
                else:
                    M[n + disk, 2 * n + 1] = -mode * self.fc[disk] / self.chain.J[disk]
            hit = self._M[modes] = M
        return hit

    def flow(self, modes: tuple, tau: float) -> np.ndarray:
        """``expm(M tau)``: ``z(tau) = E z(0)``; cached by mode and duration (rounded to 1e-15 s)."""
        key = (modes, round(tau, 15))
        hit = self._E.get(key)
        if hit is None:
            if len(self._E) > 4096:
                self._E.clear()
            hit = self._E[key] = expm(self.M(modes) * tau)
        return hit

    def flow_once(self, modes: tuple, tau: float) -> np.ndarray:
        """``expm(M tau)`` for a duration met once (a root search's), not cached."""
        return expm(self.M(modes) * tau)

    def screen(self, modes: tuple, span: float) -> tuple[int, float, np.ndarray]:
        """Sub-steps of a span: count ``J``, length ``h`` (s) and the stacked flows ``E(h)…E(Jh)``."""
        radius = max(self._radius(modes), 1e-12)
        J = max(1, math.ceil(span * radius / SCREEN_RADIUS))
        key = ("screen", modes, round(span, 15), J)
        hit = self._E.get(key)
        if hit is None:
            h = span / J
            step = self.flow(modes, h)
            stack = np.empty((J, *step.shape))
            power = step
            for j in range(J):
                stack[j] = power
                power = step @ power
            hit = self._E[key] = (J, h, stack)
        return hit

    @lru_cache(maxsize=64)  # noqa: B019 - one _Dynamics per simulation, a handful of modes
    def _radius(self, modes: tuple) -> float:
        return float(np.abs(np.linalg.eigvals(self.M(modes))).max())

    def torque(self, z: np.ndarray, disk: int) -> float:
        """``τ_i``: the torque on ``disk`` other than its friction, N·m (the input on disk 1)."""
        n = self.n
        tau = -(self.K[disk] @ z[:n]) - (self.C[disk] @ z[n : 2 * n])
        return float(tau + (z[2 * n] if disk == 0 else 0.0))

    def event_rows(self, modes: tuple) -> np.ndarray:
        """Rows ``r`` with ``r · z > 0`` while nothing happens: ``s ω_i`` for a sliding disk,
        ``fs_i ∓ τ_i`` for a stuck one."""
        n, rows = self.n, []
        for disk, mode in zip(self.disks, modes, strict=True):
            if mode != STUCK:
                row = np.zeros(2 * n + 2)
                row[n + disk] = mode
                rows.append(row)
                continue
            tau = np.zeros(2 * n + 2)
            tau[:n], tau[n : 2 * n] = -self.K[disk], -self.C[disk]
            if disk == 0:
                tau[2 * n] = 1.0
            for sign in (1.0, -1.0):
                row = -sign * tau
                row[2 * n + 1] = self.fs[disk]
                rows.append(row)
        return np.array(rows).reshape(-1, 2 * n + 2)


@dataclass
class ChainTrajectory:
    """Exact piecewise solution: knots at every sample instant and every event.

    Attributes
    ----------
    chain : Chain
    t : ndarray
        Knot times, s.
    x : ndarray, shape (len(t), 2n)
        States at the knots (``theta1 … thetan`` rad, ``omega1 … omegan`` rad/s).
    modes : ndarray of int, shape (len(t), len(friction_disks))
        Mode of each friction disk on the segment starting at each knot (1, 0, −1).
    u_knot : ndarray
        Torque held on the segment starting at each knot, N·m.
    u : ndarray
        Input samples, N·m.
    T : float
        Sample time, s.
    friction_disks : tuple of int
        The disks with friction, 1-based.
    events : list of ChainEvent
    """

    chain: Chain
    t: np.ndarray
    x: np.ndarray
    modes: np.ndarray
    u_knot: np.ndarray
    u: np.ndarray
    T: float
    friction_disks: tuple
    events: list = field(default_factory=list)
    fc: tuple = ()
    fs: tuple = ()

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def at(self, times) -> np.ndarray:
        """Exact states at times ``times`` (s) inside the simulation, shape (len(times), 2n)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if times.size and (times.min() < self.t[0] - 1e-12 or times.max() > self.t[-1] + 1e-12):
            raise ValueError(f"times must lie in [{self.t[0]}, {self.t[-1]}] s")
        dyn = _Dynamics(self.chain, self.fc, self.fs)
        k = np.clip(np.searchsorted(self.t, times + 1e-12, side="right") - 1, 0, len(self.t) - 1)
        out = np.empty((times.size, self.x.shape[1]))
        for j, (kj, tj) in enumerate(zip(k, times, strict=True)):
            tau = max(tj - self.t[kj], 0.0)
            z = np.r_[self.x[kj], self.u_knot[kj], 1.0]
            out[j] = (dyn.flow(tuple(self.modes[kj]), tau) @ z)[:-2] if tau > 0 else self.x[kj]
        return out

    def resample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(t, x)``: the states on a uniform grid of step ``dt`` (s) from 0 to the end."""
        if not dt > 0:
            raise ValueError(f"dt must be positive (s), got {dt!r}")
        times = np.arange(0.0, self.t_end + dt * 1e-9, dt)
        times = times[times <= self.t_end + 1e-12]
        return times, self.at(times)

    def spring_torques(self, x: np.ndarray | None = None) -> np.ndarray:
        """``k_i (θ_i − θ_(i+1))`` of every spring at the knots (or at states ``x``), N·m."""
        return self.chain.spring_torques(self.x if x is None else x)

    def sticks(self, disk: int, before: float = math.inf) -> int:
        """Times ``disk`` (1-based) sticks before ``before`` (s)."""
        return sum(1 for e in self.events if e.kind == "stick" and e.disk == disk and e.t < before)

    def reversed(self, disk: int = 1) -> bool:
        """Did ``disk`` (1-based, with friction) ever slide backward?"""
        if disk not in self.friction_disks:
            return bool(np.any(self.x[:, self.chain.n + disk - 1] < 0))
        return bool(np.any(self.modes[:, self.friction_disks.index(disk)] == SLIDE_BACK))

    def measures(self, theta_f: float, tf: float) -> dict:
        """What the run did, as plain JSON types: every disk's final error (rad, at the end of the
        simulation, less ``theta_f``) and final velocity (rad/s), the residual vibration after ``tf`` (s)
        — the last disk's and every spring's torque, peak to peak on the sample grid (rad, N·m) — and
        every friction disk's stops before ``tf``, reversals and events."""
        n = self.chain.n
        t, x = self.resample(self.T)
        after = t >= tf - 1e-12
        springs = self.spring_torques(x[after])
        return {
            "n_disks": n,
            "T": self.T,
            "tf": tf,
            "t_end": self.t_end,
            "theta_f": theta_f,
            "final_error": {f"theta{i + 1}": float(self.x[-1, i] - theta_f) for i in range(n)},
            "final_velocity": {f"omega{i + 1}": float(self.x[-1, n + i]) for i in range(n)},
            "residual_vibration": {f"theta{n}_p2p": float(np.ptp(x[after, n - 1]))}
            | {f"spring{i + 1}_p2p": float(np.ptp(springs[:, i])) for i in range(n - 1)},
            "friction_disks": list(self.friction_disks),
            "sticks_before_tf": {f"disk{d}": self.sticks(d, before=tf - 1e-9) for d in self.friction_disks},
            "reversed": {f"disk{d}": self.reversed(d) for d in self.friction_disks},
            "events": [{"t": e.t, "kind": e.kind, "disk": e.disk} for e in self.events],
        }

    def to_frame(self):
        """Knots as a DataFrame: ``t, u, theta1 … omegan, spring1 …`` (N·m) and one mode column per
        friction disk (``mode1``, …)."""
        import pandas as pd

        df = pd.DataFrame(self.x, columns=list(self.chain.state_names()))
        df.insert(0, "t", self.t)
        df.insert(1, "u", self.u_knot)
        for i, col in enumerate(self.spring_torques().T, start=1):
            df[f"spring{i}"] = col
        for j, disk in enumerate(self.friction_disks):
            df[f"mode{disk}"] = [MODE_NAMES[int(m)] for m in self.modes[:, j]]
        return df

    def plot(self, theta_f: float | None = None, ax=None, path=None):
        """Every disk's angle, ω₁ and every spring's torque against time
        (:func:`twomass.analysis.plots.plot_chain_trajectory`); returns its ``Plot``."""
        from twomass.analysis.plots import plot_chain_trajectory

        return plot_chain_trajectory(self, theta_f=theta_f, ax=ax, path=path)


def simulate_chain(
    chain: Chain,
    u,
    T: float,
    t_end: float | None = None,
    x0=None,
    fc=None,
    fs=None,
) -> ChainTrajectory:
    """Simulate a chain exactly under a zero-order-hold torque on disk 1.

    Parameters
    ----------
    chain : Chain
        The plant; its ``fc``, ``fs`` per disk unless given.
    u : array_like
        Input samples, N·m, each held for ``T``; zero afterwards.
    T : float
        Sample time, s.
    t_end : float, optional
        End of the simulation, s (default: end of the input); may exceed it.
    x0 : array_like, optional
        Initial state (``2n`` values, rad and rad/s; default rest at 0).
    fc, fs : sequence of float, optional
        Coulomb and static friction per disk for this run, N·m (default the chain's).

    Returns
    -------
    ChainTrajectory
    """
    u = np.asarray(u, dtype=float).ravel()
    if not T > 0 or not np.all(np.isfinite(u)):
        raise ValueError(f"T must be positive (s) and u finite (N·m); got T = {T!r}")
    fc = chain.fc if fc is None else tuple(float(v) for v in fc)
    fs = chain.fs if fs is None else tuple(float(v) for v in fs)
    dyn = _Dynamics(chain, fc, fs)
    x = np.zeros(2 * chain.n) if x0 is None else np.asarray(x0, dtype=float).copy()
    run = _Run(dyn, x, 0.0)
    for duration, torque in _pieces(u, T, len(u) * T if t_end is None else t_end):
        run.hold(torque, duration)
    return run.trajectory(u, T)


class ChainStepper:
    """One held torque at a time, exactly: the state after ``dt`` s (the virtual rig's physics).

    A friction disk at exactly zero velocity is stuck (it breaks away when its torque reaches
    ``fs``), as after a stick event of :func:`simulate_chain`, which steps the same way; the flows
    are cached per friction draw.

    >>> from twomass.plant.chain import Chain
    >>> st = ChainStepper(Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03))
    >>> x = st.advance([0.0] * 6, 0.2, 5e-3)   # from rest, 0.2 N·m for 5 ms
    >>> bool(x[3] > 0)
    True
    """

    def __init__(self, chain: Chain):
        self.chain = chain
        self._dyn: _Dynamics | None = None

    def advance(self, x, u: float, dt: float, fc=None, fs=None) -> np.ndarray:
        """The state ``dt`` s (≥ 0) after ``x`` (2n: rad, rad/s) under torque ``u`` (N·m) on disk 1,
        with this run's friction per disk ``fc``, ``fs`` (N·m; default the chain's)."""
        fc = self.chain.fc if fc is None else tuple(float(v) for v in fc)
        fs = self.chain.fs if fs is None else tuple(float(v) for v in fs)
        if self._dyn is None or (tuple(self._dyn.fc), tuple(self._dyn.fs)) != (fc, fs):
            self._dyn = _Dynamics(self.chain, fc, fs)
        run = _Run(self._dyn, np.array(x, dtype=float), 0.0)
        if dt > 0:
            run.hold(float(u), float(dt))
        return run.x


def _pieces(u: np.ndarray, T: float, t_end: float):
    """``(duration, torque)`` of every held piece: the samples, then zero torque to ``t_end``."""
    tf = len(u) * T
    for j, value in enumerate(u):
        if j * T >= t_end - 1e-12:
            return
        yield min(T, t_end - j * T), float(value)
    rest = t_end - tf
    while rest > 1e-12:
        yield min(T, rest), 0.0
        rest -= T


class _Run:
    """The simulation's running state: time, state, modes, and the knots and events so far."""

    def __init__(self, dyn: _Dynamics, x: np.ndarray, t: float):
        self.dyn, self.x, self.t = dyn, x, t
        n = dyn.n
        self.modes = tuple(
            (SLIDE_FWD if x[n + d] > 0 else SLIDE_BACK) if x[n + d] != 0 else STUCK for d in dyn.disks
        )
        self.knots: list = []
        self.events: list = []

    def hold(self, torque: float, duration: float) -> None:
        """Integrate one held torque for ``duration`` (s), through every event in it."""
        end, count = self.t + duration, 0
        while True:
            self._resolve(torque)
            self.knots.append((self.t, self.x.copy(), self.modes, torque))
            span = end - self.t
            if span <= 1e-15:
                break
            hit = self._first_event(torque, span)
            if hit is None:
                self.x = (self.dyn.flow(self.modes, span) @ self._z(torque))[:-2]
                self.t = end
                break
            tau, row = hit
            self.x = (self.dyn.flow_once(self.modes, tau) @ self._z(torque))[:-2]
            self.t += tau
            self._switch(row, torque)
            count += 1
            if count > MAX_EVENTS_PER_SAMPLE:
                raise RuntimeError(
                    f"more than {MAX_EVENTS_PER_SAMPLE} friction events in one sample at "
                    f"t = {self.t:.6f} s (a disk chatters: fs close to fc at a standstill)"
                )
        self.t = end

    def _z(self, torque: float) -> np.ndarray:
        return np.r_[self.x, torque, 1.0]

    def _resolve(self, torque: float) -> None:
        """Modes that the state decides now: a stuck disk whose ``|τ|`` reached ``fs`` breaks away; a
        disk at zero velocity not held by its friction slides."""
        n, modes = self.dyn.n, list(self.modes)
        for j, disk in enumerate(self.dyn.disks):
            if modes[j] != STUCK:
                continue
            tau = self.dyn.torque(self._z(torque), disk)
            if abs(tau) >= self.dyn.fs[disk]:
                modes[j] = SLIDE_FWD if tau > 0 else SLIDE_BACK
                self.x[n + disk] = 0.0
                self._event("breakaway", disk)
        self.modes = tuple(modes)

    def _switch(self, row: int, torque: float) -> None:
        """The mode change of the event row ``row`` (in :meth:`_Dynamics.event_rows` order)."""
        n, j = self.dyn.n, self._row_disk(row)
        disk, was = self.dyn.disks[j], self.modes[j]
        self.x[n + disk] = 0.0
        modes = list(self.modes)
        if was == STUCK:
            tau = self.dyn.torque(self._z(torque), disk)
            modes[j], kind = (SLIDE_FWD if tau > 0 else SLIDE_BACK), "breakaway"
        else:
            tau = self.dyn.torque(self._z(torque), disk)
            if abs(tau) < self.dyn.fs[disk]:
                modes[j], kind = STUCK, "stick"
            else:
                modes[j] = SLIDE_FWD if tau > 0 else SLIDE_BACK
                kind = "touch" if modes[j] == was else "reversal"
        self.modes = tuple(modes)
        self._event(kind, disk)

    def _row_disk(self, row: int) -> int:
        """Index in ``dyn.disks`` of the friction disk an event row belongs to."""
        seen = 0
        for j, mode in enumerate(self.modes):
            seen += 1 if mode != STUCK else 2
            if row < seen:
                return j
        raise IndexError(row)

    def _event(self, kind: str, disk: int) -> None:
        self.events.append(ChainEvent(self.t, kind, disk + 1, tuple(self.x)))

    def _first_event(self, torque: float, span: float):
        """``(tau, row)`` of the first event in ``(0, span]``, or None."""
        rows = self.dyn.event_rows(self.modes)
        if rows.shape[0] == 0:
            return None
        M = self.dyn.M(self.modes)
        J, h, stack = self.dyn.screen(self.modes, span)
        z0 = self._z(torque)
        Z = np.vstack([z0, stack @ z0])  # (J + 1, 2n + 2)
        values, slopes = Z @ rows.T, Z @ (rows @ M).T
        values[0] = np.maximum(values[0], 0.0)  # an event just handled starts its row at zero
        for j in range(J):
            found = self._in_substep(rows, Z[j], values[j : j + 2], slopes[j : j + 2], h, torque)
            if found is not None:
                return j * h + found[0], found[1]
        return None

    def _in_substep(self, rows, z, values, slopes, h: float, torque: float):
        """The first root in one sub-step from ``z``: a sign change, or a dip of the cubic through
        the end values and slopes that a finer look confirms."""
        best = None
        for r in range(rows.shape[0]):
            v0, v1, a0, a1 = values[0, r], values[1, r], slopes[0, r], slopes[1, r]
            if v1 > 0 and not _dips(v0, v1, a0, a1, h):
                continue
            root = self._root(rows[r], z, h, v1)
            if root is not None and (best is None or root < best[0]):
                best = (root, r)
        return best

    def _root(self, row: np.ndarray, z: np.ndarray, h: float, end_value: float):
        def g(tau):
            return float(row @ (self.dyn.flow_once(self.modes, tau) @ z))

        lo = 0.0
        if end_value > 0:  # a dip: look for the sign change on a fine grid
            grid = np.linspace(0.0, h, 33)[1:]
            vals = np.array([g(s) for s in grid])
            below = np.nonzero(vals <= 0)[0]
            if below.size == 0:
                return None
            hi = float(grid[below[0]])
            lo = float(grid[below[0] - 1]) if below[0] > 0 else 0.0
        else:
            hi = h
        if g(lo) <= 0:  # the row starts at zero (an event just handled): the root is its next one
            lo = min(hi, max(lo, 1e-15))
            if g(lo) <= 0:
                return lo
        if g(hi) > 0:  # the screen's flow (powers of a sub-step's) put the end at or below zero, the
            return hi  # direct one a rounding above it: the event is at the sub-step's end
        return brentq(g, lo, hi, xtol=1e-16, rtol=4 * np.finfo(float).eps, maxiter=200)

    def trajectory(self, u: np.ndarray, T: float) -> ChainTrajectory:
        self.knots.append((self.t, self.x.copy(), self.modes, 0.0))
        t = np.array([k[0] for k in self.knots])
        x = np.array([k[1] for k in self.knots])
        modes = np.array([k[2] for k in self.knots], dtype=int).reshape(len(self.knots), len(self.dyn.disks))
        u_knot = np.array([k[3] for k in self.knots])
        return ChainTrajectory(
            self.dyn.chain,
            t,
            x,
            modes,
            u_knot,
            u,
            T,
            tuple(d + 1 for d in self.dyn.disks),
            self.events,
            tuple(self.dyn.fc),
            tuple(self.dyn.fs),
        )


def _dips(v0: float, v1: float, a0: float, a1: float, h: float) -> bool:
    """Does the cubic through ``(v0, a0)`` and ``(v1, a1)`` over ``[0, h]`` dip to ≤ 0 inside?"""
    if v0 > 0 and a0 >= 0 and a1 <= 0:
        return False  # rising then falling to a positive end: concave-ish, stays above its ends
    s = np.linspace(0.0, 1.0, 9)[1:-1]
    cubic = (
        (2 * s**3 - 3 * s**2 + 1) * v0
        + (s**3 - 2 * s**2 + s) * h * a0
        + (-2 * s**3 + 3 * s**2) * v1
        + (s**3 - s**2) * h * a1
    )
    return bool(np.any(cubic <= 0))
