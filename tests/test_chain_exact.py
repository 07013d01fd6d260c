"""A chain's continuous minimum time (:mod:`twomass.design.chain_exact`, ``design --params CHAIN --exact``):
the LP's least-peak pulse train refined to exact switch times by the two-mass switch-time programme
on the chain's flows.

Checked: two disks against the two-mass refinement (Table I at 1 ms, nominal and robust: the same
tf* to 1e-9); three disks certified by the chain LP falling short at tf* (1 − 1e-4) and confirmed
by the exact stick–slip simulation; the final state recomputed here from the switch times by
``expm`` of the chain's equations (not the tool's flows)."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from twomass import DesignProblem, min_time
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.design.chain_exact import canonical, refine_chain
from twomass.design.exact import refine
from twomass.plant.chain import Chain, read_chain

THREE = Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml"


@pytest.mark.parametrize("robust", [(), ("k",)], ids=["nominal", "robust"])
def test_two_disks_are_the_two_mass_refinement(table1, robust):
    two = refine(min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust), T=1e-3))
    chain = refine_chain(min_time_chain(ChainProblem(Chain.from_parameters(table1), 1.0, 3.8e-3, robust=robust), 1e-3))
    assert two.certified and chain.certified
    assert chain.tf == pytest.approx(two.tf, rel=1e-9)
    assert chain.stops == 0 and chain.final_error < 1e-5


def test_three_disks_refined_certified_and_at_rest_by_the_equations():
    chain, design, _ = read_chain(THREE)
    lp = min_time_chain(ChainProblem(chain, 1.0, design["umax"]), 2e-3)
    ex = refine_chain(lp)
    assert ex.converged and ex.certified and ex.tf < lp.tf and ex.stops == 0
    n = chain.n
    K = np.zeros((n, n))
    for i, k in enumerate(chain.k):
        K[i:i + 2, i:i + 2] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    M = np.zeros((2 * n + 1, 2 * n + 1))
    M[:n, n:2 * n] = np.eye(n)
    M[n:2 * n, :n] = -K / np.array(chain.J)[:, None]
    M[n, 2 * n] = 1.0 / chain.J[0]
    x = np.zeros(2 * n + 1)
    for u, d in ex.pieces:
        x[2 * n] = u - chain.fc[0]
        x = expm(M * d) @ x
    assert np.abs(x[:2 * n] - np.r_[np.ones(n), np.zeros(n)]).max() < 1e-6
    assert sum(d for _, d in ex.pieces) == pytest.approx(ex.tf, rel=1e-12)


def test_the_least_peak_profile_is_plateaus_and_a_structure_too_coarse_is_said():
    chain, design, _ = read_chain(THREE)
    lp = min_time_chain(ChainProblem(chain, 1.0, design["umax"], robust=("k",)), 1e-3)
    c = canonical(lp)
    peak = c.u.max()
    plateau = np.isclose(c.u, peak, rtol=1e-6) | (c.u < 1e-6 * peak)
    assert plateau.mean() > 0.9 and peak < design["umax"]
    ex = refine_chain(lp)
    assert not ex.converged and ex.certificate.startswith("not refined") and ex.tf == lp.tf


def test_design_command_exact_for_a_chain(cli, tmp_path):
    out = tmp_path / "n.csv"
    r = cli("design", "--params", THREE, "--exact", "--json", "--out", out)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["exact_converged"] and got["exact_certificate"].startswith("LP infeasible")
    assert got["tf_exact"] < got["tf"] and len(got["switch_times"]) >= 3
    assert (tmp_path / "n.exact.csv").exists()
    bad = cli("design", "--params", THREE, "--exact", "--friction-range", "0.1")
    assert bad.returncode == 2 and "does not combine with --exact" in bad.stderr
