"""Continuous minimum time: the classic benchmark, Table I, the CLI contract."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from twomass import DesignProblem, min_time, preset
from twomass.design.exact import refine
from twomass.plant.model import Parameters

CLASSIC = Parameters(J1=1.0, J2=1.0, k=1.0, fc=0.0, fs=0.0)


def _classic(robust=()):
    return DesignProblem(CLASSIC, theta_f=1.0, umax=1.0, umin=-1.0, velocity_constraint=False, robust=robust)


def test_classic_benchmark_matches_the_literature():
    # frictionless two-mass rest-to-rest, |u| <= 1: tf* = 4.2179, switches 1.0027, 2.1089, 3.2152
    d = min_time(_classic(), T=0.01)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert e.tf == pytest.approx(4.2179, rel=1e-5)
    assert e.switch_times == pytest.approx([1.0027, 2.1089, 3.2152], rel=5e-5)
    assert e.tf < d.tf  # the sample grid can only be slower
    assert e.final_error < 1e-9 and e.stops == 0  # the exact simulation ends at rest at the target


def test_classic_robust_to_k():
    e = refine(min_time(_classic(("k",)), T=0.01))
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert e.tf == pytest.approx(5.8660, rel=1e-5)
    assert len(e.switch_times) == 5  # six bang-bang arcs


def test_table1_nominal_refines_below_the_sample_grid():
    problem = DesignProblem(preset(), theta_f=1.0, umax=3.8e-3)
    d = min_time(problem, T=1e-3)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert d.tf - 1e-3 < e.tf < d.tf
    assert "creep" in e.kinds  # the creep arc at the velocity floor survives refinement
    assert e.stops == 0 and e.final_error < 1e-5  # exact simulation (creep as 0.1 ms pieces)


@pytest.mark.slow
def test_table1_robust_is_certified():
    """Robust to k at 1 ms: the refinement is certified at 0.7677197 s, with 12 switches and no
    segment shorter than COLLAPSED of the move (at 1e-8 it kept a 16 ns pulse and a 74 ns coast).
    The floor holds over every segment's minimum, within 1 % of eps: with it held at the path
    points only, omega1 dipped to 9.47e-4 rad/s between them and tf* was 0.7677194 s."""
    import twomass.design.exact as exact

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=("k",)), T=1e-3)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert d.tf - 1e-3 < e.tf < d.tf
    assert e.tf == pytest.approx(0.76771968569, rel=1e-9)
    assert e.floor_dip <= 0.01 * d.problem.eps
    assert len(e.switch_times) == 12 and e.durations.min() > exact.COLLAPSED * e.tf
    assert e.stops == 0 and e.final_error < 1e-5


@pytest.mark.slow
def test_an_uncertified_refinement_restarts_and_keeps_the_shortest(monkeypatch):
    """When the LP beats the refined tf, refine solves again with every continuation stage to
    tol, then from the designs at 2T and T/2, and keeps the shortest converged answer.

    At most 40 SLSQP iterations per stage: the restart's logic is under test here, not its
    convergence.
    """
    import twomass.design.exact as exact

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=1e-3)
    first = refine(d, restarts=False, certify=False, max_iter=40)
    solves = []
    real_solve = exact._solve

    budgets = []

    def spy_solve(design, tol, max_iter, budget, stage_tol, stage_iter):
        out = real_solve(design, tol, max_iter, budget, stage_tol, stage_iter)
        solves.append((design.T, stage_tol, out))
        budgets.append(budget)
        return out

    monkeypatch.setattr(exact, "_certify", lambda problem, tf, N: "NOT certified (test)")
    monkeypatch.setattr(exact, "_solve", spy_solve)
    e = exact.refine(d, max_iter=40)
    # loose stages, then tight ones, from the design itself (721 samples: fine enough to start from)
    assert [(T, tol) for T, tol, _ in solves[:2]] == [(1e-3, exact.CONTINUATION_TOL), (1e-3, 1e-10)]
    assert solves[0][2].tf == pytest.approx(first.tf, rel=1e-12)
    assert sorted(T for T, _, _ in solves[2:]) == pytest.approx([5e-4, 2e-3])  # then 2T and T/2
    best = min([first.tf] + [out.tf for _, _, out in solves[1:] if out.converged])
    assert e.tf == pytest.approx(best, rel=1e-9)
    assert e.certificate.startswith("NOT certified (test)")
    assert all(b is budgets[0] for b in budgets)  # one time limit for the whole refinement, restarts too


def test_a_refinement_that_did_not_converge_restarts_and_keeps_a_converged_answer(monkeypatch):
    """A first solve that ends unconverged (its iteration limit) restarts although the LP does
    not beat it, and a converged answer replaces it even when longer. (Table I robust, theta_f
    0.9, under Nehalem's BLAS kernels: residual 3e-4 after 200 iterations, 0.7472359 s, reported
    not certified before; certified at 0.7472335 s after the restart with tight stages.)"""
    import twomass.design.exact as exact

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=1e-3)
    real_solve = exact._solve
    solves = []

    def first_unconverged(design, tol, max_iter, budget, stage_tol, stage_iter):
        out = real_solve(design, tol, max_iter, budget, stage_tol, stage_iter)
        if not solves:  # the first solve: as if it had hit its iteration limit, a little shorter
            out.converged, out.tf = False, out.tf * (1 - 1e-6)
        solves.append(out)
        return out

    monkeypatch.setattr(exact, "_solve", first_unconverged)
    e = exact.refine(d)
    assert len(solves) >= 2  # restarted: with the old rule (only when the LP beats it) it returned the first
    assert e.converged and e.certified and e is not solves[0]
    assert e.tf > solves[0].tf  # the converged answer, though longer than the unconverged one
    assert "restarted" in e.certificate


def test_a_solve_out_of_iterations_is_not_polished(monkeypatch):
    """A stage at umax that ends at SLSQP's iteration limit (status 9) with a collapsed segment is
    returned unconverged for the restart, not solved again for another max_iter (under Nehalem's
    BLAS kernels the polish of theta_f 0.9 took 199 more iterations to the same residual, 3e-4)."""
    import numpy as np

    import twomass.design.exact as exact

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=1e-3)
    calls = []

    def out_of_iterations(flows, kinds, tf0, counts, y, tol, max_iter, budget):
        calls.append(len(kinds))
        y = np.array(y, dtype=float)
        y[1] = 0.0  # a collapsed segment
        return 9, y, 1e-3

    monkeypatch.setattr(exact, "_slsqp", out_of_iterations)
    out = exact._solve(d, 1e-10, 200, exact._Budget(None, None, 0), exact.CONTINUATION_TOL, 30)
    assert len(calls) == len(exact._levels(exact._initial(d)[2], d.problem.umax))  # one per stage, no polish
    assert not out.converged


@pytest.mark.slow
def test_a_coarse_design_is_refined_from_a_finer_grid():
    """At the paper's 5 ms (145 samples, 42 a flexible period) the canonical profile loses the
    creep arcs, and refining its 30 segments took 17 s to a local optimum 0.3 % long, not
    certified: the structure is now read from the design at a whole fraction of the step (here
    1.25 ms, 615 samples), and the answer is the 1 ms one, certified, saying where it started."""
    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert e.start_T == pytest.approx(1.25e-3) and e.start_N == 615 and f"N = {e.start_N}" in e.certificate
    assert e.tf == pytest.approx(0.767720, abs=5e-6)
    assert "creep" in e.kinds and e.stops == 0 and e.final_error < 1e-5
    assert e.to_json()["exact_start_T"] == e.start_T


def test_a_polish_that_wanders_keeps_the_converged_answer(monkeypatch):
    """The stage at umax converges with a segment shorter than COLLAPSED; dropped as it is the
    answer is no longer feasible, so a polish (POLISH_ITER iterations) solves without it, and
    when the polish wanders (Table I robust, theta_f 0.9 rad: 200 iterations, 2.5 s, not
    converged) the converged answer stands, collapsed segment and all. SLSQP is replaced here:
    the logic is under test, not SLSQP's path."""
    import numpy as np

    import twomass.design.exact as exact

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=1e-3)
    kinds0 = exact._initial(d)[0]
    stages = len(exact._levels(exact._initial(d)[2], d.problem.umax))
    calls, answers = [], []

    def fake(flows, kinds, tf0, counts, y, tol, max_iter, budget):
        calls.append((len(kinds), max_iter))
        if len(calls) <= stages:  # each stage converges, with its second segment collapsed
            y = np.array(y, dtype=float)
            y[1] = 0.0
            answers.append(y)
            return 0, y, 1e-12
        return 9, np.array(y) * 1.1, 1e-3  # the polish wanders to its iteration limit

    monkeypatch.setattr(exact, "_slsqp", fake)
    monkeypatch.setattr(exact, "_residual", lambda eq, ineq, y: 1e-3)  # infeasible without the segment
    out = exact._solve(d, 1e-10, 200, exact._Budget(None, None, 0), exact.CONTINUATION_TOL, 30)
    assert calls[:stages] == [(len(kinds0), 30)] * (stages - 1) + [(len(kinds0), 200)]
    # one polish, the neighbours merged (then, where omega1 dips between the path points, the
    # denser solves, which wander too: the converged answer stands)
    assert calls[stages] == (len(kinds0) - 2, exact.POLISH_ITER)
    assert all(c == (len(kinds0), 200) for c in calls[stages + 1 :])
    assert len(calls) <= stages + 1 + exact.FLOOR_ROUNDS
    assert out.converged and out.kinds == kinds0
    np.testing.assert_array_equal(out.durations, answers[-1] * out.sampled_tf)


