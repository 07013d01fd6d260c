"""``twomass analyze``: run sets compared (the paper's §III table and figures)."""

from __future__ import annotations

import json
import sys

from twomass.cli.inputs import check_theta, check_writable
from twomass.cli.options import EXIT_OK, BadInput, add_json_option
from twomass.cli.output import undefined_as_null

__all__ = ["add", "run"]


def add(sub) -> None:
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
        "--while-recording",
        action="store_true",
        help="also analyse a set another process is still writing (default: refused, naming it)",
    )
    a.add_argument(
        "--unpaired",
        action="store_true",
        help="compare the sets as independent samples even when their runs met the same draws "
        "(default: paired when every run of both records the same seed and friction draw)",
    )
    a.add_argument(
        "--allow-mismatch",
        action="store_true",
        help="compare sets whose records of intent differ in Umax, T or plant (theta_f must agree or be given)",
    )
    a.add_argument(
        "--identified",
        metavar="PLANT.toml",
        help="a plant identify --from-runs learned from these sets: the runs its fit left out "
        "([identified.left_out]) are left out here too, each named with the fit's reason",
    )
    add_json_option(a)


def run(args) -> int:
    """``twomass analyze``: load the sets, measure, compare, report (text or JSON), draw."""
    from twomass.analysis.budget import error_budget
    from twomass.analysis.paired import changes
    from twomass.analysis.stats import compare

    if args.figures:
        check_writable(args.figures, "--figures", folder_ok=True)
    loaded, used = _load(args)
    if any("chain" in rs.meta for rs in used):  # a chain of more than two disks: its own measures
        from twomass.cli.chain import analyze as chain_analyze

        return chain_analyze(args, loaded, used, _analysis_target(args, used))
    first = used[0]
    theta_f = _analysis_target(args, used)
    try:
        tables = [compare(first, other, theta_f) for other in used[1:]]
        paired = [changes(first, other, theta_f, paired=False if args.unpaired else None) for other in used[1:]]
        summary = None if tables else _summary(first, theta_f)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    figures = _analysis_figures(args.figures, used, theta_f) if args.figures else []
    figures += _changes_figures(args.figures, used, paired) if args.figures else []
    sets = [_set_record(full, rs, theta_f) for full, rs in zip(loaded, used, strict=True)]
    budgets = [error_budget(rs, theta_f) for rs in used]
    for record, b in zip(sets, budgets, strict=True):
        record["error_budget"] = b.to_json() if b is not None else None
    if args.identified:  # which runs the fit left out, per set, with its reasons
        for record, rs in zip(sets, used, strict=True):
            mine = {k: v for k, v in args.left_out.items() if k.startswith(f"{rs.path.name}/")}
            record["left_out_by_identify"] = mine
    if args.json:
        _print_json(sets, used, theta_f, figures, tables, summary, paired)
    else:
        _print_text(sets, used, theta_f, figures, tables, summary, paired)
    return EXIT_OK


def _changes_figures(folder, sets, paired) -> list[str]:
    """One figure of the changes with their intervals per set against the first."""

    out = []
    for rs, c in zip(sets[1:], paired, strict=True):  # beside the paper's figures of that pair
        where = _pair_folder(folder, sets, rs)
        where.mkdir(parents=True, exist_ok=True)
        path = where / "changes.png"
        c.plot(path=path)
        out.append(str(path))
    return out


def _load(args):
    """The run sets as loaded, and as used (complete runs only unless ``--include-incomplete``)."""
    from twomass.storage.runs import RunSetError, being_written, load

    for p in args.sets:
        pid = being_written(p)
        if pid is not None and not args.while_recording:
            raise BadInput(
                f"run set {p} is still being written (process {pid}): its runs so far would be "
                "compared as if it were done; wait for it, or --while-recording"
            )
    try:
        loaded = [load(p) for p in args.sets]
    except RunSetError as exc:
        raise BadInput(str(exc)) from None
    used = loaded if args.include_incomplete else [rs.only_complete() for rs in loaded]
    args.left_out = {}
    if args.identified:
        used, args.left_out = _as_identified(args.identified, used)
    for full, rs in zip(loaded, used, strict=True):
        if not rs.runs:
            raise BadInput(
                f"run set {full.path}: no complete runs of {len(full.runs)} (--include-incomplete uses them)"
            )
    return loaded, used


def _as_identified(path, used):
    """The sets without the runs the fit of ``path`` left out (its ``[identified.left_out]``, labels
    ``SET/run_NNN``), and those runs: label -> the fit's reason."""
    import tomllib
    from pathlib import Path

    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise BadInput(f"--identified {path}: {exc}") from None
    table = data.get("identified")
    if not isinstance(table, dict):
        raise BadInput(f"--identified {path}: no [identified] table; give a plant identify --from-runs wrote")
    left = table.get("left_out", {})
    if not isinstance(left, dict) or not all(isinstance(v, str) for v in left.values()):
        raise BadInput(f"--identified {path}: [identified.left_out] must map run labels to reasons")
    out, dropped = [], {}
    for rs in used:
        here = {r.index: f"{rs.path.name}/run_{r.index:03d}" for r in rs.runs}
        gone = [i for i, label in here.items() if label in left]
        dropped.update({here[i]: left[here[i]] for i in gone})
        out.append(rs.without(gone))
    return out, dropped


