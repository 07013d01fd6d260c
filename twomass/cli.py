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

from twomass.core import limits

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
    src.add_argument(
        "--preset",
        metavar="NAME",
        help="parameter preset shipped with the package (design, rig-sim, sweep: default table1; "
        "simulate, rig run: the profile's intent file)",
    )
    src.add_argument("--params", metavar="FILE.toml", help="parameters from a TOML file")
    for name, unit in (("J1", "N·m·s²"), ("J2", "N·m·s²"), ("k", "N·m/rad"), ("fc", "N·m"), ("fs", "N·m")):
        p.add_argument(f"--{name}", type=float, metavar="V", help=f"override {name} ({unit})")


def _add_plant_error_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--plant-error",
        metavar="P=R[,P=R]",
        help="the true plant differs from the design model: k, J1, J2 times 1+R in every run "
        "(e.g. k=-0.1: a spring 10 %% softer than designed for)",
    )
    p.add_argument(
        "--plant-spread",
        metavar="P=R[,P=R]",
        help="run-to-run scatter of the true k, J1, J2: relative standard deviation R (e.g. k=0.03)",
    )


def _plant_errors(args) -> dict:
    """``--plant-error``/``--plant-spread`` as :class:`twomass.plant.experiments.Variation` fields."""
    out = {}
    for option, suffix in (("--plant-error", "offset"), ("--plant-spread", "spread")):
        text = getattr(args, option[2:].replace("-", "_"), None)
        if text is None:
            continue
        seen = set()
        for item in text.split(","):
            name, eq, value = item.strip().partition("=")
            if not eq or name not in ("k", "J1", "J2") or name in seen:
                why = "repeated" if name in seen else "not P=R with P one of k, J1, J2"
                raise BadInput(f"{option}: {item.strip()!r} is {why} (e.g. {option} k=-0.1,J2=0.05)")
            seen.add(name)
            try:
                out[f"{name}_{suffix}"] = float(value)
            except ValueError:
                raise BadInput(f"{option}: {name} must be a number, got {value!r}") from None
    return out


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
    _add_loop(sub)
    return parser


def _add_loop(sub) -> None:
    """``twomass loop``: design, runs, identify, redesign, runs (:func:`twomass.identification.loop.run_loop`)."""
    lp = sub.add_parser(
        "loop", help="close the loop: design, run, learn the plant from the runs, design for it, run again"
    )
    _add_plant_options(lp)
    rig = lp.add_mutually_exclusive_group(required=True)
    rig.add_argument("--port", help="serial port of a real rig")
    rig.add_argument(
        "--virtual",
        metavar="TRUE.toml",
        help="a virtual rig (lockstep) whose true plant is this file, hidden from the loop",
    )
    lp.add_argument(
        "--theta", type=float, metavar="RAD", help="target angle, rad (default: [design] theta_f)"
    )
    lp.add_argument("--umax", type=float, metavar="NM", help="torque limit, N·m (default: [design] umax)")
    lp.add_argument(
        "--T", type=float, metavar="S", help="the rig's period, s (default: [design] hardware_period)"
    )
    lp.add_argument(
        "--rounds", type=int, required=True, metavar="R", help="rounds (2: design, learn, redesign)"
    )
    lp.add_argument("--repeat", type=int, required=True, metavar="N", help="runs per design and per ramp set")
    lp.add_argument(
        "--out", required=True, metavar="DIR", help="a new folder for every round's sets and fits"
    )
    lp.add_argument("--seed", type=int, default=0, help="--virtual: seed of its friction draws (default 0)")
    lp.add_argument(
        "--pause", type=float, default=0.5, metavar="S", help="rest before each run, s (default 0.5)"
    )
    lp.add_argument("--config", metavar="RIG.toml", help="rig configuration")
    lp.add_argument("--json", action="store_true", help="print one JSON object")


