"""One way to print a physical quantity: significant digits and its unit.

>>> fmt(0.0023393207015270003, "N·m")
'2.339 mN·m'
>>> fmt(0.15569904996999995, "rad")
'0.1557 rad'
>>> fmt(-0.1821, "%", signed=True)
'-0.1821 %'
>>> fmt_range(-0.182, 0.426, "%")
'-0.182 … +0.426 %'

Every table the command prints, every notebook line and the reprs of
:class:`~twomass.plant.model.Parameters` and
:class:`~twomass.design.search.Design` go through :func:`fmt`, so a reader meets
the same digits and units everywhere (torques in mN·m, as on the figures' axes).
"""

from __future__ import annotations

import math

__all__ = ["DISPLAY", "display_unit", "fmt", "fmt_range", "number"]

#: SI unit -> (unit shown, factor): what a reader sees instead of the SI value.
DISPLAY = {"N·m": ("mN·m", 1e3)}

#: Significant digits unless told otherwise (a reader compares 4 digits; the files keep all).
DIGITS = 4


def number(value, digits: int = DIGITS, signed: bool = False) -> str:
    """``value`` with ``digits`` significant digits (``%g`` style: no trailing zeros); "–" for
    None or NaN, "inf" / "-inf" for infinities."""
    if value is None:
        return "–"
    value = float(value)
    if math.isnan(value):
        return "–"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == 0:
        value = 0.0  # no "-0"
    text = f"{value:{'+' if signed else ''}.{digits}g}"
    return text


def display_unit(unit: str) -> tuple[str, float]:
    """The unit a reader sees for SI ``unit`` and the factor to it: ``("mN·m", 1e3)`` for N·m."""
    return DISPLAY.get(unit, (unit, 1.0))


def fmt(value, unit: str = "", digits: int = DIGITS, signed: bool = False) -> str:
    """``value`` (in SI ``unit``) as text with its display unit: ``fmt(2.3e-3, "N·m")`` is
    ``"2.3 mN·m"``.

    Parameters
    ----------
    value : float or None
        The quantity in SI ``unit`` (None or NaN print as "–").
    unit : str
        Its SI unit (``"N·m"``, ``"rad"``, ``"s"``, ``"%"``, …); torques print in mN·m.
    digits : int
        Significant digits.
    signed : bool
        A ``+`` before positive values (changes, offsets).
    """
    shown, factor = display_unit(unit)
    text = number(None if value is None else float(value) * factor, digits, signed)
    return f"{text} {shown}" if shown and text != "–" else text


def fmt_range(low, high, unit: str = "", digits: int = DIGITS) -> str:
    """A range ``low … high`` in one display unit, signs shown: ``"-0.18 … +0.43 %"``."""
    shown, factor = display_unit(unit)
    lo = number(None if low is None else float(low) * factor, digits, signed=True)
    hi = number(None if high is None else float(high) * factor, digits, signed=True)
    return f"{lo} … {hi}" + (f" {shown}" if shown else "")
