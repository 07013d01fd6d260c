"""The ``twomass`` command.

Exit codes (a contract other tools and the tests rely on): 0 a result, 1 no
design exists (the reason on stderr, or in the JSON), 2 bad input (one line on
stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys

from . import limits

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_INFEASIBLE, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """Raised for any input problem; printed as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    """One-line errors (exit 2), and negative numbers in any notation taken as values."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse's own pattern knows -1 and -.5 but not -3.8e-3: then "--umin -3.8e-3" fails
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$")

    def error(self, message):  # one line, exit 2
        raise BadInput(message)


def _add_plant_options(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", metavar="NAME", help="parameter preset from data/ (default table1)")
    src.add_argument("--params", metavar="FILE.toml", help="parameters from a TOML file")
    for name, unit in (("J1", "N·m·s²"), ("J2", "N·m·s²"), ("k", "N·m/rad"), ("fc", "N·m"), ("fs", "N·m")):
        p.add_argument(f"--{name}", type=float, metavar="V", help=f"override {name} ({unit})")


def _add_clock_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--clock",
        choices=["auto", "lockstep", "wall"],
        help="pacing: lockstep (a virtual rig in lockstep only), wall (real rigs), "
        "auto (default: ask a pseudo-terminal's virtual rig, else wall)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="twomass", description="Rest-to-rest input design for a two-mass oscillator with friction"
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    _add_design(sub)
    _add_simulate(sub)
    _add_analyze(sub)
    _add_identify(sub)
    _add_rig_sim(sub)
    _add_sweep(sub)
    _add_rig_run(sub)
    return parser


def _add_design(sub) -> None:
    """``twomass design``: minimum-time designs (nominal, robust, minimax)."""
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
        "--robust-range",
        metavar="P=R[,P=R]",
        help="minimax over a range: k (and J1, J2) within +-R (e.g. k=0.3); the worst residual "
        "vibration of the sampled plants at tf is minimised",
    )
    d.add_argument(
        "--residual-bound",
        type=float,
        metavar="RAD",
        help="with --robust-range: the shortest move whose worst residual (spring deflection) is at most this",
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
        "--allow-reversal",
        action="store_true",
        help="let inertia 1 stick and slide backward: the mixed-integer LP (HiGHS), shortest move on the "
        "grid of --T, checked by the exact simulation (coarse grids: see twomass.reversal)",
    )
    d.add_argument(
        "--time-limit",
        type=float,
        metavar="S",
        help="with --allow-reversal: HiGHS' time limit, s (default 60)",
    )
    d.add_argument(
        "--coarse-factor",
        type=int,
        metavar="M",
        help="with --allow-reversal: first the MILP on the grid of M*T (half the time limit), its modes "
        "held M samples each as the fine MILP's first solution (reaches the 5 ms period; proves no more)",
    )
    d.add_argument(
        "--friction-range",
        type=float,
        metavar="DELTA",
        help="friction band: inertia 1 keeps sliding for every constant fc within +-DELTA (relative, "
        "e.g. 0.1) until the landing window (the last DELTA of the move), and u(1) breaks fs (1 + DELTA)",
    )
    d.add_argument(
        "--intersample-step",
        type=float,
        metavar="S",
        help="also keep omega1 >= the floor between samples, on a sub-grid of this spacing, s "
        "(default 2.5e-4; 0: at the samples only, as the paper)",
    )
    d.add_argument(
        "--objective",
        default="feasibility",
        choices=["feasibility", "fuel", "peak-spring", "smooth", "peak-torque"],
    )
    d.add_argument(
        "--exact",
        action="store_true",
        help="refine to the continuous minimum time tf* and its switch times (JSON: tf_exact, switch_times)",
    )
    d.add_argument("--backend", default="highs", choices=["highs", "cvxpy"], help="LP path (default highs)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.add_argument("--out", metavar="PROFILE.csv", help="write t,u as CSV")
    d.add_argument("--plot", metavar="FIGURE.png", help="write the profile and predicted response")


def _add_simulate(sub) -> None:
    """``twomass simulate``: exact simulation of a profile, or virtual runs."""
    s = sub.add_parser("simulate", help="exact stick-slip simulation of a profile (or 25 virtual runs)")
    s.add_argument(
        "--profile", required=True, metavar="PROFILE.csv", help="t,u CSV (from twomass design --out)"
    )
    _add_plant_options(s)
    s.add_argument("--theta", type=float, metavar="RAD", help="target angle, rad (default the preset's)")
    s.add_argument(
        "--settle", type=float, default=1.0, metavar="S", help="time simulated after the profile, s"
    )
    s.add_argument("--runs", type=int, metavar="N", help="virtual runs with friction scatter (the paper: 25)")
    s.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the virtual runs")
    s.add_argument("--out", metavar="DIR", help="write the virtual run set here")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--plot", metavar="FIGURE.png", help="write the response (or the runs)")


def _add_analyze(sub) -> None:
    """``twomass analyze``: run sets compared, the paper's figures."""
    a = sub.add_parser(
        "analyze", help="compare run sets (each against the first): table and the paper's figures"
    )
    a.add_argument(
        "sets", nargs="+", metavar="RUNSET", help="run set directories: NOMINAL ROBUST (or one, or more)"
    )
    a.add_argument(
        "--theta", type=float, metavar="RAD", help="target angle, rad (default from the run sets, else 1)"
    )
    a.add_argument("--figures", metavar="DIR", help="write the figures here")
    a.add_argument(
        "--include-incomplete",
        action="store_true",
        help="also use aborted, overrun or killed runs (default: complete runs only)",
    )
    a.add_argument("--json", action="store_true", help="print one JSON object")


