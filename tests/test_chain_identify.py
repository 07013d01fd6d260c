"""Every J and k of a chain from its runs (:mod:`twomass.identification.chain_fit`), against virtual
chains whose truth is known.

The fit's equations are exact without quantisation to the averages' fourth order (a test: 1e-4); with the encoders'
counts it must land within 0.5 % on every parameter and its intervals must hold the truth in most
cases (the coverage over seeds is measured by ``benchmarks/bench_chain_identify.py``).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from twomass.identification import chain_fit
from twomass.identification.chain_fit import identify_chain
from twomass.plant.chain import Chain, read_chain
from twomass.plant.chain_experiments import ChainVariation, chain_experiments

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"


@pytest.fixture(scope="module")
def profile():
    from twomass.design.chain import ChainProblem, min_time_chain

    chain, design, _ = read_chain(THREE)
    return min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"]), 5e-3).u


def _truth(chain):
    return np.r_[chain.J, chain.k]


def test_without_quantisation_the_equations_are_exact(profile, tmp_path, monkeypatch):
    monkeypatch.setattr(chain_fit, "RESAMPLES", 20)
    chain, _, _ = read_chain(THREE)
    rs = chain_experiments(chain, profile, 5e-3, theta_f=1.0, runs=4, seed=0, out=tmp_path / "s",
                           variation=ChainVariation(counts_per_rev=0))
    fit = identify_chain([rs])
    assert np.abs(np.r_[fit.J, fit.k] / _truth(chain) - 1).max() < 1e-4  # the averages' fourth-order term
    assert fit.fc_runs == pytest.approx([r.meta["friction"]["fc1"] for r in rs.runs], rel=1e-4)


def test_from_whole_counts_every_parameter_within_half_a_percent(profile, tmp_path, monkeypatch):
    monkeypatch.setattr(chain_fit, "RESAMPLES", 100)
    chain, _, _ = read_chain(THREE)
    rs = chain_experiments(chain, profile, 5e-3, theta_f=1.0, runs=12, seed=3, out=tmp_path / "s",
                           variation=ChainVariation(counts_per_rev=16000))
    fit = identify_chain([rs])
    truth, estimate = _truth(chain), np.r_[fit.J, fit.k]
    assert np.abs(estimate / truth - 1).max() < 5e-3
    intervals = [*fit.J_interval, *fit.k_interval]
    inside = [lo <= t <= hi for (lo, hi), t in zip(intervals, truth, strict=True)]
    assert sum(inside) >= 4, (estimate / truth - 1, intervals)
    assert all(lo < e < hi for (lo, hi), e in zip(intervals, estimate, strict=True))


def test_a_chain_with_friction_on_another_disk_or_one_run_is_refused(profile, tmp_path):
    other = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=(0.02, 0, 0.005), fs=(0.03, 0, 0.01))
    rs = chain_experiments(other, profile, 5e-3, theta_f=1.0, runs=2, seed=0, out=tmp_path / "o")
    with pytest.raises(ValueError, match="friction on disk 3"):
        identify_chain([rs])
    chain, _, _ = read_chain(THREE)
    one = chain_experiments(chain, profile, 5e-3, theta_f=1.0, runs=1, seed=0, out=tmp_path / "one")
    with pytest.raises(ValueError, match="two runs or more"):
        identify_chain([one])


@pytest.mark.slow
def test_identify_writes_a_chain_plant_file_that_design_reads(cli, profile, tmp_path):
    chain, _, _ = read_chain(THREE)
    chain_experiments(chain, profile, 5e-3, theta_f=1.0, runs=6, seed=1, out=tmp_path / "runs",
                      variation=ChainVariation(counts_per_rev=16000),
                      design={"theta_f": 1.0, "umax": 0.5, "T": 5e-3})
    r = cli("identify", "--from-runs", tmp_path / "runs", "--out", tmp_path / "learned.toml", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out["J"]) == 3 and len(out["k_interval"]) == 2 and out["runs"] == 6
    learned, design, _ = read_chain(tmp_path / "learned.toml")
    assert np.abs(np.r_[learned.J, learned.k] / _truth(chain) - 1).max() < 1e-2
    assert design == {"theta_f": 1.0, "umax": 0.5, "T": 5e-3}
    r = cli("design", "--params", tmp_path / "learned.toml", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["proved_least"], r.stderr
    r = cli("identify", "--from-runs", tmp_path / "runs", "--out", tmp_path / "again.toml", "--start", THREE)
    assert r.returncode == 2 and "--start is not applied to chain run sets" in r.stderr


# -- on the rig: the ramp and the torque pulses (twomass.identification.chain_rig) -----------------------
RIG = ROOT / "docs" / "examples" / "three_disk_rig.toml"


def _rig_config(chain, umax):
    from twomass.rig.session import chain_rig_config

    return chain_rig_config(None, RIG, umax=umax)


def test_the_rig_s_pulses_identify_every_j_and_k_of_a_chain_that_is_not_the_file_s(tmp_path):
    """The virtual rig's chain is off the file's prior by −8 % on k1, +6 % on J3 and +25 % on fc: the
    pulses are sized on the prior, the fit finds the rig's own numbers."""
    from twomass.identification.chain_rig import identify_chain_on_rig
    from twomass.plant.experiments import Variation
    from twomass.rig.session import open_rig

    prior, design, _ = read_chain(THREE)
    truth = Chain(J=(prior.J[0], prior.J[1], prior.J[2] * 1.06), k=(prior.k[0] * 0.92, prior.k[1]),
                  fc=prior.fc[0] * 1.25, fs=prior.fs[0] * 1.25)
    cfg = _rig_config(prior, design["umax"])
    session = open_rig(None, truth, seed=5, variation=Variation(warp=0.0), config=cfg)
    try:
        res = identify_chain_on_rig(session.rig, cfg, prior, tmp_path / "pulses", T=design["T"])
    finally:
        session.close()
    assert res.fit.runs == 6 and len(res.sets) == 3
    got = np.r_[res.fit.J, res.fit.k]
    assert np.all(np.abs(got / _truth(truth) - 1) < 5e-3), got / _truth(truth)
    assert res.fit.fc == pytest.approx(truth.fc[0], rel=0.1)
    assert truth.fs[0] * 0.7 < res.fs1 < truth.fs[0] * 1.3  # one run's drawn fs (10 % scatter), from above
    learned = res.chain()
    assert learned.c == prior.c and learned.fs[0] >= learned.fc[0]
    from twomass.storage.runs import load

    pulse = load(res.sets[-1])
    assert pulse.meta["n_disks"] == 3 and pulse.meta["procedure"]["kind"] == "torque pulse"
    assert pulse.meta["source"] == "rig" and len(pulse.complete_runs) == 2


