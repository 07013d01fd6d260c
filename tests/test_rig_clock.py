"""The rig clock: lockstep gives the same bytes under any load; the wall clock is guarded."""

import hashlib
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.plant.experiments import Variation
from twomass.plant.simulate import simulate
from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.runner import RunRefused, run_experiment
from twomass.rig.virtual_rig import VirtualRig
from twomass.storage.runs import load

pytestmark = [pytest.mark.rig]


@pytest.fixture(scope="module")
def profile(table1):
    return min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)


def _digests(path):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(path.glob("run_*.csv"))}


def _lockstep_set(table1, profile, out, seed=4, **kw):
    cfg = RigConfig()
    with VirtualRig(table1, cfg, seed=seed, **kw) as vr, MvpRig(vr.port, cfg) as rig:
        run_experiment(rig, profile.u, profile.T, out, config=cfg, repeat=3, settle=0.3)
        return vr


@pytest.fixture
def cpu_load():
    """Two CPU-bound processes beside the test (the machine has two cores)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    yield
    for p in procs:
        p.kill()
        p.wait()


def test_same_seed_same_bytes_under_load(tmp_path, table1, profile, cpu_load):
    _lockstep_set(table1, profile, tmp_path / "a")
    _lockstep_set(table1, profile, tmp_path / "b")
    a, b = _digests(tmp_path / "a"), _digests(tmp_path / "b")
    assert len(a) == 3 and a == b
    _lockstep_set(table1, profile, tmp_path / "c", seed=5)  # another seed: other friction, other data
    assert _digests(tmp_path / "c") != a


def test_lockstep_readings_are_the_exact_simulation(tmp_path, table1, profile):
    """Without scatter the rig reads the exact stick-slip solution at k*T, quantised to counts."""
    vr = _lockstep_set(table1, profile, tmp_path / "n", variation=Variation.none())
    run = load(tmp_path / "n").runs[0]
    n = len(run.t)
    cfg = vr.cfg
    u_sent = [cfg.units_to_torque(cfg.torque_to_units(v)) for v in profile.u]  # in command units
    u_all = np.concatenate([u_sent, np.zeros(n - len(profile.u))])
    x = simulate(table1, u_all, profile.T).at(np.arange(n) * profile.T)
    q = cfg.rad_per_count
    assert np.array_equal(np.round(run.theta1 / q), np.round(x[:, 0] / q))
    assert np.array_equal(np.round(run.theta2 / q), np.round(x[:, 1] / q))
    assert np.all(run.data["lateness"] == 0.0)


def test_service_time_well_under_a_millisecond(tmp_path, table1, profile):
    vr = _lockstep_set(table1, profile, tmp_path / "s")
    assert np.median(vr.service_times) < 2e-4  # s; the benchmark gives the figures


@pytest.mark.parametrize(
    "rig_kw, cfg_kw, message",
    [
        ({"clock": "wall"}, {"clock": "lockstep"}, "runs on the wall clock"),
        ({"clock": "lockstep"}, {"clock": "wall"}, "steps in lockstep"),
        ({"clock": "lockstep", "period": 1e-3}, {}, "steps 1 ms per sample"),
    ],
)
def test_clock_mismatch_refused_before_enable(tmp_path, table1, profile, rig_kw, cfg_kw, message):
    cfg = RigConfig(**cfg_kw)
    with VirtualRig(table1, cfg, **rig_kw) as vr, MvpRig(vr.port, cfg) as rig:
        with pytest.raises(RunRefused, match=message):
            run_experiment(rig, profile.u, profile.T, tmp_path / "x", config=cfg, repeat=1)
        assert vr.enable_count == 0 and "TQ" not in vr.log


def test_real_rig_is_never_asked_for_a_virtual_clock(table1):
    """Lockstep needs a virtual rig; on a port that is no pty, auto means wall and VC is not sent."""
    cfg = RigConfig()
    with VirtualRig(table1, cfg) as vr, MvpRig(vr.port, cfg) as rig:
        rig.port = "/dev/ttyUSB0"  # as if the same link were a serial adapter
        assert rig.virtual_clock(5e-3) is None and "VC" not in vr.log


def test_wall_watchdog_cuts_torque_within_a_few_periods(table1):
    cfg = RigConfig()
    with VirtualRig(table1, cfg, clock="wall") as vr, MvpRig(vr.port, cfg) as rig:
        assert vr.watchdog == pytest.approx(3 * 5e-3)
        rig.enable()
        rig.set_torque(2e-3)
        time.sleep(0.1)
        rig.read_angles()
        assert vr.u == 0.0 and vr.watchdog_trips == 1
        rig.disable()


def _stalled_run(tmp_path, table1, csv):
    """One wall-clock run SIGSTOPped for 0.5 s after 20 reads of encoder 2: (returncode, stderr,
    the drive's torque during the stall, watchdog trips), or None when the run ended before."""
    with VirtualRig(table1, RigConfig(), clock="wall") as vr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "twomass.cli", "rig", "run", "--port", vr.port, "--profile", str(csv)]
            + ["--repeat", "2", "--out", str(tmp_path), "--pause", "0.1", "--max-late", "40"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=dict(os.environ, MPLBACKEND="Agg"),
        )
        deadline = time.monotonic() + 30
        while vr.log.count("POS2") < 20 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.005)
        if proc.poll() is not None:
            proc.communicate()
            return None
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(0.5)
        trips, u_during = vr.watchdog_trips, vr.u
        os.kill(proc.pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=30)
        assert vr.u == 0.0 and not vr.enabled
        return proc.returncode, err, u_during, trips


