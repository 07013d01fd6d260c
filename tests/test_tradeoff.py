"""The time–robustness trade-off (``twomass compare``) and the residual-bounded design
(``design --residual-max``): dominance claims re-checked by simulation, on the light plant and on
Table I."""

import json
import math

import numpy as np
import pytest

from twomass import Parameters
from twomass.analysis.tradeoff import Tradeoff, TradeoffPoint, markdown, tradeoff
from twomass.design.lp import DesignProblem
from twomass.design.residual import min_time_residual, residual_over
from twomass.design.shapers import played

LIGHT = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)
LIGHT_MOVE = dict(theta_f=2.5, umax=8e-3)


@pytest.fixture(scope="module")
def light():
    return tradeoff(DesignProblem(LIGHT, **LIGHT_MOVE), 0.004, plant="light")


def _by_name(t):
    return {p.name: p for p in t.points}


def _independent_worst(params, u, T, theta_f, r):
    """The worst residual over k ±r on a grid other than the trade-off's (7 plants, not 9)."""
    return max(played(params.replace(k=params.k * (1 + e)), u, T, theta_f)[1] for e in np.linspace(-r, r, 7))


def test_the_lp_dominates_every_shaper_on_the_light_plant(light):
    got = _by_name(light)
    two, zvd = got["robust k, order 2"], got["ZVD"]
    assert two.valid and zvd.valid
    # the bar: no longer than ZVD's 1.808 s, and no worse than 0.003 rad over k ±10 %
    assert two.tf <= 1.808 and two.worst[0.1] <= 0.003
    assert two.tf <= zvd.tf and two.worst[0.1] <= zvd.worst[0.1]
    dominated = light.dominated(0.1)
    for shaper in ("ZV", "ZVD", "EI"):
        assert any(got[b].family == "LP" for b in dominated[shaper]), shaper


def test_dominance_holds_on_other_plants_of_the_range(light):
    """The claim's residuals are re-measured on a different grid of stiffnesses: the LP design's worst
    stays under the shaper's (which the finer grid can only raise)."""
    from twomass.design.search import min_time
    from twomass.design.shapers import shaped_move

    problem = DesignProblem(LIGHT, **LIGHT_MOVE)
    two = min_time(problem.replace(robust=("k",), robust_order=2), T=0.004)
    zvd = shaped_move(problem, 0.004, "zvd")
    lp_worst = _independent_worst(LIGHT, two.u, 0.004, 2.5, 0.1)
    assert lp_worst <= _by_name(light)["robust k, order 2"].worst[0.1] + 1e-12
    assert lp_worst < _by_name(light)["ZVD"].worst[0.1]
    assert two.tf < zvd.tf


def test_table1_shapers_are_invalid_and_the_lp_designs_valid():
    t = tradeoff(DesignProblem(Parameters.from_toml(_table1_path()), 1.0, 3.8e-3), 0.005, plant="table1")
    got = _by_name(t)
    for shaper in ("ZV", "ZVD", "EI"):
        assert not got[shaper].valid and got[shaper].stops > 0
    for name in ("nominal", "robust k", "robust k, order 2", "minimax k ±10 %"):
        assert got[name].valid and abs(got[name].final_error) < 1e-5
    assert "residual-bounded" not in got and "no valid input shaper" in t.notes[0]
    assert all(s not in t.dominated(0.1) for s in ("ZV", "ZVD", "EI"))  # invalid: neither dominated nor dominating
    assert "invalid: " in markdown(t)


def _table1_path():
    from twomass.plant.model import preset_path

    return preset_path("table1")


def _pt(name, tf, worst, valid=True):
    return TradeoffPoint(name, "LP", tf, {0.1: worst}, 0.0, 0, 1.0, valid, 0.0)


def test_dominance_rules():
    t = Tradeoff([_pt("a", 1.0, 0.01), _pt("b", 1.0, 0.01), _pt("c", 1.1, 0.01), _pt("d", 0.9, 0.02),
                  _pt("e", 0.5, 0.001, valid=False)], 1.0, 1e-3, 1e-3, "x", ranges=(0.1,))
    dom = t.dominated(0.1)
    assert "a" not in dom and "b" not in dom  # a tie dominates neither way
    assert dom["c"] == ["a", "b"]
    assert "d" not in dom  # faster, less robust: on the front
    assert "e" not in dom and all("e" not in v for v in dom.values())  # invalid never counts


def test_residual_bounded_design_meets_its_bound_by_simulation():
    problem = DesignProblem(LIGHT, **LIGHT_MOVE)
    res = min_time_residual(problem, 0.004, {"k": 0.1}, 0.003)
    assert res.feasible and res.worst <= 0.003
    assert _independent_worst(LIGHT, res.u, 0.004, 2.5, 0.1) <= 0.003
    assert len(res.checked) == 9 and min(c["errors"]["k"] for c in res.checked) == pytest.approx(-0.1)
    shorter = [h for h in res.history if h["N"] is not None and h["N"] < res.N]
    assert all(not h["passes"] for h in shorter)  # every shorter horizon played failed the bound
    assert res.tf <= 1.808  # shorter than ZVD, at the robustness ZVD is given


