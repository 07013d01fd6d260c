"""The report: the notebook series executed for one plant and move, its pages and an index.

    twomass report [--params plant.toml] --out DIR [--quick] [--port PORT] [--jobs 2]

Each notebook (the jupytext percent scripts ``notebooks/NN_*.py``) is read with jupytext and
executed by papermill, which injects the parameters after the cell tagged ``parameters``:
``PLANT`` (the plant file; its ``[design]`` table gives theta_f, Umax, T and the period; Table I
when none is given), ``PORT``, ``QUICK``, ``DATA`` and ``FIGURES``. A failed check (an
``assert``) or any error fails the report, with the notebook and cell named. The pages go to
``DIR/NN_*.html``, the figures to ``DIR/figures``, the run sets to ``DIR/data/runs``, and
``DIR/index.html`` links every page and shows the key results each notebook kept
(:meth:`twomass.lab.notebook.Workspace.keep`).

With ``jobs`` 2 the notebooks run two at a time, each in its own process, in an order that keeps
every dependency (:data:`NEEDS`: 05 and 06 read 04's runs), so the report is the same as one at a
time. A chain of more than two disks gets the chain's series, ``notebooks/chain/NN_*.py`` (design,
runs on the virtual rig, feedback and identification; every page names its n disks).
"""

from __future__ import annotations

import contextlib
import html
import json
import os
import subprocess
import sys
import time
from pathlib import Path

__all__ = [
    "NEEDS", "PRIORITY", "Interrupted", "series", "series_folder", "execute", "startable", "write_index", "notebooks_folder",
    "Record",
    "read_record",
]

#: Notebook -> the notebooks whose data it reads (they finish before it starts).
NEEDS = {"05": {"04"}, "06": {"04"}}
#: With jobs > 1: the order notebooks start in, longest chain first (04 then 05/06; 07).
PRIORITY = ["04", "07", "02", "01", "03", "08", "06", "05"]


def notebooks_folder() -> Path:
    """The series' sources: ``notebooks/`` of the checkout this package runs from."""
    return Path(__file__).resolve().parents[2] / "notebooks"


def series_folder(move) -> Path:
    """The series for a move's plant: ``notebooks/`` for two disks, ``notebooks/chain/`` for more."""
    return notebooks_folder() / "chain" if move.chain else notebooks_folder()


def series(folder: Path, only=None) -> list[Path]:
    """The numbered notebooks (percent scripts) in ``folder``, in order."""
    paths = sorted(Path(folder).glob("[0-9][0-9]_*.py"))
    return [p for p in paths if only is None or p.name[:2] in only]


def execute(path: Path, parameters: dict, out_dir: Path, timeout: int = 600) -> Path:
    """Run one notebook; writes ``out_dir/NAME.ipynb`` (with outputs) and ``NAME.html``."""
    import jupytext
    import papermill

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

    page, _ = HTMLExporter().from_notebook_node(nbformat.read(executed, as_version=4))
    executed.with_suffix(".html").write_text(page)


def parameters(folder: Path, out: Path, data: Path, quick: bool, plant=None, port=None) -> dict:
    """The papermill parameters; paths relative to the notebooks' folder (the kernel's cwd), so
    a page names no folder of the machine that built it."""
    params = {
        "QUICK": quick,
        "FIGURES": os.path.relpath(out / "figures", folder),
        "DATA": os.path.relpath(data, folder),
        # WIDGETS False: no ipywidgets in a batch run. A cell that creates widgets can leave
        # nbclient waiting for a reply the kernel already sent (jupyter/nbclient#312)
        "WIDGETS": False,
    }
    if plant is not None:
        params["PLANT"] = os.path.relpath(Path(plant).resolve(), folder)
    if port is not None:
        params["PORT"] = port
    return params


