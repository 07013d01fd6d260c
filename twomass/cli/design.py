"""``twomass design``: the minimum-time design (nominal, robust, friction band, minimax, reversal,
``--exact``), as text or JSON."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from twomass.cli.chain import is_chain_file
from twomass.cli.chain import run as chain_design
from twomass.cli.inputs import check_move, check_writable, given_value, read_params, robust_names, warn_slips
from twomass.cli.options import (
    EXIT_INFEASIBLE,
    EXIT_OK,
    BadInput,
    add_json_option,
    add_plant_options,
    add_target_options,
    step_seconds,
)
from twomass.core import limits

__all__ = ["add", "run"]

#: Every option's default (what a chain design compares against to refuse what it does not apply).
DEFAULTS: dict = {}


def add(sub) -> None:
    """``twomass design``: minimum-time designs (nominal, robust, minimax, friction band, reversal)."""
    d = sub.add_parser("design", help="minimum-time design (nominal or robust)")
    add_plant_options(d)
    _add_problem_options(d)
    _add_robust_options(d)
    _add_range_options(d)
    _add_reversal_options(d)
    _add_output_options(d)
    DEFAULTS.update({a.dest: a.default for a in d._actions if a.dest != "help"})


def _add_problem_options(d) -> None:
    """The move, its limits and the LP's own settings."""
    add_target_options(d)
    d.add_argument(
        "--umin", type=float, metavar="NM", help="lowest torque, N·m (default: [design] umin, else 0)"
    )
    h = d.add_mutually_exclusive_group()
    h.add_argument(
        "--T", type=step_seconds, metavar="S", help="fixed sample time, s: search N (default: [design] T)"
    )
    h.add_argument(
        "--N", type=int, metavar="COUNT", help="fixed number of samples: shrink T (the paper's mode)"
    )
    d.add_argument(
        "--no-velocity-constraint",
        action="store_true",
        help="drop omega1 >= eps and u(1) >= fs (frictionless or classic checks)",
    )
    d.add_argument(
        "--tf-max",
        type=float,
        metavar="S",
        help="search ceiling, s (default 10 times the rigid-body bound)",
    )
    d.add_argument(
        "--min-velocity",
        type=float,
        metavar="V",
        help="velocity floor of inertia 1, rad/s (default 1e-3): a margin against friction scatter",
    )
    d.add_argument(
        "--intersample-step",
        type=float,
        metavar="S",
        help="also keep omega1 >= the floor between samples, on a sub-grid of this spacing, s "
        "(default 5e-4, twomass.design.lp.DEFAULT_INTERSAMPLE_STEP; 0: at the samples only, as the paper)",
    )
    d.add_argument(
        "--objective",
        default="feasibility",
        choices=["feasibility", "fuel", "peak-spring", "smooth", "peak-torque"],
        help="what the LP minimises at the shortest horizon (default feasibility: the canonical "
        "profile of least peak torque); fuel, peak-spring, smooth or peak-torque",
    )


def _add_robust_options(d) -> None:
    """Robustness to the plant's parameters: sensitivities at tf, or a residual bound checked by simulation."""
    d.add_argument(
        "--robust",
        nargs="?",
        const="k",
        default=None,
        metavar="P,...",
        help="robust to these parameters (J1, J2, k); alone: k",
    )
    d.add_argument(
        "--robust-order",
        type=int,
        choices=(1, 2),
        default=None,
        metavar="{1,2}",
        help="with --robust: 1 (default) zeroes the first-order vibration sensitivities at tf, 2 the "
        "second-order ones too (residual cubic in the parameter error, as a ZVD shaper's)",
    )
    d.add_argument(
        "--residual-max",
        type=float,
        metavar="RAD",
        help="the shortest move whose residual vibration (theta2 peak to peak after the move, by the "
        "exact stick-slip simulation) stays at most this on a grid of plants over --over",
    )
    d.add_argument(
        "--over",
        metavar="P=R[,P=R]",
        help="with --residual-max: the range it holds over, k (and J1, J2) within ±R, e.g. k=0.1",
    )


