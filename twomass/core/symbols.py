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

__all__ = ["ASCII", "SYMBOLS", "label", "plain", "symbol"]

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

#: Subscript digits, for the disks and springs of a chain (``theta12`` → θ₁₂).
SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")

#: Indexed names of a chain's quantities and their letters.
INDEXED = re.compile(r"^(theta|omega|J|b|k|c)(\d+)$")
LETTERS = {"theta": "θ", "omega": "ω", "J": "J", "b": "b", "k": "k", "c": "c"}

#: ASCII operators -> their signs.
OPERATORS = {"+-": "±", "<=": "≤", ">=": "≥"}

#: What a figure must not show: the ASCII names of states and the move, and ASCII operators.
ASCII = re.compile(r"\b(theta_?f|theta\d+|omega\d+)\b|\+-|<=|>=")


def symbol(name: str) -> str:
    """The symbol of quantity ``name``: ``theta3`` → θ₃, ``k2`` → k₂, ``theta_f`` → θf; else ``name``."""
    if name in SYMBOLS:
        return SYMBOLS[name]
    match = INDEXED.match(name)
    if match:
        return LETTERS[match.group(1)] + match.group(2).translate(SUBSCRIPTS)
    return name


def label(name: str, unit: str = "") -> str:
    """The axis label of quantity ``name``: its symbol and ``unit`` in parentheses."""
    shown = symbol(name)
    return f"{shown} ({unit})" if unit else shown


def plain(text: str) -> str:
    """``text`` with every ASCII state name and operator replaced by its symbol."""
    for ascii_name, sign in OPERATORS.items():
        text = text.replace(ascii_name, sign)
    return re.sub(r"\b(theta_f|theta\d+|omega\d+)\b", lambda m: symbol(m.group(1)), text)