def _add_identify(sub) -> None:
    """``twomass identify``: identification through a rig."""
    i = sub.add_parser("identify", help="identify J1, J2, k, fc, fs on a rig; write them as TOML")
    i.add_argument("--port", required=True, help="serial port of the rig (or of twomass rig-sim)")
    i.add_argument("--out", required=True, metavar="PARAMS.toml")
    i.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    i.add_argument("--time-factor", type=float, metavar="F", help="virtual rigs only: its clock factor")
    _add_clock_option(i)
    i.add_argument("--json", action="store_true", help="print one JSON object")


def _add_rig_sim(sub) -> None:
    """``twomass rig-sim``: the virtual rig on a pseudo-terminal."""
    v = sub.add_parser("rig-sim", help="serve a virtual MVP 2001 rig on a pseudo-terminal")
    _add_plant_options(v)
    v.add_argument("--config", metavar="RIG.toml", help="rig configuration (baud, node, commands)")
    v.add_argument(
        "--clock",
        default="lockstep",
        choices=["lockstep", "wall"],
        help="lockstep (default): one period of rig time per set-point, the same data under any load; "
        "wall: real time (times --time-factor), to rehearse a real rig's timing",
    )
    v.add_argument(
        "--period",
        type=float,
        metavar="S",
        help="lockstep: fix the period stepped per set-point, s (default: as the runner declares it); "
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
    v.add_argument("--port-file", metavar="PATH", help="also write the port path to this file")
    v.add_argument(
        "--duration", type=float, metavar="S", help="stop after S wall seconds (default: until killed)"
    )


def _add_sweep(sub) -> None:
    """``twomass sweep``: design maps on Dask."""
    w = sub.add_parser("sweep", help="certified minimum-time designs over a grid of inputs, on Dask")
    _add_plant_options(w)
    w.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="NAME=V1,V2,...",
        help="one axis of the grid (repeat): theta_f, umax, umin, T, J1, J2, k, fc, fs, eps, "
        "intersample_step, robust (names joined by +, empty for nominal), objective",
    )
    w.add_argument("--theta", type=float, metavar="RAD", help="target angle of every cell, rad")
    w.add_argument("--umax", type=float, metavar="NM", help="torque limit of every cell, N·m")
    w.add_argument("--T", type=float, metavar="S", help="sample time of every cell, s (default 5e-3)")
    w.add_argument("--robust", metavar="P,...", help="robust to these parameters in every cell")
    w.add_argument("--out", metavar="DIR", help="cells.jsonl and sweep.parquet here; finished cells are kept")
    w.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (default: a local cluster)")
    w.add_argument("--serial", action="store_true", help="no Dask: one cell after the other")
    w.add_argument("--json", action="store_true", help='print {"cells": [...]}')


