"""A chain's friction band (``ChainProblem(friction_range=δ)``, ``design --params CHAIN --friction-range``):
disk 1 keeps sliding for every constant friction within fc1 (1 ± δ) until the landing window.

Checked three ways: the band's margin against the linear chain itself (a friction fc1 + d moves ω1
by −d G, written here from the recursion, not from the tool's response); two disks against the
two-mass band design; and the exact stick–slip simulation at the band's corners, where the band
design never stops before the landing window and the nominal design of the same plant does."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.design.chain import ChainDesign, ChainProblem, band_margins, min_time_chain
from twomass.plant.chain import Chain, read_chain
from twomass.plant.model import zoh

THREE = Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml"


def test_a_larger_friction_moves_omega1_by_the_band_s_margin_whatever_the_input():
    chain, _, _ = read_chain(THREE)
    A, B = chain.matrices()
    Ad, Bd = zoh(A, B, 5e-3)
    rng = np.random.default_rng(0)
    u = rng.uniform(0.03, 0.3, 120)
    d = 0.1 * chain.fc[0]

    def omega1(friction):
        x, out = np.zeros(6), []
        for uj in u:
            x = Ad @ x + Bd[:, 0] * (uj - friction)
            out.append(x[3])
        return np.array(out)

    shift = omega1(chain.fc[0]) - omega1(chain.fc[0] + d)  # d G_ω1 at the samples 1 … N
    at, _ = band_margins(ChainProblem(chain, 1.0, 0.5, friction_range=0.1), 5e-3, 120, 0)
    last = 120 - 12  # the landing window: the last 10 % of the move
    assert np.allclose(at[:last], np.abs(shift[:last]), rtol=1e-9, atol=1e-15)
    assert np.all(at[last:] == 0)


def test_two_disks_are_the_two_mass_band_design(table1):
    two = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1), T=5e-3)
    chain = min_time_chain(ChainProblem(Chain.from_parameters(table1), 1.0, 3.8e-3, friction_range=0.1), 5e-3)
    assert chain.N == two.N and chain.proved_least
    assert chain.friction_error_bound()[0] == pytest.approx(two.friction_error_bound, rel=1e-9)
    assert all(c["stops"] == 0 for c in chain.band())


def test_at_the_corners_the_band_design_slides_where_the_nominal_design_stops():
    chain, _, _ = read_chain(THREE)
    band_problem = ChainProblem(chain, 1.0, 0.05, friction_range=0.1)  # 50 mN·m: friction matters
    band = min_time_chain(band_problem, 1e-2)
    nominal = min_time_chain(ChainProblem(chain, 1.0, 0.05), 1e-2)
    assert band.feasible and band.proved_least and band.N > nominal.N  # the band costs time
    assert all(c["stops"] == 0 and c["omega1_min"] > 0 for c in band.band())
    as_band = ChainDesign(band_problem, nominal.T, nominal.N, nominal.u, nominal.x, True, (), nominal.rigid_body_N)
    assert max(c["stops"] for c in as_band.band()) >= 1  # the nominal design stops at fc1 (1 + 0.1)
    record = band.to_json()
    assert record["friction_range"] == 0.1 and len(record["band"]) == 4
    assert record["landing_samples"] == math.ceil(0.1 * band.N)
    assert len(record["friction_error_bound"]) == 3


def test_design_command_takes_the_band_for_a_chain_and_refuses_a_bad_one(cli):
    r = cli("design", "--params", THREE, "--T", "0.005", "--friction-range", "0.1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["friction_range"] == 0.1 and max(c["stops"] for c in out["band"]) == 0
    text = cli("design", "--params", THREE, "--T", "0.005", "--friction-range", "0.1")
    assert "friction band ±0.1 (exact stick–slip simulation" in text.stdout and "no input removes" in text.stdout
    bad = cli("design", "--params", THREE, "--T", "0.005", "--friction-range", "0.7")
    assert bad.returncode == 2 and "--friction-range 0.7" in bad.stderr and "Traceback" not in bad.stderr
    with pytest.raises(ValueError, match="friction_range"):
        ChainProblem(read_chain(THREE)[0], 1.0, 0.5, friction_range=-0.1)
