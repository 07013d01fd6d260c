"""A chain's loop (:mod:`twomass.identification.chain_loop`, ``loop --params CHAIN.toml``): design,
runs, every J and k learned, redesign, runs — on a virtual chain whose truth differs from the file's.

The truth is off by −8 % on k1 and +25 % on disk 1's friction: round 1's design (for the file)
ends short of the target on it; the loop learns the truth from round 1's runs and round 2's design,
for what was learned, ends nearer on the same friction draws (a paired interval that excludes
zero)."""

import json
from pathlib import Path

import numpy as np
import pytest

from twomass.identification.chain_loop import run_chain_loop
from twomass.plant.chain import Chain, read_chain
from twomass.plant.experiments import Variation
from twomass.rig.session import chain_rig_config, open_rig

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"
RIG = ROOT / "docs" / "examples" / "three_disk_rig.toml"


def _truth(start: Chain) -> Chain:
    return Chain(J=start.J, k=(start.k[0] * 0.92, start.k[1]), fc=start.fc[0] * 1.25, fs=start.fs[0] * 1.25)


def test_the_loop_learns_the_hidden_chain_and_its_redesign_lands_nearer(tmp_path):
    start, design, _ = read_chain(THREE)
    truth = _truth(start)
    cfg = chain_rig_config(None, RIG, umax=design["umax"])
    session = open_rig(None, truth, seed=2, variation=Variation(warp=0.0), config=cfg)
    try:
        res = run_chain_loop(session, start, theta_f=1.0, umax=design["umax"], T=5e-3, rounds=2, repeat=6,
                             out=tmp_path / "loop", say=lambda line: None, truth=truth)
    finally:
        session.close()
    first, second = res.rounds
    learned = np.r_[first.learned.J, first.learned.k]
    assert np.all(np.abs(learned / np.r_[truth.J, truth.k] - 1) < 5e-3), learned
    assert first.learned.fc[0] == pytest.approx(truth.fc[0], rel=0.1)
    assert second.designed_for == first.learned and first.designed_for == start
    change = {row.measure: row for row in res.against_first.rows}
    disk3 = next(row for name, row in change.items() if "final error| of disk 3" in name)
    assert disk3.verdict == "better" and disk3.high < 0, disk3
    record = json.loads((tmp_path / "loop" / "loop.json").read_text())
    assert [r["round"] for r in record["rounds"]] == [1, 2] and record["truth"]["k"][0] == truth.k[0]
    assert read_chain(tmp_path / "loop" / "chain_r1.toml")[0].k == pytest.approx(first.learned.k)
    assert "| 2 |" in res.table()


def test_loop_command_on_a_chain_and_what_it_refuses(cli, tmp_path):
    truth = tmp_path / "truth.toml"
    truth.write_text(THREE.read_text().replace("k = [2.7, 2.6]", "k = [2.484, 2.6]"))
    r = cli("loop", "--params", THREE, "--virtual", truth, "--T", "0.005", "--rounds", 2, "--repeat", 4,
            "--out", tmp_path / "loop", "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["n_disks"] == 3 and len(out["rounds"]) == 2
    assert out["rounds"][1]["designed_for"]["k"][0] == pytest.approx(2.484, rel=5e-3)
    for option, message in ((["--feedback", truth], "--feedback is not applied to a chain's loop"),
                            (["--no-ablation"], "--no-ablation is not applied to a chain's loop"),
                            (["--repeat", "1"], "two runs a round"),
                            (["--out", tmp_path / "loop"], "exists")):
        args = ["loop", "--params", THREE, "--virtual", truth, "--rounds", 2, "--repeat", 4, "--out", tmp_path / "x"]
        bad = cli(*args[:-2], *(["--out", tmp_path / "x"] if "--out" not in option else []), *option)
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr, (option, bad.stderr)