def test_a_solve_that_crawled_is_solved_again_from_where_it_stopped(monkeypatch):
    """A stage at umax whose iterates crawled (status 8, no collapsed segment) is solved again
    from its latest iterate, with SLSQP's Hessian estimate started afresh, and that answer is
    the refinement's when it converges."""
    import numpy as np

    import twomass.design.exact as exact

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=1e-3)
    stages = len(exact._levels(exact._initial(d)[2], d.problem.umax))
    calls = []

    def fake(flows, kinds, tf0, counts, y, tol, max_iter, budget):
        calls.append((len(kinds), max_iter, np.array(y)))
        if len(calls) < stages:
            return 0, np.array(y), 1e-12
        if len(calls) == stages:
            return 8, np.array(y) * 0.999, 5e-6  # crawled, infeasible
        return 0, np.array(y) * 1.0005, 1e-12

    monkeypatch.setattr(exact, "_slsqp", fake)
    out = exact._solve(d, 1e-10, 200, exact._Budget(None, None, 0), exact.CONTINUATION_TOL, 30)
    assert len(calls) == stages + 1 and calls[-1][:2] == (calls[-2][0], 200)
    np.testing.assert_array_equal(calls[-1][2], calls[-2][2] * 0.999)  # from where the crawl stopped
    assert out.converged and out.tf == pytest.approx(float((calls[-1][2] * 1.0005).sum() * out.sampled_tf))