def _add_design(sub) -> None:
    """``twomass design``: minimum-time designs (nominal, robust, minimax)."""
    d = sub.add_parser("design", help="minimum-time design (nominal or robust)")
    _add_plant_options(d)
    d.add_argument(
        "--theta",
        type=float,
        metavar="RAD",
        help="target angle, rad (default: the plant file's [design] theta_f)",
    )
    d.add_argument(
        "--umax", type=float, metavar="NM", help="torque limit, N·m (default: the plant file's [design] umax)"
    )
    d.add_argument(
        "--umin", type=float, metavar="NM", help="lowest torque, N·m (default: [design] umin, else 0)"
    )
    h = d.add_mutually_exclusive_group()
    h.add_argument(
        "--T", type=float, metavar="S", help="fixed sample time, s: search N (default: [design] T)"
    )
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
    d.add_argument(
        "--friction-range",
        type=float,
        metavar="DELTA",
        help="friction band: inertia 1 keeps sliding for every constant fc within +-DELTA (relative, "
        "e.g. 0.1) until the landing window (the last DELTA of the move), and u(1) breaks fs (1 + DELTA)",
    )
    d.add_argument(
        "--for-spread",
        action="store_true",
        help="with --params of a plant learned by identify --from-runs: the pooled plant as nominal, the "
        "minimax range sized from its run-to-run spread of k, J1, J2, else the friction band from its "
        "fc/fs spread (the JSON key for_spread says which and why)",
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
    s.add_argument(
        "--theta",
        type=float,
        metavar="RAD",
        help="target angle, rad (default: the profile's intent file, PROFILE.json, else the plant file's [design])",
    )
    s.add_argument(
        "--settle", type=float, default=1.0, metavar="S", help="time simulated after the profile, s"
    )
    s.add_argument("--runs", type=int, metavar="N", help="virtual runs with friction scatter (the paper: 25)")
    s.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the virtual runs")
    s.add_argument("--out", metavar="DIR", help="write the virtual run set here")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--plot", metavar="FIGURE.png", help="write the response (or the runs)")
    _add_plant_error_options(s)


def _add_analyze(sub) -> None:
    """``twomass analyze``: run sets compared, the paper's figures."""
    a = sub.add_parser(
        "analyze", help="compare run sets (each against the first): table and the paper's figures"
    )
    a.add_argument(
        "sets", nargs="+", metavar="RUNSET", help="run set directories: NOMINAL ROBUST (or one, or more)"
    )
    a.add_argument(
        "--theta",
        type=float,
        metavar="RAD",
        help="target angle, rad (default: the run sets' record of intent; sets that disagree are refused)",
    )
    a.add_argument("--figures", metavar="DIR", help="write the figures here")
    a.add_argument(
        "--include-incomplete",
        action="store_true",
        help="also use aborted, overrun or killed runs (default: complete runs only)",
    )
    a.add_argument(
        "--allow-mismatch",
        action="store_true",
        help="compare sets whose records of intent differ in Umax, T or plant (theta_f must agree or be given)",
    )
    a.add_argument("--json", action="store_true", help="print one JSON object")


def _add_identify(sub) -> None:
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
    i.add_argument("--out", required=True, metavar="PARAMS.toml")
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
    _add_plant_error_options(v)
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
    w.add_argument(
        "--theta", type=float, metavar="RAD", help="target angle of every cell, rad (default: [design])"
    )
    w.add_argument(
        "--umax", type=float, metavar="NM", help="torque limit of every cell, N·m (default: [design])"
    )
    w.add_argument(
        "--T",
        type=float,
        metavar="S",
        help="sample time of every cell, s (default: the plant's [design] hardware_period, else T)",
    )
    w.add_argument("--robust", metavar="P,...", help="robust to these parameters in every cell")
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
    rr.add_argument(
        "--theta",
        type=float,
        metavar="RAD",
        help="target angle of the profile, rad (default: from its intent file, PROFILE.json; must agree with it)",
    )
    _add_plant_options(rr)


def _analyze(args) -> int:
    import numpy as np

    from twomass.analysis.stats import compare, per_run
    from twomass.storage.runs import RunSetError, load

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
    theta_f = _analysis_target(args, used)
    resolution = [rs.resolution for rs in used]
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
    for st, rs in zip(sets, used, strict=True):
        st.update(
            theta_f=theta_f,
            counts_per_rev=rs.counts_per_rev,
            resolution_rad=rs.resolution,
            plant_source=rs.meta.get("plant_source"),
            kind=(rs.intent or {}).get("kind"),
        )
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
        print(json.dumps(_undefined_as_null(out), allow_nan=False))
        return EXIT_OK
    for st in sets:
        res = st["resolution_rad"]
        print(
            f"{st['path']}: {st['runs_complete']}/{st['runs_total']} runs complete, {st['runs_used']} used; "
            f"{st['kind'] or 'design kind not recorded'}; encoder resolution "
            + (f"{res:.3g} rad ({st['counts_per_rev']} counts/rev)" if res else "not recorded")
        )
    res = min((r for r in resolution if r), default=None)
    print(
        f"theta_f {theta_f:g} rad"
        + (
            f"; errors below one encoder count ({res:.3g} rad = {100 * res / abs(theta_f):.3g} % of theta_f) "
            "are not resolved"
            if res
            else ""
        )
    )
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


def _analysis_target(args, sets) -> float:
    """theta_f of the analysis, rad: ``--theta``, else the sets' own, which must agree (with their intents)."""
    from twomass.design.intent import disagreements
    from twomass.storage.runs import RunSetError

    if args.theta is not None:
        return _check_theta(args.theta)
    try:
        targets = [rs.theta_f for rs in sets]
    except RunSetError as exc:
        raise BadInput(str(exc)) from None
    first = sets[0]
    for rs, theta in zip(sets[1:], targets[1:], strict=True):
        if theta != targets[0]:
            raise BadInput(
                f"run sets {first.path} and {rs.path} were designed for different moves: theta_f "
                f"{targets[0]:g} vs {theta:g} rad (--theta RAD analyses both against one target)"
            )
        if first.intent is not None and rs.intent is not None and not args.allow_mismatch:
            differ = disagreements(first.intent, rs.intent, ("umax", "umin", "T", "params"))
            if differ:
                raise BadInput(
                    f"run sets {first.path} and {rs.path} were designed for different problems: "
                    f"{'; '.join(differ)} (--allow-mismatch compares them all the same)"
                )
    return targets[0]


def _analysis_figures(folder, sets, theta_f) -> list[str]:
    """The paper's figures for the first two sets; with more, one folder per set against the first."""
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    from twomass.analysis.plots import paper_figures

    if len(sets) < 2:
        return []
    if len(sets) == 2:
        return [str(p) for p in paper_figures(sets[0], sets[1], folder, theta_f)]
    out = []
    for rs in sets[1:]:
        out += [str(p) for p in paper_figures(sets[0], rs, Path(folder) / rs.path.name, theta_f)]
    return out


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
    _check_writable(args.out)
    start = Parameters.from_toml(args.start) if args.start else None
    sets = [runstore.load(p) for p in args.from_runs]
    try:
        res = learn(sets, start=start, skip_incomplete=args.skip_incomplete)
    except FitError as exc:
        print(f"twomass identify: {exc}; nothing written", file=sys.stderr)
        return EXIT_INFEASIBLE
    runstore.write_text_atomically(args.out, res.to_toml())
    for f in res.left_out:
        print(f"twomass identify: left out {f.label}: {f.why_left_out}", file=sys.stderr)
    if not res.fs_identified:
        print(
            f"twomass identify: fs not excited by these runs (no slow break-away); written as its bound "
            f"{res.fs_bound[1]:.4g} N·m (at least {res.fs_bound[0]:.4g}); add a break-away ramp set to identify it",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(_undefined_as_null({**res.to_dict(), "out": args.out}), allow_nan=False))
    else:
        print(res.table())
        print(
            f"{len(res.kept)} runs fitted in {res.seconds:.1f} s, rms residual {res.rms_counts:.3g} counts; written to {args.out}"
        )
    return EXIT_OK


def _loop(args) -> int:
    """``twomass loop``: the rounds of :func:`twomass.identification.loop.run_loop` and their table."""
    from pathlib import Path

    from twomass.identification.loop import run_loop
    from twomass.identification.runfit import FitError
    from twomass.plant.model import Parameters
    from twomass.rig import open_rig
    from twomass.rig.config import RigConfig

    start, defaults, source = _params(args)
    args.plant_source = source
    theta_f = _given(args, "--theta", "theta", defaults, "theta_f", source, "RAD")
    umax = _given(args, "--umax", "umax", defaults, "umax", source, "NM")
    if args.T is None and "hardware_period" in defaults:
        args.T = defaults["hardware_period"]
    T = _given(args, "--T", "T", defaults, "T", source, "S")
    for name, v in (("--rounds", args.rounds), ("--repeat", args.repeat)):
        limits.check_count(name, v, 100)
    limits.check_wait("--pause", args.pause)
    if Path(args.out).exists():
        raise BadInput(
            f"--out {args.out} exists: every loop writes a new folder (runs are never overwritten)"
        )
    truth = Parameters.from_toml(args.virtual) if args.virtual else None
    config = RigConfig.from_toml(args.config) if args.config else None
    session = open_rig(args.port, truth if truth is not None else start, seed=args.seed, config=config)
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
        )
    except (FitError, RuntimeError) as exc:
        print(f"twomass loop: {exc}; the rounds so far are in {args.out}", file=sys.stderr)
        return EXIT_INFEASIBLE
    finally:
        session.close()
    if args.json:
        print(json.dumps(_undefined_as_null({**res.to_dict(), "out": args.out}), allow_nan=False))
    else:
        print(res.table())
        print(f"every round's run sets, fits (plant.toml) and designs are in {args.out}")
    return EXIT_OK


