"""Exact stick–slip simulation of the two-mass plant (../shared/DESIGN.md §1).

The plant has three modes: sliding forward (``omega1 > 0``, friction ``+fc``),
sliding backward (``omega1 < 0``, friction ``-fc``) and stuck (``omega1 = 0``,
inertia 1 held while ``|usum| < fs``, ``usum = u - k (theta1 - theta2) - c (omega1 - omega2)``).
Under a piecewise-constant input every mode is linear with constant forcing,
so each segment is integrated exactly with a matrix exponential and the
events (``omega1`` reaching zero, ``|usum|`` reaching ``fs``) are located by
root finding on the exact solution — no small fixed step.

Friction may vary with angle (a warped brake disk, :class:`Friction`): then
``fc`` and ``fs`` are evaluated at the angle reached at the start of each
input sample and held for that sample (the angle moves a few mrad per
sample); this is the only approximation, and it is off by default.

:func:`simulate_ivp` integrates the same model with
:func:`scipy.integrate.solve_ivp` and events, as an independent reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from twomass.core.limits import check_step
from twomass.core.profiles import hold_average, keep_every  # noqa: F401 - their old home, kept importable
from twomass.plant.model import Parameters, state_space
from twomass.plant.taylor import (
    DEGREE,
    MAX_RADIUS,
    SUM_RADIUS,
    breakaway_root,
    first_root,
    scaled_powers,
    series_sum,
)

__all__ = [
    "Friction",
    "Event",
    "Trajectory",
    "simulate",
    "simulate_ivp",
    "keep_every",
    "hold_average",
    "hermite_dip",
]

SLIDE_FWD, STUCK, SLIDE_BACK = 1, 0, -1
MODE_NAMES = {SLIDE_FWD: "sliding+", STUCK: "stuck", SLIDE_BACK: "sliding-"}


@dataclass(frozen=True)
class Friction:
    """Friction seen in one run: Coulomb and static levels with an angle warp.

    ``fc(theta1) = fc * (1 + warp * sin(theta1 + phase))`` and likewise ``fs``.

    Parameters
    ----------
    fc, fs : float
        Coulomb and static friction torque, N·m.
    warp : float
        Relative amplitude of the once-per-revolution variation (0 = none).
    phase : float
        Phase of the variation, rad.
    """

    fc: float
    fs: float
    warp: float = 0.0
    phase: float = 0.0

    @classmethod
    def of(cls, params: Parameters) -> Friction:
        return cls(params.fc, params.fs)

    def at(self, theta1: float) -> tuple[float, float]:
        """``(fc, fs)`` at angle ``theta1`` (rad), N·m."""
        if self.warp == 0.0:
            return self.fc, self.fs
        g = 1.0 + self.warp * math.sin(theta1 + self.phase)
        return self.fc * g, self.fs * g


@dataclass(frozen=True)
class Event:
    """A mode change: ``kind`` is ``stick``, ``breakaway``, ``reversal`` or ``touch``."""

    t: float
    kind: str
    mode: int
    x: tuple


# -- exact flows -------------------------------------------------------------
#: Largest ``spectral radius x duration`` for which a one-off flow is the Taylor series' sum.
ONCE_RADIUS = SUM_RADIUS


class _Flows:
    """Matrix exponentials of the sliding and stuck dynamics, cached by duration."""

    def __init__(self, params: Parameters):
        A, B = state_space(params)
        self.A, self.B = A, B[:, 0]
        As = A.copy()
        As[0, :] = 0.0  # theta1 held
        As[2, :] = 0.0  # omega1 = 0
        self.As = As
        self._cache: dict = {}
        Ma = np.zeros((5, 5))  # sliding, with the net torque w as a constant fifth state
        Ma[:4, :4], Ma[:4, 4] = A, self.B
        self.slide_series = scaled_powers(Ma)
        self.stuck_series = scaled_powers(As)
        self.radius = float(max(np.abs(np.linalg.eigvals(A)).max(), np.abs(np.linalg.eigvals(As)).max()))
        self._slide_flat = self.slide_series.reshape(DEGREE + 1, 25)
        self._stuck_flat = self.stuck_series.reshape(DEGREE + 1, 16)

    def _room(self):
        if len(self._cache) > 20_000:  # long sessions (the virtual rig): keep memory bounded
            self._cache.clear()

    def slide(self, tau: float):
        """``(Phi, Gamma)``: ``x(tau) = Phi x0 + Gamma w`` with ``w = u - s*fc``."""
        self._room()
        key = ("s", round(tau, 15))
        hit = self._cache.get(key)
        if hit is None:
            M = np.zeros((5, 5))
            M[:4, :4] = self.A
            M[:4, 4] = self.B
            E = expm(M * tau)
            hit = self._cache[key] = (E[:4, :4], E[:4, 4])
        return hit

    def stuck(self, tau: float):
        """``Phi``: ``x(tau) = Phi x0`` with inertia 1 stuck; cached by duration."""
        self._room()
        key = ("k", round(tau, 15))
        hit = self._cache.get(key)
        if hit is None:
            hit = self._cache[key] = expm(self.As * tau)
        return hit

    def slide_once(self, tau: float):
        """:meth:`slide` for a duration met once (an event's, the rest of a sample): not cached.

        Within :data:`ONCE_RADIUS` the Taylor series' sum (one small matrix
        product, about a tenth of a matrix exponential's cost; exact to
        rounding, as ``expm`` is), else :meth:`slide`.
        """
        if self.radius * tau <= ONCE_RADIUS:
            E = series_sum(self._slide_flat, tau).reshape(5, 5)
            return E[:4, :4], E[:4, 4]
        return self.slide(tau)

    def stuck_once(self, tau: float):
        """:meth:`stuck` for a duration met once: the Taylor series' sum within :data:`ONCE_RADIUS`."""
        if self.radius * tau <= ONCE_RADIUS:
            return series_sum(self._stuck_flat, tau).reshape(4, 4)
        return self.stuck(tau)

    def chunk(self, T: float, K: int):
        """Stacked powers for K steps of T: ``X[1..K] = P x0 + G w``.

        Built once per step for the largest K asked so far; a shorter chunk is
        its leading block (the stacking is the same for every length).
        """
        key = ("c", round(T, 15))
        hit = self._cache.get(key)
        if hit is not None and hit[0].shape[0] >= 4 * K:
            P, G, Ps = hit
            return P[: 4 * K], G[: 4 * K, :K], Ps[: 4 * K]
        self._cache[key] = self._stacked(T, max(K, 64))
        return self.chunk(T, K)

    def _stacked(self, T: float, K: int):
        """``(P, G, Ps)`` of K steps of T, sliding (P, G) and stuck (Ps)."""
        Ad, bd = self.slide(T)
        P = np.empty((K, 4, 4))
        h = np.empty((K, 4))  # Ad^i bd
        Pi, hi = Ad.copy(), bd.copy()
        for i in range(K):
            P[i] = Pi
            h[i] = hi
            Pi = Ad @ Pi
            hi = Ad @ hi
        G = np.zeros((K, 4, K))
        for i in range(K):  # x(i+1) = sum_{m<=i} Ad^(i-m) bd w_m
            G[i, :, : i + 1] = h[i::-1].T
        Ps = np.empty((K, 4, 4))
        Es = self.stuck(T)
        Pi = Es.copy()
        for i in range(K):
            Ps[i] = Pi
            Pi = Es @ Pi
        return P.reshape(4 * K, 4), G.reshape(4 * K, K), Ps.reshape(4 * K, 4)