def _toy_eq(y):
    """A stand-in for the switch-time equalities: feasible where y[1] = 0.6."""
    import numpy as np

    return np.array([y[1] - 0.6])


def _toy_ineq(y):
    import numpy as np

    return np.ones(3)


def _feed(stall, ys):
    """Hand ``ys`` to a :class:`twomass.design.exact._Stall` as SLSQP's iterates."""
    import numpy as np
    from scipy.optimize import OptimizeResult

    for y in ys:
        stall.callback(OptimizeResult(x=np.array(y)))


def test_slsqp_iterates_that_crawl_end_the_solve():
    """STALL_ITER iterations in a row, before any iterate is feasible to tol, each infeasible and
    moving the final time by tol at most, end the solve at the latest iterate (crawled); an
    iteration that moves it further starts the count again, and once an iterate has been
    feasible the stall rule applies instead."""
    import twomass.design.exact as exact

    eq, ineq, feed = _toy_eq, _toy_ineq, _feed
    crawl = [[0.4 - 5e-11 * k, 0.6 + 5e-6] for k in range(exact.STALL_ITER + 1)]  # 5e-6 off, creeping
    stall = exact._Stall(eq, ineq, tol=1e-10)
    feed(stall, crawl[:-1])
    feed(stall, [[0.3, 0.6 + 5e-6]])  # a longer step: the count starts again
    feed(stall, [[0.3 - 5e-11 * k, 0.6 + 5e-6] for k in range(1, exact.STALL_ITER)])
    assert not stall.crawled
    with pytest.raises(StopIteration):
        feed(stall, [[0.3 - 5e-10, 0.6 + 5e-6]])
    assert (
        stall.crawled and not stall.stalled and stall.last == pytest.approx([0.3 - 5e-10, 0.6 + 5e-6], abs=0)
    )
    after = exact._Stall(eq, ineq, tol=1e-10)
    feed(after, [[0.5, 0.6]])  # feasible once: then not a crawl
    with pytest.raises(StopIteration):
        feed(after, crawl)
    assert after.stalled and not after.crawled and after.best[1] == pytest.approx([0.5, 0.6], abs=0)