def _identify(args) -> int:
    if args.from_runs:
        return _identify_from_runs(args)
    for name in ("start",):
        if getattr(args, name) is not None:
            raise BadInput(f"--{name} applies to --from-runs only")
    if args.skip_incomplete:
        raise BadInput("--skip-incomplete applies to --from-runs only")
    from twomass.identification.identify import identify
    from twomass.rig.interface import RigError
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import RunRefused, safe_stop, signals_raise_once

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


def _rig_config(args, plant_umax: float | None = None):
    """The rig configuration: ``--config`` and the options; ``torque_limit`` from ``plant_umax``
    (N·m, the design's Umax) unless the file sets it."""
    from twomass.plant.model import read_toml
    from twomass.rig.config import RigConfig

    try:
        cfg = RigConfig.from_toml(args.config) if args.config else RigConfig()
        if plant_umax is not None and not (
            args.config and "torque_limit" in read_toml(args.config, "rig config")
        ):
            cfg = cfg.replace(torque_limit=plant_umax)
        if args.time_factor is not None:
            clock = getattr(args, "clock", None) or cfg.clock
            if args.command == "rig-sim" and clock == "lockstep":
                raise BadInput(
                    "--time-factor goes with --clock wall: a lockstep rig has no wall clock to speed up"
                )
            if args.command != "rig-sim" and clock == "lockstep":
                raise BadInput("--time-factor goes with a wall-clock rig, not --clock lockstep")
            cfg = cfg.replace(time_factor=args.time_factor)
        if getattr(args, "clock", None) is not None and args.command != "rig-sim":
            cfg = cfg.replace(clock=args.clock)
        if getattr(args, "max_late", None) is not None:
            cfg = cfg.replace(max_late_periods=args.max_late)
        return cfg
    except (ValueError, TypeError) as exc:
        raise BadInput(str(exc)) from None