def test_residual_bounded_design_says_when_the_bound_is_out_of_reach():
    res = min_time_residual(DesignProblem(LIGHT, **LIGHT_MOVE), 0.004, {"k": 0.1}, 1e-7)
    assert not res.feasible and res.u is None and "no round met the bound" in res.status


def test_residual_bounded_design_refuses_bad_input():
    problem = DesignProblem(LIGHT, **LIGHT_MOVE)
    with pytest.raises(ValueError, match="residual_max must be a positive"):
        min_time_residual(problem, 0.004, {"k": 0.1}, -1.0)
    with pytest.raises(ValueError, match="over is empty"):
        min_time_residual(problem, 0.004, {}, 0.003)
    with pytest.raises(ValueError, match="takes the nominal problem"):
        min_time_residual(problem.replace(robust=("k",)), 0.004, {"k": 0.1}, 0.003)
    with pytest.raises(ValueError, match="points must be an odd"):
        min_time_residual(problem, 0.004, {"k": 0.1}, 0.003, points=4)


def test_residual_over_plays_the_range_ends():
    from twomass.design.search import min_time

    d = min_time(DesignProblem(LIGHT, **LIGHT_MOVE), T=0.004)
    rows = residual_over(LIGHT, d.u, 0.004, 2.5, {"k": 0.2}, points=3)
    assert [r["errors"]["k"] for r in rows] == pytest.approx([-0.2, 0.0, 0.2])
    assert rows[1]["residual"] < 1e-6 < rows[0]["residual"]
    assert rows[2]["residual"] == pytest.approx(played(LIGHT.replace(k=LIGHT.k * 1.2), d.u, 0.004, 2.5)[1])


def test_compare_command(cli, tmp_path):
    plant = tmp_path / "light.toml"
    plant.write_text(
        "J1 = 3.1e-4\nJ2 = 1.6e-4\nk = 0.035\nfc = 1.2e-3\nfs = 2.0e-3\n"
        "[design]\ntheta_f = 2.5\numax = 8.0e-3\nT = 4.0e-3\n"
    )
    fig = tmp_path / "tradeoff.png"
    out = cli("compare", "--params", str(plant), "--plot", str(fig), "--json")
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["theta_f"] == 2.5 and got["umax"] == 8e-3 and got["T"] == 4e-3
    assert got["plant_source"].startswith("file ")
    names = [d["name"] for d in got["designs"]]
    assert names[:5] == ["nominal", "robust k", "robust k, order 2", "minimax k ±10 %", "residual-bounded"]
    assert "ZVD" in got["dominated"]["0.1"] and fig.stat().st_size > 10_000
    assert math.isclose(got["residual_max"], next(d for d in got["designs"] if d["name"] == "ZVD")["worst_residual"]["0.1"])
    bad = cli("compare", "--params", str(plant), "--residual-max", "-1")
    assert bad.returncode == 2 and "--residual-max must be a positive" in bad.stderr
    bare = tmp_path / "bare.toml"  # no [design]: the move is the user's to give
    bare.write_text("J1 = 3.1e-4\nJ2 = 1.6e-4\nk = 0.035\nfc = 1.2e-3\nfs = 2.0e-3\n")
    nothing = cli("compare", "--params", str(bare), "--T", "0.004")
    assert nothing.returncode == 2 and "theta_f" in nothing.stderr


def test_design_residual_max_command(cli):
    args = ("design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--T", "0.005")
    out = cli(*args, "--residual-max", "0.01", "--over", "k=0.1", "--json")
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["feasible"] and got["worst_residual"] <= 0.01 and got["over"] == {"k": 0.1}
    assert got["intent"]["theta_f"] == 1.0
    alone = cli(*args, "--residual-max", "0.01")
    assert alone.returncode == 2 and "go together" in alone.stderr
    mixed = cli(*args, "--residual-max", "0.01", "--over", "k=0.1", "--exact")
    assert mixed.returncode == 2 and "does not combine with --exact" in mixed.stderr
    for extra, says in (
        (("--shaper", "zv"), "--shaper does not combine with --residual-max"),
        (("--allow-reversal",), "--allow-reversal does not combine with --residual-max"),
        (("--friction-range", "0.1"), "--residual-max does not combine with --friction-range"),
    ):
        refused = cli(*args, "--residual-max", "0.01", "--over", "k=0.1", *extra)
        assert refused.returncode == 2 and says in refused.stderr, (extra, refused.stderr)


def test_minimax_refuses_the_options_it_does_not_apply(cli):
    args = ("design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--T", "0.005", "--robust-range", "k=0.1")
    for extra, says in ((("--tf-max", "5"), "--tf-max does not combine"), (("--objective", "fuel"), "objective must be")):
        refused = cli(*args, *extra)
        assert refused.returncode == 2 and says in refused.stderr, (extra, refused.stderr)
