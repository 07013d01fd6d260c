"""Torque profiles as sample sequences: counting pulses, resampling to another period.

A profile is an array of torques (N·m), one per sample of a period ``T`` (s),
held by a zero-order hold.  This module sits below the design search and the
statistics, which both count pulses, and below the simulator, which plays
profiles resampled to a hardware period.
"""

from __future__ import annotations

import numpy as np

__all__ = ["count_pulses", "keep_every", "hold_average"]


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