#: Longest a virtual rig may be asked to serve (rig-sim --duration), s.
MAX_RIG_SIM_DURATION = 30 * 86400.0


def _rig_sim(args) -> int:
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
    params, design, _ = _params(args)
    cfg = _rig_config(args, plant_umax=design.get("umax"))  # the drive's limit: the plant's Umax
    try:
        faults = Faults.parse(args.fault)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    import dataclasses

    from twomass.plant.experiments import Variation

    variation = Variation.none() if args.no_variation else Variation()
    try:
        variation = dataclasses.replace(variation, **_plant_errors(args))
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
    from twomass.rig.interface import RigError
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import RunRefused, check_profile, run_experiment, safe_stop, signals_raise_once
    from twomass.storage.runs import RunSetError

    u, T, intent = _read_profile_intent(args.profile)
    cfg = _rig_config(args, plant_umax=intent.umax if intent is not None else None)
    limits.check_count("--repeat", args.repeat)
    limits.check_wait("--pause", args.pause)
    limits.check_wait("--settle", args.settle)
    params, theta_f, source = _plant_and_target(args, intent, "rig run")
    recorded = _intent_for_runs(intent, theta_f)
    try:
        check_profile(u, cfg)  # before the port is even opened
    except RunRefused as exc:
        raise BadInput(f"refused: {exc}") from None

    from twomass.core.progress import run_bar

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
                extra_meta={
                    "port": args.port,
                    "profile_file": str(args.profile),
                    "theta_f": theta_f,
                    "plant_source": source,
                    **({"intent": recorded} if recorded is not None else {}),
                },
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
    print(f"{len(rs.complete_runs)} runs in {rs.path} (theta_f {theta_f:g} rad, plant {source})")
    return EXIT_OK