def _add_rig_run(sub) -> None:
    """``twomass rig run``: a profile played N times on a rig."""
    r = sub.add_parser("rig", help="run experiments on a rig")
    rsub = r.add_subparsers(dest="rig_command", parser_class=_Parser)
    rr = rsub.add_parser("run", help="play a profile N times and store the run set")
    rr.add_argument("--port", required=True, help="serial port of the rig (or of twomass rig-sim)")
    rr.add_argument("--profile", required=True, metavar="PROFILE.csv")
    rr.add_argument("--repeat", type=int, default=25, metavar="N")
    rr.add_argument("--out", required=True, metavar="DIR", help="run set directory, e.g. data/runs/NOMINAL")
    rr.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    rr.add_argument("--time-factor", type=float, metavar="F", help="virtual rigs only: its clock factor")
    _add_clock_option(rr)
    rr.add_argument(
        "--max-late",
        type=float,
        metavar="PERIODS",
        help="wall clock: a sample later than this many periods ends the run (default 2)",
    )
    rr.add_argument("--pause", type=float, default=2.0, metavar="S", help="rest before each run, s")
    rr.add_argument("--settle", type=float, default=1.0, metavar="S", help="logging after the profile, s")
    _add_plant_options(rr)


def _analyze(args) -> int:
    import numpy as np

    from .runs import RunSetError, load
    from .stats import compare, per_run

    try:
        loaded = [load(p) for p in args.sets]
    except RunSetError as exc:
        raise BadInput(str(exc)) from None
    used = loaded if args.include_incomplete else [rs.only_complete() for rs in loaded]
    for full, rs in zip(loaded, used, strict=True):
        if not rs.runs:
            raise BadInput(
                f"run set {full.path}: no complete runs of {len(full.runs)} (--include-incomplete uses them)"
            )
    sets = [
        {
            "path": str(full.path),
            "runs_total": len(full.runs),
            "runs_complete": len(full.complete_runs),
            "runs_used": len(rs.runs),
        }
        for full, rs in zip(loaded, used, strict=True)
    ]
    first = used[0]
    theta_f = args.theta if args.theta is not None else float(first.meta.get("theta_f", 1.0))
    try:
        tables = [compare(first, other, theta_f) for other in used[1:]]
        summary = None
        if not tables:
            rows = per_run(first, theta_f)
            e1 = [r["error1_pct"] for r in rows]
            summary = {
                "error1_pct_min": min(e1),
                "error1_pct_max": max(e1),
                "theta2_p2p_median": float(np.median([r["theta2_p2p"] for r in rows])),
                "spring_p2p_median": float(np.median([r["spring_p2p"] for r in rows])),
            }
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    figures = _analysis_figures(args.figures, used, theta_f) if args.figures else []
    if args.json:
        out = {"sets": sets, "theta_f": theta_f, "figures": figures}
        if tables:  # the two-set contract: nominal, robust, runs, table
            out.update(
                nominal=str(first.path), robust=str(used[1].path), runs=[len(first.runs), len(used[1].runs)]
            )
            out["table"] = tables[0].to_json()
            out["comparisons"] = [
                {"against_first": str(rs.path), "table": t.to_json()}
                for rs, t in zip(used[1:], tables, strict=True)
            ]
        else:
            out["summary"] = summary
        print(json.dumps(out))
        return EXIT_OK
    for st in sets:
        print(f"{st['path']}: {st['runs_complete']}/{st['runs_total']} runs complete, {st['runs_used']} used")
    for rs, t in zip(used[1:], tables, strict=True):
        print(f"\n{first.name} ({len(first.runs)} runs) against {rs.name} ({len(rs.runs)} runs)\n")
        print(t.to_markdown())
    if summary:
        print(
            f"final error inertia 1 {summary['error1_pct_min']:+.1f} .. {summary['error1_pct_max']:+.1f} % of theta_f; "
            f"median residual spring torque p2p {summary['spring_p2p_median']:.3g} N·m"
        )
    if figures:
        print(f"\nfigures: {', '.join(figures)}")
    return EXIT_OK


