"""``twomass rig run``: a profile played on a rig, repeated, into a run set."""

from __future__ import annotations

import sys

from twomass.cli.inputs import intent_for_runs, plant_and_target, read_law, read_profile_intent, rig_config
from twomass.cli.options import (
    EXIT_BAD_INPUT,
    EXIT_INFEASIBLE,
    EXIT_OK,
    BadInput,
    Parser,
    add_clock_option,
    add_feedback_options,
    add_plant_options,
)
from twomass.core import limits
from twomass.core.quantity import fmt

__all__ = ["add", "run"]


def add(sub) -> None:
    """``twomass rig run``: a profile played N times on a rig."""
    r = sub.add_parser("rig", help="run experiments on a rig")
    rsub = r.add_subparsers(dest="rig_command", parser_class=Parser)
    rr = rsub.add_parser("run", help="play a profile N times and store the run set")
    rr.add_argument("--port", required=True, help="serial port of the rig (or of twomass rig-sim)")
    rr.add_argument(
        "--profile", required=True, metavar="PROFILE.csv", help="t (s), u (N·m) as twomass design --out writes it"
    )
    rr.add_argument("--repeat", type=int, default=25, metavar="N", help="runs to play (default 25, as the paper)")
    rr.add_argument("--out", required=True, metavar="DIR", help="run set directory, e.g. data/runs/NOMINAL")
    rr.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    rr.add_argument("--time-factor", type=float, metavar="F", help="virtual rigs only: its clock factor")
    add_clock_option(rr)
    rr.add_argument(
        "--max-late",
        type=float,
        metavar="PERIODS",
        help="wall clock: a sample later than this many periods ends the run (default 2)",
    )
    rr.add_argument("--pause", type=float, default=2.0, metavar="S", help="rest before each run, s (default 2; no wall time in lockstep)")
    rr.add_argument("--settle", type=float, default=1.0, metavar="S", help="logging after the profile, torque zero, s (default 1)")
    rr.add_argument(
        "--theta",
        type=float,
        metavar="RAD",
        help="target angle of the profile, rad (default: from its intent file, PROFILE.json; must agree with it)",
    )
    add_feedback_options(
        rr,
        "play the profile with this feedback law (twomass feedback --out): the torque of each sample "
        "is the profile's plus the law's correction, within the law's range and the rig's torque_limit",
    )
    add_plant_options(rr)


