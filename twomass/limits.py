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

from .errors import SizeLimitError

__all__ = [
    "SizeLimitError",
    "MAX_DESIGN_SAMPLES",
    "MAX_MILP_SAMPLES",
    "MAX_SIMULATED_SAMPLES",
    "MAX_RUNS",
    "MAX_WAIT",
    "check_design_horizon",
    "check_samples",
    "check_count",
    "check_wait",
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
#: Longest single wait a command may be asked for (pause, settle, enable wait), s.
MAX_WAIT = 600.0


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
