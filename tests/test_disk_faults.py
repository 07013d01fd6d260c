"""A full disk or a read-only directory loses nothing already recorded and records nothing false."""

from __future__ import annotations

import errno
import io
import subprocess

import numpy as np
import pytest

from twomass.analysis.stats import per_run
from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.runner import run_experiment
from twomass.rig.virtual_rig import VirtualRig
from twomass.storage.runs import RunSetError, RunWriter, create_runset, load

PROFILE = np.r_[np.full(20, 3.0e-3), np.zeros(20)]  # N·m at 5 ms
T = 5e-3


class _FillingDisk(io.TextIOBase):
    """A run file on a disk with ``room`` characters left: a write past it writes what fits, then ENOSPC."""

    def __init__(self, f, room: int):
        self._f, self.room = f, room

    def write(self, text):
        if len(text) > self.room:
            self._f.write(text[: self.room])
            self._f.flush()
            self.room = 0
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(text)
        return self._f.write(text)

    def flush(self):
        self._f.flush()

    def fileno(self):
        return self._f.fileno()

    def close(self):
        self._f.close()

    @property
    def closed(self):
        return self._f.closed


@pytest.fixture
def disk_fills_in_run(monkeypatch):
    """Run ``which`` of a set gets a disk that fills after ``room`` characters."""
    import csv

    plan = {}
    original = RunWriter.__init__

    def init(self, *a, **kw):
        original(self, *a, **kw)
        if self.index == plan.get("which"):
            self._f = _FillingDisk(self._f, plan["room"])
            self._w = csv.writer(self._f)

    monkeypatch.setattr(RunWriter, "__init__", init)
    return plan


def _record(table1, out, repeat=3, params=None, **cfg):
    cfg = RigConfig(clock="lockstep", **cfg)
    params = table1.as_dict() if params is None else params
    with VirtualRig(table1, cfg, seed=1) as vr, MvpRig(vr.port, cfg) as rig:
        rs = run_experiment(rig, PROFILE, T, out, config=cfg, repeat=repeat, settle=0.1, params=params)
        return rs, vr


@pytest.mark.rig
@pytest.mark.parametrize("room", [0, 25, 700, 2000])  # in the header, in the first row, mid-run, later
def test_a_full_disk_ends_the_run_naming_the_file(table1, tmp_path, disk_fills_in_run, room):
    out = tmp_path / "s"
    disk_fills_in_run.update(which=1, room=room)
    with pytest.raises(RunSetError, match=r"run_001\.csv\.part: cannot write \(No space left on device\)"):
        _record(table1, out)
    rs = load(out)  # the set still loads
    assert [r.complete for r in rs.runs] == [True, False]
    first, cut = rs.runs
    assert len(first.data) == len(PROFILE) + 20 and "No space left" in cut.meta["reason"]
    assert cut.meta["samples"] == len(cut.data) < len(first.data)
    assert np.isfinite(cut.data.to_numpy(dtype=float)).all()  # whole rows only, no row cut short
    table = per_run(rs.only_complete(), theta_f=1.0)  # the complete run is analysable
    assert len(table) == 1


def test_the_run_left_by_a_full_disk_holds_only_whole_rows(tmp_path, disk_fills_in_run):
    path = create_runset(tmp_path / "s", source="rig", profile_t=[0, T], profile_u=[1e-3, 0], T=T, params={})
    disk_fills_in_run.update(which=0, room=333)
    rows = [(i * T, 0.001 * i, 0.0005 * i, 1e-3) for i in range(100)]
    with pytest.raises(RunSetError, match="No space left"), RunWriter(path, 0) as w:
        w.extend(rows)
        w.finish()
    run = load(path).runs[0]
    assert not run.complete and 0 < len(run.data) < 100
    expected = np.array([[float(f"{v:.12g}") for v in r] for r in rows[: len(run.data)]])
    assert np.array_equal(run.data[["t", "theta1", "theta2", "u"]].to_numpy(), expected)


def test_finish_after_a_failed_write_is_refused(tmp_path, disk_fills_in_run):
    """A run that lost rows to the disk can never be marked complete."""
    path = create_runset(tmp_path / "s", source="rig", profile_t=[0, T], profile_u=[1e-3, 0], T=T, params={})
    disk_fills_in_run.update(which=0, room=100)
    w = RunWriter(path, 0)
    with pytest.raises(RunSetError):
        w.extend([(i * T, 0.0, 0.0, 0.0) for i in range(50)])
    with pytest.raises(RunSetError, match="cannot write"):
        w.finish()
    w.abort("disk full")
    assert not load(path).runs[0].complete


