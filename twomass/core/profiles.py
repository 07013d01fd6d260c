"""Torque profiles as sample sequences: their pulse structure, resampling to another period.

A profile is an array of torques (N·m), one per sample of a period ``T`` (s),
held by a zero-order hold.  This module sits below the design search and the
statistics, which both describe profiles, and below the simulator, which plays
profiles resampled to a hardware period.

The structure of a minimum-time profile (:func:`structure`) is what the paper
draws: *saturated pulses* at the peak torque, *coasts* at the lowest torque,
and *creep segments* in between, where the torque holds inertia 1 at its
velocity floor (the linearly falling segment between the two pulses of the
paper's Fig. 2a).  A sampled switch from the peak to the floor lands inside
one sample, whose intermediate value is the switch, not a segment: it is
split at the time that keeps the sample's impulse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Segment", "Structure", "structure", "count_pulses", "keep_every", "hold_average"]

#: Kinds of :class:`Segment`.
SEGMENT_KINDS = ("pulse", "coast", "creep")


@dataclass(frozen=True)
class Segment:
    """One piece of a profile.

    Attributes
    ----------
    kind : str
        ``"pulse"`` (torque at the peak), ``"coast"`` (at the lowest torque)
        or ``"creep"`` (in between, varying).
    start, end : float
        Times, s.
    level : float
        Torque, N·m: the peak for a pulse, the low for a coast, the mean
        over the segment for a creep.
    """

    kind: str
    start: float
    end: float
    level: float

    @property
    def duration(self) -> float:
        """Length, s."""
        return self.end - self.start

    def to_json(self) -> dict:
        return {"kind": self.kind, "start": self.start, "end": self.end, "level": self.level}


@dataclass(frozen=True)
class Structure:
    """Pulse structure of a profile (see :func:`structure`).

    Attributes
    ----------
    segments : tuple of Segment
        In time order, covering ``[0, N T]``.
    peak, low : float
        Torque of the pulses and of the coasts, N·m.
    """

    segments: tuple[Segment, ...]
    peak: float
    low: float

    @property
    def pulses(self) -> int:
        """Number of saturated pulses."""
        return sum(1 for s in self.segments if s.kind == "pulse")

    @property
    def creeps(self) -> tuple[Segment, ...]:
        """The creep segments."""
        return tuple(s for s in self.segments if s.kind == "creep")

    @property
    def switch_times(self) -> list[float]:
        """Times between consecutive segments, s (the last coast ends at ``N T``)."""
        return [s.end for s in self.segments[:-1]]

    def __str__(self) -> str:
        parts = [f"{s.kind} {1e3 * s.start:.2f}-{1e3 * s.end:.2f} ms" for s in self.segments]
        return f"{self.pulses} pulses, {len(self.creeps)} creep segments: " + ", ".join(parts)


def _runs(levels: np.ndarray) -> list[tuple[str, int, int]]:
    """Maximal runs ``(level, first, stop)`` of equal entries."""
    edges = np.flatnonzero(levels[1:] != levels[:-1]) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [levels.size]])
    return [(str(levels[a]), int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def structure(u, T: float, low: float = 0.0, peak: float | None = None, rtol: float = 1e-4) -> Structure:
    """Saturated pulses, coasts, creep segments and switch times of a profile.

    Parameters
    ----------
    u : array_like
        Torques, N·m, one per sample.
    T : float
        Sample time, s.
    low : float
        Torque of a coast, N·m (the design's ``umin``).
    peak : float, optional
        Torque of a pulse, N·m (default: the profile's largest).
    rtol : float
        A sample is at the peak (or the low) within ``rtol * (peak - low)``.

    Returns
    -------
    Structure
        A lone intermediate sample between a pulse and a coast is the switch
        between them, placed where the sample's impulse is kept: at
        ``t_j + a T`` after a pulse and ``t_j + (1 - a) T`` before one, with
        ``a = (u_j - low) / (peak - low)``.  Every other intermediate run is a
        creep segment.
    """
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        return Structure((), 0.0, low)
    peak = float(u.max()) if peak is None else float(peak)
    span = max(peak - low, 1e-300)
    code = np.where(u >= peak - rtol * span, "pulse", np.where(u <= low + rtol * span, "coast", "creep"))
    runs = _runs(code)
    pieces: list[list] = []  # [kind, start, end] in s
    for i, (kind, a, b) in enumerate(runs):
        t0, t1 = a * T, b * T
        prev = runs[i - 1][0] if i > 0 else None
        nxt = runs[i + 1][0] if i + 1 < len(runs) else None
        if kind == "creep" and b - a == 1 and {prev, nxt} == {"pulse", "coast"}:
            frac = (u[a] - low) / span
            cut = t0 + (frac if prev == "pulse" else 1.0 - frac) * T
            pieces[-1][2] = cut  # the previous segment runs to the switch
            pieces.append([nxt, cut, t1])  # the next one starts there (merged below)
            continue
        if pieces and pieces[-1][0] == kind:
            pieces[-1][2] = t1
        else:
            pieces.append([kind, t0, t1])
    fixed = {"pulse": peak, "coast": float(low)}
    segments = tuple(
        Segment(
            kind, float(t0), float(t1), fixed[kind] if kind in fixed else _impulse(u, T, t0, t1) / (t1 - t0)
        )
        for kind, t0, t1 in pieces
    )
    return Structure(segments, peak, float(low))


def _impulse(u: np.ndarray, T: float, t0: float, t1: float) -> float:
    """Integral of the held profile over ``[t0, t1]``, N·m·s."""
    edges = np.arange(u.size + 1) * T
    lo = np.clip(edges[:-1], t0, t1)
    hi = np.clip(edges[1:], t0, t1)
    return float(np.sum(u * (hi - lo)))


def count_pulses(u, umax: float, level: float = 0.5) -> int:
    """Number of pulses: maximal runs of samples with ``u >= level*umax`` (N·m)."""
    on = np.asarray(u) >= level * umax
    return int(np.count_nonzero(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))


def _factor(factor) -> int:
    if isinstance(factor, bool) or factor < 1 or int(factor) != factor:
        raise ValueError(f"factor must be a positive integer, got {factor!r}")
    return int(factor)


def keep_every(u, factor: int) -> np.ndarray:
    """The paper's trick: keep every ``factor``-th sample (a 1 ms design played at 5 ms)."""
    return np.asarray(u, dtype=float)[:: _factor(factor)].copy()


def hold_average(u, factor: int) -> np.ndarray:
    """Average each block of ``factor`` samples: the same impulse per hardware period."""
    u = np.asarray(u, dtype=float)
    factor = _factor(factor)
    pad = (-len(u)) % factor
    return np.concatenate([u, np.zeros(pad)]).reshape(-1, factor).mean(axis=1)
