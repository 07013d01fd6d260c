"""Second-order robustness (``robust_order=2``, ``design --robust-order 2``): the sensitivity states
against finite differences of the exact stick–slip simulation, the designs certified like the
first-order ones and checked by simulation, and the command's contract."""

import json

import numpy as np
import pytest

from twomass import Parameters
from twomass.design import lp
from twomass.design.lp import DesignProblem
from twomass.design.search import min_time
from twomass.design.shapers import played
from twomass.plant.model import sensitivity_blocks, sensitivity_system, state_names, zoh
from twomass.plant.simulate import simulate

LIGHT = dict(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)


def _sensitivities(params, p, u, T, n):
    """First and second sensitivities of the four states after ``n`` samples (linear recursion)."""
    A, B = zoh(*sensitivity_system(params, (p,), order=2), T)
    x = np.zeros(A.shape[0])
    for v in u[:n]:
        x = A @ x + B[:, 0] * (v - params.fc)
    return x[4:8], x[8:12]


@pytest.mark.parametrize("p", ["k", "J1", "J2"])
def test_second_sensitivity_matches_finite_differences_of_the_exact_simulation(table1, p):
    """d²x/dp² of the augmented model against the central second difference of the stick–slip
    simulation of a sliding profile (a nominal design with a floor of 0.05 rad/s, so that the
    perturbed plants slide too), halfway through the move."""
    T = 0.005
    d = min_time(DesignProblem(table1, 1.0, 3.8e-3, eps=0.05), T=T)
    n = d.N // 2
    first, second = _sensitivities(table1, p, d.u, T, n)
    value = getattr(table1, p)
    h = 1e-4 * value

    def state(v):
        return simulate(table1.replace(**{p: v}), d.u[:n], T).x[-1]

    plus, mid, minus = state(value + h), state(value), state(value - h)
    fd1 = (plus - minus) / (2 * h)
    fd2 = (plus - 2 * mid + minus) / h**2
    scale1, scale2 = np.abs(first).max(), np.abs(second).max()
    assert np.abs(fd1 - first).max() < 1e-5 * scale1
    assert np.abs(fd2 - second).max() < 1e-3 * scale2  # O(h²) of the difference itself


def test_blocks_and_names():
    assert sensitivity_blocks(("k", "J2"), 2) == [("k", 1), ("J2", 1), ("k", 2), ("J2", 2)]
    names = state_names(("k",), 2)
    assert names[4:6] == ["dtheta1/dk", "dtheta2/dk"] and names[8:10] == ["d2theta1/dk2", "d2theta2/dk2"]
    with pytest.raises(ValueError, match="robust order must be 1 or 2"):
        sensitivity_blocks(("k",), 3)


def test_problem_refuses_an_order_without_parameters(table1):
    with pytest.raises(ValueError, match="robust_order 2 needs robust parameters"):
        DesignProblem(table1, 1.0, 3.8e-3, robust_order=2)
    with pytest.raises(ValueError, match="robust_order must be 1 or 2"):
        DesignProblem(table1, 1.0, 3.8e-3, robust=("k",), robust_order=3)
    two = DesignProblem(table1, 1.0, 3.8e-3, robust=("k",), robust_order=2)
    assert two.replace(robust=()).robust_order == 1  # the nominal copy the searches take
    assert two.nstates == 12


@pytest.mark.parametrize("T", [0.001, 0.005])
def test_table1_second_order_is_certified_like_the_first(table1, T):
    first = min_time(DesignProblem(table1, 1.0, 3.8e-3, robust=("k",)), T=T)
    second = min_time(DesignProblem(table1, 1.0, 3.8e-3, robust=("k",), robust_order=2), T=T)
    assert first.feasible and second.feasible
    assert "reach" in second.certificate and second.stops == 0
    assert second.N > first.N  # the extra conditions cost time
    check = lp.verify(second.problem, T, second.u)
    assert check.ok
    assert check.violations["terminal_vibration_second_sensitivity_k"] <= 1e-5
    # and the LP's own transcription: N - 1 is infeasible for the cvxpy reference too (5 ms only: quick)
    if T == 0.005:
        assert not lp.solve(second.problem, second.N - 1, T, backend="cvxpy").feasible
        assert lp.solve(second.problem, second.N, T, backend="cvxpy").feasible