def _add_range_options(d) -> None:
    """Designs for a range of plants: minimax, friction band, a learned spread."""
    d.add_argument(
        "--robust-range",
        metavar="P=R[,P=R]",
        help="minimax over a range: k (and J1, J2) within ±R (e.g. k=0.3); the worst residual "
        "vibration of the sampled plants at tf is minimised",
    )
    d.add_argument(
        "--residual-bound",
        type=float,
        metavar="RAD",
        help="with --robust-range: the shortest move whose worst residual (spring deflection) is at most this",
    )
    d.add_argument(
        "--friction-range",
        type=float,
        metavar="DELTA",
        help="friction band: inertia 1 keeps sliding for every constant fc within ±DELTA (relative, "
        "e.g. 0.1) until the landing window (the last DELTA of the move), and u(1) breaks fs (1 + DELTA)",
    )
    d.add_argument(
        "--max-spring-torque",
        type=float,
        metavar="NM",
        help="cap on the torsional spring torque |k (theta1 - theta2)| at every sample, N·m (the shaft's "
        "limit; the minimum time grows where it binds); with the LP and minimax designs",
    )
    d.add_argument(
        "--for-spread",
        action="store_true",
        help="with --params of a plant learned by identify --from-runs: the pooled plant as nominal, the "
        "minimax range sized from its run-to-run spread of k, J1, J2 with the friction band from its "
        "fc/fs spread on every plant (the JSON key for_spread says which and why)",
    )


def _add_reversal_options(d) -> None:
    """The mixed-integer design in which inertia 1 may stick and reverse; the time limit of --exact."""
    d.add_argument(
        "--allow-reversal",
        action="store_true",
        help="let inertia 1 stick and slide backward: the mixed-integer LP (HiGHS), shortest move on the "
        "grid of --T, checked by the exact simulation (coarse grids: see twomass.design.reversal)",
    )
    d.add_argument(
        "--time-limit",
        type=float,
        metavar="S",
        help="with --allow-reversal: HiGHS' time limit, s (default 60); with --exact: stop the refinement "
        "after S s and report the best so far as not converged (wall clock: the answer then depends on the "
        "machine; default no limit, each SLSQP stage bounded by its iterations)",
    )
    d.add_argument(
        "--node-limit",
        type=int,
        metavar="NODES",
        help="with --allow-reversal: HiGHS' limit on branch-and-bound nodes, a limit of work that gives the "
        "same answer on a fast and a slow machine (with it, no time limit unless --time-limit is given)",
    )
    d.add_argument(
        "--coarse-factor",
        type=int,
        metavar="M",
        help="with --allow-reversal: first the MILP on the grid of M*T (half the time limit), its modes "
        "held M samples each as the fine MILP's first solution (reaches the 5 ms period; proves no more)",
    )


def _add_output_options(d) -> None:
    """What is reported and written."""
    d.add_argument(
        "--shaper",
        choices=["zv", "zvd", "ei"],
        help="instead of the LP: the rigid-body move at the torque limit with friction fed forward, shaped "
        "for the flexible mode (ZV, ZVD or EI), checked by the exact simulation (default: the LP)",
    )
    d.add_argument(
        "--exact",
        action="store_true",
        help="refine to the continuous minimum time tf* and its switch times (JSON: tf_exact, switch_times)",
    )
    d.add_argument("--backend", default="highs", choices=["highs", "cvxpy"], help="LP path (default highs)")
    add_json_option(d)
    d.add_argument("--out", metavar="PROFILE.csv", help="write t,u as CSV")
    d.add_argument("--plot", metavar="FIGURE.png", help="write the profile and predicted response")


def run(args) -> int:
    """``twomass design``: read the problem, refuse what does not apply, search, report, write."""
    try:
        if is_chain_file(args.params):  # more than two disks: the chain's own design
            return chain_design(args, DEFAULTS)
        problem = _problem(args)
        if args.shaper:
            return _design_shaper(args, problem)
        if args.allow_reversal:
            return _design_reversal(args, problem)
        _refuse_unpaired_options(args)
        if args.residual_max is not None or args.over is not None:
            return _design_residual(args, problem)
        if args.robust_range:
            return _design_minimax(args, problem)
        if args.residual_bound is not None:
            raise BadInput("--residual-bound goes with --robust-range")
        design = _min_time(args, problem)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    exact = None
    if args.exact and design.feasible:
        from twomass.design.exact import refine

        exact = refine(design, time_limit=args.time_limit, progress=_refine_progress())
    intent = _intent(args, problem, design.T if design.feasible else args.T, design.kind)
    if args.json:
        _print_json(args, problem, intent, design, exact)
    elif design.feasible:
        _print_text(problem, intent, design, exact)
    if not design.feasible:
        print(f"twomass design: no design: {design.reason}", file=sys.stderr)
        return EXIT_INFEASIBLE
    _write(args, design, exact)
    return EXIT_OK


