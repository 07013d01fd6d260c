"""Run sets on disk: one CSV per run plus JSON metadata, the same for the rig and the virtual rig.

Layout of a run set directory ``NAME/``::

    runset.json        what was run: profile hash, parameters, configuration, software version
    profile.csv        the profile, columns t (s), u (N·m)
    run_000.csv        one run: t (s), theta1, theta2 (rad, as measured), u (N·m, commanded), ...
    run_000.json       its metadata: complete flag, timestamps, samples, sha256 of the CSV, ...

A run is written as it is recorded (``run_000.csv.part``, rows flushed as they
come) and finished atomically: the CSV is renamed into place and its JSON
written through a temporary file and ``os.replace``.  An aborted run is kept,
renamed and marked ``"complete": false`` with the reason.  Loading validates
every file and raises :class:`RunSetError` naming the file and the problem.
No pickle anywhere: a person can open every file.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import hashlib
import json
import math
import os
import re
import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twomass.core.errors import DiskError, RunSetError

__all__ = [
    "FORMAT",
    "RunSetError",
    "DiskError",
    "Run",
    "RunSet",
    "RunWriter",
    "create_runset",
    "next_index",
    "writer_lock",
    "being_written",
    "signals_deferred",
    "profile_sha256",
    "load",
    "measure",
    "measure_chain",
]

FORMAT = "twomass-runset/1"
REQUIRED_COLUMNS = ("t", "theta1", "theta2", "u")


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def profile_sha256(t, u) -> str:
    """Hash of a profile (its CSV text as this module writes it)."""
    return hashlib.sha256(_profile_text(t, u).encode()).hexdigest()


def _profile_text(t, u) -> str:
    rows = ["t,u"] + [f"{ti:.10g},{ui:.10g}" for ti, ui in zip(t, u, strict=True)]
    return "\n".join(rows) + "\n"


def enclosing_runset(path) -> Path | None:
    """The run set folder ``path`` lies in (a folder above it holds ``runset.json``), or None."""
    here = Path(path).absolute()
    for folder in (here, *here.parents) if here.is_dir() else here.parents:
        if (folder / "runset.json").is_file():
            return folder
    return None


def write_text_atomically(path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it and ``os.replace``: never half a file."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()  # a half-written copy: the file itself is as it was
        raise


def _write_json(path: Path, data: dict) -> None:
    write_text_atomically(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def undefined_as_null(value):
    """``value`` with every NaN or infinity as None, through dicts, lists and tuples: JSON says
    null, never NaN (a measure not defined for a run, an interval not known)."""
    if isinstance(value, dict):
        return {k: undefined_as_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [undefined_as_null(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def create_runset(
    path,
    *,
    name: str | None = None,
    source: str,
    profile_t,
    profile_u,
    T: float,
    params: dict,
    extra: dict | None = None,
    existing: str = "append",
) -> Path:
    """Create a run set directory and its metadata, or reuse one of the same profile.

    Nothing already on disk is ever replaced or deleted.

    Parameters
    ----------
    path : path-like
        Directory of the run set.
    source : str
        ``"virtual"`` or ``"rig"``.
    profile_t, profile_u : array_like
        Profile sample times (s) and torques (N·m).
    T : float
        Profile step (s).
    params : dict
        Plant parameters the profile was designed for.
    extra : dict, optional
        More metadata (rig configuration, variation model, design info ...).
    existing : {"append", "refuse"}
        For a directory that already holds a run set of the same profile:
        add new runs after the last one (``"append"``), or refuse.  A set of
        another profile, or a non-empty directory that is no run set, is
        always refused.
    """
    from twomass import __version__

    if existing not in ("append", "refuse"):
        raise ValueError(f"existing must be 'append' or 'refuse', got {existing!r}")
    path = Path(path)
    meta_path = path / "runset.json"
    digest = profile_sha256(profile_t, profile_u)
    if meta_path.exists():
        old = _load_json(meta_path)
        if old.get("profile", {}).get("sha256") != digest:
            raise RunSetError(
                f"{meta_path}: holds runs of another profile (sha256 {old.get('profile', {}).get('sha256')}); "
                "choose another directory"
            )
        if existing == "refuse" and next_index(path) > 0:
            raise RunSetError(
                f"{path}: already holds {next_index(path)} run(s) of this profile; refusing to add more "
                "(delete the directory or choose another)"
            )
        _check_same_configuration(meta_path, old, {"source": source, "params": dict(params), **(extra or {})})
        _check_writable(path)
        return path  # reused as it is: its metadata stays what it was
    if path.exists() and any(path.iterdir()):
        raise RunSetError(f"{path}: exists and is not an empty directory or a run set; nothing written")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunSetError(
            f"{path}: cannot create the run set ({exc.strerror or exc}); nothing was run"
        ) from None
    _check_writable(path)
    (path / "profile.csv").write_text(_profile_text(profile_t, profile_u))
    meta = {
        "format": FORMAT,
        "name": name or path.name,
        "source": source,
        "created": _now(),
        "software_version": __version__,
        "profile": {"file": "profile.csv", "sha256": digest, "T": float(T), "samples": len(profile_u)},
        "params": dict(params),
    }
    meta.update(extra or {})
    _write_json(meta_path, meta)
    return path


#: Metadata that may differ between the runs of one set (the rest describes every run in it):
#: how many were planned, the seed, the link's words, the pause, the port (a virtual rig's pty
#: changes every session), where the profile file and the plant's description came from (the
#: profile's digest and the plant's values are compared).
_PER_APPEND = frozenset({"runs_planned", "seed", "link", "pause", "port", "profile_file", "plant_source"})
#: Rig settings of the link's robustness only (they change no recorded value).
_LINK_TOLERANCES = frozenset(
    {"timeout", "retries", "resync_budget", "reply_delay", "enable_wait", "max_late_periods"}
)


def _comparable(key: str, value):
    if key == "rig_config" and isinstance(value, dict):
        # no more encoders is what a set recorded before the setting existed says
        return {k: v for k, v in value.items()
                if k not in _LINK_TOLERANCES and not (k == "more_encoder_commands" and not v)}
    return value


def _check_same_configuration(meta_path: Path, old: dict, new: dict) -> None:
    """Refuse to add runs recorded under another configuration to a set (one set, one configuration).

    The set's metadata describes every run in it, so the plant, the source,
    the clock, the rig's conversions and limits, the variation model and what
    the profile was designed for must be what they were.
    """
    for key, value in new.items():
        if key in _PER_APPEND:
            continue
        was, now = _comparable(key, old.get(key)), _comparable(key, json.loads(json.dumps(value)))
        if was != now:
            if isinstance(was, dict) and isinstance(now, dict):
                diff = sorted(k for k in set(was) | set(now) if was.get(k) != now.get(k))
                key, was, now = f"{key}.{diff[0]}", was.get(diff[0]), now.get(diff[0])
            raise RunSetError(
                f"{meta_path}: the set's runs were recorded with {key} = {was!r}, these would be {now!r}; "
                "one set holds one configuration: choose another directory"
            )


def _check_writable(path: Path) -> None:
    """Refuse a run set directory where files cannot be created (read-only, full), before any run."""
    probe = path / f".write-probe-{os.getpid()}"
    try:
        with open(probe, "x") as f:
            f.write("0" * 4096)  # a run needs room for at least its first rows
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        raise RunSetError(f"{path}: cannot write here ({exc.strerror or exc}); nothing was run") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()


_RUN_NAME = re.compile(r"run_(\d{3,})\.(csv|json|csv\.part)$")


def next_index(path) -> int:
    """The index a new run of the set in ``path`` gets: one past every run file there."""
    found = [int(m.group(1)) for f in Path(path).glob("run_*") if (m := _RUN_NAME.match(f.name))]
    return max(found) + 1 if found else 0


def being_written(path) -> str | None:
    """The pid (as text) of the process that holds ``path``'s writer lock now, or None.

    Read-only: it opens the lock file only if it exists and releases at once what it takes.
    """
    import fcntl

    lock = Path(path) / ".lock"
    if not lock.is_file():
        return None
    with open(lock) as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return f.read().strip() or "unknown"
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return None


@contextlib.contextmanager
def writer_lock(path):
    """Hold the one-writer lock of a run set (``.lock``, flock); RunSetError if another holds it.

    The lock file is removed when the writer is done, so a finished set holds no ``.lock``; one left
    by a killed writer holds no lock (the kernel released it) and goes with the next writer.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    f = _locked(path / ".lock")
    try:
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path / ".lock")  # while still held: a writer waiting on this file retries
        f.close()


