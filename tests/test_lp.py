import numpy as np
import pytest

from twomass.design import lp
from twomass.design.lp import DesignProblem

T = 10e-3  # coarse step keeps the cvxpy reference quick


def test_problem_validation(table1):
    with pytest.raises(ValueError, match="umax must be positive"):
        DesignProblem(table1, theta_f=1.0, umax=0)
    with pytest.raises(ValueError, match="umin must be below umax"):
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3, umin=5e-3)
    with pytest.raises(ValueError, match="objective must be one of"):
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3, objective="fastest")
    with pytest.raises(ValueError, match="theta_f must be finite"):
        DesignProblem(table1, umax=3.8e-3, theta_f=float("nan"))
    with pytest.raises(ValueError, match="robust parameter must be one of"):
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("fs",))
    with pytest.raises(ValueError, match="N must be a positive integer"):
        lp.solve(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), 0, T)
    with pytest.raises(ValueError, match="T must be a positive step"):
        lp.solve(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), 10, -1.0)


@pytest.mark.parametrize("robust", [(), ("k",)])
@pytest.mark.parametrize("N", [70, 74, 77, 80, 90])
def test_fast_and_reference_agree_on_feasibility(table1, robust, N):
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust)
    fast = lp.solve(prob, N, T)
    ref = lp.solve(prob, N, T, backend="cvxpy")
    assert fast.feasible == ref.feasible
    r_fast, r_ref = lp.reach(prob, N, T), lp.reach(prob, N, T, backend="cvxpy")
    assert r_fast.objective_value == pytest.approx(r_ref.objective_value, rel=1e-6)
    # the reach LP decides feasibility the same way
    assert (r_fast.objective_value >= prob.theta_f) == fast.feasible
    if fast.feasible:
        assert lp.verify(prob, T, fast.u).ok and lp.verify(prob, T, ref.u).ok


@pytest.mark.parametrize("engine", ["highs-ds", "highs-ipm", "clarabel"])
def test_engines_agree(nominal, engine):
    r = lp.reach(nominal, 73, T, engine=engine)
    assert r.objective_value == pytest.approx(lp.reach(nominal, 73, T).objective_value, rel=1e-6)
    d = lp.solve(nominal, 73, T, engine=engine)
    assert d.feasible and lp.verify(nominal, T, d.u).ok


@pytest.mark.parametrize("robust", [(), ("k",)])
def test_condensed_paper_lp_agrees(table1, robust):
    prob = DesignProblem(
        table1, theta_f=1.0, umax=3.8e-3, robust=robust, intersample_step=0.0
    )  # the paper's constraints
    for N in (72, 73, 76, 77):
        assert lp.solve_condensed(prob, N, T).feasible == lp.solve(prob, N, T).feasible


def test_lp_predicted_states_equal_recursion(nominal):
    d = lp.solve(nominal, 80, T)
    assert np.allclose(d.x, lp.simulate_discrete(nominal, T, d.u), atol=1e-7)


def test_verify_catches_a_wrong_profile(nominal):
    d = lp.solve(nominal, 80, T)
    check = lp.verify(nominal, T, d.u * 1.01)
    assert not check.ok and check.violations["terminal_angle"] > 1e-3
    bad = d.u.copy()
    bad[0] = nominal.params.fs * 0.5
    assert lp.verify(nominal, T, bad).violations["u1>=fs"] == pytest.approx(0.5 * nominal.params.fs)  # N·m
    over = d.u.copy()
    over[5] = nominal.umax * 1.2
    assert lp.verify(nominal, T, over).violations["umax"] == pytest.approx(0.2 * nominal.umax)


