"""``twomass simulate``: a profile through the exact stick–slip simulation, or as virtual runs."""

from __future__ import annotations

import json

from twomass.cli.inputs import (
    check_writable,
    intent_for_runs,
    plant_and_target,
    read_law,
    read_profile_intent,
)
from twomass.cli.options import (
    EXIT_OK,
    BadInput,
    add_feedback_options,
    add_json_option,
    add_plant_error_options,
    add_plant_options,
    plant_errors,
)
from twomass.cli.output import check_finite
from twomass.core import limits
from twomass.core.quantity import fmt, fmt_range

__all__ = ["add", "run"]

#: Every option's default (what a chain simulation compares against to refuse what it does not apply).
DEFAULTS: dict = {}


def add(sub) -> None:
    """``twomass simulate``: exact simulation of a profile, or virtual runs."""
    s = sub.add_parser("simulate", help="exact stick-slip simulation of a profile (or 25 virtual runs)")
    s.add_argument(
        "--profile", required=True, metavar="PROFILE.csv", help="t,u CSV (from twomass design --out)"
    )
    add_plant_options(s)
    s.add_argument(
        "--theta",
        type=float,
        metavar="RAD",
        help="target angle, rad (default: the profile's intent file, PROFILE.json, else the plant file's [design])",
    )
    s.add_argument(
        "--settle", type=float, default=1.0, metavar="S", help="time simulated after the profile, s (default 1)"
    )
    s.add_argument("--runs", type=int, metavar="N", help="virtual runs with friction scatter (the paper: 25)")
    s.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the virtual runs")
    s.add_argument("--out", metavar="DIR", help="write the virtual run set here")
    add_json_option(s)
    s.add_argument("--plot", metavar="FIGURE.png", help="write the response (or the runs)")
    add_feedback_options(
        s,
        "play the profile with this feedback law (twomass feedback --out), on the same friction draws "
        "as the open-loop runs of the same --seed",
    )
    add_plant_error_options(s)
    DEFAULTS.update({a.dest: a.default for a in s._actions if a.dest != "help"})


def run(args) -> int:
    from pathlib import Path

    from twomass.cli.chain import is_chain_file
    from twomass.cli.chain import simulate as chain_simulate
    from twomass.plant.experiments import virtual_experiments

    if is_chain_file(args.params):  # more than two disks: the chain's own simulation
        return chain_simulate(args, DEFAULTS)
    u, T, intent = read_profile_intent(args.profile)
    if args.plot:
        check_writable(args.plot, "--plot")
    limits.check_wait("--settle", args.settle, limits.MAX_WAIT)
    limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    tf = len(u) * T
    limits.check_samples("--settle", args.settle, (tf + args.settle) / T)
    if args.runs is not None:
        limits.check_count("--runs", args.runs)
        limits.check_samples("--runs", args.runs, args.runs * (tf + args.settle) / T, per="command")
    params, theta_f, args.plant_source = plant_and_target(args, intent, "simulate")
    limits.check_plant_step(params, T)
    errors = plant_errors(args)
    if errors and args.runs is None:
        raise BadInput(
            "--plant-error and --plant-spread go with --runs (virtual runs); for one run use --k, --J1, --J2"
        )
    law = read_law(args, T, params, u) if args.feedback else None
    if args.runs is not None:
        import tempfile

        from twomass.plant.experiments import Variation

        try:
            variation = Variation(settle=args.settle, **errors)
        except ValueError as exc:
            raise BadInput(str(exc)) from None
        from twomass.analysis.stats import per_run

        with tempfile.TemporaryDirectory(prefix="twomass-simulate-") as scratch:  # removed on every exit
            common = dict(runs=args.runs, seed=args.seed, theta_f=theta_f, variation=variation,
                          out=args.out if args.out else Path(scratch) / "runs", intent=intent_for_runs(intent, theta_f))
            if law is not None:
                from twomass.design.closed_loop import closed_loop_experiments

                rs = closed_loop_experiments(law, params, u, **common)
            else:
                rs = virtual_experiments(params, u, T, **common)
            return _report_virtual_runs(args, rs, per_run(rs, theta_f), T, tf, theta_f)
    if law is not None:
        return _report_closed_loop(args, law, params, u, T, tf, theta_f)
    return _report_simulation(args, params, u, T, tf, theta_f)


def _report_closed_loop(args, law, params, u, T, tf, theta_f) -> int:
    """One run of the profile with the law on the plant with its nominal friction: the hold, then
    ``--settle`` s with the law off, where the final errors and the residual are read."""
    import numpy as np

    from twomass.design.closed_loop import play

    r = play(law, params, u, theta_f, after=law.settle + args.settle)
    after = r.t >= tf + law.settle
    out = {
        "T": T, "tf": tf, "theta_f": theta_f, "plant_source": args.plant_source, "feedback": args.feedback,
        "settle": law.settle,
        "final_error": {"theta1": float(r.x[-1, 0] - theta_f), "theta2": float(r.x[after, 1].mean() - theta_f)},
        "residual_vibration": {"theta2_p2p": float(np.ptp(r.x[after, 1]))},
        "feedback_share": r.feedback_share, "peak_torque": float(np.abs(r.u).max()),
    }
    check_finite(out, "simulate")
    if args.json:
        print(json.dumps(out))
    else:
        error = out["final_error"]
        print(f"plant {args.plant_source}, θf {fmt(theta_f, 'rad')}, with the feedback law {args.feedback}: final "
              f"error of θ₁ {fmt(error['theta1'], 'rad', 3, signed=True)}, of θ₂ {fmt(error['theta2'], 'rad', 3, signed=True)} "
              f"after the {fmt(law.settle, 's')} hold; residual vibration of θ₂ "
              f"{fmt(out['residual_vibration']['theta2_p2p'], 'rad', 3)} p-p; the law's share of the torque "
              f"{fmt(100 * r.feedback_share, '%', 3)}, peak torque {fmt(out['peak_torque'], 'N·m')}")
    return EXIT_OK