def _sweep(args) -> int:
    from twomass.scale.sweep import parse_grid, sweep

    params, defaults, source = _params(args)
    try:
        axes = parse_grid(args.grid)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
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
        base["robust"] = "+".join(_robust_names(args.robust))
    cells = 1
    for values in axes.values():
        cells *= len(values)
    limits.check_count("grid cells", cells, 1_000_000)
    if not (math.isfinite(args.connect_timeout) and 0 < args.connect_timeout <= 600):
        raise BadInput(f"--connect-timeout must be 0 .. 600 s, got {args.connect_timeout!r}")
    if args.connect_timeout != 30.0 and not args.scheduler:
        raise BadInput("--connect-timeout goes with --scheduler")
    try:
        result = sweep(
            axes,
            params=params,
            base=base,
            out=args.out,
            scheduler=args.scheduler,
            serial=args.serial,
            progress=not args.json,
            connect_timeout=args.connect_timeout,
        )
    except ConnectionError as exc:
        print(f"twomass sweep: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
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


def _design_minimax(args, problem) -> int:
    """``design --robust-range``: the multi-model minimax design (fixed T)."""
    from twomass.design.minimax import min_time_minimax, parse_range
    from twomass.design.search import exact_stops

    ranges = parse_range(args.robust_range)
    if args.N is not None:
        raise BadInput("--robust-range searches the number of samples: give --T, not --N")
    if args.residual_bound is not None and not (args.residual_bound > 0):
        raise BadInput(f"--residual-bound must be a positive deflection (rad), got {args.residual_bound!r}")
    T = args.T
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
        problem,
        "minimax over " + ", ".join(f"{k} +-{100 * r:g} %" for k, r in ranges.items()),
    )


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
        ("--allow-reversal", args.allow_reversal or None),
        ("--exact", args.exact or None),
    ):
        if value is not None:
            raise BadInput(f"--for-spread does not combine with {opt}")
    try:
        note = spread_ranges(args.params)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if note["applied"] == "robust_range":
        args.robust_range = ",".join(f"{k}={r:g}" for k, r in note["robust_range"].items())
    elif note["friction_range"] > 0:
        args.friction_range = note["friction_range"]
    if not args.json:
        print(f"for the spread of {args.params}: {note['why']['applied']}")
    return note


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


def _first_non_finite(value, where: str = ""):
    """The key path of the first NaN or infinity in a result (dicts and lists), or None."""
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list | tuple):
        items = ((f"[{i}]", v) for i, v in enumerate(value))
    else:
        return where if isinstance(value, float) and not math.isfinite(value) else None
    for key, v in items:
        found = _first_non_finite(
            v, f"{where}.{key}" if where and not str(key).startswith("[") else f"{where}{key}"
        )
        if found is not None:
            return found
    return None


def _undefined_as_null(value):
    """JSON says null, never NaN (:func:`twomass.storage.runs.undefined_as_null`; a residual after
    ``tf`` of a run cut short before it is not defined)."""
    from twomass.storage.runs import undefined_as_null

    return undefined_as_null(value)


def _check_finite(out: dict, what: str) -> None:
    """Refuse to report a result holding NaN or infinity (a degenerate plant or profile): exit, no output."""
    bad = _first_non_finite(out)
    if bad is not None:
        raise BadInput(
            f"{what}: the result is not finite ({bad} is NaN or infinite): the plant or the profile is "
            "degenerate for this step (check J1, J2, k and the torques); nothing reported"
        )


