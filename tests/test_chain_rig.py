"""A chain on the rig: the virtual rig serves n encoders over the MVP protocol, the runner records
n angles, the set is a chain set ``analyze`` reads; the motor stops on every exit as for two disks.

Cross-check: the virtual rig (stepped one set-point at a time, over the serial link) gives, run for
run, the same encoder counts as the virtual runs (:func:`chain_experiments`, the whole profile at
once) with the same seed: the same draws and the same physics.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from twomass.plant.chain import Chain, read_chain
from twomass.plant.chain_experiments import ChainVariation, chain_experiments, chain_params
from twomass.plant.experiments import Variation
from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.runner import RunRefused, columns, run_experiment
from twomass.rig.virtual_rig import VirtualRig

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"
RIG = ROOT / "docs" / "examples" / "three_disk_rig.toml"


@pytest.fixture(scope="module")
def chain_profile(tmp_path_factory):
    from twomass.cli import main

    out = tmp_path_factory.mktemp("chain_rig") / "p.csv"
    assert main(["design", "--params", str(THREE), "--T", "0.005", "--out", str(out)]) == 0
    import pandas as pd

    return out, pd.read_csv(out)["u"].to_numpy()


def test_the_rig_reads_every_encoder_and_matches_the_virtual_runs(tmp_path, chain_profile):
    chain, _, _ = read_chain(THREE)
    _, u = chain_profile
    cfg = RigConfig.from_toml(RIG).replace(torque_limit=0.5)
    with VirtualRig(chain, cfg, variation=Variation(warp=0.0), seed=5).start() as vr:
        rig = MvpRig(vr.port, cfg, disks=3)
        try:
            rs = run_experiment(rig, u, 5e-3, tmp_path / "rig", config=cfg, repeat=3, settle=0.5,
                                params=chain_params(chain), extra_meta={"n_disks": 3, "theta_f": 1.0})
        finally:
            rig.close()
    assert list(rs.runs[0].data.columns) == list(columns(3))
    sent = np.array([cfg.units_to_torque(cfg.torque_to_units(v)) for v in u])  # the drive's command units
    virtual = chain_experiments(chain, sent, 5e-3, theta_f=1.0, runs=3, seed=5, out=tmp_path / "virtual",
                                variation=ChainVariation(counts_per_rev=16000, settle=0.5))
    step = 2 * np.pi / 16000
    for a, b in zip(rs.runs, virtual.runs, strict=True):
        assert a.meta["friction"] == b.meta["friction"], "run i draws run i's friction on both"
        n = min(len(a.data), len(b.data))
        for col in ("theta1", "theta2", "theta3"):
            counts_a = np.round(a.data[col].to_numpy()[:n] / step)
            counts_b = np.round(b.data[col].to_numpy()[:n] / step)
            assert np.array_equal(counts_a, counts_b), col


def test_a_chain_rig_refuses_a_feedback_law_and_a_variation_it_does_not_model(tmp_path, chain_profile):
    chain, _, _ = read_chain(THREE)
    with pytest.raises(ValueError, match="does not model warp"):
        VirtualRig(chain, RigConfig.from_toml(RIG), variation=Variation())
    cfg = RigConfig.from_toml(RIG).replace(torque_limit=0.5)
    with VirtualRig(chain, cfg, variation=Variation.none(), seed=0).start() as vr:
        rig = MvpRig(vr.port, cfg, disks=3)
        try:
            with pytest.raises(RunRefused, match="reads 3 disks"):
                run_experiment(rig, chain_profile[1], 5e-3, tmp_path / "fb", config=cfg, repeat=1,
                               controller=lambda: None)
        finally:
            rig.close()
    two = Chain.from_parameters(__import__("twomass").preset("table1"))
    assert VirtualRig(two, RigConfig()).chain is None, "two disks, friction on disk 1: the paper's plant"


def test_a_stuck_third_encoder_aborts_the_run_and_stops_the_motor(tmp_path, chain_profile):
    """Encoder 3 frozen (the virtual rig answers POS3 with a constant): the runner's stuck-encoder
    limit, now per disk, aborts the run; the run is kept, marked incomplete; the motor is off."""
    chain, _, _ = read_chain(THREE)
    cfg = RigConfig.from_toml(RIG).replace(torque_limit=0.5)
    with VirtualRig(chain, cfg, variation=Variation.none(), seed=0).start() as vr:
        vr._encoder = lambda disk: (lambda arg: vr._value("00000000"))  # the handler of encoders 3, 4, …
        rig = MvpRig(vr.port, cfg, disks=3)
        try:
            with pytest.raises(Exception, match="encoder 3 reads a constant"):
                run_experiment(rig, chain_profile[1], 5e-3, tmp_path / "stuck", config=cfg, repeat=1)
        finally:
            rig.close()
        assert not vr.enabled and vr.u == 0.0
    meta = json.loads((tmp_path / "stuck" / "run_000.json").read_text())
    assert meta["complete"] is False and "encoder 3" in meta["reason"]


def test_the_rig_config_names_more_encoders_and_refuses_a_bad_one(tmp_path):
    assert RigConfig().encoder_commands(4) == ("POS", "POS2", "POS3", "POS4")
    assert RigConfig(more_encoder_commands=("ENC3",)).encoder_commands(3) == ("POS", "POS2", "ENC3")
    bad = tmp_path / "rig.toml"
    bad.write_text('more_encoder_commands = ["pos3"]\n')
    from twomass.core.schema.base import SchemaError

    with pytest.raises(SchemaError, match="more_encoder_commands"):
        RigConfig.from_toml(bad)
    assert 'more_encoder_commands = ["ENC3"]' in RigConfig(more_encoder_commands=("ENC3",)).to_toml()


@pytest.mark.slow
def test_rig_sim_and_rig_run_record_a_chain_set_that_analyze_reads(cli, chain_profile, tmp_path):
    import subprocess
    import sys
    import time

    port_file = tmp_path / "port"
    sim = subprocess.Popen([sys.executable, "-m", "twomass.cli", "rig-sim", "--params", str(THREE), "--config", str(RIG),
                            "--port-file", str(port_file), "--duration", "120"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(300):
            if port_file.exists() and port_file.read_text().strip():
                break
            time.sleep(0.1)
        port = port_file.read_text().strip()
        r = cli("rig", "run", "--port", port, "--profile", chain_profile[0], "--params", THREE, "--config", RIG,
                "--repeat", "3", "--out", tmp_path / "set", timeout=300)
        assert r.returncode == 0, r.stderr
        assert "3 runs" in r.stdout
        law = tmp_path / "law.toml"
        assert cli("feedback", "--params", THREE, "--T", "0.005", "--out", law).returncode == 0
        r = cli("rig", "run", "--port", port, "--profile", chain_profile[0], "--params", THREE, "--config", RIG,
                "--feedback", law, "--repeat", "2", "--out", tmp_path / "fb", timeout=300)
        assert r.returncode == 0 and "with the feedback law" in r.stdout, r.stderr
        r = cli("rig", "run", "--port", port, "--profile", chain_profile[0], "--params", THREE, "--config", RIG,
                "--feedback", "missing.toml", "--out", tmp_path / "fb2")
        assert r.returncode == 2 and "feedback law not found" in r.stderr, r.stderr
    finally:
        sim.terminate()
        out, _ = sim.communicate(timeout=30)
    assert "encoders POS, POS2, POS3" in out
    meta = json.loads((tmp_path / "set" / "runset.json").read_text())
    assert meta["n_disks"] == 3 and meta["source"] == "rig" and meta["rig_config"]["counts_per_rev"] == 16000
    r = cli("analyze", tmp_path / "set", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["n_disks"] == 3 and out["sets"][0]["runs"] == 3
    r = cli("analyze", tmp_path / "fb", "--json")  # the law on the rig: every disk within 1 % of θf
    assert r.returncode == 0, r.stderr
    fb = json.loads(r.stdout)["sets"][0]
    assert all(max(abs(e["min"]), abs(e["max"])) < 1.0 for e in fb["final_error_pct"].values()), fb
    assert json.loads((tmp_path / "fb" / "runset.json").read_text())["feedback"]["n_disks"] == 3


def test_a_chain_s_pages_never_guess_a_real_drive_s_scale(tmp_path):
    from twomass.rig.session import VIRTUAL_CHAIN_VOLTS, chain_rig_config

    with pytest.raises(ValueError, match="never guessed"):
        chain_rig_config("/dev/ttyUSB0", tmp_path / "rig.toml", 0.5)
    virtual = chain_rig_config(None, tmp_path / "rig.toml", 0.5)
    assert virtual.torque_to_volts(0.5) == pytest.approx(VIRTUAL_CHAIN_VOLTS) and virtual.torque_limit == 0.5
    (tmp_path / "rig.toml").write_text(RIG.read_text())
    given = chain_rig_config("/dev/ttyUSB0", tmp_path / "rig.toml", 0.5)
    assert given.counts_per_rev == 16000 and given.volts_per_newton_metre == 5.0 and given.torque_limit == 0.5
