"""The usual unit slips of a design problem, said before any work: warnings, not refusals.

>>> unit_slips(preset("table1"), theta_f=143.24, umax=3.8e-3, T=1e-3)   # doctest: +SKIP
['theta_f = 143.24 rad is above 20 rad (3.2 turns): theta_f is in radians; degrees meant?']
"""

from __future__ import annotations

import math

from twomass.plant.model import Parameters, rigid_body_time

__all__ = ["unit_slips", "THETA_WARN", "T_FRACTION_WARN"]

#: A target above this (rad) is more than three turns: likely degrees.
THETA_WARN = 20.0
#: A period at or above this fraction of the rigid-body bound leaves the move a few samples.
T_FRACTION_WARN = 0.1


def unit_slips(params: Parameters, theta_f: float, umax: float, T: float | None) -> list[str]:
    """What looks like a unit slip in ``theta_f`` (rad) and ``T`` (s), as sentences (empty: none).

    ``T`` at or above a tenth of the rigid-body bound (the move in a handful of samples:
    milliseconds meant?); ``theta_f`` above :data:`THETA_WARN` rad (degrees meant?).
    """
    out = []
    if math.isfinite(theta_f) and abs(theta_f) > THETA_WARN:
        out.append(
            f"theta_f = {theta_f:g} rad is above {THETA_WARN:g} rad ({abs(theta_f) / (2 * math.pi):.2g} turns): "
            f"theta_f is in radians; degrees meant? ({theta_f:g} deg = {math.radians(theta_f):.4g} rad)"
        )
    if T is not None and math.isfinite(T) and T > 0 and umax > 0 and theta_f:
        bound = rigid_body_time(params, abs(theta_f), umax)
        if T >= T_FRACTION_WARN * bound:
            out.append(
                f"T = {T:g} s is {T / bound:.2g} of the rigid-body bound {bound:.3g} s, so the move has "
                f"about {bound / T:.2g} samples: T is in seconds; milliseconds meant? ({T:g} ms = {T / 1e3:g} s)"
            )
    return out