def _report_virtual_runs(args, rs, per, T, tf, theta_f) -> int:
    """Print (or JSON) the virtual runs' summary; plot them if asked (before a scratch set goes)."""
    import numpy as np

    e1 = [r["error1"] for r in per]
    e2 = [r["error2"] for r in per]
    out = {
        "T": T,
        "tf": tf,
        "theta_f": theta_f,
        "plant_source": args.plant_source,
        "runs": per,
        "out": str(rs.path) if args.out else None,
        "summary": {
            "error1_min": min(e1),
            "error1_max": max(e1),
            "error2_min": min(e2),
            "error2_max": max(e2),
            "theta2_p2p_median": float(np.median([r["theta2_p2p"] for r in per])),
            "spring_p2p_median": float(np.median([r["spring_p2p"] for r in per])),
            "reversed_runs": sum(r["reversed"] for r in per),
            "reversed_runs_true": sum(r.get("reversed_true", False) for r in per),
        },
    }
    check_finite(out, "simulate")
    if args.json:
        print(json.dumps(out))
    else:
        sm = out["summary"]
        law = f"with the feedback law {args.feedback}" if getattr(args, "feedback", None) else "open loop"
        print(
            f"{args.runs} virtual runs, {law}, on plant {args.plant_source}, θf {fmt(theta_f, 'rad')} -> "
            f"{rs.path if args.out else '(not kept: no --out)'}: final error of θ₁ "
            f"{fmt_range(sm['error1_min'], sm['error1_max'], 'rad', 3)}, of θ₂ "
            f"{fmt_range(sm['error2_min'], sm['error2_max'], 'rad', 3)}; median residual vibration of θ₂ "
            f"{fmt(sm['theta2_p2p_median'], 'rad', 3)} p-p; θ₁ reversed in {sm['reversed_runs_true']} of "
            f"{args.runs} runs ({sm['reversed_runs']} by more than two encoder counts)"
        )
    if args.plot:
        _plot_runs(rs, args.plot)
    return EXIT_OK


def _report_simulation(args, params, u, T, tf, theta_f) -> int:
    """One exact simulation of the profile on the plant: final errors, vibration, events."""
    import pandas as pd

    from twomass.plant.simulate import simulate
    from twomass.storage.runs import Run, measure

    tr = simulate(params, u, T, t_end=tf + args.settle)
    smp = tr.resample(T)
    run = Run(0, pd.DataFrame({"t": smp.t, "theta1": smp.x[:, 0], "theta2": smp.x[:, 1], "u": smp.u}), {})
    m = measure(run, theta_f, tf, params.k, counts_per_rev=0)
    out = {
        "T": T,
        "tf": tf,
        "t_end": tr.t_end,
        "theta_f": theta_f,
        "plant_source": args.plant_source,
        "final_error": {"theta1": float(tr.x[-1, 0] - theta_f), "theta2": m["error2"]},
        "residual_vibration": {"theta2_p2p": m["theta2_p2p"], "spring_p2p": m["spring_p2p"]},
        "reversed": tr.reversed(),
        "events": [{"t": e.t, "kind": e.kind} for e in tr.events],
    }
    check_finite(out, "simulate")
    if args.json:
        print(json.dumps(out))
    else:
        stops = [e.t for e in tr.events if e.kind == "stick"]
        error = out["final_error"]
        print(
            f"plant {args.plant_source}, θf {fmt(theta_f, 'rad')}, open loop: final error of θ₁ "
            f"{fmt(error['theta1'], 'rad', 3, signed=True)}, of θ₂ {fmt(error['theta2'], 'rad', 3, signed=True)}; "
            f"residual vibration of θ₂ {fmt(m['theta2_p2p'], 'rad', 3)} p-p, of the spring torque "
            f"{fmt(m['spring_p2p'], 'N·m', 3)} p-p; {len(tr.events)} events, θ₁ sticks at "
            f"{', '.join(f'{t:.4f}' for t in stops) or 'no time'}{' s' if stops else ''}"
            f"{'; θ₁ reversed' if out['reversed'] else ''}"
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from twomass.analysis.plots import savefig

        savefig(tr.plot(), args.plot)
    return EXIT_OK


def _plot_runs(rs, path):
    import matplotlib

    matplotlib.use("Agg")
    from twomass.analysis.plots import plot_runs

    plot_runs(rs, path=path, title=f"{len(rs.runs)} virtual runs")
