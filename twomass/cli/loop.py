"""``twomass loop``: design -> runs -> identify -> redesign -> runs."""

from __future__ import annotations

import json
import sys

from twomass.cli.inputs import check_move, check_theta, given_value, read_law, read_params
from twomass.cli.options import (
    EXIT_INFEASIBLE,
    EXIT_OK,
    BadInput,
    add_feedback_options,
    add_json_option,
    add_plant_options,
    add_target_options,
    step_seconds,
)
from twomass.cli.output import undefined_as_null
from twomass.core import limits

__all__ = ["add", "run"]

#: The parser's defaults (what a chain's loop checks for options it does not apply).
DEFAULTS: dict = {}


def add(sub) -> None:
    """``twomass loop``: design, runs, identify, redesign, runs (:func:`twomass.identification.loop.run_loop`)."""
    lp = sub.add_parser(
        "loop", help="close the loop: design, run, learn the plant from the runs, design for it, run again"
    )
    add_plant_options(lp)
    rig = lp.add_mutually_exclusive_group()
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
        "--rounds", type=int, metavar="R", help="rounds (2: design, learn, redesign); required"
    )
    lp.add_argument("--repeat", type=int, metavar="N", help="runs per design and per ramp set; required")
    lp.add_argument("--out", metavar="DIR", help="a new folder for every round's sets and fits; required")
    lp.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the loop a kill or a lost link stopped in DIR, with the options it was started "
        "with (DIR/loop_args.json): complete sets are kept, the runs a set lacks are appended",
    )
    lp.add_argument(
        "--seed", type=int, metavar="S", help="with --virtual: seed of its friction draws (default 0)"
    )
    lp.add_argument(
        "--pause", type=float, default=0.5, metavar="S", help="rest before each run, s (default 0.5)"
    )
    lp.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    add_feedback_options(
        lp, "play every maneuver with this feedback law (twomass feedback --out); its period must be --T"
    )
    lp.add_argument(
        "--no-ablation",
        action="store_true",
        help="do not play the redesign's steps apart (default: from round 2 on, (a) nominal for the "
        "learned plant and (b) + friction band are also played on round 1's draws and compared)",
    )
    add_json_option(lp)
    DEFAULTS.update({a.dest: a.default for a in lp._actions if a.dest != "help"})


#: The options a loop is started with, kept in OUT/loop_args.json for --resume.
RESUMABLE = (
    "port", "virtual", "preset", "params", "J1", "J2", "k", "fc", "fs", "theta", "umax", "T",
    "rounds", "repeat", "seed", "pause", "config", "no_ablation", "feedback", "allow_other_plant",
)


