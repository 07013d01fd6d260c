"""Execute the notebook series with papermill; write executed copies and HTML.

    python scripts/run_notebooks.py [--quick] [--out reports] [--data DIR] [--only 02 03] [--jobs 2]

The notebooks' source is the jupytext percent scripts ``notebooks/NN_*.py``;
each is read with jupytext and executed by papermill, which injects the
parameters after the cell tagged ``parameters`` (as ``papermill -p QUICK True``
does for a user).  A failed check (an ``assert``) or any error fails the run with
the notebook and cell named.  The series runs in order: 05 reads 04's runs.

With ``--jobs 2`` the notebooks run two at a time, each in its own process, in an
order that keeps every dependency (:data:`NEEDS`: 05 and 06 read 04's runs), so the
report's content is the same as one at a time; on two cores beside other work
the series takes about two thirds of the time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jupytext
import papermill
from papermill.exceptions import PapermillExecutionError

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
#: Notebook -> the notebooks whose data it reads (they finish before it starts).
NEEDS = {"05": {"04"}, "06": {"04"}}
#: With --jobs: the order notebooks start in, longest chain first (04 then 05/06; 07).
PRIORITY = ["04", "07", "02", "01", "03", "06", "05"]


def series(only=None) -> list[Path]:
    """The numbered notebooks (percent scripts), in order."""
    paths = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
    return [p for p in paths if not only or p.name[:2] in only]


def execute(path: Path, parameters: dict, out_dir: Path, timeout: int = 600) -> Path:
    """Run one notebook; writes ``out_dir/NAME.ipynb`` (with outputs) and ``NAME.html``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    executed = out_dir / f"{path.stem}.ipynb"
    try:
        papermill.execute_notebook(
            jupytext.read(path),
            str(executed),
            parameters=parameters,
            kernel_name="python3",
            cwd=str(path.parent),
            progress_bar=False,
            execution_timeout=timeout,
        )
    finally:
        if executed.exists():
            _write_html(executed)
    return executed.with_suffix(".html")


def _write_html(executed: Path) -> None:
    import nbformat
    from nbconvert import HTMLExporter

    html, _ = HTMLExporter().from_notebook_node(nbformat.read(executed, as_version=4))
    executed.with_suffix(".html").write_text(html)


def _from_notebooks(path: Path) -> str:
    """``path`` relative to the notebooks' folder, where the kernel runs."""
    import os

    return os.path.relpath(path, NOTEBOOKS)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="QUICK = True (small, for CI)")
    ap.add_argument("--out", default=str(ROOT / "reports"), help="executed notebooks and HTML go here")
    ap.add_argument("--data", default=None, help="DATA directory for run sets (default ../data)")
    ap.add_argument("--only", nargs="*", help="notebook number prefixes to run, e.g. 02 03")
    ap.add_argument(
        "--jobs", type=int, default=1, help="notebooks at once, each in its own process (default 1)"
    )
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be at least 1, got {args.jobs}")
    if args.jobs > 1:
        return run_parallel(args)
    out = Path(args.out).resolve()
    # WIDGETS False: no ipywidgets in a batch run. A cell that creates widgets can leave nbclient
    # waiting for a reply the kernel already sent (jupyter/nbclient#312; seen here under load, with
    # and without displaying them), so batch runs show figures and text progress instead
    # paths relative to the notebooks' folder (the kernel's cwd): a page names no folder of the
    # machine that built it
    parameters = {"QUICK": args.quick, "FIGURES": _from_notebooks(out / "figures"), "WIDGETS": False}
    if args.data:
        parameters["DATA"] = _from_notebooks(Path(args.data).resolve())
    for p in series(args.only):
        t0 = time.perf_counter()
        try:
            html = execute(p, parameters, out)
        except PapermillExecutionError as exc:
            print(f"FAILED {p.name}: cell {exc.exec_count}: {exc.ename}: {exc.evalue}", file=sys.stderr)
            print("".join(exc.traceback)[-3000:], file=sys.stderr)
            return 1
        print(f"{p.name}: {time.perf_counter() - t0:.1f} s -> {html}")
    print(f"report: {out} (HTML per notebook, figures in {out / 'figures'})")
    return 0


def run_parallel(args) -> int:
    """The series ``args.jobs`` at a time: one child process per notebook, dependencies kept."""
    import subprocess

    todo = [p.name[:2] for p in series(args.only)]
    todo.sort(key=lambda n: PRIORITY.index(n) if n in PRIORITY else len(PRIORITY))
    base = [sys.executable, __file__, "--out", args.out] + (["--quick"] if args.quick else [])
    base += ["--data", args.data] if args.data else []
    running: dict = {}
    failed = False
    while (todo and not failed) or running:
        ready = startable(todo, running)
        while ready and len(running) < args.jobs and not failed:
            n = ready.pop(0)
            todo.remove(n)
            running[n] = subprocess.Popen([*base, "--only", n])
        if not running:
            break
        n, proc = _first_finished(running)
        del running[n]
        failed = failed or proc.returncode != 0
    if failed:
        return 1
    print(f"report: {Path(args.out).resolve()} (HTML per notebook)")
    return 0


def startable(todo: list, running) -> list:
    """The notebooks of ``todo`` (in its order) whose :data:`NEEDS` are neither to do nor running."""
    pending = set(todo) | set(running)
    return [n for n in todo if not (NEEDS.get(n, set()) & pending)]


def _first_finished(running: dict):
    while True:
        for n, proc in running.items():
            if proc.poll() is not None:
                return n, proc
        time.sleep(0.2)


if __name__ == "__main__":
    sys.exit(main())
