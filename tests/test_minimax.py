"""Minimax over a stiffness range: one input, many plants, the worst residual minimised."""

import json

import numpy as np
import pytest

from twomass import DesignProblem
from twomass.analysis.robustness import robustness_curve
from twomass.design import lp
from twomass.design.minimax import ENGINES, min_time_minimax, minimax, parse_range, range_models
from twomass.design.search import exact_stops

pytestmark = [pytest.mark.slow]  # subprocesses of the CLI, or many LPs: not in `make test-fast`

T5 = 5e-3


def test_parse_and_models(table1):
    assert parse_range("k=0.3,J2=0.2") == {"k": 0.3, "J2": 0.2}
    for bad in ("fc=0.1", "k=1.5", "k=x", "k"):
        with pytest.raises(ValueError, match="robust range"):
            parse_range(bad)
    models = range_models(table1, {"k": 0.3}, per_axis=5)
    assert [round(e["k"], 3) for e, _ in models] == [0.0, -0.3, -0.15, 0.15, 0.3]
    assert models[0][1] == table1 and models[1][1].k == pytest.approx(0.007)


def test_beats_the_sensitivity_design_over_the_range(table1):
    """Same tf: the sensitivity design's residual grows away from k; the minimax one stays small."""
    N = 175
    mm = minimax(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), N, T5, {"k": 0.3})
    sens = lp.solve(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), N, T5)
    assert mm.feasible and mm.beta < 1e-3  # rad, over every sampled plant
    assert (
        exact_stops(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T5, mm.u)[1] == 0
    )  # the nominal plant never stops before tf
    errors = np.linspace(-0.3, 0.3, 7)
    curve = robustness_curve(table1, {"sens": (sens.u, T5), "minimax": (mm.u, T5)}, errors=errors)
    assert curve.vibration["minimax"].max() < 0.1 * curve.vibration["sens"].max()
    # at the sampled plants the exact simulation keeps the LP's bound (peak-to-peak spring torque of a
    # residual deflection amplitude <= sqrt(2) beta is <= 2 sqrt(2) k beta); between them it may exceed it
    sampled = robustness_curve(table1, {"minimax": (mm.u, T5)}, errors=[-0.3, -0.15, 0.15, 0.3])
    ks = table1.k * (1 + np.array([-0.3, -0.15, 0.15, 0.3]))
    assert np.all(sampled.vibration["minimax"] <= 2 * np.sqrt(2) * ks * mm.beta * (1 + 1e-3) + 1e-9)


def test_shortest_move_for_a_bound_is_certified(table1):
    res = min_time_minimax(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T5, {"k": 0.3}, bound=5e-3)
    assert res.feasible and res.beta <= 5e-3 + 1e-9
    assert not minimax(
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3), res.N - 1, T5, {"k": 0.3}, bound=5e-3
    ).feasible
    # the search's own record: one sample fewer failed (infeasible, or a worst residual over the bound)
    assert res.lp_solves == len(res.history) >= 2
    below = [h for h in res.history if h["N"] == res.N - 1]
    assert below and all(not h["feasible"] or h["beta"] > 5e-3 for h in below)
    # the input is the least-residual one at that horizon, not just any input under the bound
    least = minimax(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), res.N, T5, {"k": 0.3})
    assert res.beta == pytest.approx(least.beta, rel=1e-6)


def test_solvers_agree(table1):
    """Clarabel (default) and HiGHS' interior point: the same least residual and the same shortest horizon."""
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3)
    betas = {e: minimax(prob, 165, T5, {"k": 0.3}, engine=e).beta for e in ENGINES}
    assert betas["clarabel"] == pytest.approx(betas["highs-ipm"], rel=1e-5)
    Ns = {e: min_time_minimax(prob, T5, {"k": 0.3}, bound=5e-3, engine=e).N for e in ENGINES}
    assert Ns["clarabel"] == Ns["highs-ipm"]


def test_bad_arguments_are_named(table1):
    with pytest.raises(ValueError, match="engine must be one of clarabel, highs-ipm, got 'simplex'"):
        minimax(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), 165, T5, {"k": 0.3}, engine="simplex")
    with pytest.raises(ValueError, match="bound must be a positive residual"):
        min_time_minimax(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T5, {"k": 0.3}, bound=0.0)


def test_cli(cli):
    r = cli(
        "design",
        "--T",
        "0.005",
        "--robust-range",
        "k=0.3",
        "--residual-bound",
        "0.005",
        "--json",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["feasible"] and out["beta"] <= 0.005 + 1e-9 and out["stops"] == 0 and out["models"] == 5
    assert out["robust_range"] == {"k": 0.3} and len(out["u"]) == out["N"]
    bad = cli("design", "--robust-range", "fc=0.1")
    assert bad.returncode == 2 and "robust range must be NAME=FRACTION" in bad.stderr


def test_a_solver_failure_ends_the_search_with_its_horizon(table1, monkeypatch):
    from twomass.core.errors import SolverError

    def broken(lp_):
        raise SolverError("Clarabel stopped with status NumericalError")

    monkeypatch.setattr(lp.solvers, "_run_clarabel", broken)  # where the solve looks it up
    res = min_time_minimax(
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T5, {"k": 0.3}, bound=5e-3, start=160
    )
    assert not res.feasible and res.u is None
    assert res.status == "solver failure at N = 161 (0.805 s): Clarabel stopped with status NumericalError"


def test_a_friction_band_on_every_plant_of_the_range(table1, cli):
    """Minimax over k +-10 % with a friction band +-10 %: every sampled plant keeps sliding until
    the landing window at every corner of the band (exact simulation); the minimax design without
    the band stops at some of them, and the band costs horizon, not residual."""
    from twomass.design.minimax import band_corners

    problem = DesignProblem(table1, theta_f=1.0, umax=3.8e-3)
    plain = min_time_minimax(problem, T5, {"k": 0.1})
    both = min_time_minimax(problem.replace(friction_range=0.1), T5, {"k": 0.1})
    assert plain.feasible and both.feasible and both.N >= plain.N
    assert plain.band is None and both.friction_range == 0.1
    assert len(both.band) == 4 * len(both.models) and both.band_stops == 0
    corners = band_corners(problem.replace(friction_range=0.1), T5, plain.u, {"k": 0.1})
    assert max(c["stops"] for c in corners) > 0
    r = cli(
        "design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--T", str(T5),
        "--robust-range", "k=0.1", "--friction-range", "0.1", "--json",
        timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["N"] == both.N and out["friction_range"] == 0.1 and out["band_stops"] == 0
    assert out["friction_error_bound"] > 0 and len(out["band"]) == 20
    assert "friction band ±0.1" in out["intent"]["kind"]