def _analysis_figures(folder, sets, theta_f) -> list[str]:
    """The paper's figures for the first two sets; with more, one folder per set against the first."""
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    from .plots import paper_figures

    if len(sets) < 2:
        return []
    if len(sets) == 2:
        return [str(p) for p in paper_figures(sets[0], sets[1], folder, theta_f)]
    out = []
    for rs in sets[1:]:
        out += [str(p) for p in paper_figures(sets[0], rs, Path(folder) / rs.path.name, theta_f)]
    return out


def _identify(args) -> int:
    from .identify import identify
    from .rig.interface import RigError
    from .rig.mvp import MvpRig
    from .rig.runner import RunRefused, safe_stop, signals_raise_once

    cfg = _rig_config(args)
    _check_writable(args.out)  # before two minutes of experiments, not after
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


def _check_writable(path) -> None:
    """BadInput unless ``path`` can be written (its folder exists and takes files)."""
    import os
    from pathlib import Path

    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise BadInput(f"--out {path} is a directory; give a file name")
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise BadInput(f"--out {path}: cannot write into {folder}")


def _rig_config(args):
    from .rig.config import RigConfig

    try:
        cfg = RigConfig.from_toml(args.config) if args.config else RigConfig()
        if args.time_factor is not None:
            cfg = cfg.replace(time_factor=args.time_factor)
        if getattr(args, "clock", None) is not None and args.command != "rig-sim":
            cfg = cfg.replace(clock=args.clock)
        if getattr(args, "max_late", None) is not None:
            cfg = cfg.replace(max_late_periods=args.max_late)
        return cfg
    except (ValueError, TypeError) as exc:
        raise BadInput(str(exc)) from None


def _rig_sim(args) -> int:
    import signal
    import time

    from .rig.virtual_rig import Faults, VirtualRig

    params, _ = _params(args)
    cfg = _rig_config(args)
    try:
        faults = Faults.parse(args.fault)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    from .experiments import Variation

    variation = Variation.none() if args.no_variation else Variation()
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
    print(rig.port, flush=True)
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


def _rig_run(args) -> int:
    from .rig.interface import RigError
    from .rig.mvp import MvpRig
    from .rig.runner import RunRefused, check_profile, run_experiment, safe_stop, signals_raise_once
    from .runs import RunSetError

    params, _ = _params(args)
    cfg = _rig_config(args)
    u, T = _read_profile(args.profile)
    limits.check_count("--repeat", args.repeat)
    limits.check_wait("--pause", args.pause)
    limits.check_wait("--settle", args.settle)
    try:
        check_profile(u, cfg)  # before the port is even opened
    except RunRefused as exc:
        raise BadInput(f"refused: {exc}") from None

    from .progress import run_bar

    progress = run_bar(args.repeat, desc="rig run", notebook=False, file=sys.stderr)

    with signals_raise_once():
        try:
            rig = MvpRig(args.port, cfg)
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
                params=params.as_dict(),
                progress=progress,
                extra_meta={"port": args.port, "profile_file": str(args.profile)},
            )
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
                f"samples so far saved in {args.out}, marked incomplete",
                file=sys.stderr,
            )
            return EXIT_INFEASIBLE
        finally:
            rig.close()
    print(f"{len(rs.complete_runs)} runs in {rs.path}")
    return EXIT_OK