def run_one(path: Path, params: dict, out: Path) -> int:
    """Execute one notebook; 0, or 1 with the failing cell on stderr."""
    from papermill.exceptions import PapermillExecutionError

    t0 = time.perf_counter()
    try:
        page = execute(path, params, out)
    except PapermillExecutionError as exc:
        print(f"FAILED {path.name}: cell {exc.exec_count}: {exc.ename}: {exc.evalue}", file=sys.stderr)
        print("".join(exc.traceback)[-3000:], file=sys.stderr)
        return 1
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # the notebook could not be read or started: its name and why, no traceback
        print(f"FAILED {path.name}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(f"{path.name}: {time.perf_counter() - t0:.1f} s -> {page.name}", flush=True)
    return 0


def run_parallel(names: list[str], command: list[str], jobs: int, on_done=None, progress=None) -> int:
    """The notebooks ``names`` ``jobs`` at a time: ``command + ["--only", name]`` per notebook,
    each in its own process (and its own session, so a Ctrl-C reaches this process only), dependencies
    kept. On SIGINT or SIGTERM every running notebook is stopped with its kernel, and
    :class:`Interrupted` is raised naming the notebooks that finished. ``progress(done, total)`` is
    called every 0.2 s (:class:`twomass.core.progress.Ticker`: a bar, or a line every 5 s)."""
    todo = sorted(names, key=lambda n: PRIORITY.index(n) if n in PRIORITY else len(PRIORITY))
    running: dict = {}
    failed, done = False, []
    from twomass.core.signals import terminate_as_interrupt

    with terminate_as_interrupt():
        try:
            while (todo and not failed) or running:
                ready = startable(todo, running)
                while ready and len(running) < jobs and not failed:
                    n = ready.pop(0)
                    todo.remove(n)
                    running[n] = subprocess.Popen([*command, "--only", n], start_new_session=True)
                if not running:
                    break
                n, proc = _first_finished(running, lambda: progress and progress(len(done), len(names)))
                del running[n]
                failed = failed or proc.returncode != 0
                if proc.returncode == 0:
                    done.append(n)
                    if on_done is not None:
                        on_done(n)
        except KeyboardInterrupt:
            _stop(running.values())
            raise Interrupted(done) from None
    return 1 if failed else 0


class Interrupted(Exception):
    """The report was stopped by SIGINT or SIGTERM; ``done``: the notebooks that finished."""

    def __init__(self, done: list[str]):
        super().__init__(f"stopped after {len(done)} notebook(s)")
        self.done = done


@contextlib.contextmanager
def _worker_stops_quietly():
    """In a notebook's process, which the report stops with SIGTERM (or a Ctrl-C): end the kernel at
    once (it runs in a session of its own, which a signal to the worker's group does not reach),
    send what would still be printed while unwinding to /dev/null (the report says in one line what
    stopped), then unwind as a KeyboardInterrupt. Main thread only."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        _end_children()
        _quiet()
        raise KeyboardInterrupt

    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _end_children() -> None:
    """SIGKILL to the process group of every child of this process (its kernel), from /proc (Linux)."""
    import signal

    me = os.getpid()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == me:  # fields after the name: state, ppid, pgrp, ...
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(int(fields[2]), signal.SIGKILL)


def _quiet() -> None:
    """stdout and stderr to /dev/null (a stopped worker's unwinding prints nothing)."""
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)


def _stop(procs, grace: float = 0.5) -> None:
    """SIGTERM to each worker's process group (the worker ends its kernel), SIGKILL after ``grace`` s."""
    import signal

    procs = [p for p in procs if p.poll() is None]
    for p in procs:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def startable(todo: list, running) -> list:
    """The notebooks of ``todo`` (in its order) whose :data:`NEEDS` are neither to do nor running."""
    pending = set(todo) | set(running)
    return [n for n in todo if not (NEEDS.get(n, set()) & pending)]


def _first_finished(running: dict, tick=lambda: None):
    while True:
        for n, proc in running.items():
            if proc.poll() is not None:
                return n, proc
        tick()
        time.sleep(0.2)


def write_index(out: Path, move) -> Path:
    """``out/index.html``: the plant and move, a link to every page, each page's result sentence and
    its key results with units."""
    from twomass.core.quantity import fmt
    from twomass.core.symbols import plain

    rows = []
    for page in sorted(out.glob("[0-9][0-9]_*.html")):
        kept = out / "results" / f"{page.stem}.json"
        results = json.loads(kept.read_text()) if kept.exists() else []
        said = [r["value"] for r in results if r["label"] == "result"]
        cells = "".join(
            f"<tr><td>{html.escape(plain(r['label']))}</td><td>{html.escape(plain(_shown(r, fmt)))}</td></tr>"
            for r in results
            if r["label"] != "result"
        )
        rows.append(
            f'<h2><a href="{html.escape(page.name)}">{html.escape(page.stem.replace("_", " "))}</a></h2>'
            + "".join(f"<p><b>Result.</b> {html.escape(s)}</p>" for s in said)
            + (f"<table>{cells}</table>" if cells else "")
        )
    title = f"twomass report: plant {move.name}, θf {fmt(move.theta_f, 'rad')}, Umax {fmt(move.umax, 'N·m')}"
    describe = html.escape(move.describe()).replace("\n", "<br>")
    text = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}td{padding:2px 12px}"
        "tr:nth-child(odd){background:#f4f4f4}</style></head><body>"
        f"<h1>{html.escape(title)}</h1><p>{describe}</p>{''.join(rows)}"
        "<p>Figures: <a href='figures/'>figures/</a>; run sets: data/runs/.</p></body></html>"
    )
    path = out / "index.html"
    path.write_text(text)
    return path


def _shown(result: dict, fmt) -> str:
    value, unit = result["value"], result.get("unit", "")
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{value} {unit}".strip()
    if isinstance(value, int):
        return f"{value} {unit}".strip()
    return fmt(value, unit)


