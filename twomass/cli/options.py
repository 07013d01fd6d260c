"""The option groups and the parser every command shares; exit codes."""

from __future__ import annotations

import argparse
import re

from twomass.core import limits

__all__ = [
    "BadInput",
    "EXIT_BAD_INPUT",
    "EXIT_INFEASIBLE",
    "EXIT_OK",
    "Parser",
    "add_clock_option",
    "add_feedback_options",
    "add_json_option",
    "add_target_options",
    "add_plant_error_options",
    "add_plant_options",
    "plant_errors",
]


EXIT_OK, EXIT_INFEASIBLE, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """Raised for any input problem; printed as one line, exit 2."""


class Parser(argparse.ArgumentParser):
    """One-line errors (exit 2), and negative numbers in any notation taken as values."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse's own pattern knows -1 and -.5 but not -3.8e-3: then "--umin -3.8e-3" fails
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$")

    def error(self, message):  # one line, exit 2
        raise BadInput(message)


def step_seconds(text: str) -> float:
    """``--T``'s type: a positive sample time, s, refused while the arguments are read (before
    the design stack is imported, which takes about a second)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}") from None
    try:
        return limits.check_step(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_feedback_options(p: argparse.ArgumentParser, help: str) -> None:
    """``--feedback LAW.toml`` and ``--allow-other-plant`` (play a law designed on another plant)."""
    p.add_argument("--feedback", metavar="LAW.toml", help=help)
    p.add_argument(
        "--allow-other-plant",
        action="store_true",
        help="play a --feedback law designed on another plant than this one (refused otherwise), with a warning",
    )


def add_plant_options(p: argparse.ArgumentParser) -> None:
    """The plant: ``--preset`` or ``--params``, and ``--J1`` to ``--fs`` overrides in SI units."""
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--preset",
        metavar="NAME",
        help="parameter preset shipped with the package (design, rig-sim, sweep: default table1; "
        "simulate, rig run: the profile's intent file)",
    )
    src.add_argument("--params", metavar="FILE.toml", help="parameters from a TOML file")
    for name, unit in (("J1", "N·m·s²"), ("J2", "N·m·s²"), ("k", "N·m/rad"), ("fc", "N·m"), ("fs", "N·m")):
        p.add_argument(f"--{name}", type=float, metavar="V", help=f"override {name} ({unit})")


def add_target_options(p: argparse.ArgumentParser, where: str = "the plant file's [design]") -> None:
    """``--theta`` (rad) and ``--umax`` (N·m): the move and the torque limit, read from ``where`` if not given."""
    p.add_argument("--theta", type=float, metavar="RAD", help=f"target angle, rad (default: {where} theta_f)")
    p.add_argument("--umax", type=float, metavar="NM", help=f"torque limit, N·m (default: {where} umax)")


def add_json_option(p: argparse.ArgumentParser, what: str = "one JSON object") -> None:
    p.add_argument("--json", action="store_true", help=f"print {what}")


def add_plant_error_options(p: argparse.ArgumentParser) -> None:
    """The true plant against the design model: ``--plant-error`` (offsets) and ``--plant-spread``."""
    p.add_argument(
        "--plant-error",
        metavar="P=R[,P=R]",
        help="the true plant differs from the design model: k, J1, J2 times 1+R in every run "
        "(e.g. k=-0.1: a spring 10 %% softer than designed for)",
    )
    p.add_argument(
        "--plant-spread",
        metavar="P=R[,P=R]",
        help="run-to-run scatter of the true k, J1, J2: relative standard deviation R (e.g. k=0.03)",
    )


def plant_errors(args, names: tuple = ("k", "J1", "J2")) -> dict:
    """``--plant-error``/``--plant-spread`` as :class:`twomass.plant.experiments.Variation` fields
    (``k_offset``, ``J2_spread``, …), each ``P=R`` with ``P`` one of ``names``."""
    out = {}
    for option, suffix in (("--plant-error", "offset"), ("--plant-spread", "spread")):
        text = getattr(args, option[2:].replace("-", "_"), None)
        if text is None:
            continue
        seen = set()
        for item in text.split(","):
            name, eq, value = item.strip().partition("=")
            if not eq or name not in names or name in seen:
                why = "repeated" if name in seen else f"not P=R with P one of {', '.join(names)}"
                raise BadInput(f"{option}: {item.strip()!r} is {why} (e.g. {option} k=-0.1,J2=0.05)")
            seen.add(name)
            try:
                out[f"{name}_{suffix}"] = float(value)
            except ValueError:
                raise BadInput(f"{option}: {name} must be a number, got {value!r}") from None
    return out


def add_clock_option(p: argparse.ArgumentParser) -> None:
    """``--clock``: lockstep with a virtual rig, the wall clock, or whichever the rig reports."""
    p.add_argument(
        "--clock",
        choices=["auto", "lockstep", "wall"],
        help="pacing: lockstep (a virtual rig in lockstep only), wall (real rigs), "
        "auto (default: ask a pseudo-terminal's virtual rig, else wall)",
    )