def _sweep(args) -> int:
    from .sweep import parse_grid, sweep

    params, defaults = _params(args)
    try:
        axes = parse_grid(args.grid)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    base = {"T": args.T if args.T is not None else defaults.get("hardware_period", 5e-3)}
    if args.theta is not None:
        base["theta_f"] = args.theta
    if args.umax is not None:
        base["umax"] = args.umax
    if args.robust:
        base["robust"] = "+".join(r.strip() for r in args.robust.split(","))
    cells = 1
    for values in axes.values():
        cells *= len(values)
    limits.check_count("grid cells", cells, 1_000_000)
    try:
        result = sweep(
            axes,
            params=params,
            base=base,
            out=args.out,
            scheduler=args.scheduler,
            serial=args.serial,
            progress=not args.json,
        )
    except KeyboardInterrupt:
        print(
            f"twomass sweep: interrupted; finished cells are in {args.out or '(no --out: not kept)'}",
            file=sys.stderr,
        )
        return EXIT_INFEASIBLE
    frame = result.frame
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(frame.drop(columns=["reason"]).to_string(index=False))
    feasible = int(frame["feasible"].sum())
    print(
        f"twomass sweep: {len(frame)} cells, {feasible} with a design, {result.computed} computed now"
        + (f"; stored in {result.path}" if result.path else ""),
        file=sys.stderr,
    )
    return EXIT_OK


def _design_minimax(args, problem, defaults) -> int:
    """``design --robust-range``: the multi-model minimax design (fixed T)."""
    from .minimax import min_time_minimax, parse_range
    from .search import exact_stops

    ranges = parse_range(args.robust_range)
    if args.N is not None:
        raise BadInput("--robust-range searches the number of samples: give --T, not --N")
    if args.residual_bound is not None and not (args.residual_bound > 0):
        raise BadInput(f"--residual-bound must be a positive deflection (rad), got {args.residual_bound!r}")
    T = args.T if args.T is not None else defaults.get("T", 1e-3)
    res = min_time_minimax(problem.replace(robust=()), T, ranges, args.residual_bound)
    stops, w_min = (None, None)
    if res.feasible:
        w_min, stops = exact_stops(problem, T, res.u)
    out = {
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
        "u": None if res.u is None else [float(v) for v in res.u],
    }
    return _emit(
        args,
        res,
        out,
        lambda: (
            f"minimax design over {', '.join(f'{k} +-{100 * r:g} %' for k, r in ranges.items())}: tf = {res.tf:.6g} s "
            f"(N = {res.N}, T = {T:g} s), worst residual deflection {res.beta:.3g} rad over {len(res.models)} plants, "
            f"{res.lp_solves} LPs, {res.seconds:.3g} s; exact stick-slip check: {stops} stops"
        ),
    )