def _read_profile_intent(path):
    """Profile CSV and its record of intent (None without a sidecar) -> (u, T, intent)."""
    import numpy as np

    from twomass.design.intent import Intent, sidecar

    u, T = _read_profile(path)
    try:
        intent = Intent.load(path)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if intent is not None and abs(intent.T - T) > 1e-9 * T:
        raise BadInput(
            f"profile {path}: step {T:g} s, but its intent {sidecar(path)} says T = {intent.T:g} s"
        )
    if intent is not None:
        low, high = min(intent.umin, 0.0), intent.umax
        top, where = "Umax", sidecar(path)
    else:
        low, high, top, where = -limits.MAX_TORQUE, limits.MAX_TORQUE, "the torque limit", "twomass.core.limits"
    slack = 1e-6 * max(abs(low), abs(high))
    outside = np.flatnonzero((u > high + slack) | (u < low - slack))
    if outside.size:
        i = int(outside[0])
        raise BadInput(
            f"profile {path}: u = {float(u[i])!r} N·m at row {i + 2} is outside {low:g} .. {high:g} N·m "
            f"({top} of {where})"
        )
    return u, T, intent


def _intent_for_runs(intent, theta_f: float):
    """The profile's intent for a run set, or None; refuses a ``--theta`` the profile was not designed for."""
    if intent is None:
        return None
    if intent.theta_f != theta_f:
        raise BadInput(
            f"--theta {theta_f:g} rad, but the profile was designed for theta_f = {intent.theta_f:g} rad "
            f"(its intent file); a run set records the move its profile makes"
        )
    return intent.to_dict()


def _plant_and_target(args, intent, what: str):
    """``(params, theta_f, source)`` for a command that plays a profile: options first, then its intent.

    The plant options (``--preset``/``--params``/overrides) and ``--theta`` win;
    what they do not give comes from the profile's intent, then from the
    plant file's ``[design]`` table; what is still missing is refused.
    """
    from twomass.plant.model import Parameters

    params, design, source = _params(args, default_preset=None)
    if params is None and intent is not None:
        params, source = _with_overrides(
            args, Parameters.from_dict(intent.params), f"intent of {args.profile}"
        )
    if params is None:
        raise BadInput(
            f"{what}: no plant: {args.profile} has no record of its design (its .json sidecar); "
            "give --preset NAME or --params FILE"
        )
    if args.theta is not None:
        theta_f = args.theta
    elif intent is not None:
        theta_f = intent.theta_f
    elif "theta_f" in design:
        theta_f = design["theta_f"]
    else:
        raise BadInput(
            f"{what}: no target angle: {args.profile} has no record of its design and the plant gives no "
            "theta_f; give --theta RAD"
        )
    return params, _check_theta(theta_f), source