def test_condensed_lp_agrees_at_second_order(table1):
    prob = DesignProblem(table1, 1.0, 3.8e-3, robust=("k",), robust_order=2, intersample_step=0.0)
    n = min_time(prob, T=0.01).N
    for N in (n - 1, n):
        assert lp.solve_condensed(prob, N, 0.01).feasible == lp.solve(prob, N, 0.01).feasible


def test_light_plant_residual_grows_as_the_cube_of_the_stiffness_error():
    """On the light plant the exact simulation's residual falls eightfold when the stiffness error
    halves at order 2 (cubic), about fourfold at order 1 (quadratic)."""
    plant = Parameters(**LIGHT)
    T = 0.004
    ratios = {}
    for order in (1, 2):
        d = min_time(DesignProblem(plant, 2.5, 8e-3, robust=("k",), robust_order=order), T=T)
        res = [played(plant.replace(k=plant.k * (1 + e)), d.u, T, 2.5)[1] for e in (0.04, 0.08)]
        ratios[order] = res[1] / res[0]
    assert 3.0 < ratios[1] < 5.0
    assert 6.0 < ratios[2] < 10.0


def test_exact_refinement_holds_the_second_order_conditions(table1):
    from twomass.design.exact import refine

    d = min_time(DesignProblem(table1, 1.0, 3.8e-3, robust=("k",), robust_order=2), T=0.001)
    ex = refine(d)
    assert ex.converged and ex.tf <= d.tf and ex.final_error < 1e-5
    A, B = sensitivity_system(table1, ("k",), order=2)
    x = np.zeros(12)
    for u, dur in ex.pieces:  # the refined profile's held pieces, through the augmented flow
        Ad, Bd = zoh(A, B, dur)
        x = Ad @ x + Bd[:, 0] * (u - table1.fc)
    assert abs(x[4] - x[5]) * table1.k < 1e-4
    assert abs(x[8] - x[9]) * table1.k**2 < 1e-4


def test_command(cli):
    out = cli("design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--T", "0.005",
              "--robust", "--robust-order", "2", "--json")
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["robust_order"] == 2 and got["N"] == 163
    assert "terminal_vibration_second_sensitivity_k" in got["acceptance"]
    bad = cli("design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--T", "0.005",
              "--robust-order", "2")
    assert bad.returncode == 2 and "--robust-order goes with --robust" in bad.stderr
    both = cli("design", "--preset", "table1", "--theta", "1", "--umax", "3.8e-3", "--T", "0.005",
               "--robust", "--robust-range", "k=0.1")
    assert both.returncode == 2 and "--robust does not combine with --robust-range" in both.stderr


def test_auto_engine_hands_a_stalled_interior_point_to_highs(table1, monkeypatch):
    """With ``auto`` an LP on which Clarabel stalls is decided by HiGHS; a named engine's failure is
    raised (Table I robust to J2 at second order, 1 ms, stalled Clarabel at N = 812 and 813)."""
    from twomass.core.errors import SolverError
    from twomass.design.lp import solvers

    prob = DesignProblem(table1, 1.0, 3.8e-3, robust=("J2",), robust_order=2)
    want = lp.reach(prob, 160, 0.005)

    def stalls(lp_):
        raise SolverError("Clarabel stopped with status InsufficientProgress")

    monkeypatch.setattr(solvers, "_run_clarabel", stalls)
    got = lp.reach(prob, 160, 0.005)
    assert got.objective_value == pytest.approx(want.objective_value, rel=1e-6)
    with pytest.raises(SolverError, match="InsufficientProgress"):
        lp.reach(prob, 160, 0.005, engine="clarabel")


def test_second_order_in_j2_at_1ms(table1):
    d = min_time(DesignProblem(table1, 1.0, 3.8e-3, robust=("J2",), robust_order=2), T=0.001)
    assert d.feasible and d.stops == 0 and "reach" in d.certificate
    assert lp.verify(d.problem, 0.001, d.u).violations["terminal_vibration_second_sensitivity_J2"] <= 1e-5