def _emit(args, res, payload: dict, line) -> int:
    """Print a design of another kind (JSON or one line), write its profile, return the exit code."""
    if args.json:
        print(json.dumps(payload))
    elif res.feasible:
        print(line())
    if not res.feasible:
        print(f"twomass design: no design: {res.status}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        from .search import save_profile

        save_profile(args.out, res.u, res.T)
    return EXIT_OK


def _read_profile(path):
    """Profile CSV -> (u, T); BadInput on anything unusable."""
    import numpy as np
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise BadInput(f"profile file not found: {path}") from None
    except Exception as exc:
        raise BadInput(f"profile {path} is not a readable CSV: {exc}") from None
    if not {"t", "u"} <= set(df.columns):
        raise BadInput(f"profile {path} needs columns t,u; has {','.join(map(str, df.columns))}")
    if len(df) > limits.MAX_SIMULATED_SAMPLES:
        raise BadInput(f"profile {path}: {len(df)} rows; limit {limits.MAX_SIMULATED_SAMPLES}")
    try:
        t, u = df["t"].to_numpy(dtype=float), df["u"].to_numpy(dtype=float)
    except (TypeError, ValueError):
        bad = next(
            i
            for i, v in enumerate(
                pd.to_numeric(df["t"], errors="coerce").isna()
                | pd.to_numeric(df["u"], errors="coerce").isna()
            )
            if v
        )
        raise BadInput(
            f"profile {path}: row {bad + 2} is not a pair of numbers: {df.iloc[bad].tolist()}"
        ) from None
    if len(u) < 2 or not np.all(np.isfinite(u)) or not np.all(np.isfinite(t)):
        raise BadInput(f"profile {path} needs at least two finite samples")
    dt = np.diff(t)
    T = float(dt.mean())
    if T <= 0 or np.abs(dt - T).max() > 1e-6 * T:
        raise BadInput(f"profile {path}: t must be uniformly spaced and increasing")
    return u, T


def _simulate(args) -> int:
    from pathlib import Path

    from .experiments import virtual_experiments

    params, defaults = _params(args)
    u, T = _read_profile(args.profile)
    theta_f = args.theta if args.theta is not None else defaults.get("theta_f", 1.0)
    limits.check_wait("--settle", args.settle, limits.MAX_WAIT)
    limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    tf = len(u) * T
    limits.check_samples("--settle", args.settle, (tf + args.settle) / T)
    if args.runs is not None:
        limits.check_count("--runs", args.runs)
        limits.check_samples("--runs", args.runs, args.runs * (tf + args.settle) / T, per="command")
        import tempfile

        from .experiments import Variation
        from .stats import per_run

        with tempfile.TemporaryDirectory(prefix="twomass-simulate-") as scratch:  # removed on every exit
            rs = virtual_experiments(
                params,
                u,
                T,
                runs=args.runs,
                seed=args.seed,
                theta_f=theta_f,
                out=args.out if args.out else Path(scratch) / "runs",
                variation=Variation(settle=args.settle),
            )
            return _report_virtual_runs(args, rs, per_run(rs, theta_f), T, tf, theta_f)
    return _report_simulation(args, params, u, T, tf, theta_f)


def _report_virtual_runs(args, rs, per, T, tf, theta_f) -> int:
    """Print (or JSON) the virtual runs' summary; plot them if asked (before a scratch set goes)."""
    import numpy as np

    e1 = [r["error1"] for r in per]
    e2 = [r["error2"] for r in per]
    out = {
        "T": T,
        "tf": tf,
        "theta_f": theta_f,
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
    if args.json:
        print(json.dumps(out))
    else:
        sm = out["summary"]
        print(
            f"{args.runs} virtual runs -> {rs.path if args.out else '(not kept: no --out)'}: theta1 error {sm['error1_min']:+.4f}..{sm['error1_max']:+.4f} rad, "
            f"theta2 error {sm['error2_min']:+.4f}..{sm['error2_max']:+.4f} rad, median residual "
            f"theta2 p2p {sm['theta2_p2p_median']:.4g} rad; inertia 1 reversed in {sm['reversed_runs_true']} runs "
            f"({sm['reversed_runs']} by more than two encoder counts)"
        )
    if args.plot:
        _plot_runs(rs, args.plot)
    return EXIT_OK


def _report_simulation(args, params, u, T, tf, theta_f) -> int:
    """One exact simulation of the profile on the plant: final errors, vibration, events."""
    import pandas as pd

    from .runs import Run, measure
    from .simulate import simulate

    tr = simulate(params, u, T, t_end=tf + args.settle)
    smp = tr.resample(T)
    run = Run(0, pd.DataFrame({"t": smp.t, "theta1": smp.x[:, 0], "theta2": smp.x[:, 1], "u": smp.u}), {})
    m = measure(run, theta_f, tf, params.k, counts_per_rev=0)
    out = {
        "T": T,
        "tf": tf,
        "t_end": tr.t_end,
        "theta_f": theta_f,
        "final_error": {"theta1": float(tr.x[-1, 0] - theta_f), "theta2": m["error2"]},
        "residual_vibration": {"theta2_p2p": m["theta2_p2p"], "spring_p2p": m["spring_p2p"]},
        "reversed": tr.reversed(),
        "events": [{"t": e.t, "kind": e.kind} for e in tr.events],
    }
    if args.json:
        print(json.dumps(out))
    else:
        stops = [e.t for e in tr.events if e.kind == "stick"]
        print(
            f"final error theta1 {out['final_error']['theta1']:+.5f} rad, theta2 {out['final_error']['theta2']:+.5f} rad; "
            f"residual theta2 p2p {m['theta2_p2p']:.4g} rad, spring p2p {m['spring_p2p']:.4g} N·m; "
            f"{len(tr.events)} events, sticks at {', '.join(f'{t:.4f}' for t in stops) or 'never'} s"
            f"{'; inertia 1 reversed' if out['reversed'] else ''}"
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from .plots import savefig

        savefig(tr.plot(), args.plot)
    return EXIT_OK


def _plot_runs(rs, path):
    import matplotlib

    matplotlib.use("Agg")
    from .plots import plot_runs

    plot_runs(rs, path=path, title=f"{len(rs.runs)} virtual runs")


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


def _exact_line(exact) -> str:
    """One line on a continuous minimum-time refinement."""
    switches = ", ".join(f"{t:.6g}" for t in exact.switch_times)
    state = "converged" if exact.converged else f"NOT converged (residual {exact.residual:.2g})"
    return (
        f"continuous minimum time tf* = {exact.tf:.8g} s ({state}, {exact.seconds:.3g} s); "
        f"switch times [{switches}] s; {exact.certificate}; exact stick-slip check: final error "
        f"{exact.final_error:.2g}, {exact.stops} stops before tf*"
    )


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
            **({"eps": args.min_velocity} if args.min_velocity is not None else {}),
            **({"intersample_step": args.intersample_step} if args.intersample_step is not None else {}),
            **({"friction_range": args.friction_range} if args.friction_range is not None else {}),
        )
        if args.allow_reversal:
            return _design_reversal(args, problem, defaults)
        if args.time_limit is not None:
            raise BadInput("--time-limit goes with --allow-reversal")
        if args.coarse_factor is not None:
            raise BadInput("--coarse-factor goes with --allow-reversal")
        if args.friction_range and (args.exact or args.robust_range):
            other = "--exact" if args.exact else "--robust-range"
            raise BadInput(f"--friction-range does not combine with {other} (its LP has no friction band)")
        if args.exact and args.objective != "feasibility":
            raise BadInput(
                f"--exact refines the canonical profile: objective must be feasibility, got {args.objective!r}"
            )
        if args.exact and args.robust_range:
            raise BadInput("--exact does not refine minimax designs (--robust-range)")
        if args.robust_range:
            return _design_minimax(args, problem, defaults)
        if args.residual_bound is not None:
            raise BadInput("--residual-bound goes with --robust-range")
        if args.N is not None:
            design = min_time(problem, N=args.N, backend=args.backend, tf_max=args.tf_max)
        else:
            T = args.T if args.T is not None else defaults.get("T", 1e-3)
            design = min_time(problem, T=T, backend=args.backend, tf_max=args.tf_max)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    exact = None
    if args.exact and design.feasible:
        from .exact import refine

        exact = refine(design)
    if args.json:
        out = design.to_json()
        if args.exact:
            # tf_exact only when refined, converged and certified; the details either way
            good = exact is not None and exact.converged and exact.certificate.startswith("LP infeasible")
            out.update(exact.to_json() if exact is not None else {})
            out["tf_exact"] = exact.tf if good else None
            if exact is not None and not good:
                out["switch_times"] = None
        print(json.dumps(out))
    elif design.feasible:
        kind = f"robust to {', '.join(robust)}" if robust else "nominal"
        print(
            f"{kind} design: tf = {design.tf:.6g} s  (N = {design.N}, T = {design.T:.6g} s), "
            f"{design.pulses} saturated pulses, {len(design.structure.creeps)} creep segments, peak "
            f"{design.peak_torque:.6g} N·m; {design.lp_solves} LP solves ({design.lp_rounds} rounds) in {design.seconds:.3g} s; "
            f"rigid-body bound {design.lower_bound_tf:.6g} s; worst re-check violation {design.max_violation:.2g}; "
            f"N-1 infeasible by {design.certificate}; exact stick-slip check: {design.stops} stops, "
            f"smallest omega1 {design.omega1_min:.3g} rad/s"
        )
        if exact is not None:
            print(_exact_line(exact))
        if design.band is not None:
            print(
                f"friction band +-{problem.friction_range:g}: {max(c['stops'] for c in design.band)} stops before "
                f"the landing window at its corners (exact simulation); final error at its edge "
                f"+-{design.friction_error_bound:.4g} rad whatever the input"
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


def _design_reversal(args, problem, defaults) -> int:
    """``design --allow-reversal``: the mixed-integer LP, arrival minimised (fixed T)."""
    from .reversal import min_time_reversal

    for flag, given in (
        ("--robust", bool(problem.robust)),
        ("--exact", args.exact),
        ("--robust-range", bool(args.robust_range)),
        ("--friction-range", bool(problem.friction_range)),
        ("--N", args.N is not None),
    ):
        if given:
            raise BadInput(f"--allow-reversal does not combine with {flag}")
    if problem.objective != "feasibility":
        raise BadInput(f"--allow-reversal minimises time only: objective must be feasibility, got {problem.objective!r}")
    limit = 60.0 if args.time_limit is None else args.time_limit
    if not (limit > 0 and math.isfinite(limit)):
        raise BadInput(f"--time-limit must be a positive number of seconds, got {limit!r}")
    if args.coarse_factor is not None and not args.coarse_factor >= 2:
        raise BadInput(f"--coarse-factor must be an integer of at least 2, got {args.coarse_factor!r}")
    T = args.T if args.T is not None else defaults.get("T", 1e-3)
    try:
        res = min_time_reversal(problem, T, time_limit=limit, coarse=args.coarse_factor)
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

    return _emit(args, res, res.to_json(), line)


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
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "analyze":
            return _analyze(args)
        if args.command == "identify":
            return _identify(args)
        if args.command == "rig-sim":
            return _rig_sim(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "rig" and args.rig_command == "run":
            return _rig_run(args)
        parser.print_help()
        return EXIT_BAD_INPUT
    except BadInput as exc:
        print(f"twomass: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"twomass: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as exc:  # RunSetError and the like: refused before any work, nothing written
        print(f"twomass: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        # a second Ctrl-C held back during a safe stop lands once it is done: the stop has
        # already happened and been reported, so end as an abort, not with a traceback
        print("twomass: interrupted", file=sys.stderr)
        return EXIT_INFEASIBLE
    finally:
        _quiet_exit_after_hardware(argv)


def _quiet_exit_after_hardware(argv) -> None:
    """After a command that drove the motor, ignore Ctrl-C while the process exits.

    The stop is done and reported by then; a late second Ctrl-C must not turn the
    exit into a traceback or a kill by signal. (Only for the rig commands, which run
    as their own process: the ``twomass`` command.)
    """
    import signal
    import threading

    words = sys.argv[1:] if argv is None else list(argv)
    if threading.current_thread() is threading.main_thread() and words[:1] in (["rig"], ["identify"]):
        signal.signal(signal.SIGINT, signal.SIG_IGN)


if __name__ == "__main__":
    sys.exit(main())