def test_pulses_that_would_pass_the_rig_s_limits_are_refused_before_the_port_opens(cli, tmp_path):
    from twomass.identification.chain_rig import plan_pulses
    from twomass.rig.config import RigConfig

    prior, design, _ = read_chain(THREE)
    with pytest.raises(ValueError, match="velocity_limit"):
        plan_pulses(prior, _rig_config(prior, design["umax"]).replace(velocity_limit=3.0), design["T"])
    with pytest.raises(ValueError, match="friction on disk 3"):
        plan_pulses(Chain(J=prior.J, k=prior.k, fc=(0.02, 0, 0.01), fs=(0.03, 0, 0.01)), RigConfig(), 2e-3)
    with pytest.raises(ValueError, match="no Coulomb friction on disk 1"):
        plan_pulses(Chain(J=prior.J, k=prior.k), RigConfig(), 2e-3)
    slow = tmp_path / "rig.toml"
    slow.write_text(RIG.read_text().replace("velocity_limit = 50.0", "velocity_limit = 3.0"))
    out = tmp_path / "learned.toml"
    r = cli("identify", "--port", "/dev/null/none", "--params", THREE, "--config", slow, "--out", out)
    assert r.returncode == 2 and "velocity_limit 3 rad/s" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists() and not (tmp_path / "learned_pulses").exists()
    (tmp_path / "kept").mkdir()
    r = cli("identify", "--port", "/dev/null/none", "--params", THREE, "--config", RIG, "--out", out,
            "--sets-out", tmp_path / "kept")
    assert r.returncode == 2 and "exists" in r.stderr and "nothing is overwritten" in r.stderr
    r = cli("identify", "--from-runs", tmp_path, "--params", THREE, "--out", out)
    assert r.returncode == 2 and "--params applies to --port" in r.stderr
    two = ROOT / "twomass" / "data" / "table1.toml"
    r = cli("identify", "--port", "/dev/null/none", "--params", two, "--out", out)
    assert r.returncode == 2 and "not a chain of more than two disks" in r.stderr


@pytest.mark.slow
@pytest.mark.rig
def test_identify_port_on_a_chain_rig_writes_a_plant_file_that_design_reads(cli, rig_sim, tmp_path):
    port = rig_sim("--params", THREE, "--config", RIG)
    out = tmp_path / "learned.toml"
    r = cli("identify", "--port", port, "--params", THREE, "--config", RIG, "--out", out, "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    record = json.loads(r.stdout)
    assert record["n_disks"] == 3 and len(record["sets"]) == 3 and record["out"] == str(out)
    learned, _, _ = read_chain(out)
    prior, _, _ = read_chain(THREE)
    assert np.all(np.abs(_truth(learned) / _truth(prior) - 1) < 5e-3)
    assert (tmp_path / "learned_pulses" / "pulse_4" / "runset.json").exists()
    d = cli("design", "--params", out, "--T", "0.005", "--theta", "1", "--umax", "0.5", "--json")
    assert d.returncode == 0 and json.loads(d.stdout)["feasible"]
