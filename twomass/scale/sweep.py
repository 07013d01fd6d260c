"""Design maps and Monte Carlo at scale, on Dask.

A *sweep* is a grid over design inputs (``theta_f``, ``umax``, ``T``, plant
fields, ``robust``, ``objective`` ...); each cell is an independent certified
minimum-time design.  A *Monte Carlo* draws many plants from given spreads and
simulates each design exactly on each plant.  Both spread over a Dask cluster —
a local one (processes) by default, or a user's scheduler by address — and
both write what finishes as it finishes, so an interrupted study keeps its
cells and a resumed one computes only the rest.

On disk (``out``)::

    cells.jsonl     one JSON object per finished cell, appended as it finishes
    sweep.parquet   the whole table once the sweep ends (also sweep.csv)
    sweep.json      what every cell was computed for: the plant, the fixed inputs, the axes
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twomass.core import limits
from twomass.design.lp import DesignProblem
from twomass.plant.model import Parameters

__all__ = [
    "GRID_NAMES",
    "parse_grid",
    "grid_cells",
    "design_cell",
    "SweepResult",
    "sweep",
    "MonteCarlo",
    "monte_carlo",
    "dask_client",
]

PLANT_FIELDS = ("J1", "J2", "k", "fc", "fs")
PROBLEM_FIELDS = ("theta_f", "umax", "umin", "robust", "robust_order", "objective", "eps", "intersample_step")
#: Names a grid axis may take.
GRID_NAMES = (*PROBLEM_FIELDS, "T", *PLANT_FIELDS)
#: What a chain's sweep varies or fixes (its plant is the chain file's; ``robust``: ``k``, ``k2``, ``J3``).
CHAIN_GRID_NAMES = ("theta_f", "umax", "T", "robust", "robust_order")
#: What each finished cell reports besides its grid values.
RESULT_KEYS = ("N", "tf", "feasible", "reason", "lp_solves", "seconds", "pulses", "stops", "omega1_min")


def parse_grid(items) -> dict:
    """``["theta_f=0.5,1,2", "robust=,k"]`` -> ``{"theta_f": [0.5, 1.0, 2.0], "robust": ["", "k"]}``.

    Numbers for numeric inputs; ``robust`` takes names joined by ``+`` (``k+J2``)
    and the empty string for nominal; ``robust_order`` 1 or 2 (the robust cells' order);
    ``objective`` takes objective names.
    """
    axes: dict = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or name not in GRID_NAMES:
            raise ValueError(
                f"grid axis must be NAME=V1,V2,... with NAME in {', '.join(GRID_NAMES)}, got {item!r}"
            )
        if name in axes:
            raise ValueError(f"grid axis {name} given twice")
        raw = [v.strip() for v in values.split(",")]
        if name in ("robust", "objective"):
            axes[name] = raw
        else:
            try:
                axes[name] = [float(v) for v in raw]
            except ValueError:
                raise ValueError(f"grid axis {name}: values must be numbers, got {values!r}") from None
            bad = [v for v, x in zip(raw, axes[name], strict=True) if not math.isfinite(x)]
            if bad:  # nan/inf would make no design and invalid JSON (NaN, Infinity)
                raise ValueError(f"grid axis {name}: values must be finite numbers, got {', '.join(bad)}")
            if name == "robust_order":
                bad = [v for v, x in zip(raw, axes[name], strict=True) if x not in (1, 2)]
                if bad:
                    raise ValueError(f"grid axis robust_order: values must be 1 or 2, got {', '.join(bad)}")
                axes[name] = [int(x) for x in axes[name]]
        if not raw or (name not in ("robust",) and "" in raw):
            raise ValueError(f"grid axis {name}: give at least one value")
    return axes


def grid_cells(axes: dict) -> list[dict]:
    """Every combination of the axes, in order (the last axis varies fastest)."""
    names = list(axes)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes.values())]


#: Version of a cell's record in ``cells.jsonl``; part of every cell's key.
CELL_SCHEMA = "twomass-sweep-cell/2"


def _cell_key(values: dict, params: dict, base: dict) -> str:
    """A cell's key: every input of its answer (plant, fixed inputs, grid values, the record's schema)."""
    import hashlib

    inputs = {"schema": CELL_SCHEMA, "params": params, "base": base, "cell": values}
    return hashlib.sha256(json.dumps(inputs, sort_keys=True, default=str).encode()).hexdigest()


def _cell_inputs(merged: dict, params: dict) -> tuple[Parameters, dict]:
    """A cell's plant and its :class:`DesignProblem` keywords from its merged inputs (``robust``
    given as ``"k+J2"`` becomes a tuple); raises on a bad plant."""
    plant = Parameters.from_dict({**params, **{k: merged[k] for k in PLANT_FIELDS if k in merged}})
    kw = {k: merged[k] for k in PROBLEM_FIELDS if k in merged}
    robust = kw.get("robust", ())
    if isinstance(robust, str):
        kw["robust"] = tuple(r for r in robust.split("+") if r)
    if "robust_order" in kw:  # the order of the robust cells; a nominal cell has no sensitivities
        kw["robust_order"] = int(kw["robust_order"]) if kw.get("robust") else 1
    return plant, kw


def design_cell(values: dict, params: dict, base: dict) -> dict:
    """One cell: the certified minimum-time design for ``base`` with ``values`` changed.

    Never raises: a cell that has no design, or bad inputs, reports
    ``feasible`` False with its ``reason``.
    """
    from twomass.design.search import min_time

    merged = {**base, **values}
    out = dict(values)
    t0 = time.perf_counter()
    if "chain" in params:  # a chain of n disks: its own LP and proof
        out.update(_chain_cell(merged, params["chain"]))
        out["seconds"] = time.perf_counter() - t0
        return out
    try:
        plant, kw = _cell_inputs(merged, params)
        # parallel=False: the sweep keeps every core busy with cells already
        missing = [k for k in ("theta_f", "umax", "T") if k not in merged]
        if missing:  # the move is the user's: given on the grid or in base, never defaulted
            raise ValueError(f"cell has no {', '.join(missing)}: give it as a grid axis or in base")
        design = min_time(DesignProblem(plant, **kw), T=float(merged["T"]), parallel=False)
        out.update(
            N=design.N,
            tf=design.tf,
            feasible=design.feasible,
            reason=design.reason,
            lp_solves=design.lp_solves,
            pulses=design.pulses if design.feasible else None,
            stops=design.stops,
            omega1_min=design.omega1_min,
        )
    except Exception as exc:  # noqa: BLE001 - a cell's failure is its result, the sweep goes on
        out.update(N=None, tf=None, feasible=False, reason=f"{type(exc).__name__}: {exc}", lp_solves=0)
        out.update(pulses=None, stops=None, omega1_min=None)
    out["seconds"] = time.perf_counter() - t0
    return out


def _chain_cell(merged: dict, arrays: dict) -> dict:
    """One chain cell (:func:`twomass.design.chain.min_time_chain`): the same keys as a two-mass
    cell's; ``reason`` is the certificate, ``stops`` the exact simulation's stops before tf."""
    from twomass.design.chain import ChainProblem, min_time_chain
    from twomass.plant.chain import Chain

    try:
        missing = [k for k in ("theta_f", "umax", "T") if k not in merged]
        if missing:
            raise ValueError(f"cell has no {', '.join(missing)}: give it as a grid axis or in base")
        robust, order = _chain_robust(merged)
        problem = ChainProblem(Chain(**arrays), float(merged["theta_f"]), float(merged["umax"]), robust=robust,
                               robust_order=order)
        design = min_time_chain(problem, float(merged["T"]))
        check = design.check() if design.feasible else {}
        return {"N": design.N, "tf": design.tf if design.feasible else None, "feasible": design.feasible,
                "reason": design.certificate(), "lp_solves": len(design.trials), "pulses": None,
                "stops": check.get("exact_events_before_tf"), "omega1_min": check.get("omega1_min")}
    except Exception as exc:  # noqa: BLE001 - a cell's failure is its result, the sweep goes on
        return {"N": None, "tf": None, "feasible": False, "reason": f"{type(exc).__name__}: {exc}", "lp_solves": 0,
                "pulses": None, "stops": None, "omega1_min": None}


def _chain_robust(merged: dict) -> tuple[tuple, int]:
    """A chain cell's ``(robust names, order)``: ``robust`` given as ``"k+J3"`` (or a sequence), the
    order 1 for a nominal cell (it has no sensitivities)."""
    robust = merged.get("robust", ())
    robust = tuple(r for r in robust.split("+") if r) if isinstance(robust, str) else tuple(robust)
    return robust, int(merged.get("robust_order", 1)) if robust else 1


def _plant_record(params) -> dict:
    """What every cell's plant is, as the cells' keys and ``sweep.json`` record it: a two-mass plant's
    fields, or ``{"chain": arrays}`` for a chain (whose axes are only :data:`CHAIN_GRID_NAMES`)."""
    from twomass.plant.chain import Chain

    if isinstance(params, Parameters):
        return params.as_dict()
    if isinstance(params, Chain):
        return {"chain": params.arrays()}
    raise ValueError(f"params must be a Parameters object or a Chain (the plant), got {params!r}")


@dataclass
class SweepResult:
    """A finished (or interrupted) sweep: one row per cell.

    Attributes
    ----------
    frame : pandas.DataFrame
        Grid values under their names, then :data:`RESULT_KEYS` (tf in s).
    axes : dict
        The grid.
    path : Path or None
        Where it is stored.
    computed : int
        Cells computed in this call (the rest came from disk).
    params : dict or None
        The plant every cell starts from (N·m·s², N·m/rad, N·m), before its own axes.
    base : dict or None
        The inputs every cell shares (``T`` s, ``theta_f`` rad, ``umax`` N·m, ``robust`` ...).
    """

    frame: object
    axes: dict
    path: Path | None = None
    computed: int = 0
    params: dict | None = None
    base: dict | None = None

    def to_json(self) -> dict:
        """``{"cells": [...]}``: each cell's grid values and its N, tf, feasible, reason (the CLI
        contract); beside it ``params`` and ``base``, what every cell was computed for, when known."""
        cells = []
        for row in self.frame.to_dict("records"):
            cells.append({k: _plain(v) for k, v in row.items()})
        out = {"cells": cells}
        if self.params is not None:
            out["params"] = dict(self.params)
        if self.base is not None:
            out["base"] = {k: _plain(v) for k, v in self.base.items()}
        return out

    def describe(self) -> str:
        """One line: what every cell shares (the plant and the fixed inputs)."""
        params = self.params or {}
        if "chain" in params:
            from twomass.plant.chain import Chain

            plant = Chain(**params["chain"]).describe()
        else:
            plant = ", ".join(f"{k} {v:.4g}" for k, v in params.items() if isinstance(v, int | float))
        fixed = ", ".join(f"{k} {v if isinstance(v, str) else format(v, '.4g')}" for k, v in (self.base or {}).items())
        return f"every cell: plant {plant or '(not recorded)'}; {fixed or 'no fixed inputs'} (SI units)"

    def map(self, value: str = "tf", x: str | None = None, y: str | None = None):
        """``value`` as a 2-D table over two axes (rows ``y``, columns ``x``), other axes fixed."""
        names = list(self.axes)
        x = x or names[0]
        y = y or (names[1] if len(names) > 1 else None)
        if y is None:
            return self.frame.set_index(x)[value]
        return self.frame.pivot_table(index=y, columns=x, values=value, aggfunc="first")

    def plot(self, value: str = "tf", x: str | None = None, y: str | None = None, ax=None):
        """Heat map of ``value`` over two axes (or a line over one)."""
        from twomass.analysis.plots import plot_sweep

        return plot_sweep(self, value=value, x=x, y=y, ax=ax)


def _plain(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def _connect(Client, scheduler: str, timeout: float):
    """``Client(scheduler)`` within ``timeout`` s, else ``ConnectionError``.

    Dask's own ``timeout`` does not cover a listener that accepts and never
    answers (the handshake waits for ever), so the connection is made in a
    daemon thread and abandoned past the deadline.
    """
    import threading

    box: dict = {}

    def connect():
        try:
            box["client"] = Client(scheduler, timeout=timeout)
        except BaseException as exc:  # noqa: BLE001 - OSError, TimeoutError, a foreign server's garbage
            box["error"] = exc

    import time

    thread = threading.Thread(target=connect, name="dask-connect", daemon=True)
    t0 = time.monotonic()
    thread.start()
    thread.join(timeout)
    if "client" in box:
        return box["client"]
    waited = time.monotonic() - t0
    if "error" in box:  # it answered, with something that is not a Dask scheduler's handshake
        exc = box["error"]
        raise ConnectionError(
            f"scheduler {scheduler} is not a Dask scheduler: its answer was refused after {waited:.3g} s "
            f"({type(exc).__name__}: {str(exc)[:120]})"
        )
    raise ConnectionError(f"scheduler {scheduler} did not answer within {timeout:g} s (--connect-timeout)")


#: Dask settings for the local cluster's workers (the nannies hand this process's configuration to
#: them): no statistical profiler (a thread that samples every task's stack every 10 ms) and the
#: event loop's watchdogs at a slower pace (its tick every 20 ms, the system monitor every 0.5 s):
#: they took the GIL from the tasks, whose CPU per cell was 40 % above one process's.
WORKER_CONFIG = {
    # Dask's default also sets MALLOC_TRIM_THRESHOLD_, which fixes glibc's mmap threshold at 128 KiB:
    # every array above it is mapped and unmapped afresh (page faults), where one process's malloc
    # raises the threshold and reuses the memory; left out, the BLAS threads stay at one
    "distributed.nanny.pre-spawn-environ": {
        "OMP_NUM_THREADS": 1,
        "MKL_NUM_THREADS": 1,
        "OPENBLAS_NUM_THREADS": 1,
    },
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
}


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None, connect_timeout: float = 30.0):
    """A Dask client: on the scheduler at ``scheduler`` (an address), or a local cluster of processes.

    The local cluster has one single-threaded worker per core (LP solvers and
    numpy are not made faster by threads here), no dashboard, and workers that
    load the design stack as they start (:mod:`twomass.scale.worker`).  A scheduler
    that does not answer as one within ``connect_timeout`` (s) — nothing
    listening, a listener that never answers, another kind of server — is a
    ``ConnectionError`` naming the address, not a hang.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler:
        if not (math.isfinite(connect_timeout) and 0 < connect_timeout <= 600):
            raise ValueError(f"connect_timeout must be 0 .. 600 s, got {connect_timeout!r}")
        client = _connect(Client, scheduler, connect_timeout)
        try:
            yield client
        finally:
            client.close()
        return
    import logging
    import os

    import dask

    from twomass.core.threads import ENV_VARS

    workers = n_workers or max(1, os.cpu_count() or 1)
    with (
        dask.config.set(WORKER_CONFIG),
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            # the scheduler's HTTP server (health, metrics) on a free port: on 8787, a second cluster on
            # the machine (another sweep, a test beside it) warned "Port 8787 is already in use"
            scheduler_kwargs={"dashboard_address": ":0"},
            env={name: "1" for name in ENV_VARS},  # one BLAS thread per worker, set before numpy loads
            preload=["twomass.scale.worker"],  # the design stack loaded while the cluster starts
            # a task's error reaches the client as its exception; what the workers would log as the
            # cluster closes under them (a Ctrl-C, a SIGTERM) is the stop itself, said in one line
            silence_logs=logging.CRITICAL,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _done_cells(path: Path) -> dict:
    """Cells already finished in ``path/cells.jsonl``, by key (:func:`_cell_key`).

    The file is the tool's own: a line that is not one of its cell records
    (not JSON, no ``_key``/``_schema``, another schema) is refused with the
    path and line named, before anything is computed or appended; only a
    last line cut short by a crash (no newline at its end) is left out.
    Cells computed under other inputs have other keys and are not reused.
    """
    done = {}
    f = path / "cells.jsonl"
    if not f.exists():
        return done
    text = f.read_text()
    lines = text.split("\n")
    cut = lines.pop()  # "" when the file ends with a newline, else a line cut short
    if cut:
        try:
            json.loads(cut)
        except json.JSONDecodeError:
            pass  # cut short by a crash mid-write: recomputed
        else:
            lines.append(cut)
    for n, line in enumerate(lines, start=1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            row = None
        if not (
            isinstance(row, dict)
            and isinstance(row.get("_key"), str)
            and row.get("_schema") == CELL_SCHEMA
            and {"N", "tf", "feasible", "reason"} <= set(row)
        ):
            raise ValueError(
                f"{f}: line {n} is not a twomass sweep cell ({CELL_SCHEMA}); this folder holds another "
                "file or another version's cells: choose another --out"
            )
        key = row.pop("_key")
        row.pop("_schema")
        done[key] = row
    return done


def _drop_cut_tail(f: Path) -> None:
    """Cut a last line left half-written by a crash, so that appends start on a line of their own."""
    if not f.exists():
        return
    data = f.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(f, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def sweep(
    axes: dict,
    *,
    params: Parameters,
    base: dict | None = None,
    out: str | Path | None = None,
    scheduler: str | None = None,
    serial: bool = False,
    n_workers: int | None = None,
    progress=False,
    connect_timeout: float = 30.0,
) -> SweepResult:
    """Certified minimum-time designs over a grid of inputs.

    Parameters
    ----------
    axes : dict
        Axis name (:data:`GRID_NAMES`) to its values, e.g. ``{"theta_f": [0.5, 1, 2]}``;
        or parse ``--grid`` strings with :func:`parse_grid`.
    params : Parameters
        The plant; axes ``J1``... change it per cell.
    base : dict, optional
        Fixed design inputs for every cell (``T``, ``robust``, ``umax`` ...).  The
        move of every cell — ``theta_f`` (rad), ``umax`` (N·m), ``T`` (s) — must
        come from an axis or from here: nothing is defaulted.
    out : path-like, optional
        Directory for ``cells.jsonl`` and ``sweep.parquet``; cells found there
        are not recomputed.
    scheduler : str, optional
        Address of a Dask scheduler; default: a local cluster of processes.
    serial : bool
        No Dask: one cell after the other in this process (a reference).
    progress : bool or callable
        True: a tqdm bar (a widget in a notebook); a callable: ``progress(done, total)`` after each
        cell (:class:`twomass.core.progress.Ticker`: a bar on a terminal, else a line every 5 s).
    connect_timeout : float
        Seconds to wait for ``scheduler`` to answer (:func:`dask_client`).

    Returns
    -------
    SweepResult
    """
    import pandas as pd

    pdict = _plant_record(params)
    names = CHAIN_GRID_NAMES if "chain" in pdict else GRID_NAMES
    for name in list(axes) + list(base or {}):
        if name not in names:
            raise ValueError(f"unknown design input {name!r}{' for a chain' if 'chain' in pdict else ''}; "
                             f"choose from {', '.join(names)}")
    missing = [k for k in ("theta_f", "umax", "T") if k not in axes and k not in (base or {})]
    if missing:
        raise ValueError(f"sweep: no {', '.join(missing)} for the cells: give each as an axis or in base")
    base = dict(base or {})
    cells = grid_cells(axes)
    path = Path(out) if out is not None else None
    done: dict = {}
    if path is not None:
        path.mkdir(parents=True, exist_ok=True)
        done = _done_cells(path)  # refuses a file that is not ours, before any work
        _drop_cut_tail(path / "cells.jsonl")
    keys = [_cell_key(c, pdict, base) for c in cells]
    todo = [c for c, key in zip(cells, keys, strict=True) if key not in done]
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cells), initial=len(cells) - len(todo), desc="sweep", unit="cell")
    sink = open(path / "cells.jsonl", "a") if path is not None else None
    try:
        for values, row in _compute(todo, pdict, base, scheduler, serial, n_workers, connect_timeout):
            key = _cell_key(values, pdict, base)
            done[key] = row
            if sink is not None:  # on disk as it finishes: Ctrl-C keeps what is done
                sink.write(json.dumps({"_key": key, "_schema": CELL_SCHEMA, **row}) + "\n")
                sink.flush()
            if bar is not None:
                bar.update()
            elif callable(progress):
                progress(_count(done, keys), len(cells))
    finally:
        if sink is not None:
            sink.close()
        if bar is not None:
            bar.close()
    frame = pd.DataFrame([done[key] for key in keys])
    if path is not None:
        frame.to_csv(path / "sweep.csv", index=False)
        record = {"schema": CELL_SCHEMA, "params": pdict, "base": base, "axes": axes}
        (path / "sweep.json").write_text(json.dumps(record, indent=1, default=_plain) + "\n")
        with contextlib.suppress(ImportError):
            frame.assign(reason=frame["reason"].astype("string")).to_parquet(
                path / "sweep.parquet", index=False
            )
    return SweepResult(frame, axes, path, len(todo), params=pdict, base=base)


def _count(done: dict, keys) -> int:
    """How many of the grid's cells are finished."""
    return sum(key in done for key in keys)


def _compute(todo, pdict, base, scheduler, serial, n_workers, connect_timeout=30.0):
    """Yield ``(values, row)`` of finished cells (in the order they finish on a cluster)."""
    if not todo:
        return
    if serial:
        for values in todo:
            yield values, design_cell(values, pdict, base)
        return
    from dask.distributed import as_completed

    with dask_client(scheduler, n_workers, connect_timeout) as client:
        futures = {
            client.submit(
                design_cell, values, pdict, base, pure=False, priority=_cost(values, pdict, base)
            ): values
            for values in todo
        }
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _cost(values: dict, params: dict, base: dict) -> float:
    """A cell's expected cost, to start the dearest first (the last cells then even out the
    workers): its samples at the rigid-body time, times its sensitivity blocks; 0 when the cell's
    inputs do not give one (the cell itself says why)."""
    from twomass.plant.model import rigid_body_time

    merged = {**base, **values}
    if "chain" in params:  # samples of the rigid-body bound, times the sensitivity blocks
        from twomass.plant.chain import Chain

        try:
            robust, order = _chain_robust(merged)  # an order only: "k" (every spring) counts as one block
            blocks = 1 + len(robust) * order
            return float(Chain(**params["chain"]).rigid_body_time(float(merged["theta_f"]), float(merged["umax"]))
                         / float(merged["T"]) * blocks)
        except Exception:  # noqa: BLE001 - only an order
            return 0.0
    try:
        plant, kw = _cell_inputs(merged, params)
        blocks = 1 + len(kw.get("robust", ())) * kw.get("robust_order", 1)
        samples = rigid_body_time(plant, abs(float(merged["theta_f"])), float(merged["umax"])) / float(
            merged["T"]
        )
        return float(samples * blocks)
    except Exception:  # noqa: BLE001 - only an order: a bad cell reports itself when it runs
        return 0.0


# -- Monte Carlo -----------------------------------------------------------------
@dataclass
class MonteCarlo:
    """Exact simulations of each design on many drawn plants.

    Attributes
    ----------
    frame : pandas.DataFrame
        One row per (design, plant): ``design``, ``plant``, the drawn fields,
        ``error1`` and ``error2`` (final error, rad), ``spring_p2p`` (residual
        spring torque peak-to-peak after tf, N·m), ``peak_spring`` (N·m),
        ``stops`` (of inertia 1 before the end of the profile).
    theta_f : float
        Target, rad.
    """

    frame: object
    theta_f: float

    def summary(self):
        """Per design: percentiles of the final error (% of theta_f) and the vibration measures."""
        f = self.frame.assign(error1_pct=100 * self.frame["error1"] / self.theta_f)
        return f.groupby("design").agg(
            plants=("plant", "count"),
            error1_pct_p5=("error1_pct", lambda s: s.quantile(0.05)),
            error1_pct_median=("error1_pct", "median"),
            error1_pct_p95=("error1_pct", lambda s: s.quantile(0.95)),
            spring_p2p_median=("spring_p2p", "median"),
            peak_spring_median=("peak_spring", "median"),
            runs_with_stops=("stops", lambda s: int((s > 0).sum())),
        )

    def plot(self, value: str = "error1", ax=None):
        """Histogram of ``value`` per design."""
        from twomass.analysis.plots import plot_monte_carlo

        return plot_monte_carlo(self, value=value, ax=ax)


def _simulate_batch(designs: dict, draws: list[dict], theta_f: float, settle: float) -> list[dict]:
    """Simulate every design on every drawn plant of one batch (runs on a worker): all plants of
    the batch at once, by the batched exact simulator (:func:`twomass.plant.batch.simulate_batch`)."""
    from twomass.plant.batch import FIELDS, PlantBatch, simulate_batch

    arrays = {f: np.array([float(d.get(f, 0.0)) for d in draws]) for f in FIELDS}
    plants = PlantBatch(**arrays)
    rows = []
    for name, (u, T) in designs.items():
        u = np.asarray(u, dtype=float)
        tf = len(u) * T
        out = simulate_batch(plants, u, T, t_end=tf + settle, states=False, after=tf)
        stops = out.stops_before(tf - T)
        for i, draw in enumerate(draws):
            rows.append(
                {
                    "design": name,
                    "plant": draw["plant"],
                    **{k: draw[k] for k in PLANT_FIELDS},
                    "error1": float(out.final[i, 0] - theta_f),
                    "error2": float(out.final[i, 1] - theta_f),
                    "spring_p2p": float(out.extra["spring_p2p"][i]),
                    "peak_spring": float(out.extra["peak_spring"][i]),
                    "stops": int(stops[i]),
                }
            )
    return rows


def monte_carlo(
    designs: dict,
    params: Parameters,
    spread: dict,
    *,
    plants: int = 1000,
    theta_f: float,
    seed: int = 0,
    settle: float = 1.0,
    batch: int = 250,
    scheduler: str | None = None,
    serial: bool = False,
    n_workers: int | None = None,
) -> MonteCarlo:
    """Simulate each design ``{name: (u, T)}`` exactly on ``plants`` plants drawn around ``params``.

    Parameters
    ----------
    designs : dict
        Name to ``(u, T)``: torques, N·m, and step, s.
    params : Parameters
        The centre of the draws.
    spread : dict
        Relative standard deviation per field, e.g. ``{"fc": 0.05, "fs": 0.05, "k": 0.02}``
        (normal, truncated to keep every field positive and ``fs >= fc``); or
        :func:`spread_from_ci` of an identification.
    plants : int
        Number of plants.
    seed : int
        Seed of the draws: the same seed, the same plants, on any cluster.
    batch : int
        Plants per Dask task.
    """
    import pandas as pd

    unknown = set(spread) - set(PLANT_FIELDS)
    if unknown:
        raise ValueError(
            f"spread: unknown field(s) {', '.join(sorted(unknown))}; choose from {', '.join(PLANT_FIELDS)}"
        )
    limits.check_count("plants", plants, limits.MAX_PLANTS)
    limits.check_count("batch", batch, limits.MAX_PLANTS)
    draws = _draw_plants(params, spread, plants, seed)
    batches = [draws[i : i + batch] for i in range(0, len(draws), batch)]
    designs = {k: (np.asarray(u, dtype=float).tolist(), float(T)) for k, (u, T) in designs.items()}
    rows: list = []
    if serial:
        for b in batches:
            rows += _simulate_batch(designs, b, theta_f, settle)
    else:
        with dask_client(scheduler, n_workers) as client:
            futures = client.map(
                _simulate_batch, [designs] * len(batches), batches, theta_f=theta_f, settle=settle
            )
            for part in client.gather(futures):
                rows += part
    frame = pd.DataFrame(rows).sort_values(["design", "plant"], kind="stable").reset_index(drop=True)
    return MonteCarlo(frame, theta_f)


def _draw_plants(params: Parameters, spread: dict, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    base = params.as_dict()
    out = []
    for i in range(n):
        d = dict(base)
        for k in PLANT_FIELDS:
            s = spread.get(k, 0.0)
            if s:
                d[k] = base[k] * max(0.05, 1.0 + s * rng.standard_normal())
        d["fs"] = max(d["fs"], d["fc"])
        d["plant"] = i
        out.append(d)
    return out


def spread_from_ci(ci95: dict, params: Parameters) -> dict:
    """Relative standard deviations from an identification's 95 % half-widths (same units as the fields)."""
    return {k: float(v) / 1.96 / getattr(params, k) for k, v in ci95.items() if k in PLANT_FIELDS}
