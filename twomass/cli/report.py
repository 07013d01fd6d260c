"""``twomass report``: the notebook series for a plant and its move, as pages with an index."""

from __future__ import annotations

import sys
from pathlib import Path

from twomass.cli.options import EXIT_INFEASIBLE, EXIT_OK, BadInput

__all__ = ["add", "run"]


def add(sub) -> None:
    """``twomass report``: execute notebooks 01–07 for a plant file; pages, figures, run sets, index."""
    r = sub.add_parser(
        "report",
        help="run the notebook series for a plant and its move: HTML pages with their figures and an index",
    )
    r.add_argument(
        "--params",
        metavar="FILE.toml",
        help="plant file with a [design] table (theta_f, umax, T or hardware_period); default: Table I",
    )
    r.add_argument("--out", metavar="DIR", help="a new folder: pages, figures/, data/, index.html (required)")
    r.add_argument(
        "--resume",
        metavar="DIR",
        help="finish the report a Ctrl-C, a kill or a failure stopped in DIR, with the options it was started "
        "with (DIR/report.json): the notebooks that finished are kept, the others run again",
    )
    r.add_argument("--quick", action="store_true", help="small and fast: 3-5 runs per design (default: 25)")
    r.add_argument("--port", metavar="PORT", help="serial port of a real rig (default: the virtual rig)")
    r.add_argument("--jobs", type=int, default=2, metavar="N", help="notebooks at once, each its own process (default 2)")
    r.add_argument(
        "--notebooks", metavar="DIR", help="the series' folder (default: notebooks/ of this checkout)"
    )


def run(args) -> int:
    """Check the plant file, the port and the folder before any notebook starts, then build the report."""
    from twomass.lab.notebook import read_move
    from twomass.lab.report import Interrupted, build, series, series_folder

    if not 1 <= args.jobs <= 8:
        raise BadInput(f"--jobs must be from 1 to 8, got {args.jobs!r}")
    only = _resumed(args) if args.resume else None
    if args.out is None:
        raise BadInput("twomass report needs --out DIR (a new folder), or --resume DIR")
    out = Path(args.out)
    _check_inputs(args, out)
    folder = Path(args.notebooks) if args.notebooks else series_folder(read_move(args.params))  # a chain: its own
    todo = [p.name[:2] for p in series(folder) if only is None or p.name[:2] in only]
    if not series(folder):
        raise BadInput(
            f"no notebooks NN_*.py in {folder}: the series ships with the source checkout "
            "(give --notebooks DIR)"
        )
    from twomass.core.signals import terminate_as_interrupt

    try:
        with terminate_as_interrupt():  # one notebook at a time (--jobs 1): SIGTERM stops it as Ctrl-C does
            code = build(out, plant=args.params, port=args.port, quick=args.quick, jobs=args.jobs,
                         notebooks=folder, only=todo)
    except (Interrupted, KeyboardInterrupt):
        print(f"twomass report: stopped; the notebooks that finished are kept in {out}: "
              f"twomass report --resume {out} runs the others", file=sys.stderr)
        return EXIT_INFEASIBLE
    if code:
        print(f"twomass report: the finished notebooks are kept in {out}; after a fix, "
              f"twomass report --resume {out} runs the others", file=sys.stderr)
        return EXIT_INFEASIBLE
    print(f"report: {out / 'index.html'} (pages, figures/, data/runs/)")
    return EXIT_OK


def _check_inputs(args, out: Path) -> None:
    """The folder, the plant file, the packages and the port, before any notebook starts."""
    from twomass.lab.notebook import read_move

    if not args.resume:
        if (out / "report.json").is_file():
            raise BadInput(f"--out {out} holds a report that was stopped or failed: twomass report --resume {out} "
                           "finishes it; or give a new --out")
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise BadInput(f"--out {out}: exists and is not an empty folder; reports are never written over")
    try:
        read_move(args.params)
    except (ValueError, OSError) as exc:
        raise BadInput(str(exc)) from None
    import importlib.util

    missing = [p for p in ("jupytext", "papermill", "nbconvert", "ipykernel", "tabulate")
               if importlib.util.find_spec(p) is None]  # found, not imported: the notebooks' workers import them
    if missing:
        raise BadInput(f"twomass report needs {', '.join(missing)}: pip install 'twomass[notebooks]'")
    if args.port:
        from twomass.rig.interface import RigError
        from twomass.rig.session import check_port

        try:
            check_port(args.port)
        except RigError as exc:
            raise BadInput(f"--port: {exc}; no rig answered, the report was not started") from None


def _resumed(args) -> list[str]:
    """``--resume DIR``: the options from DIR/report.json (no other may be given) and the notebooks
    still to run."""
    from twomass.lab.report import read_record

    given = [f"--{n}" for n in ("out", "params", "port", "notebooks") if getattr(args, n) is not None]
    given += ["--quick"] if args.quick else []
    if given:
        raise BadInput(f"--resume takes the report's options from {args.resume}/report.json: give no other "
                       f"(got {', '.join(given)})")
    if not (Path(args.resume) / "report.json").is_file():
        raise BadInput(f"--resume {args.resume}: no report.json; it is not a report's folder to finish")
    try:
        record = read_record(args.resume)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if record["complete"]:
        raise BadInput(f"--resume {args.resume}: this report is complete (index.html); nothing to finish")
    args.out, args.params, args.port, args.quick = args.resume, record["params"], record["port"], record["quick"]
    args.notebooks = record["notebooks"]
    from twomass.lab.report import series

    return [p.name[:2] for p in series(Path(args.notebooks)) if p.name[:2] not in record["done"]]
