"""``twomass identify``: the plant from rig experiments (``--port``) or from recorded run sets
(``--from-runs``)."""

from __future__ import annotations

import json
import sys

from twomass.cli.inputs import check_writable, rig_config
from twomass.cli.options import (
    EXIT_BAD_INPUT,
    EXIT_INFEASIBLE,
    EXIT_OK,
    BadInput,
    add_clock_option,
    add_json_option,
)
from twomass.cli.output import undefined_as_null

__all__ = ["add", "run"]


def add(sub) -> None:
    """``twomass identify``: identification through a rig."""
    i = sub.add_parser(
        "identify",
        help="identify J1, J2, k, fc, fs on a rig, or from recorded run sets; write them as TOML",
    )
    src = i.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="serial port of the rig (or of twomass rig-sim): run the experiments")
    src.add_argument(
        "--from-runs",
        nargs="+",
        metavar="SET",
        help="run set directories to fit (maneuvers; a break-away ramp set for fs), one rig configuration",
    )
    i.add_argument(
        "--out", required=True, metavar="PARAMS.toml", help="the learned plant file to write (a new file)"
    )
    i.add_argument(
        "--start",
        metavar="PARAMS.toml",
        help="--from-runs: starting point of the fits (default: the plant the first set was designed for)",
    )
    i.add_argument(
        "--skip-incomplete",
        action="store_true",
        help="--from-runs: leave incomplete runs out (named) instead of refusing the sets",
    )
    i.add_argument("--params", metavar="CHAIN.toml",
                   help="--port on a chain of more than two disks: its plant file (the disks, disk 1's friction, "
                        "the period in [design]); the pulses are sized on it and its c, b are kept")
    i.add_argument("--sets-out", metavar="DIR",
                   help="--port on a chain: a new folder for the pulses' run sets (default: beside --out)")
    i.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    i.add_argument("--time-factor", type=float, metavar="F", help="virtual rigs only: its clock factor")
    add_clock_option(i)
    add_json_option(i)


def run(args) -> int:
    _check_chain_options(args)
    if args.from_runs:
        return _identify_from_runs(args)
    if args.start is not None or args.skip_incomplete:
        raise BadInput(f"--{'start' if args.start is not None else 'skip-incomplete'} applies to --from-runs only")
    if args.params:  # a chain on its rig: the ramp, torque pulses as run sets, every J and k
        from twomass.cli.chain import identify_on_rig

        return identify_on_rig(args)
    from twomass.identification.identify import identify
    from twomass.rig.interface import RigError
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import RunRefused, safe_stop, signals_raise_once

    cfg = rig_config(args)
    check_writable(args.out)  # before two minutes of experiments, not after
    with signals_raise_once():
        try:
            rig = MvpRig(args.port, cfg)
        except RigError as exc:
            print(f"twomass identify: {exc}", file=sys.stderr)
            return EXIT_INFEASIBLE
        try:
            res = identify(rig, cfg)
        except RunRefused as exc:
            print(f"twomass identify: refused: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except BaseException as exc:  # noqa: BLE001 - Ctrl-C, SIGTERM, link faults: stop, say what we know
            stop = safe_stop(rig)
            what = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
            print(f"twomass identify: aborted: {what}; {stop}", file=sys.stderr)
            return EXIT_INFEASIBLE
        finally:
            rig.close()
    try:
        res.to_toml(args.out)
    except OSError as exc:  # keep the result: print it where it cannot be lost
        print(res.to_toml(), end="")
        print(
            f"twomass identify: could not write {args.out} ({exc}); the result is on stdout", file=sys.stderr
        )
        return EXIT_INFEASIBLE
    if args.json:
        print(
            json.dumps(
                {
                    "params": res.params.as_dict(),
                    "ci95": res.ci95,
                    "rms_counts": res.rms_counts,
                    "out": args.out,
                }
            )
        )
    else:
        print(res.table())
        print(f"rms residual {res.rms_counts:.3g} counts; written to {args.out}")
    return EXIT_OK


def _check_chain_options(args) -> None:
    """``--params`` (a chain's file) and ``--sets-out`` go with ``--port``, and a chain of more than two disks."""
    if args.params and not args.port:
        raise BadInput("--params applies to --port (a chain's experiments); run sets name the chain they were played on")
    if args.sets_out and not args.params:
        raise BadInput("--sets-out applies to --port with --params CHAIN.toml (a chain's pulses)")
    if args.params:
        from twomass.cli.chain import is_chain_file

        if not is_chain_file(args.params):
            raise BadInput(f"--params {args.params}: not a chain of more than two disks; the two-mass identification "
                           "on the rig needs no plant file")


def _identify_from_runs(args) -> int:
    """``identify --from-runs``: the plant learned from recorded runs (:func:`twomass.identification.runfit.learn`)."""
    from twomass.identification.runfit import FitError, learn
    from twomass.plant.model import Parameters
    from twomass.storage import runs as runstore

    for name in ("config", "time_factor"):
        if getattr(args, name) is not None:
            raise BadInput(f"--{name.replace('_', '-')} applies to --port only, not to --from-runs")
    if args.clock is not None:
        raise BadInput("--clock applies to --port only, not to --from-runs")
    check_writable(args.out)
    try:
        sets = [runstore.load(p) for p in args.from_runs]
    except runstore.RunSetError as exc:
        raise BadInput(str(exc)) from None
    if any("chain" in rs.meta for rs in sets):  # a chain: every J and k (twomass.identification.chain_fit)
        from twomass.cli.chain import identify as chain_identify

        return chain_identify(args, sets)
    start = Parameters.from_toml(args.start) if args.start else None
    try:
        res = learn(sets, start=start, skip_incomplete=args.skip_incomplete)
    except FitError as exc:
        print(f"twomass identify: {exc}; nothing written", file=sys.stderr)
        return EXIT_INFEASIBLE
    runstore.write_text_atomically(args.out, res.to_toml())
    for f in res.left_out:
        print(f"twomass identify: left out {f.label}: {f.why_left_out}", file=sys.stderr)
    for note in res.notes:
        print(f"twomass identify: {note}", file=sys.stderr)
    if not res.fs_identified:
        print(
            f"twomass identify: fs not identified by these runs (no slow break-away): the prior value "
            f"{res.params.fs:.4g} N·m is kept, marked fs_identified = false, beside the bound the runs "
            f"give ({res.fs_bound[0]:.4g} .. {res.fs_bound[1]:.4g} N·m); add a break-away ramp set to identify it",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(undefined_as_null({**res.to_dict(), "out": args.out}), allow_nan=False))
    else:
        print(res.table())
        print(
            f"{len(res.kept)} runs fitted in {res.seconds:.1f} s, rms residual {res.rms_counts:.3g} counts; written to {args.out}"
        )
        if max(res.read_delay) > 0:
            d1, d2 = (d * 1e3 for d in res.read_delay)
            print(
                f"the runs' reads lag their samples (wall clock): encoder 1 read {d1:.3g} ms and encoder 2 "
                f"{d2:.3g} ms after each sample's torque, learned with J1, J2, k"
            )
        rp = res.replay_summary()
        print(
            f"replayed by the exact stick–slip simulation on this plant (each run with its own friction): "
            f"median rms {rp['median_rms_counts']:.3g} counts, worst {rp['max_rms_counts']:.3g} ({rp['worst_run']}), "
            f"median |final error| {rp['median_abs_final_error_counts']:.3g} counts"
        )
    return EXIT_OK
