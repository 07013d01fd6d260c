"""The usual unit slips of a move, said before any work; and the moves no design can make, refused.

>>> unit_slips(preset("table1"), theta_f=143.24, umax=3.8e-3, T=1e-3)   # doctest: +SKIP
['theta_f = 143.24 rad is more than 20 rad (23 turns): theta_f is in radians. For 143.24° give 2.5 rad.']

Every command that takes a move (``design``, ``compare``, ``feedback``, ``loop``) calls
:func:`move_refusal` and :func:`unit_slips` through ``twomass.cli.inputs.check_move``.
"""

from __future__ import annotations

import math

from twomass.plant.model import Parameters, rigid_body_time

__all__ = ["unit_slips", "move_refusal", "THETA_WARN", "T_FRACTION_WARN", "MIN_SAMPLES"]

#: A target above this (rad) is more than three turns: likely degrees.
THETA_WARN = 20.0
#: A period at or above this fraction of the rigid-body bound leaves the move a few samples.
T_FRACTION_WARN = 0.1
#: A vibration period this many times the rigid-body bound is a spring far too soft for the move.
MODE_PERIOD_WARN = 100.0


def _bound(params: Parameters, theta_f: float | None, umax: float | None) -> float | None:
    """The rigid-body bound of the move, s (None when the move is not all given)."""
    if theta_f is None or umax is None or not (math.isfinite(theta_f) and theta_f and umax > 0):
        return None
    return rigid_body_time(params, abs(theta_f), umax)


def unit_slips(params: Parameters, theta_f: float | None, umax: float | None, T: float | None) -> list[str]:
    """What looks like a unit slip in ``theta_f`` (rad) and ``T`` (s), as sentences (empty: none).

    ``T`` at or above a tenth of the rigid-body bound (the move in a handful of samples:
    milliseconds meant?); ``theta_f`` above :data:`THETA_WARN` rad (degrees meant?).
    """
    out = []
    if theta_f is not None and math.isfinite(theta_f) and abs(theta_f) > THETA_WARN:
        out.append(
            f"theta_f = {theta_f:g} rad is more than {THETA_WARN:g} rad ({abs(theta_f) / (2 * math.pi):.2g} turns): "
            f"theta_f is in radians; degrees meant? For {theta_f:g}° give {math.radians(theta_f):.4g} rad."
        )
    bound = _bound(params, theta_f, umax)
    if T is not None and bound is not None and math.isfinite(T) and T > 0 and T >= T_FRACTION_WARN * bound:
        out.append(
            f"T = {T:g} s is {100 * T / bound:.2g} % of the rigid-body bound {bound:.3g} s, so the move has "
            f"about {bound / T:.2g} samples: T is in seconds; milliseconds meant? For {T:g} ms give {T / 1e3:g} s."
        )
    if bound is not None:
        period = 2 * math.pi / math.sqrt(params.k * (1 / params.J1 + 1 / params.J2))
        if period > MODE_PERIOD_WARN * bound:
            out.append(
                f"the spring's vibration period {period:.3g} s is {period / bound:.3g} times the move's "
                f"rigid-body bound {bound:.3g} s: every design waits on that vibration and takes long; "
                f"check k = {params.k:g} N·m/rad and J1, J2 (in N·m·s²)"
            )
    return out


#: Samples a rest-to-rest move needs at least: the reachable set from rest after N samples of one
#: input has dimension at most N, and the plant has 4 states.
MIN_SAMPLES = 4


def move_refusal(params: Parameters, theta_f: float | None, umax: float | None, T: float | None,
                 break_away: bool = True, ceiling: float | None = None, forward: bool = False) -> str | None:
    """Why no design can make this move, as a sentence; None when one may.

    - ``umax`` (N·m) not above the static friction ``fs`` (with ``break_away``): disk 1 never
      breaks loose from rest;
    - :data:`MIN_SAMPLES` periods ``T`` (s) longer than the search ceiling (s; default ten times
      the rigid-body bound, as :func:`twomass.design.search.min_time`'s);
    - with ``forward`` (every design keeps disk 1's velocity positive), a ``theta_f`` (rad) that is
      not positive.
    """
    from twomass.core.limits import MAX_TORQUE

    if umax is not None and not (math.isfinite(umax) and 0 < umax <= MAX_TORQUE):
        return f"the torque limit {umax!r} N·m must be positive and at most {MAX_TORQUE:g} N·m (Umax is in N·m)"
    if break_away and umax is not None and umax <= params.fs:
        return (
            f"the torque limit {umax:.4g} N·m is not above the static friction fs = {params.fs:.4g} N·m: "
            "disk 1 can never break loose from rest; give a larger Umax (--umax)"
        )
    if forward and theta_f is not None and not theta_f > 0:
        return (
            f"theta_f = {theta_f:g} rad is not positive: the designs keep disk 1 moving forward (its "
            "velocity positive, so friction is a known bias); for a move back, mirror a forward design's torque"
        )
    bound = _bound(params, theta_f, umax)
    if T is None or bound is None:
        return None
    given = ceiling is not None and math.isfinite(ceiling) and ceiling > 0  # a bad one is refused by its own check
    top = ceiling if given else 10.0 * bound
    if MIN_SAMPLES * T > top:
        return (
            f"T = {T:g} s: a rest-to-rest move needs at least {MIN_SAMPLES} samples ({MIN_SAMPLES * T:g} s), "
            f"more than the search ceiling {top:.3g} s (the rigid-body bound is {bound:.3g} s): T is in "
            f"seconds; for {T:g} ms give --T {T / 1e3:g}"
        )
    return None
