"""The chain's feedback law: for two disks the two-mass law itself, for three a stable law with the
two-mass law's margins that holds the final error of every disk under friction scatter.

Cross-check: on two disks every gain, every observer gain, the closed-loop poles and the margins
equal those of :mod:`twomass.design.feedback` (built apart: its own state layout, python-control's
feedback interconnection for the delay, its own frequency response).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from twomass import preset
from twomass.core.schema.base import SchemaError
from twomass.design.chain_feedback import (
    assess_chain,
    check_chain,
    design_chain_law,
    play_chain,
    read_chain_law,
)
from twomass.design.feedback import MIN_GAIN_MARGIN, MIN_PHASE_MARGIN, assess, design_law
from twomass.plant.chain import Chain, read_chain

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"
LIGHT = ROOT / "docs" / "examples" / "light_plant.toml"


@pytest.mark.parametrize("plant", ["table1", "light"])
def test_on_two_disks_the_chain_law_is_the_two_mass_law(plant):
    p = preset("table1") if plant == "table1" else read_chain(LIGHT)[0].to_parameters()
    T, umax = (5e-3, 3.8e-3) if plant == "table1" else (4e-3, 4 * p.fs)
    a, b = design_law(p, T, umax), design_chain_law(Chain.from_parameters(p), T, umax)
    assert np.allclose(a.K, b.K, rtol=1e-9, atol=0) and np.allclose(a.L, b.L, rtol=1e-9, atol=1e-15)
    fa, fb = assess(a), assess_chain(b)
    for case, radius in fa["spectral_radius"].items():
        assert fb["spectral_radius"][case] == pytest.approx(radius, rel=1e-9), case
    assert fb["gain_margin"] == pytest.approx(fa["gain_margin"], rel=1e-6)
    assert fb["phase_margin"] == pytest.approx(fa["phase_margin"], abs=1e-6)


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """The three-disk plant, its nominal design at 5 ms and its law."""
    from twomass.design.chain import ChainProblem, min_time_chain

    chain, design, _ = read_chain(THREE)
    d = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"]), 5e-3)
    return chain, d, design_chain_law(chain, 5e-3, design["umax"])


def test_the_three_disk_law_is_stable_with_the_two_mass_margins(three):
    _, _, law = three
    a = check_chain(law)
    assert a["stable"] and a["gain_margin"] >= MIN_GAIN_MARGIN and a["phase_margin"] >= MIN_PHASE_MARGIN
    assert law.K.shape == (8,) and law.L.shape == (6, 3)


def test_the_law_holds_every_disk_where_open_loop_misses(three):
    from twomass.plant.chain_simulate import simulate_chain

    chain, d, law = three
    for factor in (0.85, 1.15):  # friction 15 % off the design's
        fc, fs = tuple(v * factor for v in chain.fc), tuple(v * factor for v in chain.fs)
        closed = play_chain(law, chain, d.u, 1.0, fc=fc, fs=fs)
        open_loop = simulate_chain(chain, d.u, 5e-3, t_end=d.tf + 1.0, fc=fc, fs=fs)
        assert np.abs(closed["x"][-1, :3] - 1.0).max() < 0.01, factor  # every disk within 1 % of θf
        assert np.abs(open_loop.x[-1, :3] - 1.0).max() > 0.03, factor


def test_a_law_file_round_trips_and_a_bad_one_is_refused(three, tmp_path):
    _, _, law = three
    path = tmp_path / "law.toml"
    path.write_text(law.to_toml())
    back = read_chain_law(path)
    assert np.array_equal(back.K, law.K) and np.array_equal(back.L, law.L) and back.chain == law.chain
    bad = law.to_toml().replace("n_disks = 3", "n_disks = 4")
    path.write_text(bad)
    with pytest.raises(SchemaError, match="n_disks = 4"):
        read_chain_law(path)


@pytest.mark.slow
def test_feedback_and_simulate_play_a_chain_law_on_the_open_loop_runs_draws(cli, three, tmp_path):
    chain, d, _ = three
    profile = tmp_path / "p.csv"
    assert cli("design", "--params", THREE, "--T", "0.005", "--out", profile).returncode == 0
    r = cli("feedback", "--params", THREE, "--T", "0.005", "--out", tmp_path / "law.toml", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["n_disks"] == 3 and json.loads(r.stdout)["stable"] is True
    for name, extra in (("open", []), ("closed", ["--feedback", tmp_path / "law.toml"])):
        r = cli("simulate", "--params", THREE, "--profile", profile, "--runs", "10", "--seed", "2",
                "--out", tmp_path / name, *extra)
        assert r.returncode == 0, r.stderr
    r = cli("analyze", tmp_path / "open", tmp_path / "closed", "--json")
    assert r.returncode == 0, r.stderr
    change = {m["measure"]: m for m in json.loads(r.stdout)["changes"][0]["measures"]}
    assert json.loads(r.stdout)["changes"][0]["paired"] is True
    assert change["|final error| of disk 3 (median)"]["verdict"] == "better"
    r = cli("feedback", "--params", THREE, "--pid", "1,0,0")
    assert r.returncode == 2 and "--pid is not applied to a chain" in r.stderr
    r = cli("simulate", "--params", THREE, "--profile", profile, "--feedback", tmp_path / "law.toml", "--settle", "0.5")
    assert r.returncode == 0 and "with the feedback law" in r.stdout
    other = tmp_path / "other.toml"
    other.write_text(THREE.read_text().replace("k = [2.7, 2.6]", "k = [2.5, 2.6]"))
    r = cli("simulate", "--params", other, "--profile", profile, "--feedback", tmp_path / "law.toml")
    assert r.returncode == 2 and "another chain" in r.stderr, r.stderr
