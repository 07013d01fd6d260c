"""The ``twomass`` command.

Exit codes (a contract other tools and the tests rely on): 0 a result, 1 no
design exists (the reason on stderr, or in the JSON), 2 bad input (one line on
stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_INFEASIBLE, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """Raised for any input problem; printed as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise BadInput(message)


def _add_plant_options(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", metavar="NAME", help="parameter preset from data/ (default table1)")
    src.add_argument("--params", metavar="FILE.toml", help="parameters from a TOML file")
    for name, unit in (("J1", "N·m·s²"), ("J2", "N·m·s²"), ("k", "N·m/rad"), ("fc", "N·m"), ("fs", "N·m")):
        p.add_argument(f"--{name}", type=float, metavar="V", help=f"override {name} ({unit})")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="twomass", description="Rest-to-rest input design for a two-mass oscillator with friction"
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    d = sub.add_parser("design", help="minimum-time design (nominal or robust)")
    _add_plant_options(d)
    d.add_argument("--theta", type=float, metavar="RAD", help="target angle, rad (default 1)")
    d.add_argument("--umax", type=float, metavar="NM", help="torque limit, N·m (default 3.8e-3)")
    d.add_argument("--umin", type=float, metavar="NM", help="lowest torque, N·m (default 0)")
    h = d.add_mutually_exclusive_group()
    h.add_argument("--T", type=float, metavar="S", help="fixed sample time, s: search N (default 1e-3)")
    h.add_argument(
        "--N", type=int, metavar="COUNT", help="fixed number of samples: shrink T (the paper's mode)"
    )
    d.add_argument(
        "--robust",
        nargs="?",
        const="k",
        default=None,
        metavar="P,...",
        help="robust to these parameters (J1, J2, k); alone: k",
    )
    d.add_argument(
        "--no-velocity-constraint",
        action="store_true",
        help="drop omega1 >= eps and u(1) >= fs (frictionless or classic checks)",
    )
    d.add_argument(
        "--objective", default="feasibility", choices=["feasibility", "fuel", "peak-spring", "smooth"]
    )
    d.add_argument("--backend", default="highs", choices=["highs", "cvxpy"], help="LP path (default highs)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.add_argument("--out", metavar="PROFILE.csv", help="write t,u as CSV")
    d.add_argument("--plot", metavar="FIGURE.png", help="write the profile and predicted response")
    return parser


def _params(args):
    from .model import Parameters, preset, preset_design

    try:
        if args.params:
            params, design = Parameters.from_toml(args.params), {}
        else:
            name = args.preset or "table1"
            params, design = preset(name), preset_design(name)
        overrides = {
            k: getattr(args, k) for k in ("J1", "J2", "k", "fc", "fs") if getattr(args, k) is not None
        }
        return params.replace(**overrides) if overrides else params, design
    except ValueError as exc:
        raise BadInput(str(exc)) from None


def _design(args) -> int:
    from .lp import DesignProblem
    from .search import min_time

    params, defaults = _params(args)
    robust = tuple(s.strip() for s in args.robust.split(",") if s.strip()) if args.robust else ()
    try:
        problem = DesignProblem(
            params,
            theta_f=args.theta if args.theta is not None else defaults.get("theta_f", 1.0),
            umax=args.umax if args.umax is not None else defaults.get("umax", 3.8e-3),
            umin=args.umin if args.umin is not None else 0.0,
            robust=robust,
            velocity_constraint=not args.no_velocity_constraint,
            objective=args.objective,
        )
        if args.N is not None:
            design = min_time(problem, N=args.N, backend=args.backend)
        else:
            design = min_time(
                problem, T=args.T if args.T is not None else defaults.get("T", 1e-3), backend=args.backend
            )
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if args.json:
        print(json.dumps(design.to_json()))
    elif design.feasible:
        kind = f"robust to {', '.join(robust)}" if robust else "nominal"
        print(
            f"{kind} design: tf = {design.tf:.6g} s  (N = {design.N}, T = {design.T:.6g} s), "
            f"{design.pulses} pulses, {design.lp_solves} LP solves in {design.seconds:.3g} s; "
            f"rigid-body bound {design.lower_bound_tf:.6g} s; worst re-check violation {design.max_violation:.2g}; "
            f"N-1 infeasible by {design.certificate}"
        )
    if not design.feasible:
        print(f"twomass design: no design: {design.reason}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        design.to_csv(args.out)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from .plots import savefig

        savefig(design.plot(), args.plot)
    return EXIT_OK


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.version:
            from . import __version__

            print(__version__)
            return EXIT_OK
        if args.command == "design":
            return _design(args)
        parser.print_help()
        return EXIT_BAD_INPUT
    except BadInput as exc:
        print(f"twomass: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"twomass: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
