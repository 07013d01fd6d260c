"""The rig stack against the virtual rig over a real pseudo-terminal (no mocks)."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.plant.experiments import draw_run, run_rng
from twomass.rig import RigError
from twomass.rig.config import RigConfig
from twomass.rig.interface import RigStatus
from twomass.rig.mvp import MvpRig
from twomass.rig.protocol import (
    ProtocolError,
    checksum,
    frame_command,
    frame_reply,
    parse_command,
    parse_reply,
)
from twomass.rig.runner import RunRefused, check_link, run_experiment
from twomass.rig.virtual_rig import Faults, VirtualRig
from twomass.storage.runs import load

pytestmark = [pytest.mark.rig]

FAST = 2.5  # virtual rig clock factor for the tests


@pytest.fixture(scope="module")
def profile(table1):
    return min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)


def test_checksum_and_framing():
    # sum("1 POS") = 49+32+80+79+83 = 323 -> low byte 0x43 -> '4'+0x30... : chr(0x34), chr(0x33)
    assert checksum("1 POS") == "43"
    assert frame_command(1, "POS") == b"1 POS\r"
    assert frame_command(1, "TQ", -12, ck=True) == b"1 TQ -12#" + checksum("1 TQ -12").encode() + b"\r"
    assert parse_command(b"1 TQ -12#" + checksum("1 TQ -12").encode() + b"\r", ck=True) == (1, "TQ", "-12")
    raw = frame_reply(1, "000001F4", ck=True)
    assert parse_reply(raw, 1, ck=True) == "000001F4"
    with pytest.raises(ProtocolError, match="bad checksum"):
        parse_reply(raw[:-3] + bytes([raw[-3] ^ 1]) + raw[-2:], 1, ck=True)
    with pytest.raises(ProtocolError, match="short or run-together reply"):
        parse_reply(raw[:-1], 1, ck=True)
    with pytest.raises(ProtocolError, match="node 2"):
        parse_reply(frame_reply(2, "0000"), 1)


def test_status_decoding():
    st = RigStatus.decode(0x0101)
    assert st.flags["in_motion"] and st.flags["motor_power_off"] and not st.enabled
    assert "motor_power_off" in str(st)


def test_config_units_and_toml(tmp_path):
    cfg = RigConfig()
    assert cfg.torque_to_volts(3.8e-3) == pytest.approx(0.60)
    assert cfg.torque_to_units(3.8e-3) == 600 and cfg.units_to_torque(600) == pytest.approx(3.8e-3)
    assert cfg.counts_to_rad(8192) == pytest.approx(2 * math.pi) and cfg.rad_to_counts(math.pi) == 4096
    f = tmp_path / "rig.toml"
    cfg.replace(baud=19200, checksum=True).to_toml(f)
    assert RigConfig.from_toml(f) == cfg.replace(baud=19200, checksum=True)
    assert "check against your controller" in f.read_text()
    with pytest.raises(ValueError, match="node = 99: must be at most 64"):
        RigConfig(node=99)
    f.write_text("baud = 9600\nbogus = 1\n")
    with pytest.raises(ValueError, match="unknown key bogus"):
        RigConfig.from_toml(f)


def test_link_budget():
    assert "ms of a 5.00 ms period" in check_link(58, 460800, 5e-3)
    with pytest.raises(
        RunRefused, match=r"link too slow: 58 bytes per sample x 10 bits / 9600 baud = 60.42 ms"
    ):
        check_link(58, 9600, 5e-3)


def test_enable_needs_abort_first_and_watchdog(table1):
    cfg = RigConfig(time_factor=FAST)
    # a watchdog of 0.5 s: a loaded host can stall 50 ms between a set-point and the check (the
    # watchdog of 0.05 s this test had then dropped the torque first: it failed beside CPU burners)
    with VirtualRig(table1, cfg, watchdog=0.5, clock="wall") as vr:
        rig = MvpRig(vr.port, cfg)
        rig._set("EN")  # without AB: the MVP stays off
        assert not rig.status().enabled
        rig.enable()  # AB then EN
        assert rig.status().enabled
        rig.set_torque(2e-3)
        deadline = time.monotonic() + 0.4
        while vr.u == 0.0 and time.monotonic() < deadline:  # the rig's thread applies it
            time.sleep(0.005)
        assert vr.u == pytest.approx(2e-3, rel=1e-3)
        time.sleep(1.0)  # no set-points: the watchdog drops the torque
        rig.read_angles()
        assert vr.u == 0.0 and vr.watchdog_trips >= 1
        with pytest.raises(RigError, match="torque_limit"):
            rig.set_torque(1.0)
        rig.disable()
        rig.close()


def test_port_is_exclusive(table1):
    with VirtualRig(table1, RigConfig(time_factor=FAST)) as vr:
        rig = MvpRig(vr.port, RigConfig(time_factor=FAST))
        code = f"import serial; serial.Serial({vr.port!r}, exclusive=True)"
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert r.returncode != 0 and "lock" in r.stderr.lower()
        with pytest.raises(RigError, match="cannot open"):
            MvpRig(vr.port, RigConfig())
        rig.close()


def test_profile_outside_limits_refused_before_enable(tmp_path, table1, profile):
    cfg = RigConfig(time_factor=FAST)
    with VirtualRig(table1, cfg) as vr:
        rig = MvpRig(vr.port, cfg)
        with pytest.raises(RunRefused, match="exceeds the rig's torque_limit"):
            run_experiment(rig, profile.u * 2, profile.T, tmp_path / "x", config=cfg, repeat=1)
        with pytest.raises(RunRefused, match="link too slow"):
            run_experiment(rig, profile.u, profile.T, tmp_path / "y", config=cfg.replace(baud=9600), repeat=1)
        assert vr.enable_count == 0 and "EN" not in vr.log and "TQ" not in vr.log
        rig.close()


def test_wall_clock_runs_keep_their_schedule(tmp_path, table1, profile):
    """On the wall clock no sample goes out early and every sample's lateness is logged.

    What holds under any load: on a busy machine a run may be ended by the overrun bound (the
    safety stop), and then it is kept and marked with the lateness; a run that completes never had
    a sample beyond the bound.
    """
    cfg = RigConfig(time_factor=FAST)
    with VirtualRig(table1, cfg, seed=5, clock="wall") as vr, MvpRig(vr.port, cfg) as rig:
        try:
            run_experiment(
                rig, profile.u, profile.T, tmp_path / "w", config=cfg, repeat=2, pause=0.1, settle=0.2
            )
        except RigError as exc:
            assert "host overrun" in str(exc)
        assert vr.u == 0.0 and not vr.enabled
    meta = json.loads((tmp_path / "w" / "runset.json").read_text())
    assert meta["clock"] == "wall" and meta["rig_config"]["time_factor"] == FAST
    runs = load(tmp_path / "w").runs
    assert runs
    for r in runs:
        k = np.arange(len(r.t))
        late = r.data["lateness"].to_numpy()
        assert np.all(late >= 0) and np.allclose(r.t, k * profile.T + late, atol=1e-9)
        assert np.all(r.data["t_read"].to_numpy() >= r.t)
        if r.complete:
            assert r.meta["lateness_max"] == pytest.approx(late.max(), abs=1e-9)
            assert late.max() <= cfg.max_late_periods * profile.T
        else:
            assert "host overrun" in r.meta["reason"] and "ms late" in r.meta["reason"]


def test_full_25_run_set_lands_on_disk(tmp_path, table1, profile):
    cfg = RigConfig()
    with VirtualRig(table1, cfg, seed=5) as vr:
        with MvpRig(vr.port, cfg) as rig:
            rs = run_experiment(
                rig,
                profile.u,
                profile.T,
                tmp_path / "nominal",
                config=cfg,
                repeat=25,
                pause=0.1,
                settle=0.2,
                params=table1.as_dict(),
            )
        assert not vr.enabled and vr.u == 0.0  # disabled at zero torque afterwards
        # the rig keeps what it drew, one draw per run: run i's draws are run_rng(seed, i)'s, as in
        # virtual_experiments (the truth benchmarks compare with); and only the last commands of
        # its debugging log
        expected = [draw_run(table1, vr.variation, run_rng(5, i))[2] for i in range(25)]
        assert [d["friction"] for d in vr.drawn] == expected
        assert [d["seed"] for d in vr.drawn] == [[5, i] for i in range(25)]
        assert all("k" not in d["friction"] for d in vr.drawn)  # no plant error asked for
        assert len(vr.log) == vr.log.maxlen < vr.frames
    again = load(tmp_path / "nominal")
    assert len(again.complete_runs) == 25 and len(rs.runs) == 25
    n = profile.N + 40
    assert all(len(r.data) == n for r in again.runs)
    meta = json.loads((tmp_path / "nominal" / "runset.json").read_text())
    assert meta["source"] == "rig" and meta["clock"] == "lockstep"
    # lockstep: every sample on its schedule, none late
    assert all(np.allclose(r.t, np.arange(n) * profile.T, rtol=0, atol=1e-12) for r in again.runs)
    assert sum(r.meta["overruns"] for r in again.runs) == 0
    finals = np.array([r.theta1[-1] for r in again.runs])
    assert 0.5 < finals.mean() < 1.5 and finals.std() > 0  # friction differs from run to run


@pytest.mark.parametrize(
    "faults, cfg_changes",
    [
        (Faults(drop_byte=0.02), {}),
        (Faults(bad_checksum=0.02), {"checksum": True}),
        (Faults(late_reply=0.01, late_by=0.15), {"acknowledge": True}),
    ],
)
def test_recoverable_faults_are_retried(tmp_path, table1, profile, faults, cfg_changes):
    cfg = RigConfig(time_factor=FAST, **cfg_changes)
    with VirtualRig(table1, cfg, seed=1, faults=faults) as vr:
        rig = MvpRig(vr.port, cfg)
        rs = run_experiment(
            rig, profile.u, profile.T, tmp_path / "r", config=cfg, repeat=1, pause=0.1, settle=0.1
        )
        assert rs.runs[0].complete and rig.retried > 0
        rig.close()


def test_disconnect_leaves_motor_off_and_data_marked(tmp_path, table1, profile):
    cfg = RigConfig(time_factor=FAST, retries=2, timeout=0.02)
    with VirtualRig(table1, cfg, seed=1, faults=Faults(disconnect_after=300)) as vr:
        rig = MvpRig(vr.port, cfg)
        with pytest.raises(RigError, match="no valid exchange"):
            run_experiment(
                rig, profile.u, profile.T, tmp_path / "d", config=cfg, repeat=2, pause=0.1, settle=0.1
            )
        assert vr.u == 0.0 and not vr.enabled
        rig.close()
    rs = load(tmp_path / "d")
    run = rs.runs[0]
    assert not run.complete and "no valid exchange" in run.meta["reason"] and len(run.data) > 10


def test_stuck_encoder_aborts_the_run(tmp_path, table1, profile):
    cfg = RigConfig(time_factor=FAST)
    with VirtualRig(table1, cfg, seed=1, faults=Faults(stuck_encoder=40)) as vr:
        rig = MvpRig(vr.port, cfg)
        with pytest.raises(RigError, match="stuck encoder"):
            run_experiment(rig, profile.u, profile.T, tmp_path / "s", config=cfg, repeat=1, pause=0.1)
        assert vr.u == 0.0 and not vr.enabled
        rig.close()
    run = load(tmp_path / "s").runs[0]
    assert not run.complete and "stuck encoder" in run.meta["reason"]


def test_sigterm_stops_a_cli_run_safely(tmp_path, table1, profile):
    csv = tmp_path / "p.csv"
    profile.to_csv(csv)
    cfg = RigConfig()
    with VirtualRig(table1, cfg) as vr:  # lockstep: only SIGTERM can end it, whatever the load
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "twomass.cli",
                "rig",
                "run",
                "--port",
                vr.port,
                "--profile",
                str(csv),
                "--repeat",
                "200",
                "--out",
                str(tmp_path / "t"),
                "--pause",
                "0.1",
                "--settle",
                "30",  # 6 000 samples of logging: the signal lands inside the first run, whatever the load
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=dict(os.environ, MPLBACKEND="Agg"),
        )
        deadline = time.monotonic() + 20
        while "POS2" not in vr.log and time.monotonic() < deadline:  # the first sample is being read
            time.sleep(0.05)
        time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        time.sleep(0.1)
        assert proc.returncode == 1 and "marked incomplete" in err
        assert vr.u == 0.0 and not vr.enabled
    (run,) = load(tmp_path / "t").runs  # the run SIGTERM ended, the first
    assert not run.complete and "SIGTERM" in run.meta["reason"] and len(run.data) > 0


def test_two_terminals(tmp_path, profile, rig_sim, cli):
    """`twomass rig-sim` in one process, `twomass rig run` in another."""
    csv = tmp_path / "p.csv"
    profile.to_csv(csv)
    port = rig_sim("--seed", "3")
    r = cli(
        "rig",
        "run",
        "--port",
        port,
        "--profile",
        csv,
        "--repeat",
        2,
        "--out",
        tmp_path / "runs",
        "--time-factor",
        FAST,
        "--pause",
        0.1,
        "--settle",
        0.2,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "2 runs, open loop, in" in r.stdout and "run 2/2" in r.stderr
    assert len(load(tmp_path / "runs").complete_runs) == 2
    assert json.loads((tmp_path / "runs" / "runset.json").read_text())["clock"] == "lockstep"
    bad = cli(
        "rig",
        "run",
        "--port",
        port,
        "--profile",
        csv,
        "--out",
        tmp_path / "x",
        "--config",
        tmp_path / "none.toml",
    )
    assert bad.returncode == 2 and "rig config not found" in bad.stderr
    assert port.startswith("/dev/pts/")


def test_a_wall_clock_run_holds_the_garbage_collector_off(tmp_path, table1, profile):
    """A full collection paused a wall-clock run 175-184 ms (a host overrun) in a process that had
    just recorded and fitted 50 runs: on the wall clock the collector runs before each run and is
    held off during it, then enabled again, also when the run aborts; lockstep leaves it alone."""
    import gc

    from twomass.rig.runner import collector_held

    cfg = RigConfig(time_factor=FAST)
    seen = []
    with VirtualRig(table1, cfg, seed=5, clock="wall") as vr, MvpRig(vr.port, cfg) as rig:
        try:
            run_experiment(
                rig,
                profile.u,
                profile.T,
                tmp_path / "w",
                config=cfg,
                repeat=1,
                pause=0.1,
                settle=0.2,
                progress=lambda run, k, n: seen.append((0 < k < n, gc.isenabled())),
            )
        except RigError as exc:  # a busy machine may end it by the overrun bound: still held
            assert "host overrun" in str(exc)
    assert seen[0] == (False, True)  # before the run
    assert all(not enabled for during, enabled in seen if during)  # every report from inside it
    assert gc.isenabled()
    with pytest.raises(RuntimeError), collector_held("wall"):
        assert not gc.isenabled()
        raise RuntimeError("an aborted run")
    assert gc.isenabled()
    with collector_held("lockstep"):
        assert gc.isenabled()