def _flows(params: Parameters) -> _Flows:
    """The flows of ``params``' dynamics, shared by every plant with the same J1, J2, k, c, b1.

    The friction (fc, fs) enters the flows only as a bias, so plants that differ
    in friction alone (a Monte Carlo of friction scatter) share one cache.
    """
    return _flows_of(params.J1, params.J2, params.k, params.c, params.b1)


@lru_cache(maxsize=32)
def _flows_of(J1: float, J2: float, k: float, c: float, b1: float) -> _Flows:
    return _Flows(Parameters(J1=J1, J2=J2, k=k, fc=0.0, fs=0.0, c=c, b1=b1))


# -- trajectory ----------------------------------------------------------------
@dataclass
class Trajectory:
    """Exact piecewise solution of a simulation.

    Attributes
    ----------
    params : Parameters
    t : ndarray
        Knot times, s: every input sample instant and every event.
    x : ndarray, shape (len(t), 4)
        States at the knots, rad and rad/s.
    mode : ndarray of int
        Mode of the segment starting at each knot (1 sliding forward, 0 stuck,
        -1 sliding backward).
    w : ndarray
        Net torque ``u - s*fc`` of the sliding segment starting at each knot, N·m.
    u : ndarray
        Input samples, N·m; ``u_at(t)`` gives the held value.
    T : float
        Input step, s (nominal; see ``durations`` under timing jitter).
    events : list of Event
    durations : ndarray or None
        Actual duration of each input sample, s, when jittered.
    """

    params: Parameters
    t: np.ndarray
    x: np.ndarray
    mode: np.ndarray
    w: np.ndarray
    u: np.ndarray
    T: float
    events: list = field(default_factory=list)
    durations: np.ndarray | None = None

    # ---- queries
    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def input_edges(self) -> np.ndarray:
        d = self.durations if self.durations is not None else np.full(len(self.u), self.T)
        return np.concatenate([[0.0], np.cumsum(d)])

    def u_at(self, t) -> np.ndarray:
        """Held input at times ``t`` (s), N·m; zero after the profile ends."""
        edges = self.input_edges()
        # the same tolerance as ``at``: a time on a sample's edge holds that sample's input,
        # whichever way the edge's sum of durations rounded
        idx = np.searchsorted(edges, np.asarray(t, dtype=float) + 1e-12, side="right") - 1
        out = np.zeros(np.shape(idx))
        ok = (idx >= 0) & (idx < len(self.u))
        out[ok] = self.u[idx[ok]]
        return out

    def at(self, times) -> np.ndarray:
        """Exact states at arbitrary times (s), shape (len(times), 4)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if times.size and (times.min() < self.t[0] - 1e-12 or times.max() > self.t[-1] + 1e-12):
            raise ValueError(f"times must lie in [{self.t[0]}, {self.t[-1]}] s")
        flows = _flows(self.params)
        k = np.clip(np.searchsorted(self.t, times + 1e-12, side="right") - 1, 0, len(self.t) - 1)
        tau = np.maximum(times - self.t[k], 0.0)
        out = self.x[k].copy()
        # offsets of a few ns (rounding between k*dt and summed knot times, long profiles): the
        # Taylor series to third order, all points at once (truncation ~ (30 tau)^4/24, below rounding)
        tiny = (tau > 1e-12) & (tau <= 1e-6)
        if tiny.any():
            out[tiny] = self._taylor_near(flows, k[tiny], tau[tiny])
        # otherwise one matrix exponential per distinct offset and mode, applied to all its points
        idx = np.nonzero(tau > 1e-6)[0]
        if idx.size:
            keys = np.round(tau[idx], 13)
            modes = self.mode[k[idx]]
            order = np.lexsort((modes, keys))
            cuts = np.nonzero((np.diff(keys[order]) != 0) | (np.diff(modes[order]) != 0))[0] + 1
            for group in np.split(order, cuts):
                sel, key, m = idx[group], float(keys[group[0]]), int(modes[group[0]])
                x0 = self.x[k[sel]]
                if m == STUCK:
                    out[sel] = x0 @ flows.stuck(key).T
                else:
                    Phi, gam = flows.slide(key)
                    out[sel] = x0 @ Phi.T + np.outer(self.w[k[sel]], gam)
        return out

    def _taylor_near(self, flows: _Flows, k: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """States a tiny ``tau`` (s) after knots ``k``: the flow's Taylor series to third order."""
        x0 = self.x[k]
        stuck = self.mode[k] == STUCK
        d1 = x0 @ flows.A.T + np.outer(self.w[k], flows.B)
        d1[stuck] = x0[stuck] @ flows.As.T
        d2 = d1 @ flows.A.T
        d2[stuck] = d1[stuck] @ flows.As.T
        d3 = d2 @ flows.A.T
        d3[stuck] = d2[stuck] @ flows.As.T
        t = tau[:, None]
        return x0 + t * d1 + t**2 / 2 * d2 + t**3 / 6 * d3

    def resample(self, dt: float, t_end: float | None = None) -> Samples:
        """States on a uniform grid of step ``dt`` (s) from 0 to ``t_end``."""
        if not dt > 0:
            raise ValueError(f"dt must be positive (s), got {dt!r}")
        t_end = self.t_end if t_end is None else t_end
        times = np.arange(0.0, t_end + dt * 1e-9, dt)
        times = times[times <= self.t_end + 1e-12]
        return Samples(times, self.at(times), self.u_at(times), self.params.k)

    def spring_torque(self) -> np.ndarray:
        """``k (theta1 - theta2)`` at the knots, N·m."""
        return self.params.k * (self.x[:, 0] - self.x[:, 1])

    def stops_before(self, t: float) -> int:
        """Times inertia 1 sticks before ``t`` (s)."""
        return sum(1 for e in self.events if e.kind == "stick" and e.t < t)

    def reversed(self) -> bool:
        """Did inertia 1 ever slide backward?"""
        return bool(np.any(self.mode == SLIDE_BACK))

    def to_frame(self):
        """Knots as a pandas DataFrame (t, u, theta1, theta2, omega1, omega2, mode, spring_torque)."""
        import pandas as pd

        df = pd.DataFrame(self.x, columns=["theta1", "theta2", "omega1", "omega2"])
        df.insert(0, "t", self.t)
        df.insert(1, "u", self.u_at(self.t))
        df["mode"] = [MODE_NAMES[int(m)] for m in self.mode]
        df["spring_torque"] = self.spring_torque()
        return df

    def plot(self, ax=None, dt: float | None = None, label: str | None = None, path=None):
        """Angles, velocity of inertia 1 (stuck spans shaded) and spring torque against time.

        Returns a :class:`twomass.analysis.plots.Plot`.
        """
        from twomass.analysis.plots import plot_trajectory

        return plot_trajectory(self, ax=ax, dt=dt, label=label, path=path)