def test_slsqp_iterates_that_stall_at_a_feasible_point_end_the_solve():
    """SLSQP's own test also wants a short step: on the flat optimum its iterates can bounce about
    the answer while it steps on to its iteration limit. STALL_ITER iterations in which the
    shortest iterate feasible to the tolerance has not become shorter by more than it end the
    solve at that iterate; a shorter feasible one starts the count again, infeasible ones do not
    count as progress."""
    import twomass.design.exact as exact

    eq, ineq, feed = _toy_eq, _toy_ineq, _feed
    stall = exact._Stall(eq, ineq, tol=1e-10)
    feed(stall, [[0.5, 0.7]] * 3)  # infeasible: nothing to stop at yet
    feed(stall, [[0.40, 0.6]])  # the first feasible iterate: the count starts
    feed(stall, [[0.30, 0.5], [0.35, 0.6]])  # infeasible and shorter; feasible and shorter: again
    bounce = [[0.35 + 3e-11, 0.6], [0.2, 0.9], [0.35 - 2e-11, 0.6]]  # about the answer, within tol
    feed(stall, (bounce * 3)[: exact.STALL_ITER - 1])
    assert not stall.stalled
    with pytest.raises(StopIteration):
        feed(stall, [[0.2, 0.9]])
    assert stall.stalled and stall.best[1] == pytest.approx([0.35 - 2e-11, 0.6], abs=0)
    moving = exact._Stall(eq, ineq, tol=1e-10)
    feed(moving, [[0.4 - 1e-9 * k, 0.6] for k in range(3 * exact.STALL_ITER)])  # still falling
    assert not moving.stalled


@pytest.mark.slow
def test_cli_exact_json_keys():
    cmd = [sys.executable, "-m", "twomass.cli", "design", "--J1", "1", "--J2", "1", "--k", "1", "--fc", "0"]
    cmd += ["--fs", "0", "--umax", "1", "--umin", "-1", "--no-velocity-constraint", "--T", "0.02"]
    out = json.loads(
        subprocess.run([*cmd, "--exact", "--json"], capture_output=True, text=True, check=True).stdout
    )
    assert out["tf_exact"] == pytest.approx(4.2179, rel=1e-5)
    assert out["switch_times"] == pytest.approx([1.0027, 2.1089, 3.2152], rel=5e-5)
    bad = subprocess.run([*cmd, "--exact", "--objective", "fuel"], capture_output=True, text=True)
    assert bad.returncode == 2 and "objective must be feasibility" in bad.stderr


def test_a_time_limit_stops_the_refinement_and_says_so():
    """The wall-clock limit is an explicit mode: past it the best so far, not converged, said so."""
    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=5e-3)
    seen = []
    e = refine(d, time_limit=1e-9, progress=lambda *a: seen.append(a))
    assert e.stopped and not e.converged
    assert e.certificate.startswith("stopped at the time limit (1e-09 s, stage 1 of")
    assert len(seen) == 1 and seen[0][0] == 1 and seen[0][2] == 1  # stage 1, iteration 1, then stopped
    assert e.to_json()["exact_stopped"] is True
    assert not refine(d, max_iter=5, certify=False).stopped  # no limit: never stopped by the clock


def test_path_flows_are_the_matrix_exponential_and_its_powers():
    """The path's steps (Taylor sum within SUM_RADIUS, expm beyond) and their powers (by
    doubling, all segments at once) against scipy's expm and repeated products."""
    import numpy as np
    from scipy.linalg import expm

    import twomass.design.exact as exact
    from twomass.plant.taylor import SUM_RADIUS

    flows = exact._Flows(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=("k",)))
    kinds = ("pulse", "creep", "coast", "pulse")
    taus = np.array([1e-4, 1e-3, SUM_RADIUS / flows.radius["coast"] * 0.99, 0.05])  # the last: expm
    steps = flows.steps(kinds, taus)
    for kind, tau, S in zip(kinds, taus, steps, strict=True):
        E = expm(flows.M[kind] * tau)
        assert np.abs(S - E).max() <= 1e-14 * np.abs(E).max()
    counts = [16, 40, 3, 1]
    for S, c, P in zip(steps, counts, exact._powers(steps, counts), strict=True):
        assert P.shape == (c + 1, *S.shape)
        Q = np.eye(len(S))
        for k in range(c + 1):
            assert np.abs(P[k] - Q).max() <= 1e-12 * np.abs(Q).max()
            Q = Q @ S


def test_the_users_robust_plant_refines():
    """The robust design of issue 25's plant at 10 ms ran 29 minutes without an answer: now
    bounded, converged and certified."""
    p = Parameters(J1=2e-4, J2=5e-4, k=0.35, fc=1.2e-3, fs=1.6e-3)
    d = min_time(DesignProblem(p, theta_f=2.0, umax=6e-3, robust=("k",)), T=1e-2)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible") and not e.stopped
    assert e.start_T == pytest.approx(2.5e-3)  # 175 samples, 13 a flexible period: read finer
    assert d.tf - 1e-2 < e.tf < d.tf
    assert e.stops == 0 and e.final_error < 1e-5


