"""One notation for every figure and page: the symbol a reader sees for each quantity.

>>> SYMBOLS["theta1"], label("theta_f", "rad")
('θ₁', 'θf (rad)')
>>> plain("theta1 within +-2 % of theta_f")
'θ₁ within ±2 % of θf'

The code, the files and ``--json`` keep the ASCII names (``theta1``, ``theta_f``); what a person
reads — axis labels, legends, titles, page lines — uses the symbols.
:func:`twomass.analysis.figure_check.check_figure` flags an ASCII name left in a figure.
"""

from __future__ import annotations

import re

__all__ = ["ASCII", "SYMBOLS", "label", "plain"]

#: ASCII name -> symbol, for states, the move and the plant.
SYMBOLS = {
    "theta1": "θ₁",
    "theta2": "θ₂",
    "omega1": "ω₁",
    "omega2": "ω₂",
    "theta_f": "θf",
    "umax": "Umax",
    "umin": "Umin",
    "J1": "J₁",
    "J2": "J₂",
    "b1": "b₁",
    "eps": "ε",
}

#: ASCII operators -> their signs.
OPERATORS = {"+-": "±", "<=": "≤", ">=": "≥"}

#: What a figure must not show: the ASCII names of states and the move, and ASCII operators.
ASCII = re.compile(r"\b(theta_?f|theta[12]|omega[12])\b|\+-|<=|>=")


def label(name: str, unit: str = "") -> str:
    """The axis label of quantity ``name``: its symbol and ``unit`` in parentheses."""
    shown = SYMBOLS.get(name, name)
    return f"{shown} ({unit})" if unit else shown


def plain(text: str) -> str:
    """``text`` with every ASCII state name and operator replaced by its symbol."""
    for ascii_name, sign in OPERATORS.items():
        text = text.replace(ascii_name, sign)
    return re.sub(r"\b(theta_f|theta[12]|omega[12])\b", lambda m: SYMBOLS[m.group(1)], text)
