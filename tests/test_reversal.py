"""Velocity reversal allowed: the mixed-integer LP, checked by the exact stick-slip simulation."""

import json
import math

import numpy as np
import pytest

from twomass import DesignProblem
from twomass.design.reversal import min_time_reversal, model_violations, repair, solve_milp
from twomass.design.search import min_time

T50 = 0.05

#: Work limit of the tests' MILPs: branch-and-bound nodes, not seconds, so an answer does not
#: depend on how fast or busy the machine is (no wall-clock limit beside it).
NODES = dict(time_limit=math.inf, node_limit=20_000)


def test_all_forward_modes_reproduce_the_positive_velocity_design(table1):
    """With every sample fixed forward the MILP is the LP: feasible at the LP's N, not one sample sooner."""
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, intersample_step=0.025)
    lp_design = min_time(prob, T=T50)
    res = solve_milp(prob, lp_design.N, T50, fix_modes=["forward"] * lp_design.N)
    assert res.feasible and res.N == lp_design.N and res.modes == ["forward"] * lp_design.N
    assert not solve_milp(prob, lp_design.N - 1, T50, fix_modes=["forward"] * (lp_design.N - 1)).feasible


def test_reversal_pays_with_a_bidirectional_motor(table1):
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, intersample_step=0.005)
    res = min_time_reversal(prob, T50, **NODES)
    assert res.feasible and res.optimal
    assert res.tf < res.positive_velocity_tf - T50 / 2  # 0.35 s against 0.40 s
    assert res.reversed and res.modes.count("backward") >= 1
    ex = res.exact  # the exact plant, not the MILP's model, ends at rest at the target
    assert ex["verified"] and ex["reversals"] >= 1
    # verified: within VERIFY_TOL of theta_f; with the MILP's model holding between the sub-grid
    # points too (repaired if need be), the exact plant follows the MILP to the solver's tolerance
    assert ex["model_holds"] and model_violations(prob, T50, res) == {}
    assert abs(ex["final_error1"]) < 1e-6 and max(abs(w) for w in ex["omega_at_tf"]) < 1e-6
    assert res.lower_bound_N == res.N
    assert np.all(res.u >= prob.umin - 1e-12) and np.all(res.u <= prob.umax + 1e-12)


def test_repair_confirms_a_move_that_dips_between_sub_grid_points(table1):
    """Table I at 10 ms with the 20 ms answer's modes held two samples each (forward, backward, forward).

    The MILP's move keeps its modes at the 2.5 ms sub-grid but omega1 dips to zero between the
    points, where the exact simulation sticks and ends 0.09 rad short; with the conditions imposed at
    those instants the same 0.72 s move (the positive-velocity minimum is 0.73 s) is confirmed.
    """
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, intersample_step=0.0025)
    modes = ["forward"] * 8 + ["backward"] * 8 + ["forward"] * 56
    raw = solve_milp(prob, 73, 0.01, fix_modes=modes)
    assert raw.feasible and raw.N == 72 and not raw.exact["verified"]
    found = model_violations(prob, 0.01, raw)
    assert found and all(0 < t < 0.01 for t in found.values())
    fixed = repair(prob, 0.01, raw)
    assert fixed is not raw and fixed.N == raw.N and fixed.modes == raw.modes
    assert fixed.repaired_points >= 1 and fixed.solves >= 1
    ex = fixed.exact
    assert (
        ex["verified"]
        and ex["reversals"] >= 1
        and ex["stops_before_tf"] == 0
        and abs(ex["final_error1"]) < 1e-6
    )


def test_coarse_grid_seeds_the_fine_milp(table1):
    """Bidirectional motor at 25 ms: the 50 ms answer's modes start the 25 ms MILP, which proves 0.325 s."""
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, intersample_step=0.005)
    res = min_time_reversal(prob, 0.025, coarse=2, **NODES)
    assert res.feasible and res.exact["verified"] and res.tf < res.positive_velocity_tf - 0.025
    assert "first solution from the grid of 0.05 s" in res.certificate and res.solves >= 3
    for bad in (1, 2.0, True):
        with pytest.raises(ValueError, match="coarse must be an integer factor >= 2"):
            min_time_reversal(prob, 0.025, coarse=bad)


@pytest.mark.slow
def test_reversal_and_sticking_at_20_ms(table1):
    """Finer grid, bidirectional motor: a shorter move that sticks and reverses, proved and verified."""
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, intersample_step=0.005)
    res = min_time_reversal(prob, 0.02, **NODES)
    assert res.optimal and res.tf < res.positive_velocity_tf - 0.01
    assert res.exact["verified"] and res.exact["reversals"] >= 1


@pytest.mark.slow
def test_table1_reversal_does_not_pay(table1):
    """u >= 0 only: HiGHS proves the positive-velocity minimum is the minimum on this grid."""
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, intersample_step=0.0025)
    res = min_time_reversal(prob, T50, **NODES)
    assert res.optimal and res.tf == pytest.approx(res.positive_velocity_tf)
    assert res.exact["verified"] and res.exact["stops_before_tf"] == 0


@pytest.mark.slow
def test_cli_allow_reversal(table1):
    from test_cli import run

    r = run(
        "design",
        "--allow-reversal",
        "--T",
        "0.05",
        "--umin",
        "-0.0038",
        "--intersample-step",
        "0.005",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)  # stdout is JSON only (HiGHS' banner kept off it)
    for key in (
        "tf",
        "N",
        "T",
        "optimal",
        "positive_velocity_tf",
        "modes",
        "reversal",
        "exact",
        "u",
        "certificate",
    ):
        assert key in out
    assert (
        out["reversal"] is True
        and out["exact"]["verified"] is True
        and out["tf"] < out["positive_velocity_tf"]
    )
    for bad, msg in (
        (("--T", "0.05", "--robust"), "does not combine with --robust"),
        (("--N", "10"), "does not combine with --N"),
        (("--T", "0.05", "--time-limit", "-1"), "--time-limit must be a positive number"),
        (("--T", "0.05", "--coarse-factor", "1"), "--coarse-factor must be an integer from 2 to 1000"),
    ):
        r = run("design", "--allow-reversal", *bad)
        assert r.returncode == 2 and msg in r.stderr, r.stderr
    r = run("design", "--T", "0.05", "--coarse-factor", "2")
    assert r.returncode == 2 and "--coarse-factor goes with --allow-reversal" in r.stderr, r.stderr


def test_refused_before_any_work(table1):
    from twomass.core.errors import SizeLimitError

    with pytest.raises(SizeLimitError, match="T = 0.0001 s: the move needs at least 6.66e\\+03 samples"):
        min_time_reversal(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), 1e-4)
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="T must be a positive step in seconds"):
            min_time_reversal(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), bad)
    with pytest.raises(ValueError, match="velocity_constraint must stay True"):
        solve_milp(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, velocity_constraint=False), 10, T50)
    with pytest.raises(ValueError, match="nominal feasibility design only"):
        solve_milp(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), 10, T50)
