"""Trust with hardware: no wrong value recorded after link faults, a safe stop no signal breaks."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.protocol import ProtocolError, frame_reply, int_to_hex32, parse_reply
from twomass.rig.runner import run_experiment
from twomass.rig.virtual_rig import Faults, VirtualRig
from twomass.storage.runs import load

pytestmark = [pytest.mark.rig]


@pytest.fixture(scope="module")
def profile(table1):
    return min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)


@pytest.mark.parametrize("ck", [False, True])
def test_every_single_byte_drop_is_caught(ck):
    """Each reply kind, each byte dropped: the parser raises or returns the payload as sent."""
    rng = np.random.default_rng(0)
    cases = [(int_to_hex32(int(v)), 8) for v in rng.integers(-(2**31), 2**31, 300)]
    cases += [(f"{int(v):04X}", 4) for v in rng.integers(0, 2**16, 100)] + [("Ok", "Ok")]
    wrong = checked = 0
    for payload, expect in cases:
        raw = frame_reply(1, payload, ck)
        for i in range(len(raw)):
            damaged = raw[:i] + raw[i + 1 :]
            try:
                got = parse_reply(damaged, 1, ck, expect=expect)
            except ProtocolError:
                continue
            checked += 1
            wrong += got != payload
    assert wrong == 0 and checked == 0  # not one damaged reply was even accepted


def _recorded(table1, profile, tmp_path, name, faults=None, **cfg):
    cfg = RigConfig(**cfg)
    with VirtualRig(table1, cfg, seed=2, faults=faults) as vr, MvpRig(vr.port, cfg) as rig:
        rs = run_experiment(rig, profile.u, profile.T, tmp_path / name, config=cfg, repeat=2, settle=0.2)
        return rs, rig.retried


@pytest.mark.parametrize(
    "faults, cfg",
    [
        (Faults(late_reply=0.006, late_by=0.3), {"checksum": False}),  # later than the drain window
        (Faults(late_reply=0.006, late_by=0.3), {}),
        (Faults(drop_byte=0.02), {"checksum": False}),
        (Faults(drop_byte=0.02, bad_checksum=0.02), {}),
    ],
)
def test_faulty_link_records_exactly_what_a_clean_one_does(table1, profile, tmp_path, faults, cfg):
    """Lockstep: the physics does not depend on timing, so every recorded value must equal the clean run's."""
    clean, _ = _recorded(table1, profile, tmp_path, "clean", **cfg)
    faulty, retried = _recorded(table1, profile, tmp_path, "faulty", faults, **cfg)
    assert retried > 0  # the faults did strike
    assert len(faulty.complete_runs) == 2
    for a, b in zip(clean.runs, faulty.runs, strict=True):
        assert a.data[["theta1", "theta2", "u"]].equals(b.data[["theta1", "theta2", "u"]])


def _cli_run(port, csv, out, config):
    return subprocess.Popen(
        [sys.executable, "-m", "twomass.cli", "rig", "run", "--port", port, "--profile", str(csv)]
        + ["--repeat", "200", "--out", str(out), "--pause", "0.05", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
    )


@pytest.mark.parametrize("trial", range(4))
def test_two_quick_ctrl_c_with_acknowledgements(tmp_path, table1, profile, trial):
    csv, config = tmp_path / "p.csv", tmp_path / "rig.toml"
    profile.to_csv(csv)
    RigConfig(acknowledge=True).to_toml(config)
    # lockstep: on a loaded machine the wall clock's overrun bound could end the run before Ctrl-C does
    with VirtualRig(table1, RigConfig()) as vr:
        proc = _cli_run(vr.port, csv, tmp_path / "r", config)
        deadline = time.monotonic() + 30
        while vr.log.count("POS2") < 30 + 7 * trial and time.monotonic() < deadline:
            time.sleep(0.002)
        proc.send_signal(signal.SIGINT)
        time.sleep(0.002 * trial)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        time.sleep(0.05)
        assert proc.returncode == 1, err
        assert vr.u == 0.0 and not vr.enabled, err
        assert "torque 0 and disabled, acknowledged by the drive" in err
    run = load(tmp_path / "r").runs[-1]  # the run Ctrl-C ended
    assert not run.complete and "interrupted" in run.meta["reason"]


def test_link_lost_is_said_as_such(tmp_path, table1, profile):
    csv, config = tmp_path / "p.csv", tmp_path / "rig.toml"
    profile.to_csv(csv)
    RigConfig(retries=1, timeout=0.02).to_toml(config)
    with VirtualRig(table1, RigConfig(), faults=Faults(disconnect_after=200)) as vr:
        proc = _cli_run(vr.port, csv, tmp_path / "r", config)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "link lost" in err and "watchdog must stop it" in err and "acknowledged" not in err


def test_identify_sigterm_stops_the_motor(tmp_path, table1, cli):
    config = tmp_path / "rig.toml"
    RigConfig().to_toml(config)
    with VirtualRig(table1, RigConfig()) as vr:  # lockstep: no overrun can end it before SIGTERM does
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "twomass.cli",
                "identify",
                "--port",
                vr.port,
                "--out",
                str(tmp_path / "p.toml"),
                "--config",
                str(config),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 30
        while vr.log.count("TQ") < 40 and time.monotonic() < deadline:
            time.sleep(0.005)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 1 and "SIGTERM" in err and "acknowledged by the drive" in err
        assert vr.u == 0.0 and not vr.enabled
    # an --out that cannot be written is refused before anything moves
    with VirtualRig(table1, RigConfig()) as vr:
        r = cli("identify", "--port", vr.port, "--out", tmp_path / "no" / "such" / "p.toml")
        assert r.returncode == 2 and "cannot write into" in r.stderr and "EN" not in vr.log