def _locked(lock: Path):
    """The lock file opened and flocked, on the file that is at ``lock`` now (not one unlinked by
    the writer before); RunSetError naming the holder when another process holds it."""
    import fcntl

    for _ in range(100):
        f = open(lock, "a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            f.close()
            raise RunSetError(f"{lock.parent}: another writer holds this run set (pid {holder})") from None
        try:
            same = os.fstat(f.fileno()).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return f
        f.close()  # the last writer removed this file between our open and our lock: take the new one
    raise RunSetError(f"{lock.parent}: its lock file keeps changing; another writer is starting and stopping")


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM until the block is done (main thread, POSIX; else no-op)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class RunWriter:
    """Writes one run as it is recorded; finish or abort it exactly once.

    Usage::

        with RunWriter(runset_dir, index, columns) as w:
            for row in samples:
                w.append(row)
            w.finish(extra_meta)
        # leaving the block without finish() (an exception, Ctrl-C) aborts the run:
        # the rows so far are kept and marked incomplete.
    """

    def __init__(
        self,
        runset: str | Path,
        index: int,
        columns=REQUIRED_COLUMNS,
        meta: dict | None = None,
        flush_every: int = 50,
    ):
        self.dir = Path(runset)
        self.index = int(index)
        self.columns = tuple(columns)
        missing = [c for c in REQUIRED_COLUMNS if c not in self.columns]
        if missing:
            raise ValueError(f"run columns must include {', '.join(missing)}")
        self.stem = f"run_{self.index:03d}"
        self.part = self.dir / f"{self.stem}.csv.part"
        self.final = self.dir / f"{self.stem}.csv"
        self.meta_path = self.dir / f"{self.stem}.json"
        self.meta = {"index": self.index, "complete": False, "samples": 0, "started": _now(), **(meta or {})}
        taken = [p.name for p in (self.part, self.final, self.meta_path) if p.exists()]
        if taken:
            raise RunSetError(f"{self.dir}: {', '.join(taken)} exist(s); runs are never overwritten")
        self._n = 0
        self._flush_every = flush_every
        self.closed = False
        self.write_error: OSError | None = None
        self._f = open(self.part, "x", newline="")
        try:
            self._w = csv.writer(self._f)
            self._w.writerow(self.columns)
            self._f.flush()  # the header on disk at once: a kill before the first flush leaves a loadable run
            _write_json(self.meta_path, {**self.meta, "recording": True, "columns": list(self.columns)})
        except OSError as exc:  # nothing recorded yet: take back the run's files, say where
            self._drop_unwritten()
            for p in (self.part, self.meta_path):
                with contextlib.suppress(OSError):
                    p.unlink()
            self.closed = True
            raise DiskError(
                f"{self.part}: cannot write ({exc.strerror or exc}); this run was not started"
            ) from None

    def append(self, row) -> None:
        """Append one sample (values in the order of ``columns``).

        A write that fails (a full disk, a lost mount) ends the run: RunSetError
        naming the file; what reached the disk stays, marked incomplete.
        """
        try:
            self._w.writerow([f"{float(v):.12g}" for v in row])
            self._n += 1
            if self._n % self._flush_every == 0:
                self._f.flush()
        except OSError as exc:
            raise self._write_failed(exc) from None

    def _write_failed(self, exc: OSError) -> RunSetError:
        self.write_error = exc
        return DiskError(f"{self.part}: cannot write ({exc.strerror or exc}); the run stops here")

    def extend(self, rows) -> None:
        for row in rows:
            self.append(row)

    def _close(self, complete: bool, extra: dict) -> Path:
        with signals_deferred():  # Ctrl-C or SIGTERM now would leave the files half-closed
            return self._close_now(complete, extra)

    def _close_now(self, complete: bool, extra: dict) -> Path:
        if self.closed:
            return self.final
        self._close_file()
        if self.write_error is not None:
            if complete:  # rows are missing: this run cannot be complete
                raise self._write_failed(self.write_error)
            _cut_to_whole_lines(self.part)  # a full disk may have cut the last row short
        # rows as they are in the file: an interrupt between a row's write and its count
        # (Ctrl-C lands anywhere) must not make the metadata disagree with the data
        with open(self.part) as f:
            self._n = max(0, sum(1 for _ in f) - 1)
        self.meta.update(extra)
        self.meta.update(complete=complete, samples=self._n, finished=_now(), file=self.final.name)
        try:
            os.replace(self.part, self.final)
            self.meta["sha256"] = _sha256(self.final)
            _write_json(self.meta_path, self.meta)
        except OSError as exc:  # the set still loads: this run as one whose writer died
            raise DiskError(
                f"{self.meta_path}: cannot write ({exc.strerror or exc}); the run's rows are kept, "
                "and it loads as incomplete"
            ) from None
        finally:
            self.closed = True
        return self.final

    def _close_file(self) -> None:
        """Flush, sync and close the run's file once; a failure is kept in ``write_error``."""
        if self._f.closed:
            return
        try:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
        except OSError as exc:  # the disk is full: the rows that reached it are the run
            self.write_error = self.write_error or exc
            self._drop_unwritten()

    def _drop_unwritten(self) -> None:
        """Close the file without writing what its buffer still holds (it would fail again)."""
        try:
            os.close(self._f.fileno())
        except OSError:
            pass
        try:
            self._f.close()  # flushes into a closed descriptor: fails, and frees the buffer
        except (OSError, ValueError):
            pass

    def finish(self, extra: dict | None = None) -> Path:
        """Mark the run complete (atomically)."""
        return self._close(True, extra or {})

    def abort(self, reason: str, extra: dict | None = None) -> Path:
        """Keep what was recorded, marked incomplete with ``reason``."""
        return self._close(False, {"reason": reason, **(extra or {})})

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self.closed:
            what = (
                "interrupted"
                if exc_type is KeyboardInterrupt
                else f"{exc_type.__name__}: {exc}"
                if exc_type
                else "not finished"
            )
            self.abort(what)
        return False


@dataclass
class Run:
    """One recorded run: its samples (a pandas DataFrame) and metadata."""

    index: int
    data: object  # pandas.DataFrame
    meta: dict

    @property
    def complete(self) -> bool:
        return bool(self.meta.get("complete"))

    @property
    def t(self) -> np.ndarray:
        return self.data["t"].to_numpy()

    @property
    def theta1(self) -> np.ndarray:
        return self.data["theta1"].to_numpy()

    @property
    def theta2(self) -> np.ndarray:
        return self.data["theta2"].to_numpy()

    @property
    def u(self) -> np.ndarray:
        return self.data["u"].to_numpy()


@dataclass
class RunSet:
    """A set of runs of one profile, as stored on disk."""

    path: Path
    meta: dict
    profile_t: np.ndarray
    profile_u: np.ndarray
    runs: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.meta.get("name", self.path.name)

    @property
    def T(self) -> float:
        return float(self.meta["profile"]["T"])

    @property
    def tf(self) -> float:
        """Designed final time (end of the profile), s."""
        return float(self.meta["profile"]["samples"]) * self.T

    @property
    def intent(self) -> dict | None:
        """What the profile was designed for (:mod:`twomass.design.intent`, as a dict), or None if not recorded."""
        got = self.meta.get("intent")
        return got if isinstance(got, dict) else None

    @property
    def counts_per_rev(self) -> int | None:
        """Encoder counts per revolution of the recorded angles (rig config, or the virtual
        rig's quantisation); None when the set does not say (0: not quantised)."""
        for table in ("rig_config", "variation"):
            value = (
                self.meta.get(table, {}).get("counts_per_rev")
                if isinstance(self.meta.get(table), dict)
                else None
            )
            if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
                return value
        return None

    @property
    def resolution(self) -> float | None:
        """One encoder count, rad (None when unknown or not quantised)."""
        cpr = self.counts_per_rev
        return 2 * math.pi / cpr if cpr else None

    @property
    def theta_f(self) -> float:
        """Target angle of the move, rad: from the set's record of intent (or its ``theta_f``).

        Raises
        ------
        RunSetError
            When the set records none (say it: ``analyze --theta RAD``, ``per_run(rs, theta_f)``).
        """
        value = (self.intent or {}).get("theta_f", self.meta.get("theta_f"))
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value == 0
        ):
            raise RunSetError(
                f"run set {self.path}: records no target angle (theta_f = {value!r}); "
                "give it (twomass analyze --theta RAD)"
            )
        return float(value)

    @property
    def complete_runs(self) -> list:
        return [r for r in self.runs if r.complete]

    def only_complete(self) -> RunSet:
        """The same set with its incomplete (aborted, overrun, killed) runs left out."""
        return RunSet(self.path, self.meta, self.profile_t, self.profile_u, self.complete_runs)

    def without(self, indices) -> RunSet:
        """The same set with the runs of these indices left out."""
        drop = set(indices)
        return RunSet(self.path, self.meta, self.profile_t, self.profile_u, [r for r in self.runs if r.index not in drop])

    def __len__(self) -> int:
        return len(self.runs)

    def __repr__(self) -> str:
        return f"RunSet({self.name!r}, runs={len(self.runs)}, complete={len(self.complete_runs)}, source={self.meta.get('source')!r})"