@dataclass(frozen=True)
class Samples:
    """Uniformly sampled trajectory: t (s), x (rad, rad/s), u (N·m)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    k: float

    def spring_torque(self) -> np.ndarray:
        return self.k * (self.x[:, 0] - self.x[:, 1])


# -- the simulator -------------------------------------------------------------
def _usum(params: Parameters, u: float, x) -> float:
    """Torque on inertia 1 other than friction, N·m."""
    return u - params.k * (x[0] - x[1]) - params.c * (x[2] - x[3]) - params.b1 * x[2]


def _after_zero_velocity(params, u, x, fs, was):
    """Mode once omega1 is exactly zero: stick, or slide in the direction of usum."""
    us = _usum(params, u, x)
    if abs(us) < fs:
        return STUCK, "stick"
    s = SLIDE_FWD if us > 0 else SLIDE_BACK
    if was == STUCK:
        return s, "breakaway"
    return s, ("touch" if s == was else "reversal")


def hermite_dip(w0, w1, a0, a1, h):
    """True where the cubic through (w0, a0) and (w1, a1) over [0, h] dips to <= 0."""
    s = np.linspace(0.0, 1.0, 9)[1:-1, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    cubic = h00 * w0 + h10 * h * a0 + h01 * w1 + h11 * h * a1
    return np.any(cubic <= 0, axis=0)


def _stop_time(flows: _Flows, x_start, w: float, s: int, span: float, w_start: float):
    """First time in (0, span] at which s*omega1 reaches zero while sliding, or None.

    The Taylor series of the exact flow about the interval's start when it
    converges fast (:mod:`twomass.plant.taylor`), else matrix exponentials on a grid.
    """
    if flows.radius * span <= MAX_RADIUS:
        c = s * (flows.slide_series @ np.append(x_start, w))[:, 2]
        return first_root(c, span)

    def om(tau):
        Phi, gam = flows.slide(tau)
        return s * (Phi[2] @ x_start + gam[2] * w)

    grid = np.linspace(0.0, span, 33)
    vals = np.array([w_start] + [om(g) for g in grid[1:]])
    hit = np.nonzero(vals[1:] <= 0)[0]
    if hit.size == 0:
        return None
    q = hit[0] + 1
    return brentq(om, grid[q - 1], grid[q], xtol=1e-15, rtol=1e-14) if vals[q - 1] > 0 else 0.0


def _breakaway_time(p: Parameters, flows: _Flows, x_start, u: float, fs: float, span: float) -> float:
    """Time in (0, span] at which |usum| reaches fs while stuck (known to happen in the interval)."""
    if flows.radius * span <= MAX_RADIUS:
        tau = breakaway_root(flows.stuck_series @ x_start, u, fs, p.k, p.c, span)
        if tau is not None:
            return tau

    def g(tau):
        return abs(_usum(p, u, flows.stuck(tau) @ x_start)) - fs

    grid = np.linspace(0.0, span, 17)
    q = next(q for q in range(1, len(grid)) if g(grid[q]) >= 0)
    return brentq(g, grid[q - 1], grid[q], xtol=1e-15, rtol=1e-14)


def simulate(
    params: Parameters,
    u,
    T: float,
    t_end: float | None = None,
    x0=None,
    friction: Friction | None = None,
    durations=None,
    chunk: int = 64,
) -> Trajectory:
    """Simulate the full stick–slip model under a zero-order-hold input.

    Parameters
    ----------
    params : Parameters
        Plant (friction levels from ``friction`` when given).
    u : array_like
        Input samples, N·m, each held for ``T``; zero afterwards.
    T : float
        Sample time, s.
    t_end : float, optional
        End of the simulation, s (default: end of the input); may exceed it.
    x0 : array_like, optional
        Initial state ``[theta1, theta2, omega1, omega2]`` (default rest at 0).
    friction : Friction, optional
        Per-run friction (levels, angle warp); default ``params.fc``, ``params.fs``.
    durations : array_like, optional
        Actual duration of each input sample, s (timing jitter); default all ``T``.
    chunk : int
        Samples propagated at once while nothing happens (speed only).

    Returns
    -------
    Trajectory
    """
    u = np.asarray(u, dtype=float).ravel()
    schedule = _Schedule.of(u, T, t_end, durations)
    run = _Run(params, friction or Friction.of(params), schedule, x0, chunk)
    run.start()
    run.integrate()
    return run.trajectory(u, T, None if durations is None else schedule.dd[: len(u)])


@dataclass(frozen=True)
class _Schedule:
    """The held inputs to integrate: the profile, then zeros in steps of T up to t_end."""

    uu: np.ndarray  # N·m per interval
    dd: np.ndarray  # s per interval
    edges: np.ndarray  # interval boundaries, s
    t_end: float
    uniform: bool

    @classmethod
    def of(cls, u: np.ndarray, T: float, t_end, durations) -> _Schedule:
        T = check_step(T)
        if not np.all(np.isfinite(u)):
            raise ValueError("u must be finite")
        if durations is None:
            dur, uniform = np.full(len(u), T), True
        else:
            dur = np.asarray(durations, dtype=float)
            if dur.shape != u.shape or np.any(dur <= 0):
                raise ValueError("durations must be positive, one per input sample")
            uniform = False
        t_in = float(dur.sum())
        t_end = t_in if t_end is None else float(t_end)
        if t_end < 0:
            raise ValueError(f"t_end must be non-negative (s), got {t_end!r}")
        n_tail = max(0, math.ceil((t_end - t_in) / T - 1e-9))  # after the profile: zeros in steps of T
        uu = np.concatenate([u, np.zeros(n_tail)])
        dd = np.concatenate([dur, np.full(n_tail, T)])
        edges = np.concatenate([[0.0], np.cumsum(dd)])
        if n_tail:
            edges[-1] = max(edges[-1], t_end)
        return cls(uu, dd, edges, t_end, uniform)


class _Run:
    """One integration in named steps: start, then chunks of stuck or sliding intervals to t_end.

    State: time ``t`` (s), state ``x``, input interval ``j``, mode, friction levels
    ``fc``, ``fs`` (N·m) of the current sample, and the knots and events so far.
    """

    def __init__(self, params: Parameters, fr: Friction, sched: _Schedule, x0, chunk: int):
        self.p, self.fr, self.s = params, fr, sched
        self.flows = _flows(params)
        self.x = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.fc, self.fs = fr.at(self.x[0])
        self.mode = SLIDE_FWD if self.x[2] > 0 else SLIDE_BACK if self.x[2] < 0 else STUCK
        self.t, self.j, self.hold = 0.0, 0, False
        self.const_fric = fr.warp == 0.0
        self.K = chunk
        # intervals that end by t_end: a chunk never runs past it (the one t_end cuts is its own)
        self.whole = int(np.searchsorted(sched.edges, sched.t_end + 1e-15, side="right")) - 1
        self.ts, self.xs, self.ms, self.ws, self.events = [], [], [], [], []

    def span(self, j: int) -> int:
        """Intervals from ``j`` on that one stacked flow serves: at most the chunk, none past
        ``t_end``, and with non-uniform durations only those of sample ``j``'s duration (a creep
        arc's pieces, the tail)."""
        n = min(self.K, len(self.s.uu) - j, max(1, self.whole - j))
        if self.s.uniform or n == 1:
            return n
        d = self.s.dd[j : j + n]
        other = np.flatnonzero(d != d[0])
        return int(other[0]) if other.size else n

    # -- bookkeeping ---------------------------------------------------------------
    def knot(self, tk, xk, mk, wk) -> None:
        self.ts.append(tk)
        self.xs.append(xk.copy())
        self.ms.append(mk)
        self.ws.append(wk)

    def take(self, i: int, X, steps, mk, wv) -> None:
        """Accept the first ``i`` intervals of a chunk: a knot at each start; advance t and x."""
        if i <= 0:
            return
        t = self.t
        starts = [t]
        for m in range(i - 1):  # the same sums, in the same order, as one interval at a time
            t += steps[m]
            starts.append(t)
        self.ts.extend(starts)
        self.xs.append(self.x.copy())
        self.xs.extend(np.array(X[: i - 1], dtype=float, copy=True))
        self.ms.extend([mk] * i)
        self.ws.extend(np.asarray(wv[:i], dtype=float).tolist())
        self.t = t + steps[i - 1]
        self.x = X[i - 1].copy()

    def event(self, kind: str) -> None:
        self.events.append(Event(self.t, kind, self.mode, tuple(self.x)))

    # -- steps -----------------------------------------------------------------------
    def start(self) -> None:
        """At rest with |usum| >= fs already: break away at t = 0."""
        uu = self.s.uu
        if self.mode == STUCK and len(uu) and abs(_usum(self.p, uu[0], self.x)) >= self.fs:
            self.mode, _ = _after_zero_velocity(self.p, uu[0], self.x, self.fs, STUCK)
            self.event("breakaway")

    def integrate(self) -> None:
        """Chunks until t_end, each ending at its last interval or at the first event in it."""
        s = self.s
        budget = 64 * (len(s.uu) + 8)  # far more loop turns than samples plus events need
        while self.j < len(s.uu) and self.t < s.t_end - 1e-15:
            budget -= 1
            if budget < 0:
                raise RuntimeError(
                    f"simulate made no progress at t = {self.t!r} s, mode {self.mode}, x = {self.x.tolist()}, "
                    f"u = {s.uu[self.j]!r}, fc = {self.fc!r}, fs = {self.fs!r} (please report)"
                )
            t_next = min(s.edges[self.j + 1], s.t_end)
            partial = self.t > s.edges[self.j] + 1e-15 or t_next < s.edges[self.j + 1] - 1e-15
            if not self.const_fric and self.t <= s.edges[self.j] + 1e-15:
                self.fc, self.fs = self.fr.at(self.x[0])  # at the start of each sample, held for it
            if self.mode == STUCK and self.hold:
                self.hold_to(t_next)
            elif self.mode == STUCK:
                self.stuck_chunk(t_next, partial)
            else:
                self.slide_chunk(t_next, partial)

    def hold_to(self, t_next: float) -> None:
        """Degenerate tangency (|usum| = fs = fc: no net torque): held stuck to the end of the sample."""
        self.hold = False
        self.knot(self.t, self.x, STUCK, 0.0)
        self.x = self.flows.stuck_once(t_next - self.t) @ self.x
        self.t = t_next
        self.j += 1

    def stuck_chunk(self, t_next: float, partial: bool) -> None:
        """Stuck intervals until one where |usum| may reach fs; there, the break-away (or the new mode)."""
        p, s, flows, x, j = self.p, self.s, self.flows, self.x, self.j
        if partial:
            n = 1
            X = (flows.stuck_once(t_next - self.t) @ x)[None, :]
            steps = np.array([t_next - self.t])
        else:
            n = self.span(j)
            X = (
                (flows.chunk(s.dd[j], n)[2] @ x).reshape(n, 4)
                if s.uniform or n > 1
                else (flows.stuck_once(s.dd[j]) @ x)[None, :]
            )
            steps = s.dd[j : j + n]
        # usum at the start (the input has just changed), middle and end of each interval
        starts = np.vstack([x[None, :], X[:-1]])
        uj = s.uu[j : j + n]
        us0 = uj - p.k * (starts[:, 0] - starts[:, 1]) + p.c * starts[:, 3]
        us1 = uj - p.k * (X[:, 0] - X[:, 1]) + p.c * X[:, 3]
        usm = uj - p.k * 0.5 * (starts[:, 0] + X[:, 0] - starts[:, 1] - X[:, 1])
        bad = (np.abs(us0) >= self.fs) | (np.abs(us1) >= self.fs) | (np.abs(usm) >= self.fs)
        i = int(np.argmax(bad)) if bad.any() else n
        self.take(i, X, steps, STUCK, np.zeros(n))
        self.j += i
        if i == n:
            return
        uk = s.uu[self.j]
        if abs(us0[i]) < self.fs:  # the spring brings |usum| to fs inside the interval
            x_start = self.x.copy()
            tau = _breakaway_time(p, flows, x_start, uk, self.fs, steps[i])
            self.knot(self.t, self.x, STUCK, 0.0)
            self.x = flows.stuck_once(tau) @ x_start
            self.t += tau
            # |usum| reached fs here by construction: break away (rounding must not re-stick)
            self.mode, kind = (SLIDE_FWD if _usum(p, uk, self.x) > 0 else SLIDE_BACK), "breakaway"
        else:
            self.mode, kind = _after_zero_velocity(p, uk, self.x, self.fs, STUCK)
        self.x[2] = 0.0
        self.event(kind)

    def _slide_states(self, t_next: float, partial: bool, sgn: int):
        """States at the ends of the next sliding intervals, their net torques and durations."""
        s, flows, x, j, fr = self.s, self.flows, self.x, self.j, self.fr
        if partial:
            wv = np.array([s.uu[j] - sgn * self.fc])
            Phi, gam = flows.slide_once(t_next - self.t)
            return (Phi @ x + gam * wv[0])[None, :], wv, np.array([t_next - self.t])
        n = self.span(j)
        wv = s.uu[j : j + n] - sgn * self.fc
        steps = s.dd[j : j + n]
        if not s.uniform and n == 1:
            Phi, gam = flows.slide_once(s.dd[j])
            return (Phi @ x + gam * wv[0])[None, :], wv, steps
        P, G, _ = flows.chunk(s.dd[j], n)
        X = (P @ x + G @ wv).reshape(n, 4)
        if not self.const_fric:
            # friction at each sample's starting angle: a fixed point, reached in a few
            # passes because the warp changes fc by a few per cent at most
            for _ in range(50):
                th0 = np.concatenate([[x[0]], X[:-1, 0]])
                g = 1.0 + fr.warp * np.sin(th0 + fr.phase)
                w_new = s.uu[j : j + n] - sgn * fr.fc * g
                change = np.abs(w_new - wv).max()
                wv = w_new
                X = (P @ x + G @ wv).reshape(n, 4)
                if change < 1e-16:
                    break
        return X, wv, steps

    def slide_chunk(self, t_next: float, partial: bool) -> None:
        """Sliding intervals until one where omega1 may reach zero; there, the stop (or a false alarm)."""
        p, flows, sgn = self.p, self.flows, self.mode
        X, wv, steps = self._slide_states(t_next, partial, sgn)
        n = len(X)
        starts = np.vstack([self.x[None, :], X[:-1]])

        def acc(Y):
            return (wv - p.k * (Y[:, 0] - Y[:, 1]) - p.c * (Y[:, 2] - Y[:, 3]) - p.b1 * Y[:, 2]) / p.J1

        # signed velocity and acceleration of inertia 1 at both ends of each interval
        w0, w1 = sgn * starts[:, 2], sgn * X[:, 2]
        bad = (w1 <= 0) | hermite_dip(w0, w1, sgn * acc(starts), sgn * acc(X), steps)
        i = int(np.argmax(bad)) if bad.any() else n
        self.take(i, X, steps, sgn, wv)
        self.j += i
        if i == n:
            return
        if not self.const_fric:
            self.fc, self.fs = self.fr.at(self.x[0])  # the friction of sample j, where the event is
        x_start, wi, span = self.x.copy(), wv[i], steps[i]
        tau = _stop_time(flows, x_start, wi, sgn, span, w0[i])
        if tau is None:  # the cubic test was cautious: no zero in this interval
            self.knot(self.t, self.x, sgn, wi)
            self.t += span
            self.x = X[i].copy()
            self.j += 1
            return
        if tau > 0:
            self.knot(self.t, self.x, sgn, wi)
            Phi, gam = flows.slide_once(tau)
            self.x = Phi @ x_start + gam * wi
            self.t += tau
        self.x[2] = 0.0
        new, kind = _after_zero_velocity(p, self.s.uu[self.j], self.x, self.fs, sgn)
        if new == sgn and tau == 0.0:
            # zero velocity, pushed on, yet not moving in direction s: no net torque
            # (fs = fc). Held for the rest of this sample, so that time moves on.
            new, kind, self.hold = STUCK, "stick", True
        self.mode = new
        self.event(kind)

    def trajectory(self, u, T: float, durations) -> Trajectory:
        self.knot(self.t, self.x, self.mode, 0.0)
        return Trajectory(
            params=self.p,
            t=np.asarray(self.ts),
            x=np.asarray(self.xs),
            mode=np.asarray(self.ms, dtype=int),
            w=np.asarray(self.ws),
            u=u,
            T=T,
            events=self.events,
            durations=durations,
        )