def test_the_constraint_jacobians_are_the_derivatives_of_the_constraints():
    """The one-pass derivatives of the switch-time programme (rest, sensitivities, creep entries,
    velocity and creep torque at every path point) against central differences of the values."""
    import numpy as np

    import twomass.design.exact as exact

    problem = DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=("k",))
    flows = exact._Flows(problem)
    kinds = ("pulse", "coast", "creep", "pulse", "coast", "pulse")
    d = np.array([0.026, 0.04, 0.087, 0.015, 0.067, 0.005])
    counts = exact._counts(d)
    eq, ineq = exact._constraints(flows, kinds, float(d.sum()), counts)
    y = d / d.sum()
    for fn in (eq, ineq):
        J = fn.jac(y)
        fd = np.empty_like(J)
        for j in range(len(y)):
            h = 1e-7 * y[j]
            up, dn = y.copy(), y.copy()
            up[j] += h
            dn[j] -= h
            fd[:, j] = (fn(up) - fn(dn)) / (2 * h)
        assert np.abs(J - fd).max() <= 1e-5 * np.abs(fd).max()


def test_the_path_rows_are_the_rows_segment_by_segment():
    """The path rows, gathered from all segments at once (exact._PathRows), against the same rows
    built segment by segment: creep torque within [umin, umax] at every point, omega1 above its
    floor at a pulse's or coast's interior points and end (not before a creep, nor the move's end,
    which its rest pins; the floor 0 on the last segment)."""
    import numpy as np

    import twomass.design.exact as exact

    problem = DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=("k",))
    flows = exact._Flows(problem)
    kinds = ("pulse", "coast", "creep", "pulse", "coast", "creep", "coast", "pulse")
    d = np.array([0.026, 0.04, 0.087, 0.015, 0.067, 0.03, 0.02, 0.005])
    counts = exact._counts(d)
    one = flows.run_sensitive(kinds, d, counts)
    paths, dpaths = (np.split(a, np.cumsum(np.add(counts, 1))[:-1]) for a in (one.paths, one.dpaths))
    S2 = exact._scales(problem, float(d.sum()))[2]
    du = problem.umax - problem.umin

    def by_segment(pts_list, value):
        out = []
        for i, (kind, pts) in enumerate(zip(kinds, pts_list, strict=True)):
            if kind == "creep":
                u = np.moveaxis(pts[:, : flows.n], 1, -1) @ flows.K
                if value:
                    u = u + problem.params.fc
                    out += [(u - problem.umin) / du, (problem.umax - u) / du]
                else:
                    out += [u / du, -u / du]
            else:
                floor = (0.0 if i == len(kinds) - 1 else problem.eps) if value else 0.0
                stop = -1 if i == len(kinds) - 1 or kinds[i + 1] == "creep" else None
                out.append((pts[1:stop, 2] - floor) / S2)
        return np.concatenate(out)

    rows = exact._PathRows(flows, kinds, counts)
    for pts, flat, value in ((paths, one.paths, True), (dpaths, one.dpaths, False)):
        want = by_segment(pts, value)
        got = rows(flat, value, S2)
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15 * np.abs(want).max())
    assert (
        exact._PathRows(
            exact._Flows(problem.replace(velocity_constraint=False)), ("pulse", "coast"), [16, 16]
        ).total
        == 0
    )


def test_the_floor_holds_over_each_segment_not_only_at_its_points():
    """Table I nominal at 1 ms: omega1 used to dip to 9.19e-4 rad/s (8 % under the 1e-3 floor)
    between the path points. Each segment's exact minimum (segment_minima: a dense grid, then
    the bounded minimiser) is now within 1 % of the floor, and an independent dense evaluation
    of the held pieces by the exact simulation agrees."""
    import numpy as np

    from twomass.plant.simulate import Friction, simulate

    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=1e-3)
    e = refine(d)
    assert e.converged and e.floor_dip <= 0.01 * d.problem.eps
    u = np.array([p[0] for p in e.pieces])
    dur = np.array([p[1] for p in e.pieces])
    tr = simulate(d.problem.params, u, 1.0, durations=dur, friction=Friction.of(d.problem.params))
    t = np.linspace(0.0, e.tf, 200_001)
    w = tr.at(t)[:, 2]
    after = t >= t[np.argmax(w >= d.problem.eps)]  # from the first time the floor is reached
    last = t < e.tf - e.durations[-1]  # the last coast comes to rest at tf
    assert w[after & last].min() >= 0.99 * d.problem.eps
