"""The spring torque cap (``DesignProblem.spring_torque_max``): the LP keeps |k (theta1 - theta2)|
under it at every sample, the minimum time grows where it binds, both LP paths agree, and the
design kinds without it refuse it."""

import json

import numpy as np
import pytest

from twomass import DesignProblem, Parameters, min_time
from twomass.design import lp
from twomass.design.minimax import min_time_minimax
from twomass.design.search import sampled_spring_torque

T5 = 5e-3


USER = Parameters(J1=2e-4, J2=5e-4, k=0.35, fc=1.2e-3, fs=1.6e-3)  # issue 25's plant, not Table I


@pytest.mark.parametrize(
    "which, theta_f, umax, T",
    [("table1", 1.0, 3.8e-3, T5), ("user", 2.0, 6e-3, 1e-2)],
    ids=["table1", "user"],
)
def test_the_cap_holds_at_every_sample_and_the_minimum_time_never_shrinks(table1, which, theta_f, umax, T):
    plant = table1 if which == "table1" else USER
    problem = DesignProblem(plant, theta_f=theta_f, umax=umax)
    free = min_time(problem, T=T)
    peak = np.abs(free.spring_torque()).max()
    loose = min_time(problem.replace(spring_torque_max=1.01 * peak), T=T)
    assert loose.N == free.N  # a cap above the free design's peak changes nothing
    if which == "table1":  # where the cap binds the time too
        assert min_time(problem.replace(spring_torque_max=0.6 * peak), T=T).N > free.N
    tf = free.tf
    for share in (0.8, 0.6):
        capped = min_time(problem.replace(spring_torque_max=share * peak), T=T)
        assert capped.feasible and capped.stops == 0  # the exact stick-slip check
        assert capped.N >= free.N and capped.tf >= tf  # Table I at 0.6: 0.745 s against 0.725 s
        tf = capped.tf
        assert np.abs(capped.spring_torque()).max() <= share * peak * (1 + 1e-7)
        # the design model's own simulation of the profile, independent of the LP's states
        assert np.abs(sampled_spring_torque(problem, capped.u, T)).max() <= share * peak * (1 + 1e-6)
        assert capped.to_json()["spring_torque_max"] == pytest.approx(share * peak)
        assert "spring torque ≤" in capped.kind
        # the sparse LP and cvxpy agree: feasible at N, infeasible at N - 1
        capped_problem = problem.replace(spring_torque_max=share * peak)
        for backend in ("highs", "cvxpy"):
            assert lp.solve(capped_problem, capped.N, T, backend=backend).feasible, backend
            assert not lp.solve(capped_problem, capped.N - 1, T, backend=backend).feasible, backend


def test_minimax_caps_every_sampled_plant(table1):
    problem = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, spring_torque_max=1.6e-3)
    res = min_time_minimax(problem, T5, {"k": 0.1})
    assert res.feasible
    for factor in (0.9, 0.95, 1.0, 1.05, 1.1):
        plant = table1.replace(k=table1.k * factor)
        assert np.abs(sampled_spring_torque(problem.replace(params=plant), res.u, T5)).max() <= 1.6e-3 * (
            1 + 1e-6
        )


def test_bad_caps_and_the_kinds_without_one_are_refused(table1, cli):
    for bad in (0.0, -1e-3, float("nan"), float("inf"), True, "1e-3"):
        with pytest.raises(ValueError, match="spring_torque_max must be a positive torque"):
            DesignProblem(table1, theta_f=1.0, umax=3.8e-3, spring_torque_max=bad)
    from twomass.design.exact import refine

    capped = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, spring_torque_max=2e-3), T=T5)
    with pytest.raises(ValueError, match="refine does not model a spring torque cap"):
        refine(capped)
    base = ("design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--max-spring-torque", "2e-3")
    r = cli(*base, "--T", "0.001", "--exact")
    assert r.returncode == 2 and "--max-spring-torque does not combine with --exact" in r.stderr
    r = cli(*base, "--T", "0.01", "--allow-reversal")
    assert r.returncode == 2 and "--allow-reversal does not combine with --max-spring-torque" in r.stderr
    r = cli(*base, "--T", "0.005", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["spring_torque_max"] == 2e-3 and out["peak_spring_torque"] <= 2e-3 * (1 + 1e-7)
    assert "spring torque ≤ 0.002 N·m" in out["intent"]["kind"]


def test_the_reach_slope_with_a_cap_reads_the_between_samples_duals(table1):
    # the cap's rows come after the between-samples rows in A_ub and do not depend on T: the
    # slope must read the duals of the latter (reading the last rows gave 450.6 against 445.5)
    problem = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",), spring_torque_max=1.2e-3)
    N, h = 120, 1e-6  # the slope bends: a step of 1e-5 s is off by 0.5 %
    r = lp.reach(problem, N, T5)
    up, dn = lp.reach(problem, N, T5 + h), lp.reach(problem, N, T5 - h)
    assert r.extra["dD_dT"] == pytest.approx((up.objective_value - dn.objective_value) / (2 * h), rel=2e-3)
