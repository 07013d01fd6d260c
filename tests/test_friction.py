"""The friction band: sliding guaranteed for every constant friction in fc (1 +- delta), checked independently."""

import json
import math

import numpy as np
import pytest

from twomass import DesignProblem
from twomass.analysis.robustness import friction_curve
from twomass.design import lp
from twomass.design.band import band_check
from twomass.design.lp import friction_error_bound, friction_response, landing_samples, velocity_floors
from twomass.design.search import min_time

T5 = 5e-3


def test_floors_are_eps_without_a_band_and_add_the_margin_with_one(table1):
    N = 140
    at0, in0 = velocity_floors(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), N, T5)
    assert np.all(at0 == DesignProblem(table1, theta_f=1.0, umax=3.8e-3).eps) and np.all(
        in0[:-1] == DesignProblem(table1, theta_f=1.0, umax=3.8e-3).eps
    )
    assert np.all(in0[-1] == 0.0)
    band = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1)
    at, inside = velocity_floors(band, N, T5)
    L = landing_samples(band, N)
    assert L == math.ceil(0.1 * N)
    G = friction_response(table1, N, T5)
    j = np.arange(2, N + 1)
    keep = j <= N - L + 1
    expected = band.eps + np.where(keep, 0.1 * table1.fc * np.abs(G[1:N, 2]), 0.0)
    np.testing.assert_allclose(at, expected, rtol=1e-12)
    assert np.all(inside[~(j <= N - L)] <= band.eps)  # no margin in the landing window
    assert inside[: N - L - 1].min() > band.eps  # a margin everywhere before it


def test_friction_response_is_input_independent(table1):
    """x(fc + d) - x(fc) = -d G for any input: the recursion, not the formula, says so."""
    rng = np.random.default_rng(3)
    u = rng.uniform(0, 3.8e-3, 60)
    G = friction_response(table1, 60, T5)
    d = 0.07 * table1.fc
    for _ in range(2):
        x0 = lp.simulate_discrete(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T5, u)
        x1 = lp.simulate_discrete(
            DesignProblem(table1.replace(fc=table1.fc + d), theta_f=1.0, umax=3.8e-3), T5, u
        )
        np.testing.assert_allclose(x1[:, :4] - x0[:, :4], -d * G, atol=1e-12)
        u = rng.uniform(0, 3.8e-3, 60)


@pytest.mark.parametrize("delta", [0.1, 0.2])
def test_band_design_slides_at_every_edge_of_the_band(table1, delta):
    """Two independent checks: the sampled recursion of each edge model, and the exact stick-slip simulation."""
    band = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=delta)
    d = min_time(band, T=T5)
    assert d.feasible and d.stops == 0
    plain = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=T5)
    assert d.tf >= plain.tf  # the margin costs time (or nothing), never saves it
    L = landing_samples(band, d.N)
    for s in (-1, 1):
        edge = DesignProblem(table1.replace(fc=table1.fc * (1 + s * delta)), theta_f=1.0, umax=3.8e-3)
        x = lp.simulate_discrete(edge, T5, d.u)
        assert x[1 : d.N - L + 1, 2].min() >= band.eps * (1 - 1e-6)  # omega1 at the samples, in rad/s
    assert d.u[0] >= table1.fs * (1 + delta) * (1 - 1e-9)  # every fs of the band breaks away at once
    corners = band_check(band, T5, d.u)
    assert len(corners) == 4 and all(c["stops"] == 0 and c["omega1_min"] > 0 for c in corners)
    # the final error at the edges is the input-independent bound, to the stick-slip end game
    bound = friction_error_bound(band, d.N, T5)
    assert bound == pytest.approx(d.friction_error_bound)
    for c in corners:
        assert abs(c["final_error"]) == pytest.approx(bound, rel=0.2)
        assert np.sign(c["final_error"]) == (-1 if c["fc"] > table1.fc else 1)


def test_the_plain_design_stops_inside_the_band(table1):
    """What the band buys: the plain design creeps at 1e-3 rad/s and sticks when friction is 10 % higher."""
    plain = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=T5)
    corners = band_check(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1), T5, plain.u)
    assert max(c["stops"] for c in corners if c["fc"] > table1.fc) >= 1


def test_fast_and_cvxpy_paths_agree_on_a_band_design(table1):
    band = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1)
    N = min_time(band, T=1e-2).N
    fast = lp.solve(band, N, 1e-2)
    ref = lp.solve(band, N, 1e-2, backend="cvxpy")
    assert fast.feasible and ref.feasible
    np.testing.assert_allclose(fast.u, ref.u, atol=2e-4 * band.umax)
    assert (
        not lp.solve(band, N - 1, 1e-2).feasible and not lp.solve(band, N - 1, 1e-2, backend="cvxpy").feasible
    )
    assert lp.verify(band, 1e-2, fast.u).ok


def test_bad_band_is_refused_by_name(table1):
    for bad in (-0.1, 0.9, math.nan):
        with pytest.raises(ValueError, match="friction_range"):
            DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=bad)
    with pytest.raises(ValueError, match="friction_range needs the velocity constraint"):
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1, velocity_constraint=False)


def test_refine_refuses_a_band(table1):
    from twomass.design.exact import refine

    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1), T=1e-2)
    with pytest.raises(ValueError, match="friction_range = 0.1, must be 0"):
        refine(d)


def test_paper_mode_with_a_band(table1):
    """N fixed, T shrunk: the band's margin moves with T and the search still certifies."""
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1), N=145)
    assert d.feasible and max(c["stops"] for c in d.band) == 0
    assert d.tf > min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), N=145).tf


def test_friction_curve_follows_its_floor_for_a_band_design(table1):
    band = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1), T=T5)
    curve = friction_curve(table1, {"band": (band.u, T5)}, errors=[-0.1, 0.0, 0.1], theta_f=1.0)
    e, floor = curve.final_error["band"], curve.floor["band"]
    assert floor[1] == 0 and floor[0] > 0 > floor[2]
    np.testing.assert_allclose(e[[0, 2]], floor[[0, 2]], rtol=0.2)
    assert abs(e[1]) < 0.02  # the design plant lands on the target


@pytest.mark.slow
def test_cli_friction_range_json(table1):
    from test_cli import run

    r = run("design", "--friction-range", "0.1", "--T", "0.005", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["friction_range"] == 0.1 and out["band_stops"] == 0 and len(out["band"]) == 4
    assert out["friction_error_bound"] == pytest.approx(0.1417, rel=1e-2)
    r = run("design", "--friction-range", "0.1", "--exact")
    assert r.returncode == 2 and "--friction-range does not combine with --exact" in r.stderr
    r = run("design", "--friction-range", "1.5")
    assert r.returncode == 2 and "friction_range must lie in [0, 0.9)" in r.stderr