def _load_json(path: Path, schema=None) -> dict:
    """A set's JSON file as written: an object, checked against ``schema``
    (:mod:`twomass.core.schema.runset`: its keys and their values) when given. RunSetError naming
    the file and the key."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunSetError(f"{path}: missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise RunSetError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise RunSetError(f"{path}: expected a JSON object")
    if schema is not None:
        from twomass.core.schema.base import SchemaError, validate

        try:
            validate(schema, data, str(path))
        except SchemaError as exc:
            raise RunSetError(str(exc)) from None
    return data


def _load_csv(path: Path, required) -> object:
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise RunSetError(f"{path}: missing") from None
    except Exception as exc:  # pandas raises several parser errors
        raise RunSetError(f"{path}: unreadable CSV ({exc})") from None
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise RunSetError(f"{path}: missing column(s) {', '.join(missing)}")
    for c in df.columns:
        if len(df) and not pd.api.types.is_numeric_dtype(df[c]):
            raise RunSetError(f"{path}: column {c!r} is not numeric (corrupt or truncated row?)")
    if df[list(required)].isna().to_numpy().any():
        bad = int(np.nonzero(df[list(required)].isna().to_numpy().any(axis=1))[0][0])
        raise RunSetError(f"{path}: empty value in row {bad + 2} (truncated file?)")
    t = df["t"].to_numpy()
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise RunSetError(f"{path}: time column t is not increasing")
    return df


def load(path, allow_incomplete: bool = True) -> RunSet:
    """Load and validate a run set directory.

    Parameters
    ----------
    path : path-like
    allow_incomplete : bool
        Keep runs marked incomplete (default); False raises on one.

    Raises
    ------
    RunSetError
        On a missing, corrupt or inconsistent file, naming it.
    """
    path = Path(path)
    if not path.is_dir():
        raise RunSetError(f"{path}: not a run set directory")
    from twomass.core.schema.runset import RunsetRecord

    meta = _load_json(path / "runset.json", RunsetRecord)
    if meta["format"] != FORMAT:
        raise RunSetError(f"{path / 'runset.json'}: format {meta['format']!r}, expected {FORMAT!r}")
    if meta["profile"].get("file", "profile.csv") != "profile.csv":
        raise RunSetError(f"{path / 'runset.json'}: profile file must be profile.csv inside the set")
    prof = _load_csv(path / "profile.csv", ("t", "u"))
    digest = profile_sha256(prof["t"].to_numpy(), prof["u"].to_numpy())
    if digest != meta["profile"].get("sha256"):
        raise RunSetError(f"{path / 'profile.csv'}: sha256 {digest} does not match runset.json")
    runs = []
    for mp in sorted(path.glob("run_*.json")):
        run = _load_run(path, mp)
        if not run.complete and not allow_incomplete:
            raise RunSetError(f"{mp}: run {run.index} is incomplete ({run.meta.get('reason', 'no reason')})")
        runs.append(run)
    return RunSet(path, meta, prof["t"].to_numpy(), prof["u"].to_numpy(), runs)


def _load_run(path: Path, mp: Path) -> Run:
    """One run from its JSON and CSV, both inside the set; a run whose writer died loads incomplete."""
    from twomass.core.schema.runset import RunRecord

    rmeta = _load_json(mp, RunRecord)
    index = rmeta["index"]
    if not (isinstance(index, int) and not isinstance(index, bool) and mp.name == f"run_{index:03d}.json"):
        raise RunSetError(f"{mp}: index {index!r} does not match the file name")
    expected = f"run_{index:03d}.csv"
    if rmeta.get("recording"):  # the writer died before closing: keep what reached the disk, marked
        part, final = path / f"{expected}.part", path / expected
        columns = rmeta.get("columns")  # older sets did not record them
        if part.exists():
            df, why = _load_partial(part, columns), "writer died while recording"
        elif final.exists():  # died between the rename and the metadata's write: every row is whole
            df, why = _load_partial(final, columns), "writer died while closing the run"
        else:
            raise RunSetError(f"{mp}: run {index} was still recording and {part.name} is missing")
        meta = {**rmeta, "complete": False, "samples": len(df), "reason": why}
        return Run(index, df, meta)
    if rmeta.get("file", expected) != expected:
        raise RunSetError(
            f"{mp}: file {rmeta.get('file')!r} is not this run's {expected!r} (files stay in the set)"
        )
    if "sha256" not in rmeta:
        raise RunSetError(f"{mp}: no sha256 of {expected}; a closed run always has one")
    csvp = path / expected
    df = _load_csv(csvp, REQUIRED_COLUMNS)
    if len(df) != rmeta["samples"]:
        raise RunSetError(f"{csvp}: {len(df)} rows but {mp.name} says {rmeta['samples']} (truncated?)")
    if _sha256(csvp) != rmeta["sha256"]:
        raise RunSetError(f"{csvp}: sha256 does not match {mp.name} (file changed or corrupt)")
    return Run(index, df, rmeta)


def _cut_to_whole_lines(path: Path) -> None:
    """Truncate ``path`` after its last newline (a row cut short by a failed write goes)."""
    data = path.read_bytes()
    keep = data.rfind(b"\n") + 1
    if keep < len(data):
        with open(path, "r+b") as f:
            f.truncate(keep)


def _load_partial(part: Path, columns):
    """Rows of a run file whose writer died: complete rows only (the last may be cut short).

    A file killed before its header reached the disk (empty, or a header cut short of the
    recorded ``columns``) is a run of no rows.
    """
    import pandas as pd

    lines = part.read_text().splitlines()
    header = lines[0].split(",") if lines else []
    if not lines or (columns is not None and header != list(columns)):
        return pd.DataFrame({c: np.zeros(0) for c in (columns or REQUIRED_COLUMNS)})
    rows = []
    for line in lines[1:]:
        cells = line.split(",")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            break
        if len(values) != len(header) or not all(math.isfinite(v) for v in values):
            break
        rows.append(values)
    return pd.DataFrame(np.array(rows, dtype=float).reshape(-1, len(header)), columns=header)


def measure(run: Run, theta_f: float, tf: float, k: float, counts_per_rev: int = 8192) -> dict:
    """Per-run measures (rad, N·m).

    * ``error1``, ``error2``: steady-state error of each inertia, rad: mean angle over
      the last 10 % of the record minus ``theta_f``; also in % of ``theta_f``;
    * ``theta2_p2p``, ``spring_p2p``: residual vibration after the designed ``tf`` (s):
      peak-to-peak of theta2 (rad) and of the spring torque ``k (theta1 - theta2)`` (N·m);
    * ``reversed``: inertia 1 went back by more than two encoder counts.
    """
    t, th1, th2 = run.t, run.theta1, run.theta2
    tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
    after = t >= tf
    spring = k * (th1 - th2)
    e1 = float(th1[tail].mean() - theta_f)
    e2 = float(th2[tail].mean() - theta_f)
    count = 2 * math.pi / counts_per_rev if counts_per_rev else 0.0
    back = np.maximum.accumulate(th1) - th1
    return {
        "error1": e1,
        "error2": e2,
        "error1_pct": 100 * e1 / theta_f,
        "error2_pct": 100 * e2 / theta_f,
        "theta2_p2p": float(np.ptp(th2[after])) if after.any() else math.nan,
        "spring_p2p": float(np.ptp(spring[after])) if after.any() else math.nan,
        "reversed": bool(back.max() > 2 * count + 1e-12),
    }


def measure_chain(run: Run, theta_f: float, tf: float, k, counts_per_rev: int = 8192) -> dict:
    """Per-run measures of a chain's run (its columns ``theta1 … thetan``; rad, N·m).

    * ``error{i}``, ``error{i}_pct``: steady-state error of disk i, rad (mean angle over the last
      10 % of the record minus ``theta_f``) and in % of ``theta_f``;
    * ``theta{n}_p2p``: residual vibration of the last disk after the designed ``tf`` (s), p-p, rad;
    * ``spring{i}_p2p``, ``peak_spring{i}``: residual p-p after ``tf`` and largest magnitude of spring
      i's torque ``k_i (theta_i - theta_(i+1))``, N·m;
    * ``reversed``: disk 1 went back by more than two encoder counts.

    ``k`` holds the n − 1 stiffnesses, N·m/rad. For two disks the keys ``error1``, ``error2``,
    ``theta2_p2p`` and ``spring1_p2p`` are :func:`measure`'s ``error1``, ``error2``, ``theta2_p2p``
    and ``spring_p2p``.
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    n = k.size + 1
    t = run.t
    theta = np.column_stack([run.data[f"theta{i}"].to_numpy() for i in range(1, n + 1)])
    tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
    after = t >= tf
    out = {}
    for i in range(n):
        e = float(theta[tail, i].mean() - theta_f)
        out[f"error{i + 1}"], out[f"error{i + 1}_pct"] = e, 100 * e / theta_f
    out[f"theta{n}_p2p"] = float(np.ptp(theta[after, n - 1])) if after.any() else math.nan
    springs = (theta[:, :-1] - theta[:, 1:]) * k
    for i in range(n - 1):
        out[f"spring{i + 1}_p2p"] = float(np.ptp(springs[after, i])) if after.any() else math.nan
        out[f"peak_spring{i + 1}"] = float(np.max(np.abs(springs[:, i])))
    count = 2 * math.pi / counts_per_rev if counts_per_rev else 0.0
    back = np.maximum.accumulate(theta[:, 0]) - theta[:, 0]
    out["reversed"] = bool(back.max() > 2 * count + 1e-12)
    return out