def _simulate(args) -> int:
    from pathlib import Path

    from twomass.plant.experiments import virtual_experiments

    u, T, intent = _read_profile_intent(args.profile)
    limits.check_wait("--settle", args.settle, limits.MAX_WAIT)
    limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    tf = len(u) * T
    limits.check_samples("--settle", args.settle, (tf + args.settle) / T)
    if args.runs is not None:
        limits.check_count("--runs", args.runs)
        limits.check_samples("--runs", args.runs, args.runs * (tf + args.settle) / T, per="command")
    params, theta_f, args.plant_source = _plant_and_target(args, intent, "simulate")
    limits.check_plant_step(params, T)
    errors = _plant_errors(args)
    if errors and args.runs is None:
        raise BadInput(
            "--plant-error and --plant-spread go with --runs (virtual runs); for one run use --k, --J1, --J2"
        )
    if args.runs is not None:
        import tempfile

        from twomass.plant.experiments import Variation

        try:
            variation = Variation(settle=args.settle, **errors)
        except ValueError as exc:
            raise BadInput(str(exc)) from None
        from twomass.analysis.stats import per_run

        with tempfile.TemporaryDirectory(prefix="twomass-simulate-") as scratch:  # removed on every exit
            rs = virtual_experiments(
                params,
                u,
                T,
                runs=args.runs,
                seed=args.seed,
                theta_f=theta_f,
                out=args.out if args.out else Path(scratch) / "runs",
                variation=variation,
                intent=_intent_for_runs(intent, theta_f),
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
    _check_finite(out, "simulate")
    if args.json:
        print(json.dumps(out))
    else:
        sm = out["summary"]
        print(
            f"{args.runs} virtual runs on plant {args.plant_source}, theta_f {theta_f:g} rad -> "
            f"{rs.path if args.out else '(not kept: no --out)'}: theta1 error {sm['error1_min']:+.4f}..{sm['error1_max']:+.4f} rad, "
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
    _check_finite(out, "simulate")
    if args.json:
        print(json.dumps(out))
    else:
        stops = [e.t for e in tr.events if e.kind == "stick"]
        print(
            f"plant {args.plant_source}, theta_f {theta_f:g} rad: "
            f"final error theta1 {out['final_error']['theta1']:+.5f} rad, theta2 {out['final_error']['theta2']:+.5f} rad; "
            f"residual theta2 p2p {m['theta2_p2p']:.4g} rad, spring p2p {m['spring_p2p']:.4g} N·m; "
            f"{len(tr.events)} events, sticks at {', '.join(f'{t:.4f}' for t in stops) or 'never'} s"
            f"{'; inertia 1 reversed' if out['reversed'] else ''}"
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


def _params(args, default_preset: str | None = "table1"):
    """The plant, its file's ``[design]`` table and where both came from: ``(params, design, source)``.

    ``--params FILE`` applies every table of the file (``[design]`` too); the
    command line overrides it.  Without ``--preset``/``--params`` the
    ``default_preset`` is used and the source says so; with
    ``default_preset=None`` and no plant option the result is ``(None, {}, None)``
    (the caller takes the plant from a profile's intent, or refuses).
    """
    from twomass.plant.model import Parameters, design_table, preset, preset_design

    try:
        if args.params:
            params, design = Parameters.from_toml(args.params), design_table(args.params)
            source = f"file {args.params}"
        elif args.preset or default_preset:
            name = args.preset or default_preset
            params, design = preset(name), preset_design(name)
            source = f"preset {name}" + ("" if args.preset else " (default)")
        else:  # the caller's plant (a profile's intent) gets the overrides
            return None, {}, None
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    params, source = _with_overrides(args, params, source)
    return params, design, source


def _with_overrides(args, params, source: str):
    """``params`` with the ``--J1 .. --fs`` options applied, and ``source`` saying so."""
    overrides = {
        k: getattr(args, k) for k in ("J1", "J2", "k", "fc", "fs") if getattr(args, k, None) is not None
    }
    if not overrides:
        return params, source
    try:
        return params.replace(**overrides), source + " + overrides " + ", ".join(overrides)
    except ValueError as exc:
        raise BadInput(str(exc)) from None


def _check_theta(theta_f) -> float:
    """A target angle the analysis can divide by: finite and non-zero (rad)."""
    if not (math.isfinite(theta_f) and theta_f != 0):
        raise BadInput(f"--theta must be a finite, non-zero angle (rad), got {theta_f!r}")
    return theta_f


def _robust_names(text) -> tuple:
    """``--robust k,J2`` -> ``("k", "J2")``; an empty name (``--robust ,,``) is refused, not dropped."""
    if text is None:
        return ()
    names = tuple(s.strip() for s in text.split(","))
    if not all(names):
        raise BadInput(f"--robust {text!r}: a parameter name is empty; give e.g. --robust k or --robust k,J2")
    return names


def _given(args, option: str, attr: str, design: dict, key: str, source, unit: str) -> float:
    """A value of the user's problem: the option, else the plant file's ``[design]`` table, else refused."""
    value = getattr(args, attr, None)
    if value is not None:
        return value
    if key in design:
        return design[key]
    if source and source.startswith("file "):
        name = source.removeprefix("file ").split(" + overrides")[0]
        where = f"the [design] table of {name} has no {key}" if design else f"{name} has no [design] table"
    else:
        where = f"the plant ({source}) records no {key}"
    raise BadInput(
        f"{option} is not given and {where}: give {option} {unit} (or {key} in the file's [design] table)"
    )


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
        f"continuous minimum time tf* = {exact.tf:.8g} s ({state}, {exact.seconds:.3g} s); "
        f"switch times [{switches}] s; {exact.certificate}; exact stick-slip check: final error "
        f"{exact.final_error:.2g}, {exact.stops} stops before tf*"
    )


def _design(args) -> int:
    from twomass.design.lp import DesignProblem
    from twomass.design.search import min_time

    params, defaults, source = _params(args)
    args.plant_source = source
    if args.out:  # before any work: the intent goes to PROFILE.json
        from twomass.design.intent import check_profile_path

        try:
            check_profile_path(args.out)
        except ValueError as exc:
            raise BadInput(f"--out: {exc}") from None
    args.spread_note = _for_spread(args) if args.for_spread else None
    robust = _robust_names(args.robust)
    if args.robust_range is not None and not args.robust_range.strip():
        raise BadInput("--robust-range is empty: give P=R[,P=R], e.g. --robust-range k=0.3")
    theta_f = _given(args, "--theta", "theta", defaults, "theta_f", source, "RAD")
    umax = _given(args, "--umax", "umax", defaults, "umax", source, "NM")
    if args.N is None:
        args.T = _given(args, "--T", "T", defaults, "T", source, "S")
    try:
        problem = DesignProblem(
            params,
            theta_f=theta_f,
            umax=umax,
            umin=args.umin if args.umin is not None else defaults.get("umin", 0.0),
            robust=robust,
            velocity_constraint=not args.no_velocity_constraint,
            objective=args.objective,
            **({"eps": args.min_velocity} if args.min_velocity is not None else {}),
            **({"intersample_step": args.intersample_step} if args.intersample_step is not None else {}),
            **({"friction_range": args.friction_range} if args.friction_range is not None else {}),
        )
        if args.allow_reversal:
            return _design_reversal(args, problem)
        if args.time_limit is not None and not args.exact:
            raise BadInput("--time-limit goes with --allow-reversal or --exact")
        if args.time_limit is not None and not (args.time_limit > 0 and math.isfinite(args.time_limit)):
            raise BadInput(f"--time-limit must be a positive number of seconds, got {args.time_limit!r}")
        if args.coarse_factor is not None:
            raise BadInput("--coarse-factor goes with --allow-reversal")
        if args.node_limit is not None:
            raise BadInput("--node-limit goes with --allow-reversal")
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
            return _design_minimax(args, problem)
        if args.residual_bound is not None:
            raise BadInput("--residual-bound goes with --robust-range")
        if args.N is not None:
            design = min_time(problem, N=args.N, backend=args.backend, tf_max=args.tf_max)
        else:
            design = min_time(problem, T=args.T, backend=args.backend, tf_max=args.tf_max)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    exact = None
    if args.exact and design.feasible:
        from twomass.design.exact import refine

        exact = refine(design, time_limit=args.time_limit, progress=_refine_progress())
    kind = design.kind
    intent = _intent(args, problem, design.T if design.feasible else args.T, kind)
    if args.json:
        out = design.to_json()
        out.update(_intent_keys(args, problem, intent))
        if args.exact:
            # tf_exact only when refined, converged and certified; the details either way
            good = exact is not None and exact.converged and exact.certificate.startswith("LP infeasible")
            out.update(exact.to_json() if exact is not None else {})
            out["tf_exact"] = exact.tf if good else None
            if exact is not None and not good:
                out["switch_times"] = None
        print(json.dumps(out))
    elif design.feasible:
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
        print(f"designed for: {intent.line()}")
    if not design.feasible:
        print(f"twomass design: no design: {design.reason}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        design.to_csv(args.out, plant_source=args.plant_source)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from twomass.analysis.plots import savefig

        savefig(design.plot(), args.plot)
    return EXIT_OK


def _design_reversal(args, problem) -> int:
    """``design --allow-reversal``: the mixed-integer LP, arrival minimised (fixed T)."""
    from twomass.design.reversal import min_time_reversal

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


def main(argv=None) -> int:
    parser = build_parser()
    try:
        from twomass.core.threads import limit_process

        limit_process()  # one BLAS thread per process (TWOMASS_BLAS_THREADS to change), before numpy loads
        args = parser.parse_args(argv)
        if args.version:
            from twomass import __version__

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
        if args.command == "loop":
            return _loop(args)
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