def _mount_read_only(path) -> bool:
    path.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(path)], capture_output=True
    )
    return done.returncode == 0


@pytest.mark.rig
def test_a_read_only_directory_is_refused_before_the_motor_is_enabled(table1, tmp_path):
    ro = tmp_path / "ro"
    if not _mount_read_only(ro):
        pytest.skip("cannot mount a read-only filesystem here (not root, or no mount)")
    try:
        cfg = RigConfig(clock="lockstep")
        with VirtualRig(table1, cfg) as vr, MvpRig(vr.port, cfg) as rig:
            with pytest.raises(RunSetError, match="nothing was run"):
                run_experiment(rig, PROFILE, T, ro / "set", config=cfg, repeat=1)
            assert vr.enable_count == 0 and "EN" not in vr.log
    finally:
        subprocess.run(["umount", str(ro)], check=False)


def test_a_file_in_the_way_is_refused_before_any_run(tmp_path):
    (tmp_path / "f").write_text("not a directory")
    with pytest.raises(RunSetError, match="cannot create the run set"):
        create_runset(tmp_path / "f" / "s", source="rig", profile_t=[0], profile_u=[0], T=T, params={})


@pytest.mark.rig
def test_one_set_one_configuration(table1, tmp_path):
    out = tmp_path / "s"
    _record(table1, out, repeat=1)
    with pytest.raises(RunSetError, match=r"rig_config.counts_per_rev = 8192, these would be 4096"):
        _record(table1, out, repeat=1, counts_per_rev=4096)
    with pytest.raises(RunSetError, match=r"params.k = "):
        _record(table1, out, repeat=1, params={**table1.as_dict(), "k": table1.k * 0.9})
    _record(table1, out, repeat=1, timeout=0.1, retries=5)  # the link's tolerances may differ
    assert len(load(out).runs) == 2


def test_a_set_is_appended_to_from_another_session_and_port(cli, table1, tmp_path):
    """The port (a virtual rig's pty) and the profile's path are not the set's configuration."""
    import shutil

    from twomass import DesignProblem, min_time

    first = tmp_path / "p.csv"
    min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=T).to_csv(first)
    copy = tmp_path / "copy" / "p.csv"
    copy.parent.mkdir()
    shutil.copy(first, copy)
    shutil.copy(first.with_suffix(".json"), copy.with_suffix(".json"))
    for profile in (first, copy):  # two sessions: two virtual rigs on two ptys
        with VirtualRig(table1, RigConfig(), seed=1) as vr:
            r = cli(
                "rig",
                "run",
                "--port",
                vr.port,
                "--profile",
                profile,
                "--repeat",
                "1",
                "--out",
                tmp_path / "s",
            )
            assert r.returncode == 0, r.stderr
    assert len(load(tmp_path / "s").runs) == 2


@pytest.mark.rig
def test_a_full_disk_during_rig_run_is_an_abort_said_on_stderr(table1, tmp_path, disk_fills_in_run, capsys):
    """``twomass rig run`` used to call a disk that filled mid-run a refusal of its input (exit 2);
    it is an abort (exit 1), said on stderr with the file, and the motor is stopped."""
    import signal

    import pandas as pd

    from twomass.cli import main

    csv = tmp_path / "p.csv"
    pd.DataFrame({"t": np.arange(len(PROFILE)) * T, "u": PROFILE}).to_csv(csv, index=False)
    disk_fills_in_run.update(which=1, room=700)
    held = signal.getsignal(signal.SIGINT)
    try:
        with VirtualRig(table1, RigConfig()) as vr:
            code = main(
                ["rig", "run", "--port", vr.port, "--profile", str(csv), "--theta", "0.1", "--preset", "table1"]
                + ["--repeat", "3", "--pause", "0", "--out", str(tmp_path / "runs")]
            )
            assert vr.u == 0.0 and not vr.enabled
    finally:
        signal.signal(signal.SIGINT, held)  # main ignores Ctrl-C after a rig command, as its process exits
    err = capsys.readouterr().err
    assert code == 1 and "aborted" in err and "No space left on device" in err and "motor was stopped" in err
    assert "Traceback" not in err