def test_design_satisfies_every_constraint(robust):
    d = lp.solve(robust, 80, T)
    x = lp.simulate_discrete(robust, T, d.u)
    assert np.all(d.u >= -1e-9) and np.all(d.u <= robust.umax * (1 + 1e-9))
    assert d.u[0] >= robust.params.fs * (1 - 1e-9)
    assert np.all(x[1:80, 2] >= robust.eps * (1 - 1e-6))
    assert np.allclose(x[-1, :4], [1, 1, 0, 0], atol=1e-6)
    # robust to k: the paper's condition, every sensitivity state zero (eq. 14 makes
    # the mean-angle and momentum parts vanish by themselves)
    assert np.allclose(x[-1, 4:] * robust.params.k, 0, atol=1e-5)


def _residual_energy(prob, u, params):
    """Vibration energy left at the end (J), simulating the plant with other parameters."""
    x = lp.simulate_discrete(prob.replace(params=params, robust=()), T, u)[-1]
    p = params
    # energy of the flexible mode: spring + relative kinetic energy about the centre of mass
    wc = (p.J1 * x[2] + p.J2 * x[3]) / p.J
    return 0.5 * p.k * (x[0] - x[1]) ** 2 + 0.5 * (p.J1 * (x[2] - wc) ** 2 + p.J2 * (x[3] - wc) ** 2)


@pytest.mark.parametrize("step, factor", [(0.0, 0.1), (lp.DEFAULT_INTERSAMPLE_STEP, 0.1)])  # measured <= 0.08
def test_robust_design_is_less_sensitive_to_stiffness(nominal, robust, step, factor):
    """The paper's LP (step 0), and ours with the between-samples rows, each at its minimum horizon."""
    from twomass.design.search import min_time

    nominal, robust = nominal.replace(intersample_step=step), robust.replace(intersample_step=step)
    un, ur = min_time(nominal, T=T).u, min_time(robust, T=T).u
    for scale in (0.9, 0.95, 1.05, 1.1):
        p = nominal.params.replace(k=nominal.params.k * scale)
        assert _residual_energy(robust, ur, p) < factor * _residual_energy(nominal, un, p)


def test_objectives(nominal):
    N = 90
    base = lp.solve(nominal, N, T)
    u0 = base.u

    def fuel(u):
        return np.abs(u).sum() * T

    def tv(u):
        return np.abs(np.diff(np.concatenate([[0], u, [0]]))).sum()

    def peak(x):
        return np.abs(nominal.params.k * (x[:, 0] - x[:, 1])).max()

    got = {}
    for obj in ("fuel", "peak-spring", "smooth"):
        prob = nominal.replace(objective=obj)
        fast = lp.solve(prob, N, T)
        ref = lp.solve(prob, N, T, backend="cvxpy")
        assert fast.feasible and lp.verify(prob, T, fast.u).ok
        assert fast.objective_value == pytest.approx(ref.objective_value, rel=1e-4)
        got[obj] = fast
    assert got["fuel"].objective_value == pytest.approx(fuel(got["fuel"].u), rel=1e-6)
    assert fuel(got["fuel"].u) <= fuel(u0) + 1e-12
    x = lp.simulate_discrete(nominal, T, got["peak-spring"].u)
    assert got["peak-spring"].objective_value == pytest.approx(peak(x), rel=1e-6)
    assert peak(x) <= peak(lp.simulate_discrete(nominal, T, u0)) + 1e-12
    assert got["smooth"].objective_value == pytest.approx(tv(got["smooth"].u), rel=1e-6)
    assert tv(got["smooth"].u) <= tv(u0) + 1e-12


def test_bidirectional_fuel_uses_absolute_value(table1):
    p = table1.replace(fc=0, fs=0)
    prob = DesignProblem(
        p, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, velocity_constraint=False, objective="fuel"
    )
    fast, ref = lp.solve(prob, 120, T), lp.solve(prob, 120, T, backend="cvxpy")
    assert fast.u.min() < 0  # braking needs negative torque without friction
    assert fast.objective_value == pytest.approx(np.abs(fast.u).sum() * T, rel=1e-6)
    assert fast.objective_value == pytest.approx(ref.objective_value, rel=1e-4)