def _summary(runset, theta_f: float) -> dict:
    """One set alone: its range of final errors (% of theta_f) and median residuals (rad, N·m)."""
    import numpy as np

    from twomass.analysis.stats import per_run

    rows = per_run(runset, theta_f)
    e1 = [r["error1_pct"] for r in rows]
    return {
        "error1_pct_min": min(e1),
        "error1_pct_max": max(e1),
        "theta2_p2p_median": float(np.median([r["theta2_p2p"] for r in rows])),
        "spring_p2p_median": float(np.median([r["spring_p2p"] for r in rows])),
    }


def _set_record(full, rs, theta_f: float) -> dict:
    """What one set is and what it was analysed for (with a feedback law: what the law did)."""
    from twomass.analysis.stats import feedback_summary

    return {
        "path": str(full.path),
        "runs_total": len(full.runs),
        "runs_complete": len(full.complete_runs),
        "runs_used": len(rs.runs),
        "theta_f": theta_f,
        "counts_per_rev": rs.counts_per_rev,
        "resolution_rad": rs.resolution,
        "plant_source": rs.meta.get("plant_source"),
        "kind": (rs.intent or {}).get("kind"),
        "feedback": feedback_summary(rs),
    }


def _print_json(sets, used, theta_f, figures, tables, summary, paired) -> None:
    first = used[0]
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
        out["changes"] = [c.to_json() for c in paired]
    else:
        out["summary"] = summary
    print(json.dumps(undefined_as_null(out), allow_nan=False))


def _print_text(sets, used, theta_f, figures, tables, summary, paired) -> None:
    first = used[0]
    for st in sets:
        res = st["resolution_rad"]
        print(
            f"{st['path']}: {st['runs_complete']}/{st['runs_total']} runs complete, {st['runs_used']} used; "
            f"{st['kind'] or 'design kind not recorded'}; encoder resolution "
            + (f"{res:.3g} rad ({st['counts_per_rev']} counts/rev)" if res else "not recorded")
        )
        for label, why in st.get("left_out_by_identify", {}).items():
            print(f"  left out, as identify did: {label} ({why})")
        fb = st["feedback"]
        if fb:
            print(
                f"  with a feedback law: the correction is {100 * fb['share_median']:.1f} % of the torque (median; "
                f"at most {100 * fb['share_max']:.1f} %); it held {fb['hold_s']:g} s after the profile and worked "
                f"{fb['active_s_median']:.3g} s of it (median; at most {fb['active_s_max']:.3g} s)"
            )
    res = min((rs.resolution for rs in used if rs.resolution), default=None)
    print(
        f"θf {theta_f:g} rad"
        + (
            f"; errors below one encoder count ({res:.3g} rad = {100 * res / abs(theta_f):.3g} % of θf) "
            "are not resolved"
            if res
            else ""
        )
    )
    for rs, t, c in zip(used[1:], tables, paired, strict=True):
        print(f"\n{first.name} ({len(first.runs)} runs) against {rs.name} ({len(rs.runs)} runs)\n")
        print(t.to_markdown())
        print()
        print(c.to_markdown())
    if summary:
        print(
            f"final error inertia 1 {summary['error1_pct_min']:+.1f} .. {summary['error1_pct_max']:+.1f} % of theta_f; "
            f"median residual spring torque p2p {summary['spring_p2p_median']:.3g} N·m"
        )
    budgets = [st["error_budget"] for st in sets if st["error_budget"]]
    if budgets:
        print("\nerror budget (the runs' recorded friction draws replayed on the model):")
        for b in budgets:
            print(f"  {b['statement']}")
    if figures:
        print(f"\nfigures: {', '.join(figures)}")


def _say_other_target(theta_f: float, sets) -> None:
    """``--theta`` other than the move a set records: said on stderr (the analysis is then against
    a target its runs were not played for)."""
    from twomass.storage.runs import RunSetError

    for rs in sets:
        try:
            recorded = rs.theta_f
        except RunSetError:
            continue  # a set that records no target: --theta is what it needs
        if recorded != theta_f:
            print(f"twomass analyze: warning: {rs.path} records theta_f = {recorded:g} rad; analysed against "
                  f"--theta {theta_f:g} rad as asked", file=sys.stderr)


def _analysis_target(args, sets) -> float:
    """theta_f of the analysis, rad: ``--theta``, else the sets' own, which must agree (with their intents)."""
    from twomass.design.intent import disagreements
    from twomass.storage.runs import RunSetError

    if args.theta is not None:
        _say_other_target(check_theta(args.theta), sets)
        return args.theta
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
    from twomass.analysis.plots import paper_figures

    out = []
    for rs in sets[1:]:
        out += [str(p) for p in paper_figures(sets[0], rs, _pair_folder(folder, sets, rs), theta_f)]
    return out


def _pair_folder(folder, sets, rs):
    """Where the figures of ``rs`` against the first set go: ``folder`` for two sets, else
    ``folder/<rs's name>``."""
    from pathlib import Path

    return Path(folder) if len(sets) == 2 else Path(folder) / rs.path.name
