"""``twomass sweep``: a design map over a grid, on Dask."""

from __future__ import annotations

import json
import math
import sys

from twomass.cli.inputs import read_params, robust_names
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


def add(sub) -> None:
    """``twomass sweep``: design maps on Dask."""
    w = sub.add_parser("sweep", help="certified minimum-time designs over a grid of inputs, on Dask")
    add_plant_options(w)
    w.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="NAME=V1,V2,...",
        help="one axis of the grid (repeat): theta_f, umax, umin, T, J1, J2, k, fc, fs, eps, "
        "intersample_step, robust (names joined by +, empty for nominal), robust_order (1 or 2), objective",
    )
    add_target_options(w)  # every cell's, unless a --grid axis
    w.add_argument(
        "--T",
        type=step_seconds,
        metavar="S",
        help="sample time of every cell, s (default: the plant's [design] hardware_period, else T)",
    )
    w.add_argument("--robust", metavar="P,...", help="robust to these parameters in every cell")
    w.add_argument(
        "--robust-order",
        type=int,
        choices=(1, 2),
        help="the robust cells' sensitivities vanish to this order (default 1; 2: second derivatives too)",
    )
    w.add_argument("--out", metavar="DIR", help="cells.jsonl and sweep.parquet here; finished cells are kept")
    w.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (default: a local cluster)")
    w.add_argument("--serial", action="store_true", help="no Dask: one cell after the other")
    w.add_argument(
        "--connect-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="with --scheduler: seconds for it to answer as a Dask scheduler (default 30)",
    )
    add_json_option(w, 'one JSON object, {"cells": [...]}')


def run(args) -> int:
    from twomass.scale.sweep import sweep

    params, axes, base, source = _grid(args)
    if not (math.isfinite(args.connect_timeout) and 0 < args.connect_timeout <= 600):
        raise BadInput(f"--connect-timeout must be 0 .. 600 s, got {args.connect_timeout!r}")
    if args.connect_timeout != 30.0 and not args.scheduler:
        raise BadInput("--connect-timeout goes with --scheduler")
    from twomass.core.progress import Ticker
    from twomass.core.signals import terminate_as_interrupt

    try:
        with terminate_as_interrupt():  # SIGTERM, like Ctrl-C, keeps the finished cells
            result = sweep(
                axes,
                params=params,
                base=base,
                out=args.out,
                scheduler=args.scheduler,
                serial=args.serial,
                progress=None if args.json else Ticker("sweep cells"),
                connect_timeout=args.connect_timeout,
            )
    except ConnectionError as exc:
        print(f"twomass sweep: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    except KeyboardInterrupt:
        where = (f"the finished cells are in {args.out}: the same command with --out {args.out} computes only "
                 "the rest" if args.out else "no --out, so nothing was kept")
        print(f"twomass sweep: stopped; {where}", file=sys.stderr)
        return EXIT_INFEASIBLE
    frame = result.frame
    if args.json:
        print(json.dumps({**result.to_json(), "plant_source": source}))
    else:
        print(f"plant: {source}; " + result.describe())
        print(frame.drop(columns=["reason"]).to_string(index=False))
    feasible = int(frame["feasible"].sum())
    print(
        f"twomass sweep: {len(frame)} cells, {feasible} with a design, {result.computed} computed now"
        + (f"; stored in {result.path}" if result.path else ""),
        file=sys.stderr,
    )
    return EXIT_OK


def _grid(args):
    """``(params, axes, base, source)``: the plant, the grid's axes, what every cell shares, all checked,
    and where the plant came from."""
    from twomass.cli.chain import is_chain_file, sweep_plant
    from twomass.scale.sweep import CHAIN_GRID_NAMES, parse_grid

    chain = is_chain_file(args.params)
    params, defaults, source = sweep_plant(args) if chain else read_params(args)
    try:
        axes = parse_grid(args.grid)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    other = [name for name in axes if chain and name not in CHAIN_GRID_NAMES]
    if other:
        raise BadInput(f"--grid {other[0]}=...: a chain's sweep varies {', '.join(CHAIN_GRID_NAMES)} "
                       f"(its plant is {args.params}'s arrays)")
    base = {}
    # every cell's move: a grid axis, else the option, else the plant's [design] table, else refused
    for key, attr, option, table_keys, unit in (
        ("T", "T", "--T", ("hardware_period", "T"), "S"),
        ("theta_f", "theta", "--theta", ("theta_f",), "RAD"),
        ("umax", "umax", "--umax", ("umax",), "NM"),
    ):
        if key in axes:
            continue
        value = getattr(args, attr)
        if value is None:
            value = next((defaults[k] for k in table_keys if k in defaults), None)
        if value is None:
            raise BadInput(
                f"{key} of the cells is not given: give {option} {unit}, a --grid {key}=... axis, or "
                f"{' or '.join(table_keys)} in the plant file's [design] table (plant: {source})"
            )
        base[key] = value
    if args.robust:
        base["robust"] = "+".join(robust_names(args.robust))
    _robust_order(args, axes, base)
    cells = 1
    for values in axes.values():
        cells *= len(values)
    limits.check_count("grid cells", cells, 1_000_000)
    return params, axes, base, source


def _robust_order(args, axes: dict, base: dict) -> None:
    """``--robust-order`` into ``base``; it, or a robust_order axis, is refused where no cell is robust."""
    if args.robust_order is not None:
        if "robust_order" in axes:
            raise BadInput("--robust-order and a --grid robust_order=... axis: give one of them")
        base["robust_order"] = args.robust_order
    if "robust_order" in axes or args.robust_order is not None:
        robust_cells = bool(base.get("robust")) or any(axes.get("robust", []))
        if not robust_cells:
            raise BadInput(
                "--robust-order (or a robust_order axis) goes with --robust or a --grid robust=... axis "
                "naming parameters: no cell here is robust"
            )
