"""Acceptance in physical units, and the repair of an LP answer the solver left short of it
(twomass.design.lp.checks, twomass.design.lp.refinement)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.design import lp
from twomass.design.lp import checks
from twomass.design.lp.refinement import accept, repair

TABLE1 = preset("table1")


def test_acceptance_does_not_depend_on_the_move_or_its_length():
    """The same rad, rad/s and N·m whatever theta_f: the old relative re-check let theta_f = 1e4
    miss by 0.1 rad (1e-5 of theta_f)."""
    small = checks.acceptance(DesignProblem(TABLE1, theta_f=1.0, umax=3.8e-3))
    large = checks.acceptance(DesignProblem(TABLE1, theta_f=1e4, umax=3.8e-3))
    assert small == large
    assert small["terminal_angle"] == checks.TARGET_TOL == 1e-5
    assert small["terminal_velocity"] == checks.REST_TOL
    assert small["omega1>=eps"] == min(checks.FLOOR_TOL, 0.01 * 1e-3)
    assert checks.unit_of("terminal_vibration_sensitivity_k").startswith("rad per unit")


def test_the_large_move_answer_that_misses_its_target_is_refused():
    """theta_f = 1e4 rad at 10 ms, N = 6656: an independent LP finds it infeasible. The solver's
    answer, run through the plain recursion, ends 0.018 rad short. The relative re-check passed it;
    the physical one, even after repair, does not."""
    prob = DesignProblem(TABLE1, theta_f=1e4, umax=3.8e-3)
    res = lp.solve(prob, 6656, 0.01)
    assert res.feasible  # the solver says so
    check = lp.verify(prob, 0.01, res.u)
    assert not check.ok and check.violations["terminal_angle"] > 1e-3
    assert check.violations["terminal_angle"] / 1e4 < 1e-5  # what the old relative rule accepted
    refused = accept(prob, res)
    assert not refused.feasible and refused.status.startswith(lp.REFUSED), refused.status


def test_the_large_move_is_repaired_at_its_true_minimum():
    """The same move at N = 6657, the first horizon an independent LP finds feasible: the solver's
    answer misses by 0.17 rad; repaired it meets every tolerance, and the exact stick–slip
    simulation (not the LP's model) lands it without a stop."""
    from twomass.design.search.certificate import exact_stops

    prob = DesignProblem(TABLE1, theta_f=1e4, umax=3.8e-3)
    res = lp.solve(prob, 6657, 0.01)
    assert lp.verify(prob, 0.01, res.u).violations["terminal_angle"] > 0.01
    fixed = accept(prob, res)
    assert fixed.feasible and fixed.extra["repair_rounds"] >= 1
    check = lp.verify(prob, 0.01, fixed.u)
    assert check.ok and check.violations["terminal_angle"] < 1e-6, check.violations
    omega_min, stops = exact_stops(prob, 0.01, fixed.u)
    assert stops == 0 and omega_min > 0.9 * prob.eps


def test_classic_robust_benchmark_at_1_ms_is_the_first_step_above_its_continuous_minimum():
    """m1 = m2 = k = 1, |u| <= 1, robust to k, T = 1 ms: tf* = 5.86596 s (the literature's
    5.8660), so N = 5866. The solver's answer there misses the sensitivity by 2.8e-5; the old
    check refused it and the search answered 5867. Repaired, it meets every tolerance."""
    p = Parameters(J1=1.0, J2=1.0, k=1.0, fc=0.0, fs=0.0)
    prob = DesignProblem(p, theta_f=1.0, umax=1.0, umin=-1.0, velocity_constraint=False, robust=("k",))
    d = min_time(prob, T=1e-3)
    assert d.feasible and d.N == math.ceil(5.865958 / 1e-3) == 5866
    assert d.max_violation <= 1.0 and "refused" not in d.certificate
    x = lp.simulate_discrete(prob, 1e-3, d.u)  # independent of the LP: the plain recursion
    assert np.abs(x[-1, :4] - prob.target()).max() < 1e-5
    assert abs(x[-1, 4] - x[-1, 5]) < 1e-5 and abs(x[-1, 6] - x[-1, 7]) < 1e-5


def test_repair_mends_a_perturbed_answer_and_keeps_its_floors():
    """Table I at 1 ms: the answer with its free samples nudged 1e-5 of Umax misses the target;
    the repair brings it back within every tolerance, the velocity floor included."""
    prob = DesignProblem(TABLE1, theta_f=1.0, umax=3.8e-3)
    u = min_time(prob, T=1e-3).u.copy()
    inside = np.flatnonzero((u > 1e-6) & (u < prob.umax - 1e-6))
    u[inside[: len(inside) // 2]] += 1e-5 * prob.umax
    assert not lp.verify(prob, 1e-3, u).ok
    fixed, check, rounds = repair(prob, 1e-3, u)
    assert check.ok and rounds >= 1, check.violations
    assert check.violations["omega1>=eps between samples"] <= check.tolerances["omega1>=eps between samples"]
    assert fixed.max() <= prob.umax and fixed.min() >= prob.umin - check.tolerances["umin"]


@pytest.mark.parametrize("theta", [1.0, 3.0])
def test_a_good_answer_passes_untouched(theta):
    prob = DesignProblem(TABLE1, theta_f=theta, umax=3.8e-3)
    d = min_time(prob, T=1e-3)
    u, check, rounds = repair(prob, 1e-3, d.u)
    assert check.ok and rounds == 0 and np.array_equal(u, d.u)


def test_an_answer_with_a_spring_torque_cap_is_not_moved():
    """The correction has no rows for the cap: a capped design's answer is taken or refused as given."""
    prob = DesignProblem(TABLE1, theta_f=1.0, umax=3.8e-3, spring_torque_max=2e-3)
    d = min_time(prob, T=1e-3)
    u = d.u.copy()
    u[len(u) // 2] += 1e-4  # misses the target now
    fixed, check, rounds = repair(prob, 1e-3, u)
    assert not check.ok and rounds == 0 and np.array_equal(fixed, u)


def test_the_floors_a_correction_would_break_come_in_as_it_needs_them(monkeypatch):
    """With no floor among the correction's rows at the start, the rounds that add the floors it
    would push omega1 under still end on every floor; with one round (no floor rows at all) the
    correction breaks them: the added rows are what holds them."""
    from twomass.design.lp import refinement

    prob = DesignProblem(TABLE1, theta_f=1.0, umax=3.8e-3)
    u = min_time(prob, T=1e-3).u.copy()
    inside = np.flatnonzero((u > 1e-6) & (u < prob.umax - 1e-6))
    u[inside[: len(inside) // 2]] += 1e-5 * prob.umax
    monkeypatch.setattr(refinement, "NEAR_FLOOR", -math.inf)
    fixed, check, rounds = repair(prob, 1e-3, u)
    assert check.ok and rounds >= 1, check.violations
    monkeypatch.setattr(refinement, "FLOOR_ROUNDS", 1)
    _, blind, _ = repair(prob, 1e-3, u)
    assert not blind.ok
    assert blind.violations["omega1>=eps between samples"] > blind.tolerances["omega1>=eps between samples"]


def test_the_large_move_search_is_certified_by_a_reach_in_full():
    """The whole search over 1e4 rad at 10 ms: N = 6657, the independent LP's answer. Its design at
    6656 is refused by the acceptance, and a reach LP in full (every between-samples row) then
    shows 6656 cannot reach theta_f, so the minimum is certified."""
    from twomass.design.search.pair import REFUSED_PROVED

    d = min_time(DesignProblem(TABLE1, theta_f=1e4, umax=3.8e-3), T=1e-2)
    assert d.feasible and d.N == 6657 and d.certificate == REFUSED_PROVED
    last = d.history[-1]
    assert last.kind == "reach" and last.N == 6656 and not last.feasible and last.reach < 1e4 - 1.0


def test_a_refused_design_that_a_full_reach_cannot_disprove_stays_uncertified(monkeypatch):
    """Table I at 1 ms with the acceptance made to refuse N = 721 (which is feasible): the search
    answers 722, the reach in full at 721 reaches theta_f, and the certificate says the minimum
    is not certified."""
    from twomass.design.lp import refinement
    from twomass.design.search import pair

    real = refinement.accept

    def refuse_721(problem, res):
        out = real(problem, res)
        if res.N == 721 and out.feasible:
            import dataclasses

            return dataclasses.replace(out, feasible=False, status=f"{lp.REFUSED} (made so by the test)")
        return out

    monkeypatch.setattr(pair._lp, "accept", refuse_721)
    d = min_time(DesignProblem(TABLE1, theta_f=1.0, umax=3.8e-3), T=1e-3)
    assert d.feasible and d.N == 722 and d.certificate == pair.REFUSED_WHY
    full = [h for h in d.history if h.kind == "reach" and h.N == 721]
    assert full and full[-1].feasible  # the reach in full reaches theta_f at 721: nothing proved
