"""Minimax over a stiffness range: one input, many plants, the worst residual minimised."""

import json

import numpy as np
import pytest

from twomass import DesignProblem, lp
from twomass.minimax import min_time_minimax, minimax, parse_range, range_models
from twomass.robustness import robustness_curve
from twomass.search import exact_stops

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
    mm = minimax(DesignProblem(table1), N, T5, {"k": 0.3})
    sens = lp.solve(DesignProblem(table1, robust=("k",)), N, T5)
    assert mm.feasible and mm.beta < 1e-3  # rad, over every sampled plant
    assert exact_stops(DesignProblem(table1), T5, mm.u)[1] == 0  # the nominal plant never stops before tf
    errors = np.linspace(-0.3, 0.3, 7)
    curve = robustness_curve(table1, {"sens": (sens.u, T5), "minimax": (mm.u, T5)}, errors=errors)
    assert curve.vibration["minimax"].max() < 0.1 * curve.vibration["sens"].max()
    # at the sampled plants the exact simulation keeps the LP's bound (peak-to-peak spring torque of a
    # residual deflection amplitude <= sqrt(2) beta is <= 2 sqrt(2) k beta); between them it may exceed it
    sampled = robustness_curve(table1, {"minimax": (mm.u, T5)}, errors=[-0.3, -0.15, 0.15, 0.3])
    ks = table1.k * (1 + np.array([-0.3, -0.15, 0.15, 0.3]))
    assert np.all(sampled.vibration["minimax"] <= 2 * np.sqrt(2) * ks * mm.beta * (1 + 1e-3) + 1e-9)


def test_shortest_move_for_a_bound_is_certified(table1):
    res = min_time_minimax(DesignProblem(table1), T5, {"k": 0.3}, bound=5e-3)
    assert res.feasible and res.beta <= 5e-3 + 1e-9
    assert not minimax(DesignProblem(table1), res.N - 1, T5, {"k": 0.3}, bound=5e-3).feasible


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