def run(args) -> int:
    """``twomass loop``: the rounds of :func:`twomass.identification.loop.run_loop` and their table."""
    from pathlib import Path

    from twomass.cli.chain import is_chain_file
    from twomass.identification.runfit import FitError
    from twomass.rig.interface import RigError

    if is_chain_file(args.params):  # more than two disks: the chain's loop (every J and k learned)
        from twomass.cli.chain import loop as chain_loop

        return chain_loop(args, DEFAULTS)
    resume = _resumed(args)
    start, source, move, truth = _inputs(args, resume)
    try:
        session = _session(args, start, truth, move[1])
    except RigError as exc:
        print(f"twomass loop: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    from twomass.rig.runner import Terminated, safe_stop

    try:
        res = _rounds(args, session, start, source, move, resume)
    except (FitError, RuntimeError, KeyboardInterrupt, Terminated) as exc:
        stopped = isinstance(exc, KeyboardInterrupt | Terminated)
        what = f"stopped; {safe_stop(session.rig)}" if stopped else str(exc)  # stopped again, read back
        where = f"the rounds so far are in {args.out}; twomass loop --resume {args.out} continues"
        resumable = resume or (stopped and (Path(args.out) / "loop_args.json").is_file())
        where = where if resumable else _left_behind(Path(args.out))
        print(f"twomass loop: {what}; {where}", file=sys.stderr)
        return EXIT_INFEASIBLE
    finally:
        session.close()
    _print(args, res)
    return EXIT_OK


def _resumed(args) -> bool:
    """``--resume DIR``: the options the loop was started with, from DIR/loop_args.json (no other
    option may be given: the rounds must be the ones the loop was playing)."""
    if args.resume is None:
        missing = [f"--{n}" for n in ("rounds", "repeat", "out") if getattr(args, n) is None]
        if args.port is None and args.virtual is None:
            missing.append("--port or --virtual")
        if missing:
            raise BadInput(f"twomass loop needs {', '.join(missing)} (or --resume DIR)")
        return False
    defaults = {"pause": 0.5, "no_ablation": False, "allow_other_plant": False}  # the parser's, for options that have one
    given = [
        n for n in (*RESUMABLE, "out") if getattr(args, n, None) is not None and getattr(args, n) != defaults.get(n)
    ]
    if given:
        raise BadInput(
            f"--resume takes the loop's options from {args.resume}/loop_args.json: give no other "
            f"(got {', '.join('--' + g.replace('_', '-') for g in given)})"
        )
    from pathlib import Path

    record = Path(args.resume) / "loop_args.json"
    if (Path(args.resume) / "loop.json").is_file():
        raise BadInput(f"--resume {args.resume}: this loop is complete (loop.json); nothing to continue")
    if not record.is_file():
        raise BadInput(f"--resume {args.resume}: no loop_args.json; it is not a loop's folder to continue")
    from twomass.core.schema.base import SchemaError, read_json, validate
    from twomass.core.schema.loop_args import LoopArgs

    try:
        recorded = validate(LoopArgs, read_json(record, "loop record"), f"--resume: {record}")
    except SchemaError as exc:
        raise BadInput(f"{exc}; it was not written by twomass loop, or was edited") from None
    for name in RESUMABLE:
        setattr(args, name, getattr(recorded, name))
    args.out = args.resume
    return True


def _inputs(args, resume: bool):
    """The starting plant, its source, the move (theta_f rad, Umax N·m, T s) and the hidden truth."""
    from pathlib import Path

    from twomass.plant.model import Parameters

    if args.port is not None and args.seed is not None:
        raise BadInput("--seed seeds a virtual rig's friction draws: it goes with --virtual, not --port")
    start, defaults, source = read_params(args)
    args.plant_source = source
    theta_f = given_value(args, "--theta", "theta", defaults, "theta_f", source, "RAD")
    umax = given_value(args, "--umax", "umax", defaults, "umax", source, "NM")
    if args.T is None and "hardware_period" in defaults:
        args.T = defaults["hardware_period"]
    T = given_value(args, "--T", "T", defaults, "T", source, "S")
    check_move("loop", start, check_theta(theta_f), umax, T)
    for name, v in (("--rounds", args.rounds), ("--repeat", args.repeat)):
        limits.check_count(name, v, 100)
    limits.check_wait("--pause", args.pause)
    if Path(args.out).exists() and not resume:
        raise BadInput(
            f"--out {args.out} exists: every loop writes a new folder (runs are never overwritten); "
            "twomass loop --resume DIR continues a stopped one"
        )
    if args.config and not Path(args.config).is_file():
        raise BadInput(f"--config {args.config}: no such file")
    args.law = _law(args, T, start, umax) if args.feedback else None
    truth = Parameters.from_toml(args.virtual) if args.virtual else None
    return start, source, (theta_f, umax, T), truth


def _law(args, T: float, start, umax: float):
    """``--feedback``: the law, checked (stable at k ±30 %, with one more sample of delay, margins
    kept), for the loop's period, the starting plant and its Umax, before the rig is opened."""
    return read_law(args, T, start, [umax], stability=True)


def _session(args, start, truth, umax: float):
    """The rig: the drive's torque limit follows the design's Umax unless the rig file sets it."""
    from twomass.rig import open_rig

    seed = 0 if args.seed is None else args.seed
    return open_rig(args.port, truth if truth is not None else start, seed=seed, config_file=args.config, umax=umax)


def _rounds(args, session, start, source, move, resume: bool):
    from pathlib import Path

    from twomass.identification.loop import run_loop

    theta_f, umax, T = move
    say = None if args.json else (lambda msg: print(f"twomass loop: {msg}", file=sys.stderr))
    record = {n: _absolute(n, getattr(args, n, None)) for n in RESUMABLE}
    return run_loop(
        session, start, theta_f=theta_f, umax=umax, T=T, out=args.out, rounds=args.rounds,
        repeat=args.repeat, pause=args.pause, plant_source=source, progress=say,
        ablation=not args.no_ablation, resume=resume, feedback=args.law,
        on_start=lambda out: (Path(out) / "loop_args.json").write_text(json.dumps(record, indent=1)),
    )


def _absolute(name: str, value):
    """A file option as an absolute path (a resumed loop may run from another folder)."""
    from pathlib import Path

    if name in ("virtual", "params", "config", "feedback") and value is not None:
        return str(Path(value).resolve())
    return value


def _print(args, res) -> None:
    if args.json:
        print(json.dumps(undefined_as_null({**res.to_dict(), "out": args.out}), allow_nan=False))
        return
    print(res.table())
    if res.comparison_table():
        print("\nthe kept designs against round 1's:\n")
        print(res.comparison_table())
    if res.ablation_table():
        print("\nwhat each step of the redesign buys, on round 1's draws (paired):\n")
        print(res.ablation_table())
    print(f"every round's run sets, fits (plant.toml) and designs are in {args.out}")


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