def test_reach_slope_matches_finite_difference(robust):
    # h = 1e-5 s: with the between-samples rows active the interior-point optimum carries
    # ~1e-9 of noise, too much for a step of 1e-7 (measured: one-sided slopes 516.9 / 520.4)
    h = 1e-5
    r = lp.reach(robust, 80, T)
    up, dn = lp.reach(robust, 80, T + h), lp.reach(robust, 80, T - h)
    fd = (up.objective_value - dn.objective_value) / (2 * h)
    assert r.extra["dD_dT"] == pytest.approx(fd, rel=1e-3)


@pytest.mark.parametrize("robust", [(), ("k",)])
def test_between_samples_rows_agree_and_hold(table1, robust):
    """At 5 ms the sampled LP lets inertia 1 stop between samples; the sub-grid rows do not."""
    from twomass.design.search import exact_stops

    T5 = 5e-3
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust)
    assert lp.sub_grid(prob, T5).tau.size == 9  # 0.5 ms spacing: 9 interior points
    N = 160
    fast, ref = lp.solve(prob, N, T5), lp.solve(prob, N, T5, backend="cvxpy")
    assert fast.feasible and ref.feasible
    for res in (fast, ref):
        check = lp.verify(prob, T5, res.u)
        assert check.violations["omega1>=eps between samples"] < 1e-6, res.backend
        w_min, stops = exact_stops(prob, T5, res.u)
        assert stops == 0 and w_min > 0.9 * prob.eps, (res.backend, w_min)
    paper = prob.replace(intersample_step=0.0)
    for N_min in range(140, 170):  # the paper's LP at its own minimum N: stops between samples
        sampled = lp.solve(paper, N_min, T5)
        if sampled.feasible:
            break
    assert exact_stops(paper, T5, sampled.u)[1] >= 1
    assert lp.verify(prob, T5, sampled.u).violations["omega1>=eps between samples"] > 1e-3
    assert lp.reach(prob, N, T5).objective_value == pytest.approx(
        lp.reach(prob, N, T5, backend="cvxpy").objective_value, rel=1e-5
    )


def test_dual_simplex_decides_an_infeasible_robust_lp(table1):
    """HiGHS dual simplex without presolve ends 'Unknown' here; the retry with presolve says infeasible."""
    robust = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",))
    for engine in ("highs-ds", "highs-ipm", "clarabel"):
        assert not lp.solve(robust, 145, 5e-3, engine=engine).feasible, engine


@pytest.mark.parametrize("robust", [(), ("k",)])
def test_lazy_between_samples_rows_give_the_full_lps_answers(table1, robust, monkeypatch):
    """Rows added as the answer needs them (large LPs, ``LAZY_ROWS``) against every row at once, on
    Table I at 1 ms: the same feasibility at the minimum and one sample under it, the same reach and
    its derivative in T, the same canonical profile."""
    from twomass.design.lp import solvers

    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust)
    n = 721 if not robust else 768
    full = {N: (lp.solve(prob, N, 1e-3), lp.reach(prob, N, 1e-3)) for N in (n - 1, n)}
    monkeypatch.setattr(solvers, "LAZY_ROWS", 0)
    for N, (design, reach) in full.items():
        lazy, lazy_reach = lp.solve(prob, N, 1e-3), lp.reach(prob, N, 1e-3)
        assert lazy.feasible == design.feasible == (N == n)
        assert lazy_reach.objective_value == pytest.approx(reach.objective_value, rel=1e-7)
        assert lazy_reach.extra["dD_dT"] == pytest.approx(reach.extra["dD_dT"], rel=1e-4)
        if design.feasible:
            assert np.abs(lazy.u - design.u).max() < 1e-5 * prob.umax  # to the interior point's tolerance
            assert lp.verify(prob, 1e-3, lazy.u).ok