def _problem(args):
    """The :class:`~twomass.design.lp.DesignProblem` of the command line and the plant file's ``[design]``."""
    from twomass.design.lp import DesignProblem

    params, defaults, source = read_params(args)
    args.plant_source = source
    if args.out:  # before any work: the intent goes to PROFILE.json
        from twomass.design.intent import check_profile_path

        try:
            check_profile_path(args.out)
        except ValueError as exc:
            raise BadInput(f"--out: {exc}") from None
        check_writable(args.out)
    if args.plot:
        check_writable(args.plot, "--plot")
    args.spread_note = _for_spread(args) if args.for_spread else None
    robust = robust_names(args.robust)
    if args.robust_order is not None and not robust:
        raise BadInput("--robust-order goes with --robust (the parameters whose sensitivities vanish)")
    if robust and args.robust_range:
        raise BadInput("--robust does not combine with --robust-range (the minimax design samples the range instead)")
    if args.robust_range is not None and not args.robust_range.strip():
        raise BadInput("--robust-range is empty: give P=R[,P=R], e.g. --robust-range k=0.3")
    theta_f = given_value(args, "--theta", "theta", defaults, "theta_f", source, "RAD")
    umax = given_value(args, "--umax", "umax", defaults, "umax", source, "NM")
    if args.N is None:
        args.T = given_value(args, "--T", "T", defaults, "T", source, "S")
    if args.umin is not None and not (math.isfinite(args.umin) and abs(args.umin) <= limits.MAX_TORQUE):
        raise BadInput(f"--umin must be a torque within ±{limits.MAX_TORQUE:g} N·m, got {args.umin!r}")
    cap = args.max_spring_torque
    if cap is not None and not (math.isfinite(cap) and cap > 0):
        raise BadInput(f"--max-spring-torque must be a positive torque in N·m, got {cap!r}")
    problem = DesignProblem(
        params,
        theta_f=theta_f,
        umax=umax,
        umin=args.umin if args.umin is not None else defaults.get("umin", 0.0),
        robust=robust,
        robust_order=args.robust_order or 1,
        velocity_constraint=not args.no_velocity_constraint,
        objective=args.objective,
        **({"eps": args.min_velocity} if args.min_velocity is not None else {}),
        **({"intersample_step": args.intersample_step} if args.intersample_step is not None else {}),
        **({"friction_range": args.friction_range} if args.friction_range is not None else {}),
        **({"spring_torque_max": args.max_spring_torque} if args.max_spring_torque is not None else {}),
    )
    _warn_unit_slips(problem, args)
    return problem


def _warn_unit_slips(problem, args) -> None:
    """A move no design can make refused, the usual unit slips (degrees for radians, ms for s)
    warned about, on stderr before any work; a problem the size limits refuse gets its one-line
    refusal alone (raised here, as the search would)."""
    from twomass.design.lp.problem import sub_grid
    from twomass.design.search.certificate import check_size

    T = args.T if args.N is None else None
    check_move("design", problem.params, problem.theta_f, problem.umax, T, warn=False,
               break_away=bool(args.shaper), ceiling=args.tf_max, forward=False)  # the LP's search says why itself
    check_size(problem, T=T, N=args.N)
    if T is not None:
        sub_grid(problem, T)  # its own limit check; cached, the search takes it from there
    warn_slips("design", problem.params, problem.theta_f, problem.umax, T)


def _refuse_unpaired_options(args) -> None:
    """An option without the mode it belongs to is refused, never ignored (not reversal here)."""
    if args.time_limit is not None and not args.exact:
        raise BadInput("--time-limit goes with --allow-reversal or --exact")
    if args.time_limit is not None and not (args.time_limit > 0 and math.isfinite(args.time_limit)):
        raise BadInput(f"--time-limit must be a positive number of seconds, got {args.time_limit!r}")
    if args.coarse_factor is not None:
        raise BadInput("--coarse-factor goes with --allow-reversal")
    if args.node_limit is not None:
        raise BadInput("--node-limit goes with --allow-reversal")
    if args.friction_range and args.exact:
        raise BadInput("--friction-range does not combine with --exact (its programme has no friction band)")
    if args.max_spring_torque is not None and args.exact:
        raise BadInput(
            "--max-spring-torque does not combine with --exact (its programme has no spring torque cap)"
        )
    if args.exact and args.objective != "feasibility":
        raise BadInput(
            f"--exact refines the canonical profile: objective must be feasibility, got {args.objective!r}"
        )
    if args.exact and args.robust_range:
        raise BadInput("--exact does not refine minimax designs (--robust-range)")


