"""Size limits checked before any work starts: one line naming the field, its value and the limit.

Every command estimates what it is about to build — LP horizon, simulated
samples, runs — from its inputs alone and refuses what would exceed these
limits, in well under a second, rather than failing after minutes with a
memory error.  The limits are generous for this 2-core, 24 GB machine class:
the robust design at 0.1 ms (7 678 samples) takes 180 MB, and memory grows
linearly with the horizon.
"""

from __future__ import annotations

import math

from twomass.core.errors import SizeLimitError

__all__ = [
    "SizeLimitError",
    "MAX_DESIGN_SAMPLES",
    "MAX_MILP_SAMPLES",
    "MAX_SIMULATED_SAMPLES",
    "MAX_RUNS",
    "MAX_PLANTS",
    "MAX_WAIT",
    "MAX_SUB_GRID_POINTS",
    "MAX_TORQUE",
    "MAX_COARSE_FACTOR",
    "check_design_horizon",
    "check_samples",
    "check_sub_grid",
    "check_plant_step",
    "check_count",
    "check_wait",
    "check_step",
]

#: Longest design horizon, samples (about 2.5 GB of LP for a robust design).
MAX_DESIGN_SAMPLES = 100_000
#: Longest horizon of the reversal MILP, samples (HiGHS proves nothing beyond ~100 here; the
#: rows are built in Python, about 1 s per 100 samples).
MAX_MILP_SAMPLES = 1_000
#: Most samples one simulation (or one virtual run) may produce.
MAX_SIMULATED_SAMPLES = 2_000_000
#: Most runs one command may play or simulate.
MAX_RUNS = 10_000
#: Most plants one Monte Carlo study may draw.
MAX_PLANTS = 1_000_000
#: Longest single wait a command may be asked for (pause, settle, enable wait), s.
MAX_WAIT = 600.0
#: Largest torque magnitude a profile without a record of intent may hold, N·m.
MAX_TORQUE = 1_000.0
#: Most velocity check points between two samples (``intersample_step``): each is a row per sample.
MAX_SUB_GRID_POINTS = 10_000
#: Largest ratio of the reversal search's coarse period to the design period.
MAX_COARSE_FACTOR = 1_000


def check_step(T) -> float:
    """A sample time, s: finite and positive (the one rule the design stack and the command line share)."""
    T = float(T)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"T must be a positive step in seconds, got {T!r}")
    return T


def check_design_horizon(field: str, value, samples: float, what: str) -> None:
    """Refuse a design whose horizon would exceed :data:`MAX_DESIGN_SAMPLES`.

    ``samples`` is the estimate (e.g. the rigid-body bound over the step),
    ``what`` says how it was obtained.
    """
    if not math.isfinite(samples) or samples > MAX_DESIGN_SAMPLES:
        shown = "infinitely many" if not math.isfinite(samples) else f"{samples:.3g}"
        raise SizeLimitError(
            f"{field} = {value!r}: the design needs at least {shown} samples ({what}); "
            f"limit {MAX_DESIGN_SAMPLES} samples"
        )


def check_sub_grid(step: float, T: float, points: float) -> None:
    """Refuse more than :data:`MAX_SUB_GRID_POINTS` velocity check points between two samples."""
    if not math.isfinite(points) or points > MAX_SUB_GRID_POINTS:
        raise SizeLimitError(
            f"intersample_step (--intersample-step) = {step!r} s: {points:.3g} check points between "
            f"two samples {T!r} s apart; limit {MAX_SUB_GRID_POINTS} (a larger step, or 0 for none)"
        )


#: Most radians the plant's oscillation may turn through in one sample (natural frequency x step).
MAX_PHASE_PER_SAMPLE = 1_000.0


def check_plant_step(params, T: float) -> None:
    """Refuse a plant whose oscillation is far too fast for the step ``T`` (s) to mean anything.

    The natural frequency ``sqrt(k (1/J1 + 1/J2))`` (rad/s) times ``T`` above
    :data:`MAX_PHASE_PER_SAMPLE` rad is a degenerate plant (``J1 = 1e-300``),
    whose exact simulation would overflow.
    """
    omega = math.sqrt(params.k * (1.0 / params.J1 + 1.0 / params.J2))
    if not math.isfinite(omega) or omega * T > MAX_PHASE_PER_SAMPLE:
        raise SizeLimitError(
            f"plant J1 = {params.J1!r} N·m·s², J2 = {params.J2!r} N·m·s², k = {params.k!r} N·m/rad: natural "
            f"frequency {omega:.3g} rad/s turns {omega * T:.3g} rad per {T:g} s sample; limit {MAX_PHASE_PER_SAMPLE:g}"
        )


def check_samples(field: str, value, samples: float, per: str = "simulation") -> None:
    """Refuse more than :data:`MAX_SIMULATED_SAMPLES` samples in one ``per``."""
    if not math.isfinite(samples) or samples > MAX_SIMULATED_SAMPLES:
        raise SizeLimitError(
            f"{field} = {value!r}: {samples:.3g} samples per {per}; limit {MAX_SIMULATED_SAMPLES}"
        )


def check_count(field: str, value, limit: int = MAX_RUNS, low: int = 1) -> int:
    """A whole number in ``[low, limit]``, else SizeLimitError naming the field."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= limit:
        raise SizeLimitError(f"{field} must be a whole number from {low} to {limit}, got {value!r}")
    return value


def check_wait(field: str, value, limit: float = MAX_WAIT) -> float:
    """A finite duration in ``[0, limit]`` s, else SizeLimitError naming the field."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SizeLimitError(f"{field} must be a duration in s, got {value!r}") from None
    if not (math.isfinite(v) and 0 <= v <= limit):
        raise SizeLimitError(f"{field} must be from 0 to {limit:g} s, got {value!r}")
    return v