def build(
    out,
    *,
    plant=None,
    port=None,
    quick: bool = False,
    data=None,
    only=None,
    jobs: int = 2,
    notebooks=None,
    index: bool = True,
) -> int:
    """Execute the series for ``plant`` (a plant file; None: Table I) into ``out``; 0 on success.

    Parameters
    ----------
    out : path-like
        Pages, ``figures/``, ``results/`` and (default) ``data/`` go here.
    plant : path-like, optional
        Plant file with a ``[design]`` table; checked before any notebook starts.
    port : str, optional
        A real rig's serial port; None: the virtual rig.
    quick : bool
        The notebooks' QUICK mode (small, for CI).
    data : path-like, optional
        Where run sets go (default ``out/data``).
    only : list of str, optional
        Notebook number prefixes to run.
    jobs : int
        Notebooks at once, each in its own process.
    notebooks : path-like, optional
        The series' folder (default :func:`notebooks_folder`).
    index : bool
        Write ``out/index.html`` at the end.
    """
    from twomass.lab.notebook import read_move

    move = read_move(plant)  # a file without its move is refused before any work
    folder = Path(notebooks) if notebooks is not None else series_folder(move)
    paths = series(folder, only)
    if not paths and only is None:
        raise ValueError(f"no notebooks NN_*.py in {folder} (the series is in the source checkout)")
    out = Path(out).resolve()
    data = Path(data).resolve() if data is not None else out / "data"
    out.mkdir(parents=True, exist_ok=True)
    record = Record(out, plant, port, quick, folder) if index else None  # the top-level build keeps it
    if jobs > 1:
        command = [sys.executable, "-m", "twomass.lab.report", "--out", str(out), "--data", str(data)]
        command += ["--jobs", "1", "--no-index", "--notebooks", str(folder)]
        command += (["--quick"] if quick else []) + (["--params", str(plant)] if plant else [])
        command += ["--port", port] if port else []
        from twomass.core.progress import Ticker

        ticker = Ticker("report notebooks")
        try:
            code = run_parallel([p.name[:2] for p in paths], command, jobs, on_done=record.done if record else None,
                                progress=ticker)
        finally:
            ticker.close()
    else:
        params = parameters(folder, out, data, quick, plant, port)
        code = 0
        for p in paths:
            code = run_one(p, params, out)
            if code:
                break
            if record is not None:
                record.done(p.name[:2])
    if code == 0 and index:
        write_index(out, move)
        record.finish()
    return code


class Record:
    """``OUT/report.json`` (:class:`twomass.core.schema.report.ReportRecord`): the report's options
    and the notebooks done so far, so that ``twomass report --resume OUT`` runs only the rest."""

    def __init__(self, out: Path, plant, port, quick: bool, folder: Path):
        self.path = out / "report.json"
        old = read_record(out) if self.path.exists() else None
        self.data = {
            "format": "twomass-report/1", "params": str(Path(plant).resolve()) if plant else None,
            "port": port, "quick": bool(quick), "notebooks": str(Path(folder).resolve()),
            "done": old["done"] if old else [], "complete": False,
        }
        self._write()

    def done(self, name: str) -> None:
        self.data["done"] = sorted(set(self.data["done"]) | {name})
        self._write()

    def finish(self) -> None:
        self.data["complete"] = True
        self._write()

    def _write(self) -> None:
        from twomass.storage.runs import write_text_atomically

        write_text_atomically(self.path, json.dumps(self.data, indent=1) + "\n")


def read_record(out) -> dict:
    """The checked ``report.json`` of a report folder (SchemaError naming the file and the key)."""
    from twomass.core.schema.base import read_json, validate
    from twomass.core.schema.report import ReportRecord

    path = Path(out) / "report.json"
    return validate(ReportRecord, read_json(path, "report record"), f"report record {path}").model_dump()


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="pages, figures/ and results/ go here")
    ap.add_argument("--data", default=None, help="where run sets go (default OUT/data)")
    ap.add_argument("--params", default=None, help="plant file with a [design] table (default: Table I)")
    ap.add_argument("--port", default=None, help="serial port of a real rig (default: the virtual rig)")
    ap.add_argument("--quick", action="store_true", help="QUICK = True (small, for CI)")
    ap.add_argument("--only", nargs="*", help="notebook number prefixes to run, e.g. 02 03")
    ap.add_argument("--jobs", type=int, default=1, help="notebooks at once (default 1)")
    ap.add_argument("--notebooks", default=None, help="the series' folder (default: the checkout's)")
    ap.add_argument("--no-index", action="store_true", help="do not write index.html")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be at least 1, got {args.jobs}")
    try:
        from twomass.core.signals import terminate_as_interrupt

        stops = _worker_stops_quietly() if args.no_index else terminate_as_interrupt()  # --no-index: a worker
        with stops:
            return _build_from(args)
    except (KeyboardInterrupt, Interrupted):
        return 130


def _build_from(args) -> int:
    return build(
        args.out,
        plant=args.params,
        port=args.port,
        quick=args.quick,
        data=args.data,
        only=args.only,
        jobs=args.jobs,
        notebooks=args.notebooks,
        index=not args.no_index,
    )


if __name__ == "__main__":
    sys.exit(main())
