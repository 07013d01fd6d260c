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