def _min_time(args, problem):
    from twomass.design.search import min_time

    horizon = {"N": args.N} if args.N is not None else {"T": args.T}
    return min_time(problem, **horizon, backend=args.backend, tf_max=args.tf_max)


def _print_json(args, problem, intent, design, exact) -> None:
    out = design.to_json()
    out.update(_intent_keys(args, problem, intent))
    if args.exact:
        # tf_exact only when refined, converged and certified; the details either way
        good = exact is not None and exact.certified
        out.update(exact.to_json() if exact is not None else {})
        out["tf_exact"] = exact.tf if good else None
        if exact is not None and not good:
            out["switch_times"] = None
    print(json.dumps(out))


def _count(n: int, what: str) -> str:
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def _pulses(design, problem) -> str:
    """``2 saturated pulses`` at Umax; below it (a long enough move needs less), ``2 pulses at the peak``."""
    n = design.pulses
    if design.peak_torque is not None and design.peak_torque >= problem.umax * (1 - 1e-6):
        return _count(n, "saturated pulse")
    return f"{_count(n, 'pulse')} at the peak (below Umax)"


def _print_text(problem, intent, design, exact) -> None:
    from twomass.core.quantity import fmt

    print(
        f"{design.kind} design: tf = {design.tf:.6g} s  (N = {design.N}, T = {design.T:.6g} s), "
        f"{_pulses(design, problem)}, {_count(len(design.structure.creeps), 'creep segment')}, peak "
        f"{fmt(design.peak_torque, 'N·m')}; {design.lp_solves} LP solves ({design.lp_rounds} rounds) "
        f"in {design.seconds:.3g} s; rigid-body bound {design.lower_bound_tf:.6g} s; re-checked: the worst "
        f"constraint is off by {design.max_violation:.2g} of its tolerance; one sample less (N - 1) proved "
        f"infeasible ({design.certificate}); exact stick-slip check: {_count(design.stops, 'stop')}, "
        f"smallest ω₁ {design.omega1_min:.3g} rad/s"
    )
    if exact is not None:
        print(_exact_line(exact))
    if design.band is not None:
        print(
            f"friction band ±{problem.friction_range:g}: {max(c['stops'] for c in design.band)} stops before "
            f"the landing window at its corners (exact simulation); final error at its edge "
            f"±{design.friction_error_bound:.4g} rad whatever the input"
        )
    print(f"designed for: {intent.line()}")


def exact_path(out) -> Path:
    """Where ``--exact --out PROFILE.csv`` writes the continuous profile: ``PROFILE.exact.csv``."""
    out = Path(out)
    return out.with_name(out.stem + ".exact.csv")