# -- reference: solve_ivp with events -----------------------------------------
def simulate_ivp(params: Parameters, u, T: float, t_end: float | None = None, rtol=1e-11, atol=1e-13):
    """The same model integrated by :func:`scipy.integrate.solve_ivp` (DOP853) with events.

    Independent of :func:`simulate` except for the physics; constant friction only.
    Returns ``(t, x, events)`` with the states at every input sample instant and
    at each event.
    """
    from scipy.integrate import solve_ivp

    p = params
    u = np.asarray(u, dtype=float)
    t_in = len(u) * T
    t_end = t_in if t_end is None else t_end
    n = max(len(u), math.ceil(t_end / T - 1e-9))
    x = np.zeros(4)
    mode = STUCK
    out_t, out_x, events = [0.0], [x.copy()], []
    for j in range(n):
        uj = u[j] if j < len(u) else 0.0
        t0, t1 = j * T, min((j + 1) * T, t_end)
        t = t0
        while t < t1 - 1e-15:
            us = uj - p.k * (x[0] - x[1]) - p.c * (x[2] - x[3]) - p.b1 * x[2]
            if mode == STUCK:
                if abs(us) >= p.fs:
                    mode = 1 if us > 0 else -1
                    events.append((t, "breakaway"))
                    continue

                def f_stuck(_t, y, uj=uj):
                    return [0.0, y[3], 0.0, (p.k * (y[0] - y[1]) + p.c * (0.0 - y[3])) / p.J2]

                def ev_break(_t, y, uj=uj):
                    return abs(uj - p.k * (y[0] - y[1]) + p.c * y[3]) - p.fs

                ev_break.terminal = True
                sol = solve_ivp(f_stuck, (t, t1), x, method="DOP853", rtol=rtol, atol=atol, events=ev_break)
            else:
                s = mode

                def f_slide(_t, y, uj=uj, s=s):
                    tq = uj - s * p.fc - p.k * (y[0] - y[1]) - p.c * (y[2] - y[3]) - p.b1 * y[2]
                    return [y[2], y[3], tq / p.J1, (p.k * (y[0] - y[1]) + p.c * (y[2] - y[3])) / p.J2]

                def ev_zero(_t, y):
                    return y[2]

                ev_zero.terminal = True
                ev_zero.direction = -s
                sol = solve_ivp(f_slide, (t, t1), x, method="DOP853", rtol=rtol, atol=atol, events=ev_zero)
            if sol.status == 1:  # event
                te = float(sol.t_events[0][0])
                x = np.asarray(sol.y_events[0][0], dtype=float)
                t = te
                if mode == STUCK:
                    us = uj - p.k * (x[0] - x[1]) + p.c * x[3]
                    mode = 1 if us > 0 else -1
                    events.append((t, "breakaway"))
                else:
                    x[2] = 0.0
                    us = uj - p.k * (x[0] - x[1]) - p.c * (x[2] - x[3])
                    if abs(us) < p.fs:
                        mode = STUCK
                        events.append((t, "stick"))
                    else:
                        new = 1 if us > 0 else -1
                        events.append((t, "reversal" if new != mode else "touch"))
                        mode = new
                out_t.append(t)
                out_x.append(x.copy())
            else:
                x = sol.y[:, -1].copy()
                t = t1
        out_t.append(t1)
        out_x.append(x.copy())
    return np.asarray(out_t), np.asarray(out_x), events


# -- profiles at the hardware period ------------------------------------------
