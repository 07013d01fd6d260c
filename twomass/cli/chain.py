"""The commands for a chain of more than two disks: ``design`` (the LP, with ``--friction-range``;
``--robust-range``; or ``--shaper``),
``simulate``, ``compare``, ``feedback``, ``sweep``, ``monte-carlo``, ``rig-sim``, ``rig run``,
``analyze`` and ``identify --from-runs`` with ``--params CHAIN.toml`` (or chain run sets).

A plant file in the array form with more than two disks (:mod:`twomass.core.schema.chain`) comes
here from ``twomass design`` and ``twomass simulate``. ``design`` takes the move from the options or
the file's ``[design]`` table, ``--robust`` (``k`` = every spring, ``k2``, ``J3``), ``--json`` and
``--out``; ``simulate`` takes ``--profile``, ``--theta``, ``--settle``, ``--json`` and ``--plot``. Any
other option is refused by name, not ignored (the chain does not serve it yet).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from twomass.cli.inputs import check_writable, given_value, robust_names
from twomass.cli.options import EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_OK, BadInput
from twomass.cli.output import check_finite, undefined_as_null

__all__ = ["is_chain_file", "run", "simulate", "analyze", "compare", "feedback", "identify", "rig_sim_inputs",
           "rig_run_inputs", "sweep_plant", "monte_carlo", "identify_on_rig", "loop"]

#: The design options a chain design applies.
APPLIED = {"params", "theta", "umax", "T", "robust", "robust_order", "friction_range", "exact", "json", "out", "command",
           "func", "plant_source"}

#: The simulate options a chain simulation applies.
SIMULATE_APPLIED = {"profile", "params", "theta", "settle", "json", "plot", "runs", "seed", "out", "feedback",
                    "allow_other_plant", "command", "func", "plant_source"}


def is_chain_file(path) -> bool:
    """A plant file in the array form with more than two disks (two disks read as the two-mass plant)."""
    from twomass.core.schema.base import read_toml
    from twomass.core.schema.chain import is_chain

    if not path:
        return False
    data = read_toml(path, "params file")
    return is_chain(data) and len(data["J"]) > 2


def run(args, defaults: dict) -> int:
    """Design for the chain of ``args.params``: refuse what does not apply, search, report, write."""
    if args.shaper:
        return _shaped(args, defaults)
    if args.robust_range:
        return _minimax(args, defaults)
    if args.residual_bound is not None:
        raise BadInput("--residual-bound goes with --robust-range")
    _refuse_unapplied(args, defaults)
    problem, T, name = _problem(args)
    if args.out:
        check_writable(args.out)
    from twomass.design.chain import min_time_chain

    if args.exact and problem.friction_range:
        raise BadInput("--friction-range does not combine with --exact (its programme has no friction band)")
    design = min_time_chain(problem, T)
    exact = None
    if args.exact and design.feasible:
        from twomass.design.chain_exact import refine_chain

        exact = refine_chain(design)
    out = design.to_json() | {"plant_file": str(args.params), "plant_name": name}
    out |= undefined_as_null(exact.to_json()) if exact is not None else {}
    if args.json:
        print(json.dumps(out))
    elif design.feasible:
        _print_text(design, name, out["check"])
        if exact is not None and exact.certificate.startswith("not refined"):
            print(f"continuous minimum time: {exact.certificate}")
        elif exact is not None:
            from twomass.cli.design import _exact_line

            print(_exact_line(exact))
    if not design.feasible:
        print(f"twomass design: no design: {design.certificate()}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        _write(args.out, design, out)
        if exact is not None and exact.converged:
            from twomass.cli.design import exact_path

            exact.to_csv(exact_path(args.out))
            print(f"twomass design: and {exact_path(args.out)}: the continuous profile, tf* {exact.tf:.6g} s "
                  "(held pieces: t_start, duration, u)", file=sys.stderr)
    return EXIT_OK


def _refuse_unapplied(
    args,
    defaults: dict,
    applied=APPLIED,
    takes="a chain design takes --theta, --umax, --T, --robust, --robust-order, --friction-range, --exact, --json and --out",
    why="is not applied to a chain of disks yet (it applies to the two-mass plant)",
) -> None:
    given = [
        key
        for key, value in vars(args).items()
        if key in defaults and key not in applied and value != defaults[key]
    ]
    if given:
        option = "--" + given[0].replace("_", "-")
        raise BadInput(f"{option} {why}; {takes}")


def _move(args):
    """``(chain, theta_f, umax, T, name)``: the chain of ``args.params`` and the move of the options
    or, where an option is not given, the file's ``[design]`` (otherwise refused, naming it)."""
    from twomass.plant.chain import read_chain

    try:
        chain, design, name = read_chain(args.params)
        if "T" not in design and "hardware_period" in design:  # the rig's period is the step
            design = {**design, "T": design["hardware_period"]}
        source = f"file {args.params}"
        theta_f = given_value(args, "--theta", "theta", design, "theta_f", source, "RAD")
        umax = given_value(args, "--umax", "umax", design, "umax", source, "NM")
        T = given_value(args, "--T", "T", design, "T", source, "S")
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return chain, theta_f, umax, T, name


def _problem(args):
    """The :class:`~twomass.design.chain.ChainProblem` of the options and the file's ``[design]``."""
    from twomass.design.chain import ChainProblem

    chain, theta_f, umax, T, name = _move(args)
    if args.robust_order is not None and not args.robust:
        raise BadInput("--robust-order goes with --robust (the parameters whose sensitivities vanish)")
    if args.friction_range is not None and not (math.isfinite(args.friction_range) and 0 <= args.friction_range < 0.5):
        raise BadInput(f"--friction-range {args.friction_range!r}: a relative band 0 ≤ DELTA < 0.5 (0.1: fc1 within ±10 %)")
    try:
        problem = ChainProblem(chain, theta_f, umax, robust=robust_names(args.robust),
                               robust_order=args.robust_order or 1, friction_range=args.friction_range or 0.0)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return problem, T, name