def run(args) -> int:
    from twomass.rig.interface import RigError
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import RunRefused, run_experiment, safe_stop, signals_raise_once
    from twomass.storage.runs import DiskError, RunSetError

    u, T, cfg, params, theta_f, source, meta = _checked_inputs(args)
    controller = meta.pop("_controller", None)  # --feedback: a fresh tracker per run
    from twomass.core.progress import run_bar

    progress = run_bar(args.repeat, desc="rig run", notebook=False, file=sys.stderr)

    with signals_raise_once():
        try:
            rig = MvpRig(args.port, cfg, disks=meta.get("n_disks", 2))  # a chain: one encoder per disk
        except RigError as exc:
            print(f"twomass rig run: {exc}", file=sys.stderr)
            return EXIT_INFEASIBLE
        try:
            rs = run_experiment(
                rig,
                u,
                T,
                args.out,
                config=cfg,
                repeat=args.repeat,
                pause=args.pause,
                settle=args.settle,
                params=params if isinstance(params, dict) else params.as_dict(),
                progress=progress,
                extra_meta=meta,
                controller=controller,
            )
        except DiskError as exc:  # mid-run: not bad input, an abort; the runner stopped the motor
            print(
                f"\ntwomass rig run: aborted: {exc}; the motor was stopped (torque zero, disabled); "
                f"the runs before are kept in {args.out}",
                file=sys.stderr,
            )
            return EXIT_INFEASIBLE
        except (RunRefused, RunSetError) as exc:
            print(f"twomass rig run: refused: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except BaseException as exc:  # noqa: BLE001 - Ctrl-C, SIGTERM, link faults: report any abort the same way
            stop = safe_stop(rig)  # again, and read back what the drive says
            what = (
                "interrupted (Ctrl-C)"
                if isinstance(exc, KeyboardInterrupt)
                else f"{type(exc).__name__}: {exc}"
            )
            print(
                f"\ntwomass rig run: aborted: {what}; {stop}; "
                f"samples so far saved in {args.out}, marked incomplete{_plant_mismatch(args.out, params)}",
                file=sys.stderr,
            )
            return EXIT_INFEASIBLE
        finally:
            rig.close()
    print(f"{_runs(len(rs.complete_runs))}, {_played(args)}, in {rs.path} (θf {fmt(theta_f, 'rad')}, plant {source})")
    return EXIT_OK


def _played(args) -> str:
    """How the profile was played: open loop, or with which feedback law."""
    return f"with the feedback law {args.feedback}" if getattr(args, "feedback", None) else "open loop"


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"


def _plant_mismatch(out, params) -> str:
    """A hint when the virtual rig serves another plant than the profile was designed for
    (read from the set's ``virtual_rig`` record); "" otherwise or on a real rig."""
    import json
    from pathlib import Path

    from twomass.plant.model import Parameters

    if isinstance(params, dict):  # a chain's numbers: its rig serves the file's chain
        return ""
    try:
        served = json.loads((Path(out) / "runset.json").read_text())["virtual_rig"]["model_plant"]
        served = Parameters.from_dict(served)
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    if served == params:
        return ""
    return (
        f"; note: the virtual rig serves another plant ({served}) than the profile was designed for "
        f"({params}): a limit it trips may be the plant's; start twomass rig-sim with the profile's "
        "--params or --preset"
    )


def _checked_inputs(args):
    """Profile, rig configuration, plant and target, all checked before the port is opened.

    Returns ``(u, T, config, params, theta_f, plant_source, meta)``: ``meta`` is
    what the run set records of where the profile came from and what it is for. A chain file:
    :func:`twomass.cli.chain.rig_run_inputs` (``params`` the chain's numbers, ``meta`` its
    ``n_disks`` and ``chain``).
    """
    from twomass.cli.chain import is_chain_file, rig_run_inputs
    from twomass.rig.runner import RunRefused, check_profile

    if is_chain_file(args.params):  # more than two disks: one encoder per disk
        return rig_run_inputs(args)
    u, T, intent = read_profile_intent(args.profile)
    cfg = rig_config(args, plant_umax=intent.umax if intent is not None else None)
    limits.check_count("--repeat", args.repeat)
    limits.check_wait("--pause", args.pause)
    limits.check_wait("--settle", args.settle)
    params, theta_f, source = plant_and_target(args, intent, "rig run")
    recorded = intent_for_runs(intent, theta_f)
    try:
        check_profile(u, cfg)  # before the port is even opened
    except RunRefused as exc:
        raise BadInput(f"refused: {exc}") from None
    meta = {
        "port": args.port,
        "profile_file": str(args.profile),
        "theta_f": theta_f,
        "plant_source": source,
        **({"intent": recorded} if recorded is not None else {}),
    }
    if args.feedback:
        meta.update(_feedback(args, u, T, cfg, theta_f, params))
    return u, T, cfg, params, theta_f, source, meta


def _feedback(args, u, T: float, cfg, theta_f: float, params) -> dict:
    """``--feedback``: the law read and checked against the profile and the rig before the port opens;
    ``feedback`` (what the set records of it) and ``_controller`` (a fresh tracker per run)."""
    import math

    from twomass.design.closed_loop import Tracker, law_record, reference

    law = read_law(args, T, params, u, stability=True)  # stable at k ±30 %, one more sample of delay, margins kept
    if law.umax > cfg.torque_limit * (1 + 1e-12):
        raise BadInput(f"--feedback: the law's torque range ±{law.umax:.4g} N·m exceeds the rig's torque_limit "
                       f"{cfg.torque_limit:.4g} N·m")
    x_star = reference(law.plant, u, T, theta_f, len(u) + math.ceil((law.settle + args.settle) / T))
    return {"feedback": {**law_record(law), "file": str(args.feedback)},
            "_controller": lambda: Tracker(law, u, x_star)}
