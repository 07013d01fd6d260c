"""``twomass loop``: design -> runs -> identify -> redesign -> runs."""

from __future__ import annotations

import json
import sys

from twomass.cli.inputs import given_value, read_params
from twomass.cli.options import (
    EXIT_INFEASIBLE,
    EXIT_OK,
    BadInput,
    add_json_option,
    add_plant_options,
    add_target_options,
    step_seconds,
)
from twomass.cli.output import undefined_as_null
from twomass.core import limits

__all__ = ["add", "run"]


def add(sub) -> None:
    """``twomass loop``: design, runs, identify, redesign, runs (:func:`twomass.identification.loop.run_loop`)."""
    lp = sub.add_parser(
        "loop", help="close the loop: design, run, learn the plant from the runs, design for it, run again"
    )
    add_plant_options(lp)
    rig = lp.add_mutually_exclusive_group(required=True)
    rig.add_argument("--port", help="serial port of a real rig")
    rig.add_argument(
        "--virtual",
        metavar="TRUE.toml",
        help="a virtual rig (lockstep) whose true plant is this file, hidden from the loop",
    )
    add_target_options(lp)
    lp.add_argument(
        "--T", type=step_seconds, metavar="S", help="the rig's period, s (default: [design] hardware_period)"
    )
    lp.add_argument(
        "--rounds", type=int, required=True, metavar="R", help="rounds (2: design, learn, redesign)"
    )
    lp.add_argument("--repeat", type=int, required=True, metavar="N", help="runs per design and per ramp set")
    lp.add_argument(
        "--out", required=True, metavar="DIR", help="a new folder for every round's sets and fits"
    )
    lp.add_argument(
        "--seed", type=int, metavar="S", help="with --virtual: seed of its friction draws (default 0)"
    )
    lp.add_argument(
        "--pause", type=float, default=0.5, metavar="S", help="rest before each run, s (default 0.5)"
    )
    lp.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    lp.add_argument(
        "--no-ablation",
        action="store_true",
        help="do not play the redesign's steps apart (default: from round 2 on, (a) nominal for the "
        "learned plant and (b) + friction band are also played on round 1's draws and compared)",
    )
    add_json_option(lp)


def run(args) -> int:
    """``twomass loop``: the rounds of :func:`twomass.identification.loop.run_loop` and their table."""
    from pathlib import Path

    from twomass.identification.loop import run_loop
    from twomass.identification.runfit import FitError
    from twomass.plant.model import Parameters
    from twomass.rig import open_rig
    from twomass.rig.interface import RigError

    if args.port is not None and args.seed is not None:
        raise BadInput("--seed seeds a virtual rig's friction draws: it goes with --virtual, not --port")
    start, defaults, source = read_params(args)
    args.plant_source = source
    theta_f = given_value(args, "--theta", "theta", defaults, "theta_f", source, "RAD")
    umax = given_value(args, "--umax", "umax", defaults, "umax", source, "NM")
    if args.T is None and "hardware_period" in defaults:
        args.T = defaults["hardware_period"]
    T = given_value(args, "--T", "T", defaults, "T", source, "S")
    for name, v in (("--rounds", args.rounds), ("--repeat", args.repeat)):
        limits.check_count(name, v, 100)
    limits.check_wait("--pause", args.pause)
    if Path(args.out).exists():
        raise BadInput(
            f"--out {args.out} exists: every loop writes a new folder (runs are never overwritten)"
        )
    truth = Parameters.from_toml(args.virtual) if args.virtual else None
    if args.config and not Path(args.config).is_file():
        raise BadInput(f"--config {args.config}: no such file")
    seed = 0 if args.seed is None else args.seed
    try:  # the drive's torque limit follows the design's Umax unless the rig file sets it
        session = open_rig(
            args.port, truth if truth is not None else start, seed=seed, config_file=args.config, umax=umax
        )
    except RigError as exc:
        print(f"twomass loop: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    try:
        say = None if args.json else (lambda msg: print(f"twomass loop: {msg}", file=sys.stderr))
        res = run_loop(
            session,
            start,
            theta_f=theta_f,
            umax=umax,
            T=T,
            out=args.out,
            rounds=args.rounds,
            repeat=args.repeat,
            pause=args.pause,
            plant_source=source,
            progress=say,
            ablation=not args.no_ablation,
        )
    except (FitError, RuntimeError) as exc:
        where = _left_behind(Path(args.out))
        print(f"twomass loop: {exc}; {where}", file=sys.stderr)
        return EXIT_INFEASIBLE
    finally:
        session.close()
    if args.json:
        print(json.dumps(undefined_as_null({**res.to_dict(), "out": args.out}), allow_nan=False))
    else:
        print(res.table())
        if res.ablation_table():
            print("\nwhat each step of the redesign buys, on round 1's draws (paired):\n")
            print(res.ablation_table())
        print(f"every round's run sets, fits (plant.toml) and designs are in {args.out}")
    return EXIT_OK


def _left_behind(out) -> str:
    """After a failed loop: a folder that holds no recorded run is removed (a failed start leaves
    nothing, so the same command can be given again); one with runs is kept and named."""
    import shutil

    if not out.exists():
        return "nothing was written"
    if any(out.rglob("run_*.csv")) or any(out.rglob("run_*.part")):
        return f"the rounds so far are in {out}"
    shutil.rmtree(out)
    return f"no run was recorded, and {out} was removed"