#: The design options a chain's design over a range applies.
MINIMAX_APPLIED = {"params", "theta", "umax", "T", "robust_range", "residual_bound", "json", "out", "command", "func",
                   "plant_source"}


def _minimax(args, defaults: dict) -> int:
    """``design --params CHAIN.toml --robust-range k=0.2 [--residual-bound RAD]``: one input for every
    sampled chain, the worst residual at tf least (:mod:`twomass.design.chain_minimax`)."""
    from twomass.design.chain import ChainProblem
    from twomass.design.chain_minimax import min_time_chain_minimax, parse_chain_range

    if args.robust:
        raise BadInput("--robust and --robust-range: a design over a range replaces the sensitivity rows; give one")
    _refuse_unapplied(args, defaults, MINIMAX_APPLIED,
                      "a chain's design over a range takes --theta, --umax, --T, --robust-range, --residual-bound, "
                      "--json and --out")
    chain, theta_f, umax, T, name = _move(args)
    if args.residual_bound is not None and not (math.isfinite(args.residual_bound) and args.residual_bound > 0):
        raise BadInput(f"--residual-bound must be a positive residual (rad), got {args.residual_bound!r}")
    try:
        ranges = parse_chain_range(args.robust_range, chain.n)
        problem = ChainProblem(chain, theta_f, umax)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if args.out:
        check_writable(args.out)
    res = min_time_chain_minimax(problem, T, ranges, args.residual_bound)
    out = res.to_json() | {"plant_file": str(args.params), "plant_name": name}
    if args.json:
        print(json.dumps(undefined_as_null(out)))
    elif res.feasible:
        _print_minimax(res, out, name)
    if not res.feasible:
        print(f"twomass design: no design: {res.certificate()}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        _write(args.out, res, out)
    return EXIT_OK


def _print_minimax(res, out: dict, name: str) -> None:
    from twomass.core.quantity import fmt

    over = ", ".join(f"{k} ±{100 * r:g} %" for k, r in res.ranges.items())
    print(f"design over {over} for {name} ({res.problem.chain.describe()}): tf = {fmt(res.tf, 's')} "
          f"(N = {res.N}, T = {fmt(res.T * 1e3, 'ms')}); worst final stretch over {len(res.models)} sampled chains "
          f"{fmt(res.beta, 'rad', 3)}" + (f" (bound {fmt(res.bound, 'rad', 3)})" if res.bound else "")
          + f"; {out['lp_solves']} horizons in {fmt(out['seconds'], 's', 3)}")
    print(f"certificate: {res.certificate()}")
    print(f"check (exact stick–slip simulation on every sampled chain): disk 1 stops {out['exact_stops']} times before "
          f"the last sample; worst residual of disk {res.problem.chain.n} {fmt(out['exact_worst_residual'], 'rad', 3)} p-p")
    print(f"designed for: θf {fmt(res.problem.theta_f, 'rad')}, Umax {fmt(res.problem.umax, 'N·m')}, T {fmt(res.T, 's')}, "
          f"plant {name}, over {over}")


#: The design options a chain's shaped move applies.
SHAPER_APPLIED = {"params", "theta", "umax", "T", "shaper", "json", "out", "plot", "command", "func", "plant_source"}


def _shaped(args, defaults: dict) -> int:
    """``design --params CHAIN.toml --shaper NAME``: one shaper per mode, convolved, on the chain's
    rigid-body move (:mod:`twomass.design.chain_shapers`), checked by the exact simulation."""
    from twomass.design.chain_shapers import chain_grid_refusal, chain_shaped_move

    _refuse_unapplied(args, defaults, SHAPER_APPLIED,
                      "a chain's shaped move takes --theta, --umax, --T, --json, --out and --plot",
                      "does not combine with --shaper (a shaped move is not an LP design)")
    chain, theta_f, umax, T, name = _move(args)
    for path, option in ((args.out, "--out"), (args.plot, "--plot")):
        if path:
            check_writable(path, option)
    try:
        why = chain_grid_refusal(chain, T, args.shaper)
        if why is not None:
            raise ValueError(why)
        move = chain_shaped_move(chain, theta_f, umax, T, args.shaper)
    except ValueError as exc:
        raise BadInput(f"--shaper {args.shaper}: {exc}") from None
    out = move.to_json() | {"plant_file": str(args.params), "plant_name": name, "robust": []}
    check_finite(out, "design")
    print(json.dumps(undefined_as_null(out))) if args.json else _print_shaped(move, name)
    if args.out:
        _write(args.out, move, out)
    if args.plot:
        from twomass.analysis.plots import caption, savefig

        plot = move.plot()
        caption(plot.figure, f"plant {name} ({chain.n} disks), θf {theta_f:g} rad, {move.kind}")
        savefig(plot, args.plot)
    return EXIT_OK


def _print_shaped(move, name: str) -> None:
    from twomass.core.quantity import fmt
    from twomass.core.symbols import symbol

    ex, n = move.measures, move.chain.n
    modes = ", ".join(f"{fmt(w / (2 * math.pi), 'Hz', 3)} (ζ {z:.2g})" for w, z in zip(move.omega, move.zeta, strict=True))
    errors = ", ".join(f"{symbol(k)} {fmt(v, 'rad', 3, signed=True)}" for k, v in ex["final_error"].items())
    stops = move.stops
    verdict = "disk 1 never stops" if stops == 0 else f"disk 1 stops {stops} times"
    if ex["reversed"].get("disk1"):
        verdict += " and turns back"
    print(
        f"{move.kind} for {name} ({move.chain.describe()}): modes {modes}; tf = {fmt(move.tf, 's')} "
        f"(N = {move.N}, T = {fmt(move.T * 1e3, 'ms')}), {len(move.shaper.times)} impulses over "
        f"{fmt(move.shaper.duration, 's', 3)}"
    )
    print(
        f"exact stick–slip simulation, {fmt(move.settle, 's', 3)} after tf: {verdict}; final error {errors}; "
        f"residual vibration of {symbol(f'theta{n}')} {fmt(move.residual, 'rad', 3)} p-p"
    )
    print(f"designed for: θf {fmt(move.theta_f, 'rad')}, Umax {fmt(move.umax, 'N·m')}, T {fmt(move.T, 's')}, plant {name}")


def _print_text(design, name: str, check: dict) -> None:
    from twomass.core.quantity import fmt

    pr = design.problem  # check: design.check(), computed once for --json and for this text
    robust = f"robust to {', '.join(pr.robust)}" if pr.robust else "nominal"
    if pr.robust_order == 2:
        robust += " (second order too)"
    print(
        f"{robust} design for {name} ({pr.chain.describe()}): tf = {fmt(design.tf, 's')} "
        f"(N = {design.N}, T = {fmt(design.T * 1e3, 'ms')}), peak torque {fmt(max(design.u), 'N·m')}; "
        f"{len(design.trials)} LP solves in {fmt(sum(t.seconds for t in design.trials), 's', 3)}"
    )
    print(f"certificate: {design.certificate()}")
    print(
        f"check (plain recursion, apart from the LP): every disk ends {fmt(check['final_error'], '', 2)} of θf "
        f"from rest at θf; least ω₁ inside the move {fmt(check['omega1_min'], 'rad/s', 3)} (disk 1 never stops)"
    )
    print(
        f"check (exact stick–slip simulation): every disk ends {fmt(check['exact_final_error'], '', 2)} of θf "
        f"from rest at θf; disk 1 stops {check['exact_events_before_tf']} times before tf"
    )
    if pr.friction_range:
        _print_band(design)
        robust += f", friction band ±{pr.friction_range:g}"
    print(
        f"designed for: θf {fmt(pr.theta_f, 'rad')}, Umax {fmt(pr.umax, 'N·m')}, T {fmt(design.T, 's')}, "
        f"plant {name}, {robust}"
    )


def _print_band(design) -> None:
    """The band's corners by the exact simulation, and the final error no input removes."""
    from twomass.core.quantity import fmt
    from twomass.design.chain import landing_samples

    pr, corners = design.problem, design.band()
    window = landing_samples(pr, design.N) * design.T
    print(f"friction band ±{pr.friction_range:g} (exact stick–slip simulation at fc₁, fs₁ × (1 ± {pr.friction_range:g})): "
          f"disk 1 stops {max(c['stops'] for c in corners)} times before the landing window (the last "
          f"{fmt(window, 's')}); least ω₁ there {fmt(min(c['omega1_min'] for c in corners), 'rad/s', 3)}; final error "
          f"at the corners up to {fmt(max(c['final_error'] for c in corners), 'rad', 3)}, of which "
          f"{fmt(max(design.friction_error_bound()), 'rad', 3)} no input removes (the band's edge)")


def _write(path, design, record: dict) -> None:
    """The profile (``t, u`` CSV, as every profile) and its chain design record beside it."""
    import numpy as np

    path = Path(path)
    t = np.arange(len(design.u)) * design.T
    lines = ["t,u"] + [f"{float(ti)!r},{float(ui)!r}" for ti, ui in zip(t, design.u, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    record_path = path.with_suffix(".chain.json")
    record_path.write_text(json.dumps(record, indent=1))
    print(
        f"twomass design: wrote {path} (t, u) and {record_path} (the chain design it was computed for)",
        file=sys.stderr,
    )


# -- simulate ----------------------------------------------------------------------------------------
def simulate(args, defaults: dict) -> int:
    """Simulate a profile exactly on the chain of ``args.params``: every disk's final error, the last
    disk's residual vibration and every spring's, the friction events of every disk."""
    from twomass.core import limits

    _refuse_unapplied(
        args,
        defaults,
        SIMULATE_APPLIED,
        "a chain simulation takes --profile, --params, --theta, --settle, --runs, --seed, --out, --feedback, "
        "--allow-other-plant, --json and --plot",
    )
    u, T, record = _profile_and_record(args.profile)
    if args.plot:
        check_writable(args.plot, "--plot")
    limits.check_wait("--settle", args.settle, limits.MAX_WAIT)
    limits.check_samples("--settle", args.settle, (len(u) * T + args.settle) / T)
    chain, theta_f, name, source, _ = _chain_and_target(args, record)
    if record is not None and abs(record["T"] - T) > 1e-9 * T:
        raise BadInput(
            f"profile {args.profile}: step {T:g} s, but its design record says T = {record['T']:g} s"
        )
    law = _chain_law(args, chain, T) if args.feedback else None
    if args.runs is not None:
        return _virtual_runs(args, chain, u, T, theta_f, name, record, law)
    if law is not None:
        return _closed_loop_run(args, law, chain, u, theta_f, name)
    from twomass.plant.chain_simulate import simulate_chain

    tr = simulate_chain(chain, u, T, t_end=len(u) * T + args.settle)
    out = tr.measures(theta_f, len(u) * T) | {
        "plant_file": str(args.params),
        "plant_name": name,
        "theta_f_source": source,
        "designed_for": _designed_for(record),
    }
    check_finite(out, "simulate")
    print(json.dumps(out)) if args.json else _print_simulation(out)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from twomass.analysis.plots import caption, savefig

        plot = tr.plot(theta_f=theta_f)
        caption(plot.figure, f"plant {name} ({chain.n} disks), θf {theta_f:g} rad, open loop")
        savefig(plot, args.plot)
    return EXIT_OK


def _chain_law(args, chain, T: float):
    """``--feedback LAW.toml``: a chain law, for this period and this chain (another chain only with
    ``--allow-other-plant``, said on stderr)."""
    from twomass.core.schema.base import SchemaError
    from twomass.design.chain_feedback import read_chain_law

    try:
        law = read_chain_law(args.feedback)
    except (SchemaError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    if abs(law.T - T) > 1e-9 * T:
        raise BadInput(f"--feedback {args.feedback}: the law is for T = {law.T:g} s, the profile's step is {T:g} s")
    if law.chain.n != chain.n:
        raise BadInput(f"--feedback {args.feedback}: the law is for {law.chain.n} disks, {args.params} has {chain.n}")
    if law.chain != chain:
        if not args.allow_other_plant:
            raise BadInput(f"--feedback {args.feedback} was designed on another chain than {args.params} "
                           "(--allow-other-plant plays it anyway)")
        print(f"twomass simulate: warning: the law was designed on another chain ({law.chain.describe()})",
              file=sys.stderr)
    return law


def _closed_loop_run(args, law, chain, u, theta_f: float, name: str) -> int:
    """One run of the profile with the law on the chain with its nominal friction."""
    import numpy as np

    from twomass.core.quantity import fmt
    from twomass.core.symbols import symbol
    from twomass.design.chain_feedback import play_chain

    r = play_chain(law, chain, u, theta_f, after=law.settle + args.settle)
    n, tf = chain.n, len(u) * law.T
    after = r["t"] >= tf + law.settle
    out = {"n_disks": n, "T": law.T, "tf": tf, "theta_f": theta_f, "plant_name": name, "feedback": args.feedback,
           "settle": law.settle, "final_error": {f"theta{i + 1}": float(r["x"][-1, i] - theta_f) for i in range(n)},
           "residual_vibration": {f"theta{n}_p2p": float(np.ptp(r["x"][after, n - 1]))},
           "feedback_share": float(np.abs(r["u"] - r["u_star"]).sum() / max(np.abs(r["u"]).sum(), 1e-300)),
           "peak_torque": float(np.abs(r["u"]).max())}
    check_finite(out, "simulate")
    if args.json:
        print(json.dumps(out))
        return EXIT_OK
    errors = ", ".join(f"{symbol(k)} {fmt(v, 'rad', 3, signed=True)}" for k, v in out["final_error"].items())
    print(f"plant {name} ({n} disks), θf {fmt(theta_f, 'rad')}, with the feedback law {args.feedback}: final error "
          f"{errors}; residual vibration of {symbol(f'theta{n}')} {fmt(out['residual_vibration'][f'theta{n}_p2p'], 'rad', 3)}"
          f" p-p; the law's share of the torque {fmt(100 * out['feedback_share'], '%', 3)}")
    return EXIT_OK


def _virtual_runs(args, chain, u, T: float, theta_f: float, name: str, record, law=None) -> int:
    """``--runs N``: the profile on N virtual chains (friction scattered per disk and run, one
    encoder per disk), with the law when given, kept in ``--out`` (else a scratch folder removed on
    exit), summarised."""
    import tempfile

    from twomass.analysis.chain_runs import summarize_chain_set
    from twomass.core import limits
    from twomass.plant.chain_experiments import ChainVariation, chain_experiments

    limits.check_count("--runs", args.runs)
    limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    limits.check_samples("--runs", args.runs, args.runs * (len(u) * T + args.settle) / T, per="command")
    if args.out:
        check_writable(args.out, "--out", folder_ok=True)
    with tempfile.TemporaryDirectory(prefix="twomass-chain-") as scratch:
        where = Path(args.out) if args.out else Path(scratch) / "runs"
        try:
            variation = ChainVariation(settle=args.settle)
            if law is None:
                rs = chain_experiments(chain, u, T, theta_f=theta_f, runs=args.runs, seed=args.seed, out=where,
                                       variation=variation, design=record)
            else:
                from twomass.design.chain_feedback import chain_closed_loop_experiments

                rs = chain_closed_loop_experiments(law, chain, u, theta_f=theta_f, runs=args.runs, seed=args.seed,
                                                   out=where, variation=variation, design=record)
        except ValueError as exc:
            raise BadInput(str(exc)) from None
        summary = summarize_chain_set(rs, theta_f)
        out = {"plant_file": str(args.params), "plant_name": name, "seed": args.seed,
               "out": str(rs.path) if args.out else None, "summary": summary.to_json()}
        check_finite(out, "simulate")
        if args.json:
            print(json.dumps(out))
        else:
            kept = str(rs.path) if args.out else "not kept: no --out"
            how = f"with the feedback law {args.feedback}" if law is not None else "open loop"
            print(f"{args.runs} virtual runs, {how}, on plant {name} (seed {args.seed}) -> {kept}")
            print("\n".join(summary.lines()))
    return EXIT_OK


def _profile_and_record(profile):
    """The profile's ``(u, T)`` and its chain design record (``PROFILE.chain.json``) or None."""
    from twomass.cli.inputs import read_profile

    u, T = read_profile(profile)
    path = Path(profile).with_suffix(".chain.json")
    if not path.exists():
        return u, T, None
    from twomass.core.schema.base import SchemaError, read_json, validate
    from twomass.core.schema.chain import ChainDesignRecord

    try:
        record = read_json(path, "design record")
        validate(ChainDesignRecord, record, f"design record {path}")  # the one declaration of its keys
    except SchemaError as exc:
        raise BadInput(str(exc)) from None
    if u.max(initial=0.0) > record["umax"] * (1 + 1e-6):
        raise BadInput(
            f"profile {profile}: u reaches {u.max()!r} N·m, above Umax = {record['umax']:g} N·m of {path}"
        )
    return u, T, record


def _chain_and_target(args, record):
    """The chain of ``--params``, θf (``--theta``, else the profile's record, else the file's ``[design]``),
    the plant's name, where θf came from and the file's ``[design]`` table."""
    from twomass.plant.chain import read_chain

    try:
        chain, design, name = read_chain(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    theta_f, source = _profile_target(args, args.profile, record, chain, design)
    return chain, theta_f, name, source, design


def _profile_target(args, profile, record, chain, design) -> tuple[float, str]:
    """A profile's θf and where it came from: ``--theta``, else its design record, else the plant
    file's ``[design]``; a record for another number of disks refused."""
    if record is not None and record["n_disks"] != chain.n:
        raise BadInput(f"profile {profile} was designed for {record['n_disks']} disks; {args.params} has {chain.n}")
    if args.theta is not None:
        return args.theta, "--theta"
    if record is not None:
        return record["theta_f"], f"design record {Path(profile).with_suffix('.chain.json')}"
    theta_f = given_value(args, "--theta", "theta", design, "theta_f", f"file {args.params}", "RAD")
    return theta_f, f"the [design] table of {args.params}"


def _designed_for(record) -> dict | None:
    if record is None:
        return None
    keys = ("theta_f", "umax", "T", "robust", "tf", "plant_name", "plant")
    return {key: record.get(key) for key in keys}


def _print_simulation(out: dict) -> None:
    from twomass.core.quantity import fmt
    from twomass.core.symbols import symbol

    n = out["n_disks"]
    errors = ", ".join(f"{symbol(k)} {fmt(v, 'rad', 3, signed=True)}" for k, v in out["final_error"].items())
    rv = out["residual_vibration"]
    springs = ", ".join(fmt(rv[f"spring{i}_p2p"], "N·m", 3) for i in range(1, n))
    sticks = ", ".join(f"disk {k.removeprefix('disk')} {v} times" for k, v in out["sticks_before_tf"].items())
    print(
        f"plant {out['plant_name']} ({n} disks), θf {fmt(out['theta_f'], 'rad')} ({out['theta_f_source']}), "
        f"open loop: final error {errors}; residual vibration of {symbol(f'theta{n}')} "
        f"{fmt(rv[f'theta{n}_p2p'], 'rad', 3)} p-p, of the springs {springs} p-p; stops before tf: "
        f"{sticks or 'no friction disk'}; {len(out['events'])} friction events"
    )


# -- analyze -----------------------------------------------------------------------------------------
def analyze(args, loaded, used, theta_f: float) -> int:
    """Chain run sets: each set's per-disk final errors, residual vibration and spring torques
    (medians with intervals), every set against the first (:func:`twomass.analysis.paired.changes`),
    and the figures."""
    from twomass.analysis.chain_runs import chain_n, summarize_chain_set
    from twomass.analysis.paired import changes

    if args.identified or args.allow_mismatch:
        option = "--identified" if args.identified else "--allow-mismatch"
        raise BadInput(f"{option} is not applied to chain run sets yet (it applies to two-mass sets)")
    lengths = {rs.path: chain_n(rs) if "chain" in rs.meta else 2 for rs in used}
    if len(set(lengths.values())) > 1:
        named = ", ".join(f"{path} ({n} disks)" for path, n in lengths.items())
        raise BadInput(f"run sets of different chains are not compared: {named}")
    try:
        summaries = [summarize_chain_set(rs, theta_f) for rs in used]
        paired = [changes(used[0], rs, theta_f, paired=False if args.unpaired else None) for rs in used[1:]]
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    figures = _chain_figures(args.figures, used, theta_f, paired) if args.figures else []
    if args.json:
        out = {"theta_f": theta_f, "n_disks": summaries[0].n, "figures": figures,
               "sets": [s.to_json() | {"path": str(full.path), "runs_total": len(full.runs)}
                        for s, full in zip(summaries, loaded, strict=True)],
               "changes": [c.to_json() for c in paired]}
        print(json.dumps(undefined_as_null(out), allow_nan=False))
        return EXIT_OK
    for s in summaries:
        print("\n".join(s.lines()))
    for rs, c in zip(used[1:], paired, strict=True):
        print(f"\n{used[0].name} ({len(used[0].runs)} runs) against {rs.name} ({len(rs.runs)} runs)\n")
        print(c.to_markdown())
    if figures:
        print(f"\nfigures: {', '.join(figures)}")
    return EXIT_OK


def _chain_figures(folder, sets, theta_f: float, paired) -> list[str]:
    """Every disk's final error per set, the last disk's angle over time per set, the changes."""
    import matplotlib

    matplotlib.use("Agg")
    from twomass.analysis.plots import caption, plot_box_evolution, plot_chain_errors, savefig
    from twomass.analysis.stats import box_over_time

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    n = sets[0].meta["n_disks"]
    about = f"{n} disks, θf {theta_f:g} rad"
    figures = [(folder / "final_errors.png", plot_chain_errors(sets, theta_f), f"{about}: every set")]
    for rs in sets:
        figures.append((folder / f"{rs.path.name}_theta{n}_over_time.png",
                        plot_box_evolution(box_over_time(rs, f"theta{n}")), f"{rs.name}, {about}"))
    for rs, c in zip(sets[1:], paired, strict=True):
        figures.append((folder / f"changes_{rs.path.name}.png", c.plot(), f"{rs.name} against {sets[0].name}, {about}"))
    for path, plot, text in figures:
        caption(plot.figure, text)
        savefig(plot, path)
    return [str(path) for path, _, _ in figures]


# -- the rig -----------------------------------------------------------------------------------------
def rig_sim_inputs(args) -> tuple:
    """``rig-sim --params CHAIN.toml``: ``(chain, its [design] table, variation)``; the scatter options
    the chain's virtual rig does not model (the warp, plant errors) refused by name."""
    from twomass.cli.options import plant_errors
    from twomass.plant.chain import read_chain
    from twomass.plant.experiments import Variation

    _refuse_overrides(args)
    if args.paper_rig or plant_errors(args):
        option = "--paper-rig" if args.paper_rig else "--plant-error/--plant-spread"
        raise BadInput(f"{option} is not applied to a chain of disks yet (its virtual rig models friction scatter "
                       "per disk only)")
    try:
        chain, design, name = read_chain(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    args.plant_source = f"file {args.params}"
    variation = Variation.none() if args.no_variation else Variation(warp=0.0)
    return chain, design, variation


def rig_run_inputs(args) -> tuple:
    """``rig run --params CHAIN.toml``: the profile, the rig configuration, the chain's numbers
    (``params``), θf, the plant's source and what the set records, all checked before the port opens."""
    from twomass.core import limits
    from twomass.plant.chain_experiments import chain_params
    from twomass.rig.runner import RunRefused, check_profile

    _refuse_overrides(args)
    u, T, record = _profile_and_record(args.profile)
    chain, theta_f, name, source, design = _chain_and_target(args, record)
    law = _chain_law(args, chain, T) if args.feedback else None
    from twomass.cli.inputs import rig_config

    umax = record["umax"] if record is not None else design.get("umax")
    cfg = rig_config(args, plant_umax=umax)
    limits.check_count("--repeat", args.repeat)
    limits.check_wait("--pause", args.pause)
    limits.check_wait("--settle", args.settle)
    try:
        check_profile(u, cfg)
    except RunRefused as exc:
        raise BadInput(f"refused: {exc}") from None
    meta = {"port": args.port, "profile_file": str(args.profile), "theta_f": theta_f,
            "plant_source": f"file {args.params} ({name})", "n_disks": chain.n,
            "chain": chain.arrays(),
            **({"design": {key: record[key] for key in ("theta_f", "umax", "T", "robust", "tf") if key in record}}
               if record is not None else {})}
    if law is not None:
        if law.umax > cfg.torque_limit * (1 + 1e-12):
            raise BadInput(f"--feedback: the law's torque range ±{law.umax:.4g} N·m exceeds the rig's torque_limit "
                           f"{cfg.torque_limit:.4g} N·m")
        import math

        from twomass.design.chain_feedback import ChainTracker, chain_reference

        x_star = chain_reference(law.chain, u, T, theta_f, len(u) + math.ceil((law.settle + args.settle) / T))
        meta["feedback"] = {**law.record(), "file": str(args.feedback)}
        meta["_controller"] = lambda: ChainTracker(law, u, x_star)
    return u, T, cfg, chain_params(chain), theta_f, meta["plant_source"], meta


def _refuse_overrides(args) -> None:
    """``--J1`` … ``--fs`` name the two-mass plant's keys: refused for a chain file (edit the file)."""
    given = [name for name in ("J1", "J2", "k", "fc", "fs") if getattr(args, name, None) is not None]
    if given:
        raise BadInput(f"--{given[0]} is not applied to a chain of disks (it overrides a two-mass key); "
                       f"edit the arrays of {args.params}")


# -- compare -----------------------------------------------------------------------------------------
def compare(args) -> int:
    """``compare --params CHAIN.toml``: the chain's design kinds on the time–robustness trade-off
    (:func:`twomass.analysis.chain_tradeoff.chain_tradeoff`), every spring off by ±10 % and ±20 %."""
    from twomass.analysis.chain_tradeoff import chain_tradeoff
    from twomass.cli.compare import report
    from twomass.core.progress import Ticker

    _refuse_overrides(args)
    if args.residual_max is not None:
        raise BadInput("--residual-max is not applied to a chain of disks yet (the residual-bounded LP is "
                       "built for the two-mass plant); a chain's compare takes --theta, --umax, --T, --plot and --json")
    chain, theta_f, umax, T, name = _move(args)
    if args.plot:
        check_writable(args.plot, "--plot")
    ticker = None if args.json else Ticker("compare designs")
    try:
        result = chain_tradeoff(chain, theta_f, umax, T, plant=f"{name} (file {args.params}, {chain.n} disks)",
                                progress=ticker)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    finally:
        if ticker is not None:
            ticker.close()
    said = (f"for: θf {theta_f:g} rad, Umax {1e3 * umax:.4g} mN·m, T {T:g} s, plant {name} ({chain.n} disks); "
            f"k ±10 % and ±20 %: every spring off by the same fraction; residual: θ{chain.n} p-p after the move")
    title = (f"{name}, {chain.n} disks: time against robustness, θf {theta_f:g} rad, "
             f"Umax {1e3 * umax:.3g} mN·m, T {1e3 * T:g} ms")
    return report(args, result, said, title)


# -- sweep -------------------------------------------------------------------------------------------
def sweep_plant(args) -> tuple:
    """``sweep --params CHAIN.toml``: ``(chain, [design] table, where it came from)``; the two-mass
    overrides refused (:func:`twomass.scale.sweep.sweep` takes the chain itself)."""
    from twomass.plant.chain import read_chain

    _refuse_overrides(args)
    try:
        chain, design, name = read_chain(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return chain, design, f"{name} (file {args.params}, {chain.n} disks)"


# -- feedback ----------------------------------------------------------------------------------------
def feedback(args) -> int:
    """``feedback --params CHAIN.toml``: the chain's LQR law, its poles and margins; written with ``--out``."""
    from twomass.core.quantity import fmt
    from twomass.design.chain_feedback import check_chain, design_chain_law
    from twomass.design.feedback import Weights
    from twomass.plant.chain import read_chain

    if args.pid is not None:
        raise BadInput("--pid is not applied to a chain of disks yet (a chain's law is the LQR law)")
    _refuse_overrides(args)
    try:
        chain, design, name = read_chain(args.params)
        if args.T is None and "hardware_period" in design:
            args.T = design["hardware_period"]
        source = f"file {args.params}"
        umax = given_value(args, "--umax", "umax", design, "umax", source, "NM")
        T = given_value(args, "--T", "T", design, "T", source, "S")
        weights = Weights.parse(args.weights) if args.weights else Weights()
        law = design_chain_law(chain, T, umax, weights, settle=1.0 if args.settle is None else args.settle,
                               source=f"{source} ({name})")
        check = check_chain(law)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if args.out:
        check_writable(args.out)
        if Path(args.out).exists():
            raise BadInput(f"--out {args.out} exists: a law is never written over another file")
    if args.json:
        print(json.dumps({"n_disks": chain.n, "T": law.T, "umax": law.umax, "settle": law.settle,
                          "plant_source": law.source, "K": law.K.tolist(), **check}))
    else:
        radius = ", ".join(f"{k} {v:.4f}" for k, v in check["spectral_radius"].items())
        print(f"LQR feedback law for {law.source}, {chain.n} disks: T {law.T:g} s, torque ±{fmt(law.umax, 'N·m')}, "
              f"hold {law.settle:g} s then off; {chain.n} encoders, {2 * chain.n} states\n"
              f"largest closed-loop pole |z|: {radius} (all stable)\n"
              f"margins on the nominal chain: gain x{check['gain_margin']:.3g}, phase {check['phase_margin']:.3g} deg "
              f"at {check['crossover']:.3g} rad/s")
    if args.out:
        Path(args.out).write_text(law.to_toml())
        if not args.json:
            print(f"law written to {args.out}")
    return EXIT_OK


# -- identify ----------------------------------------------------------------------------------------
def identify(args, sets) -> int:
    """``identify --from-runs`` on chain sets: every J and k with intervals; ``--out`` a chain plant file."""
    from twomass.identification.chain_fit import identify_chain
    from twomass.storage.runs import write_text_atomically

    if args.start or args.skip_incomplete:
        option = "--start" if args.start else "--skip-incomplete"
        raise BadInput(f"{option} is not applied to chain run sets yet (a chain's fit uses every complete run)")
    try:
        fit = identify_chain(sets)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    from twomass.plant.chain_experiments import chain_of_set

    model = chain_of_set(sets[0])
    write_text_atomically(args.out, _identified_file(fit, model, sets))
    if args.json:
        print(json.dumps(fit.to_json() | {"out": str(args.out), "sets": [str(rs.path) for rs in sets]}))
    else:
        print("\n".join(fit.lines()))
        print(f"wrote {args.out} (fs, c, b: the sets' model's, not identified)")
    return EXIT_OK


def _identified_file(fit, model, sets, fs1: float | None = None, how: str = "--from-runs") -> str:
    """A chain plant file of the fit (:meth:`twomass.identification.chain_fit.ChainFit.plant_file`)."""
    return fit.plant_file(model, sets, fs1=fs1, how=f"twomass identify {how}")


# -- monte-carlo -------------------------------------------------------------------------------------
#: The monte-carlo options a chain's Monte Carlo applies.
MONTE_CARLO_APPLIED = {"profile", "plants", "params", "theta", "plant_error", "plant_spread", "seed", "settle",
                       "batch", "workers", "scheduler", "out", "json", "command", "func", "plant_source"}


def monte_carlo(args, defaults: dict) -> int:
    """``monte-carlo --params CHAIN.toml``: every profile on the same drawn chains, by the batched
    exact chain simulator (:mod:`twomass.scale.chain_montecarlo`)."""
    from twomass.cli.monte_carlo import check_counts, execute
    from twomass.scale.chain_montecarlo import BATCH, chain_monte_carlo

    _refuse_unapplied(args, defaults, MONTE_CARLO_APPLIED,
                      "a chain's Monte Carlo takes --profile, --plants, --params, --theta, --plant-spread, "
                      "--plant-error, --seed, --settle, --batch, --workers, --scheduler, --out and --json")
    check_counts(args)
    chain, profiles, name, designed_for = _mc_profiles(args)
    spread, offset = _mc_scatter(args, chain)
    batch = BATCH if args.batch == defaults["batch"] else args.batch

    def play(tick):
        from twomass.plant.chain_experiments import ChainVariation

        return chain_monte_carlo(profiles, chain, plants=args.plants, seed=args.seed, spread=spread, offset=offset,
                                 variation=ChainVariation(settle=args.settle), settle=args.settle, batch=batch,
                                 scheduler="local" if args.workers else args.scheduler, n_workers=args.workers,
                                 progress=tick)

    return execute(args, play, f"file {args.params} ({name}, {chain.n} disks)", designed_for)


def _mc_profiles(args):
    """The chain, every profile with its θf (``--theta``, else its design record, else the file's
    ``[design]``), the plant's name and what each profile was designed for."""
    from twomass.cli.inputs import check_theta
    from twomass.core import limits
    from twomass.plant.chain import read_chain
    from twomass.scale.montecarlo import Profile

    try:
        chain, design, name = read_chain(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if args.theta is not None:
        check_theta(args.theta)
    profiles, designed_for = [], {}
    for path in args.profile:
        u, T, record = _profile_and_record(path)
        theta, _ = _profile_target(args, path, record, chain, design)
        if record is not None and abs(record["T"] - T) > 1e-9 * T:
            raise BadInput(f"--profile {path}: step {T:g} s, but its design record says T = {record['T']:g} s")
        limits.check_samples("--settle", args.settle, (len(u) * T + args.settle) / T)
        stem = Path(path).stem
        key = str(path) if any(p.name == stem for p in profiles) else stem
        profiles.append(Profile(key, u, T, float(theta)))
        designed_for[key] = _designed_for(record)
    return chain, profiles, name, designed_for


def _mc_scatter(args, chain):
    """``--plant-spread`` and ``--plant-error`` of a chain (``k``, ``k1 …``, ``J``, ``J1 …``), checked."""
    from twomass.cli.options import plant_errors
    from twomass.scale.chain_montecarlo import check_scatter, spread_names

    errors = plant_errors(args, spread_names(chain.n))
    spread = {k.removesuffix("_spread"): v for k, v in errors.items() if k.endswith("_spread")}
    offset = {k.removesuffix("_offset"): v for k, v in errors.items() if k.endswith("_offset")}
    try:
        check_scatter(chain, spread, offset)
    except ValueError as exc:
        raise BadInput(str(exc).replace("plant spread", "--plant-spread").replace("plant offset", "--plant-error")) \
            from None
    return spread, offset


# -- identify --port ---------------------------------------------------------------------------------
def identify_on_rig(args) -> int:
    """``identify --port P --params CHAIN.toml``: the ramp and the torque pulses on the rig, the pulses
    kept as run sets, every J and k fitted (:mod:`twomass.identification.chain_rig`); ``--out`` a
    chain plant file."""
    from twomass.cli.inputs import rig_config
    from twomass.identification.chain_rig import identify_chain_on_rig, plan_pulses
    from twomass.plant.chain import read_chain
    from twomass.rig.interface import RigError
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import RunRefused, safe_stop, signals_raise_once
    from twomass.storage.runs import write_text_atomically

    try:
        chain, design, name = read_chain(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    T = design.get("T", design.get("hardware_period"))
    if T is None:
        raise BadInput(f"{args.params}: its [design] table gives no T (the experiments' period, s); add T = ...")
    cfg = rig_config(args, plant_umax=design.get("umax"))
    check_writable(args.out)
    sets_out = Path(args.sets_out) if args.sets_out else Path(args.out).with_suffix("").with_name(
        Path(args.out).stem + "_pulses")
    if sets_out.exists():
        raise BadInput(f"--sets-out {sets_out} exists: the pulses' run sets go to a new folder (nothing is overwritten)")
    try:
        plan_pulses(chain, cfg, T)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    with signals_raise_once():
        try:
            rig = MvpRig(args.port, cfg, disks=chain.n)
        except RigError as exc:
            print(f"twomass identify: {exc}", file=sys.stderr)
            return EXIT_INFEASIBLE
        try:
            res = identify_chain_on_rig(rig, cfg, chain, sets_out, T=T)
        except RunRefused as exc:
            print(f"twomass identify: refused: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except BaseException as exc:  # noqa: BLE001 - Ctrl-C, SIGTERM, link faults, a fit that fails: stop, say it
            stop = safe_stop(rig)
            what = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
            kept = f"; the runs done are in {sets_out}" if sets_out.exists() else ""
            print(f"twomass identify: aborted: {what}; {stop}{kept}", file=sys.stderr)
            return EXIT_INFEASIBLE
        finally:
            rig.close()
    from twomass.storage.runs import load

    sets = [load(p) for p in res.sets]
    write_text_atomically(args.out, _identified_file(res.fit, chain, sets, fs1=res.fs1, how=f"--port {args.port}"))
    if args.json:
        print(json.dumps(res.to_json() | {"out": str(args.out), "plant_name": name}))
    else:
        print("\n".join(res.lines()))
        print(f"wrote {args.out} (c, b and the other disks' friction: {args.params}'s, not identified); "
              f"the pulses' run sets are in {sets_out}")
    return EXIT_OK


# -- loop --------------------------------------------------------------------------------------------
#: The loop options a chain's loop applies.
LOOP_APPLIED = {"params", "virtual", "port", "theta", "umax", "T", "rounds", "repeat", "out", "seed", "pause",
                "config", "json", "command", "func", "plant_source"}


def loop(args, defaults: dict) -> int:
    """``loop --params CHAIN.toml``: design, runs, every J and k learned, redesign, runs
    (:func:`twomass.identification.chain_loop.run_chain_loop`); the rounds' table and the last
    round against the first on the same draws."""
    from twomass.identification.chain_loop import run_chain_loop
    from twomass.rig.interface import RigError
    from twomass.rig.runner import Terminated, safe_stop

    _refuse_unapplied(args, defaults, LOOP_APPLIED,
                      "a chain's loop takes --params, --virtual or --port, --theta, --umax, --T, --rounds, --repeat, "
                      "--out, --seed, --pause, --config and --json",
                      why="is not applied to a chain's loop yet (it applies to the two-mass loop)")
    chain, truth, theta_f, umax, T, cfg = _loop_inputs(args)
    try:
        session = _loop_session(args, chain, truth, cfg)
    except RigError as exc:
        print(f"twomass loop: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    try:
        res = run_chain_loop(session, chain, theta_f=theta_f, umax=umax, T=T, rounds=args.rounds, repeat=args.repeat,
                             out=args.out, pause=args.pause, say=(lambda line: None) if args.json else print,
                             truth=truth)
    except (ValueError, RuntimeError, KeyboardInterrupt, Terminated) as exc:
        stopped = isinstance(exc, KeyboardInterrupt | Terminated)
        what = f"stopped; {safe_stop(session.rig)}" if stopped else str(exc)
        print(f"twomass loop: {what}; the rounds so far are in {args.out}", file=sys.stderr)
        return EXIT_INFEASIBLE
    finally:
        session.close()
    if args.json:
        print(json.dumps(undefined_as_null(res.to_json() | {"out": str(args.out)}), allow_nan=False))
        return EXIT_OK
    print(res.table())
    if res.against_first is not None:
        print(f"\nround {len(res.rounds)} against round 1 (the same draws)\n")
        print(res.against_first.to_markdown())
    print(f"\nevery round's runs and learned chain are in {args.out}")
    return EXIT_OK


def _loop_inputs(args):
    """The file's chain and move, the virtual rig's hidden chain, the rig configuration: checked
    before any rig is opened."""
    from twomass.core import limits
    from twomass.plant.chain import read_chain
    from twomass.rig.session import chain_rig_config

    missing = [f"--{n}" for n in ("rounds", "repeat", "out") if getattr(args, n) is None]
    if args.port is None and args.virtual is None:
        missing.append("--port or --virtual")
    if missing:
        raise BadInput(f"twomass loop needs {', '.join(missing)}")
    chain, theta_f, umax, T, _ = _move(args)
    limits.check_count("--rounds", args.rounds, 20)
    limits.check_count("--repeat", args.repeat)
    if args.repeat < 2:
        raise BadInput(f"--repeat {args.repeat}: a chain's fit needs two runs a round or more")
    limits.check_wait("--pause", args.pause)
    if args.seed is not None:
        limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    if Path(args.out).exists():
        raise BadInput(f"--out {args.out} exists: every loop writes a new folder (nothing is overwritten)")
    truth = None
    if args.virtual is not None:
        try:
            truth, _, _ = read_chain(args.virtual)
        except ValueError as exc:
            raise BadInput(str(exc)) from None
        if truth.n != chain.n:
            raise BadInput(f"--virtual {args.virtual} has {truth.n} disks, {args.params} {chain.n}")
    try:
        cfg = chain_rig_config(args.port, args.config, umax)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return chain, truth, theta_f, umax, T, cfg


def _loop_session(args, chain, truth, cfg):
    """The rig the loop plays on: ``--virtual``'s hidden chain (lockstep, in memory), or ``--port``."""
    from twomass.plant.experiments import Variation
    from twomass.rig.session import open_rig

    if truth is not None:
        return open_rig(None, truth, seed=args.seed or 0, variation=Variation(warp=0.0), config=cfg)
    return open_rig(args.port, chain, config=cfg)
