"""``twomass report``: the notebook series for a plant and its move, as pages with an index."""

from __future__ import annotations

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
    r.add_argument("--out", required=True, metavar="DIR", help="a new folder: pages, figures/, data/, index.html")
    r.add_argument("--quick", action="store_true", help="small and fast: 3-5 runs per design (default: 25)")
    r.add_argument("--port", metavar="PORT", help="serial port of a real rig (default: the virtual rig)")
    r.add_argument("--jobs", type=int, default=2, metavar="N", help="notebooks at once, each its own process (default 2)")
    r.add_argument(
        "--notebooks", metavar="DIR", help="the series' folder (default: notebooks/ of this checkout)"
    )


def run(args) -> int:
    """Check the plant file and the folder before any notebook starts, then build the report."""
    from twomass.lab.notebook import read_move
    from twomass.lab.report import build, notebooks_folder, series

    if not 1 <= args.jobs <= 8:
        raise BadInput(f"--jobs must be from 1 to 8, got {args.jobs!r}")
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise BadInput(f"--out {out}: exists and is not an empty folder; reports are never written over")
    try:
        read_move(args.params)
    except (ValueError, OSError) as exc:
        raise BadInput(str(exc)) from None
    folder = Path(args.notebooks) if args.notebooks else notebooks_folder()
    if not series(folder):
        raise BadInput(
            f"no notebooks NN_*.py in {folder}: the series ships with the source checkout "
            "(give --notebooks DIR)"
        )
    try:
        import jupytext  # noqa: F401
        import papermill  # noqa: F401
    except ImportError as exc:
        raise BadInput(f"twomass report needs jupytext and papermill ({exc}): pip install 'twomass[notebooks]'") from None
    code = build(out, plant=args.params, port=args.port, quick=args.quick, jobs=args.jobs, notebooks=folder)
    if code:
        return EXIT_INFEASIBLE
    print(f"report: {out / 'index.html'} (pages, figures/, data/runs/)")
    return EXIT_OK