def _write(args, design, exact=None) -> None:
    """``--out`` (the profile and its intent; with ``--exact`` the continuous one beside it) and ``--plot``."""
    if args.out:
        design.to_csv(args.out, plant_source=args.plant_source)
    if args.out and exact is not None and exact.pieces:
        exact.to_csv(exact_path(args.out))
        print(
            f"twomass design: wrote {args.out}: the LP profile sampled every {design.T:g} s (what a rig "
            f"plays), and {exact_path(args.out)}: the continuous profile, tf* {exact.tf:.6g} s "
            "(held pieces: t_start, duration, u)",
            file=sys.stderr,
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from twomass.analysis.plots import savefig

        savefig(design.plot(), args.plot)


def _design_minimax(args, problem) -> int:
    """``design --robust-range``: the multi-model minimax design (fixed T)."""
    from twomass.design.minimax import min_time_minimax, parse_range

    ranges = parse_range(args.robust_range)
    if args.N is not None:
        raise BadInput("--robust-range searches the number of samples: give --T, not --N")
    if args.tf_max is not None:
        raise BadInput("--tf-max does not combine with --robust-range (its search ceiling is 10 times the rigid-body bound)")
    if problem.objective != "feasibility":
        raise BadInput(f"--robust-range minimises the worst residual: objective must be feasibility, got {problem.objective!r}")
    if args.residual_bound is not None and not (args.residual_bound > 0):
        raise BadInput(f"--residual-bound must be a positive deflection (rad), got {args.residual_bound!r}")
    T = args.T
    res = min_time_minimax(problem.replace(robust=()), T, ranges, args.residual_bound)
    out = _minimax_payload(args, problem, res, ranges)

    def line():
        band = (
            f"; friction band ±{problem.friction_range:g} on every plant: {res.band_stops} stops before "
            f"the landing window at its corners (exact simulation), final error at its edge "
            f"±{out['friction_error_bound']:.4g} rad whatever the input"
            if res.band is not None
            else ""
        )
        return (
            f"minimax design over {', '.join(f'{k} ±{100 * r:g} %' for k, r in ranges.items())}: tf = {res.tf:.6g} s "
            f"(N = {res.N}, T = {T:g} s), worst residual deflection {res.beta:.3g} rad over {len(res.models)} plants, "
            f"{res.lp_solves} LPs, {res.seconds:.3g} s; exact stick-slip check: {out['stops']} stops{band}"
        )

    kind = "minimax over " + ", ".join(f"{k} ±{100 * r:g} %" for k, r in ranges.items())
    if problem.friction_range:
        kind += f", friction band ±{problem.friction_range:g}"
    if problem.spring_torque_max is not None:
        kind += f", spring torque ≤ {problem.spring_torque_max:.4g} N·m"
    return _emit(args, res, out, line, problem, kind)


def _minimax_payload(args, problem, res, ranges: dict) -> dict:
    """The JSON of a minimax design, with the exact stick–slip check of its nominal plant."""
    from twomass.design.search import exact_stops, sampled_spring_torque

    T = res.T
    stops, w_min, edge, peak = (None, None, None, None)
    if res.feasible:
        w_min, stops = exact_stops(problem, T, res.u)
        peak = float(abs(sampled_spring_torque(problem, res.u, T)).max())
        if problem.friction_range:
            from twomass.design.lp import friction_error_bound

            edge = friction_error_bound(problem, res.N, T)
    return {
        "feasible": res.feasible,
        "reason": None if res.feasible else res.status,
        "tf": res.tf if res.feasible else None,
        "N": res.N if res.feasible else None,
        "T": T,
        "robust_range": ranges,
        "residual_bound": args.residual_bound,
        "beta": res.beta,
        "models": len(res.models),
        "seconds": res.seconds,
        "lp_solves": res.lp_solves,
        "stops": stops,
        "omega1_min": w_min,
        "friction_range": problem.friction_range,
        "friction_error_bound": edge,
        "band_stops": res.band_stops,
        "band": res.band,
        "spring_torque_max": problem.spring_torque_max,
        "peak_spring_torque": peak,
        "u": None if res.u is None else [float(v) for v in res.u],
    }


def _design_reversal(args, problem) -> int:
    """``design --allow-reversal``: the mixed-integer LP, arrival minimised (fixed T)."""
    from twomass.design.reversal import min_time_reversal

    for flag, given in (
        ("--robust", bool(problem.robust)),
        ("--exact", args.exact),
        ("--robust-range", bool(args.robust_range)),
        ("--residual-max", args.residual_max is not None or args.over is not None),
        ("--friction-range", bool(problem.friction_range)),
        ("--max-spring-torque", problem.spring_torque_max is not None),
        ("--N", args.N is not None),
    ):
        if given:
            raise BadInput(f"--allow-reversal does not combine with {flag}")
    if problem.objective != "feasibility":
        raise BadInput(
            f"--allow-reversal minimises time only: objective must be feasibility, got {problem.objective!r}"
        )
    if args.time_limit is not None and not (args.time_limit > 0 and math.isfinite(args.time_limit)):
        raise BadInput(f"--time-limit must be a positive number of seconds, got {args.time_limit!r}")
    if args.node_limit is not None and not 1 <= args.node_limit <= 10**9:
        raise BadInput(f"--node-limit must be an integer from 1 to 1e9, got {args.node_limit!r}")
    if args.time_limit is not None:
        limit = args.time_limit
    else:  # a node limit alone is the whole limit: the answer must not depend on the clock
        limit = math.inf if args.node_limit is not None else 60.0
    if args.coarse_factor is not None and not 2 <= args.coarse_factor <= limits.MAX_COARSE_FACTOR:
        raise BadInput(
            f"--coarse-factor must be an integer from 2 to {limits.MAX_COARSE_FACTOR}, got {args.coarse_factor!r}"
        )
    T = args.T
    try:
        res = min_time_reversal(
            problem, T, time_limit=limit, coarse=args.coarse_factor, node_limit=args.node_limit
        )
    except ValueError as exc:
        raise BadInput(str(exc)) from None

    def line():
        ex = res.exact
        counts = {m: res.modes.count(m) for m in ("forward", "stuck", "backward")}
        return (
            f"reversal allowed: tf = {res.tf:.6g} s (N = {res.N}, T = {res.T:g} s) against "
            f"{res.positive_velocity_tf:.6g} s with positive velocity; samples {counts}; {res.certificate}; "
            f"{res.seconds:.3g} s; exact simulation: final error {ex['final_error1']:.3g} rad, "
            f"{ex['reversals']} reversals, {'verified' if ex['verified'] else 'NOT verified'}"
        )

    return _emit(args, res, res.to_json(), line, problem, "reversal allowed")


def _design_shaper(args, problem) -> int:
    """``design --shaper``: the shaped rigid-body move (:mod:`twomass.design.shapers`), checked by
    the exact stick–slip simulation; the options of the LP are refused."""
    from twomass.design.shapers import grid_refusal, shaped_move

    for flag, given in (
        ("--robust", bool(problem.robust)),
        ("--exact", args.exact),
        ("--allow-reversal", args.allow_reversal),
        ("--robust-range", bool(args.robust_range)),
        ("--residual-bound", args.residual_bound is not None),
        ("--residual-max", args.residual_max is not None or args.over is not None),
        ("--friction-range", bool(problem.friction_range)),
        ("--max-spring-torque", problem.spring_torque_max is not None),
        ("--N", args.N is not None),
        ("--tf-max", args.tf_max is not None),
        ("--min-velocity", args.min_velocity is not None),
        ("--intersample-step", args.intersample_step is not None),
        ("--no-velocity-constraint", not problem.velocity_constraint),
        ("--objective", problem.objective != "feasibility"),
        ("--time-limit", args.time_limit is not None),
        ("--plot", args.plot is not None),
    ):
        if given:
            raise BadInput(f"--shaper does not combine with {flag} (a shaped move is not an LP design)")
    why = grid_refusal(problem.params, args.T, args.shaper)
    if why is not None:
        raise BadInput(f"--shaper {args.shaper}: {why}")
    move = shaped_move(problem, args.T, args.shaper)

    def line():
        verdict = "no stop" if move.stops == 0 else f"{move.stops} stops"
        if move.omega1_min < 0:
            verdict += ", inertia 1 turns back"
        return (
            f"{move.kind}: tf = {move.tf:.6g} s (N = {move.N}, T = {move.T:g} s), impulses at "
            f"{', '.join(f'{t:.4g}' for t in move.shaper.times)} s; exact simulation: {verdict}, final error "
            f"{move.final_error:+.3g} rad ({100 * move.final_error / problem.theta_f:+.3g} % of θf), "
            f"residual vibration {move.residual:.3g} rad p-p"
        )

    return _emit(args, move, move.to_json(), line, problem, move.kind)


def _design_residual(args, problem) -> int:
    """``design --residual-max R --over k=0.1``: the shortest move whose exact-simulation residual stays
    under R over the range (:mod:`twomass.design.residual`); options it does not apply are refused."""
    from twomass.design.minimax import parse_range
    from twomass.design.residual import min_time_residual

    if args.residual_max is None or args.over is None:
        raise BadInput("--residual-max and --over go together, e.g. --residual-max 0.003 --over k=0.1")
    if not (math.isfinite(args.residual_max) and args.residual_max > 0):
        raise BadInput(f"--residual-max must be a positive peak-to-peak residual (rad), got {args.residual_max!r}")
    for flag, given in (
        ("--robust", bool(problem.robust)),
        ("--robust-range", bool(args.robust_range)),
        ("--residual-bound", args.residual_bound is not None),
        ("--exact", args.exact),
        ("--N", args.N is not None),
        ("--tf-max", args.tf_max is not None),
        ("--objective", problem.objective != "feasibility"),
        ("--time-limit", args.time_limit is not None),
        ("--plot", args.plot is not None),
        ("--friction-range", bool(problem.friction_range)),
        ("--for-spread", args.for_spread),
    ):
        if given:
            raise BadInput(f"--residual-max does not combine with {flag}")
    res = min_time_residual(problem, args.T, parse_range(args.over), args.residual_max)

    def line():
        rounds = ", ".join(f"N {h['N']}: {h['worst']:.3g} rad" for h in res.history if h["N"])
        return (
            f"{res.kind}: tf = {res.tf:.6g} s (N = {res.N}, T = {res.T:g} s); worst residual {res.worst:.3g} "
            f"rad p-p on {len(res.checked)} plants by exact simulation; rounds {rounds}; {res.seconds:.3g} s"
        )

    return _emit(args, res, res.to_json(), line, problem, res.kind)


def _for_spread(args) -> dict:
    """``design --for-spread``: size the range or band from the learned plant's spread; set it on ``args``."""
    from twomass.identification.runfit import spread_ranges

    if not args.params:
        raise BadInput(
            "--for-spread needs --params PLANT.toml, a plant learned by twomass identify --from-runs"
        )
    for opt, value in (("--robust-range", args.robust_range), ("--friction-range", args.friction_range)):
        if value is not None:
            raise BadInput(f"--for-spread sizes the ranges from the plant's spread: do not give {opt} too")
    for opt, value in (
        ("--robust", args.robust),
        ("--residual-max", args.residual_max),
        ("--allow-reversal", args.allow_reversal or None),
        ("--exact", args.exact or None),
    ):
        if value is not None:
            raise BadInput(f"--for-spread does not combine with {opt}")
    try:
        note = spread_ranges(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if note["robust_range"]:
        args.robust_range = ",".join(f"{k}={r:g}" for k, r in note["robust_range"].items())
    if note["friction_range"] > 0:
        args.friction_range = note["friction_range"]
    if not args.json:
        print(f"for the spread of {args.params}: {note['why']['applied']}")
    return note


def _refine_progress(every: float = 2.0):
    """A progress callback for :func:`twomass.design.exact.refine`: a line on stderr at most every ``every`` s."""
    last = [0.0]

    def report(stage, stages, iteration, tf, seconds):
        if seconds - last[0] >= every:
            last[0] = seconds
            print(
                f"twomass design --exact: stage {stage}/{stages}, SLSQP iteration {iteration}, {seconds:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    return report


def _exact_line(exact) -> str:
    """One line on a continuous minimum-time refinement."""
    switches = ", ".join(f"{t:.6g}" for t in exact.switch_times)
    state = "converged" if exact.converged else f"NOT converged (residual {exact.residual:.2g})"
    return (
        f"continuous minimum time tf* = {exact.tf:.8g} s ({state}, {exact.seconds:.3g} s; structure read "
        f"from the LP design at T = {exact.start_T:g} s, N = {exact.start_N}); "
        f"switch times [{switches}] s; {exact.certificate}; exact stick-slip check: final error "
        f"{exact.final_error:.2g}, {exact.stops} stops before tf*"
    )


def _emit(args, res, payload: dict, line, problem, kind: str) -> int:
    """Print a design of another kind (JSON or one line), write its profile, return the exit code."""
    intent = _intent(args, problem, res.T, kind)
    if args.json:
        print(json.dumps({**payload, **_intent_keys(args, problem, intent)}))
    elif res.feasible:
        print(line())
        print(f"designed for: {intent.line()}")
    if not res.feasible:
        print(f"twomass design: no design: {res.status}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        from twomass.design.search import save_profile

        save_profile(args.out, res.u, res.T)
        intent.save(args.out)
    return EXIT_OK


def _intent(args, problem, T, kind: str):
    """What this design is for (:class:`twomass.design.intent.Intent`): written beside ``--out``, in the JSON.

    None when no step is known (a fixed-N search that found no design)."""
    from twomass.design.intent import Intent

    if T is None:
        return None
    return Intent.of(problem, T, args.plant_source, kind)


def _intent_keys(args, problem, intent) -> dict:
    """The JSON keys that say what a result was computed for."""
    keys = {
        "theta_f": problem.theta_f,
        "umax": problem.umax,
        "umin": problem.umin,
        "plant_source": args.plant_source,
        "intent": None if intent is None else intent.to_dict(),
    }
    if getattr(args, "spread_note", None) is not None:
        keys["for_spread"] = args.spread_note
    return keys