def test_host_stall_ends_the_run_safely(tmp_path, table1, profile):
    """SIGSTOP the runner for 0.5 s mid-run: the run ends on the overrun, never at the angle limit.

    The bound is 40 periods (200 ms), far above what scheduling produces on a loaded machine (tens
    of ms) and far below the stall's 500 ms, so the overrun that ends the run is the stall's. A run
    that ended before the stall anyway (a host that cannot hold even that) is tried again, three
    times at most.
    """
    csv = tmp_path / "p.csv"
    profile.to_csv(csv)
    for attempt in range(3):
        got = _stalled_run(tmp_path / f"t{attempt}", table1, csv)
        if got is not None:
            break
    assert got is not None, "every run ended before the stall"
    code, err, u_during, trips = got
    assert code == 1, err
    late = re.search(r"would go out ([0-9.]+) ms late", err)
    assert late and float(late.group(1)) > 200, err  # the 0.5 s stall, not a scheduling hiccup
    # no torque acted during the stall: the drive's watchdog cut it within three periods (or the
    # last set-point was already 0; the watchdog itself: test_wall_watchdog_cuts_torque...)
    assert u_during == 0.0, trips
    run = load(tmp_path / f"t{attempt}").runs[-1]
    assert not run.complete and "host overrun" in run.meta["reason"] and "ms late" in run.meta["reason"]
    assert np.abs(run.data[["theta1", "theta2"]].to_numpy()).max() < 2.0  # no run-away


def test_rig_sim_clock_option(rig_sim, cli, tmp_path, profile):
    csv = tmp_path / "p.csv"
    profile.to_csv(csv)
    port = rig_sim("--clock", "wall", "--time-factor", "2")
    r = cli("rig", "run", "--port", port, "--profile", csv, "--out", tmp_path / "r", "--clock", "lockstep")
    assert r.returncode == 2 and "runs on the wall clock" in r.stderr
    assert not (tmp_path / "r").exists()
    bad = cli("rig-sim", "--clock", "fast")
    assert bad.returncode == 2 and "--clock" in bad.stderr
    meta_less = cli("rig-sim", "--period", "5")
    assert meta_less.returncode == 2 and "period must be" in meta_less.stderr
