"""``twomass rig-sim``: the virtual rig on a pseudo-terminal."""

from __future__ import annotations

import math

from twomass.cli.inputs import read_params, rig_config
from twomass.cli.options import EXIT_OK, BadInput, add_plant_error_options, add_plant_options, plant_errors
from twomass.core import limits

__all__ = ["add", "run"]


def add(sub) -> None:
    """``twomass rig-sim``: the virtual rig on a pseudo-terminal."""
    v = sub.add_parser("rig-sim", help="serve a virtual MVP 2001 rig on a pseudo-terminal")
    add_plant_options(v)
    v.add_argument("--config", metavar="RIG.toml", help="rig configuration (baud, node, commands)")
    v.add_argument(
        "--clock",
        default="lockstep",
        choices=["lockstep", "wall"],
        help="lockstep (default): one period of rig time per sample, the same data under any load; "
        "wall: real time (times --time-factor), to rehearse a real rig's timing",
    )
    v.add_argument(
        "--period",
        type=float,
        metavar="S",
        help="lockstep: fix the period stepped per sample, s (default: as the runner declares it); "
        "wall: the watchdog's unit (3 periods, default 5 ms)",
    )
    v.add_argument("--time-factor", type=float, metavar="F", help="wall clock: run it F times faster")
    v.add_argument("--seed", type=int, default=0, help="seed of the per-run friction draws")
    v.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="inject a fault: drop_byte=P, bad_checksum=P, late_reply=P, late_by=S, "
        "disconnect_after=N, stuck_encoder=N",
    )
    v.add_argument(
        "--no-variation",
        action="store_true",
        help="same friction every run (default: 10 %% scatter of fc, fs and a 5 %% warped disk)",
    )
    v.add_argument(
        "--paper-rig",
        action="store_true",
        help="the deviation that reproduces the paper's ranges: spring 10 %% softer than the model, "
        "5 %% friction scatter (Variation.paper; default: the model's spring, 10 %% scatter)",
    )
    add_plant_error_options(v)
    v.add_argument("--port-file", metavar="PATH", help="also write the port path to this file")
    v.add_argument(
        "--duration", type=float, metavar="S", help="stop after S wall seconds (default: until killed)"
    )


def run(args) -> int:
    import signal
    import time

    from twomass.rig.virtual_rig import Faults, VirtualRig

    if args.duration is not None and not (
        math.isfinite(args.duration) and 0 < args.duration <= MAX_RIG_SIM_DURATION
    ):
        raise BadInput(
            f"--duration must be from 0 to {MAX_RIG_SIM_DURATION:g} s (30 days), got {args.duration!r}"
        )
    limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    from twomass.cli.chain import is_chain_file, rig_sim_inputs

    if is_chain_file(args.params):  # more than two disks: one encoder per disk
        params, design, variation = rig_sim_inputs(args)
    else:
        params, design, args.plant_source = read_params(args)
        variation = _variation(args)
    cfg = rig_config(args, plant_umax=design.get("umax"))  # the drive's limit: the plant's Umax
    try:
        faults = Faults.parse(args.fault)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    try:
        rig = VirtualRig(
            params,
            cfg,
            variation=variation,
            seed=args.seed,
            faults=faults,
            clock=args.clock,
            period=args.period,
        ).start()
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    print(rig.port, flush=True)  # the first line is the port, for scripts: $(twomass rig-sim | head -1)
    print(_serving(rig, args), flush=True)
    if args.port_file:
        from pathlib import Path

        Path(args.port_file).write_text(rig.port + "\n")
    stop = {"now": False}

    def handler(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    t_end = time.monotonic() + args.duration if args.duration else None
    while not stop["now"] and rig.connected and (t_end is None or time.monotonic() < t_end):
        time.sleep(0.05)
    rig.stop()
    return EXIT_OK


def _variation(args):
    """The scatter and plant error the rig serves: the default, none, the paper's, plus --plant-error."""
    import dataclasses

    from twomass.plant.experiments import Variation

    if args.paper_rig and args.no_variation:
        raise BadInput("--paper-rig and --no-variation are two settings of the scatter: give one")
    if args.paper_rig and plant_errors(args):
        raise BadInput(
            "--paper-rig sets the plant error (k -10 %): it does not combine with --plant-error or --plant-spread"
        )
    variation = Variation.none() if args.no_variation else Variation.paper() if args.paper_rig else Variation()
    try:
        return dataclasses.replace(variation, **plant_errors(args))
    except ValueError as exc:
        raise BadInput(str(exc)) from None


def _serving(rig, args) -> str:
    """What the virtual rig serves, in one line: plant, its source, plant error, scatter, seed, clock."""
    v = rig.variation
    errors = [f"{n} {100 * getattr(v, n + '_offset'):+g} %" for n in ("k", "J1", "J2") if getattr(v, n + "_offset")]
    spreads = [f"{n} ±{100 * getattr(v, n + '_spread'):g} % per run" for n in ("k", "J1", "J2") if getattr(v, n + "_spread")]
    source = args.plant_source if getattr(args, "plant_source", None) else "the plant options"
    if rig.chain is not None:
        return (
            f"serving: plant ({source}): {rig.chain.describe()}; encoders {', '.join(rig.cfg.encoder_commands(rig.disks))}; "
            f"friction scatter fc ±{100 * v.fc_spread:g} %, fs ±{100 * v.fs_spread:g} % per friction disk; "
            f"warp and plant error not modelled for chains; seed {rig.seed}; {rig.clock} clock"
        )
    return (
        f"serving: plant ({source}): {rig.params}; plant error: {', '.join(errors + spreads) or 'none'}; "
        f"friction scatter fc ±{100 * v.fc_spread:g} %, fs ±{100 * v.fs_spread:g} %, warp {100 * v.warp:g} %; "
        f"seed {rig.seed}; {rig.clock} clock"
    )


#: Longest a virtual rig may be asked to serve (rig-sim --duration), s.
MAX_RIG_SIM_DURATION = 30 * 86400.0
