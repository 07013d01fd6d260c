"""``twomass compare``: every design kind on one plant, move time against worst residual vibration over
k ±10 % and ±20 % by the exact simulation, and which designs are dominated
(:mod:`twomass.analysis.tradeoff`)."""

from __future__ import annotations

import json
import math
import sys

from twomass.cli.inputs import check_move, check_theta, check_writable, given_value, read_params
from twomass.cli.options import (
    EXIT_OK,
    BadInput,
    add_json_option,
    add_plant_options,
    add_target_options,
    step_seconds,
)
from twomass.cli.output import undefined_as_null

__all__ = ["add", "run", "report"]


def add(sub) -> None:
    c = sub.add_parser(
        "compare",
        help="LP designs against input shapers: move time against worst residual over k ±10 %% and ±20 %%",
    )
    add_plant_options(c)
    add_target_options(c)
    c.add_argument("--T", type=step_seconds, metavar="S", help="sample period, s (default: [design] T)")
    c.add_argument(
        "--residual-max",
        type=float,
        metavar="RAD",
        help="bound of the residual-bounded LP design over k ±10 %%, rad p-p (default: the best valid "
        "input shaper's worst residual, so that the LP is asked to match it)",
    )
    c.add_argument("--plot", metavar="FILE.png", help="draw the trade-off (PNG, SVG or PDF by suffix)")
    add_json_option(c)


def run(args) -> int:
    from twomass.analysis.tradeoff import tradeoff
    from twomass.cli.chain import compare as chain_compare
    from twomass.cli.chain import is_chain_file
    from twomass.design.lp import DesignProblem

    if is_chain_file(args.params):  # more than two disks: the chain's design kinds
        return chain_compare(args)
    params, defaults, source = read_params(args)
    theta_f = given_value(args, "--theta", "theta", defaults, "theta_f", source, "RAD")
    umax = given_value(args, "--umax", "umax", defaults, "umax", source, "NM")
    T = given_value(args, "--T", "T", defaults, "T", source, "S")
    check_move("compare", params, check_theta(theta_f), umax, T)
    if args.residual_max is not None and not (math.isfinite(args.residual_max) and args.residual_max > 0):
        raise BadInput(f"--residual-max must be a positive peak-to-peak residual (rad), got {args.residual_max!r}")
    if args.plot:
        check_writable(args.plot, "--plot")
    try:
        problem = DesignProblem(params, theta_f=theta_f, umax=umax, umin=defaults.get("umin", 0.0))
        from twomass.core.progress import Ticker

        ticker = None if args.json else Ticker("compare designs")
        try:
            result = tradeoff(problem, T, residual_max=args.residual_max, plant=source, progress=ticker)
        finally:
            if ticker is not None:
                ticker.close()
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return report(args, result, f"for: θf {theta_f:g} rad, Umax {1e3 * umax:.4g} mN·m, T {T:g} s, plant {source}")


def report(args, result, said: str, title: str | None = None) -> int:
    """The trade-off as the command shows it: ``--plot`` (``title``: the figure's, default the
    move's), then ``--json`` or the ``said`` line, the table and its notes (the two-mass plant's and
    a chain's alike)."""
    from twomass.analysis.tradeoff import markdown

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        result.plot(path=args.plot, title=title)
    if args.json:
        print(json.dumps(undefined_as_null(result.to_json())))
        return EXIT_OK
    print(said)
    print(markdown(result))
    for note in result.notes:
        print(f"note: {note}")
    if args.plot:
        print(f"figure: {args.plot}", file=sys.stderr)
    return EXIT_OK
