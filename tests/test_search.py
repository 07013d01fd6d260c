import json
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import fsolve

from twomass.design import lp
from twomass.design.lp import DesignProblem
from twomass.design.search import count_pulses, min_time
from twomass.plant.model import Parameters, state_space

T = 10e-3


def _cases(table1):
    free = table1.replace(fc=0.0, fs=0.0)
    return {
        "nominal": DesignProblem(table1, theta_f=1.0, umax=3.8e-3),
        "robust": DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)),
        "frictionless-bidirectional": DesignProblem(
            free, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, velocity_constraint=False
        ),
        "friction-bidirectional": DesignProblem(table1, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3),
        "robust-k-J2": DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k", "J2")),
    }


@pytest.mark.parametrize(
    "case", ["nominal", "robust", "frictionless-bidirectional", "friction-bidirectional"]
)
def test_fast_and_reference_agree_on_minimum_time(table1, case):
    prob = _cases(table1)[case]
    fast = min_time(prob, T=T)
    ref = min_time(prob, T=T, backend="cvxpy")
    assert fast.feasible and ref.feasible
    assert fast.N == ref.N
    assert fast.tf >= fast.lower_bound_tf


@pytest.mark.parametrize("case", ["nominal", "robust", "robust-k-J2"])
def test_minimum_is_certified_independently(table1, case):
    prob = _cases(table1)[case]
    d = min_time(prob, T=T)
    assert d.feasible and d.max_violation <= 1.0  # every violation within its physical tolerance
    # the reference path and the paper's condensed LP: feasible at N, infeasible at N-1
    assert lp.solve(prob, d.N, T, backend="cvxpy").feasible
    assert not lp.solve(prob, d.N - 1, T, backend="cvxpy").feasible
    assert not lp.solve_condensed(prob, d.N - 1, T).feasible
    assert d.lp_solves == len(d.history) and d.lp_solves <= 8


def test_brute_force_scan_finds_the_same_minimum(nominal):
    d = min_time(nominal, T=T)
    first = next(n for n in range(60, 100) if lp.solve(nominal, n, T, backend="cvxpy").feasible)
    assert first == d.N


def test_table1_numbers(nominal, robust):
    """Our figures for Table I at T = 1 ms (the paper quotes tf = 0.572 s, which is
    below the rigid-body bound 0.666 s for these parameters: see the notebooks)."""
    dn, dr = min_time(nominal, T=1e-3), min_time(robust, T=1e-3)
    assert dn.lower_bound_tf == pytest.approx(0.66554, rel=1e-4)
    assert dn.N == 721 and dr.N == 768
    assert dr.pulses > dn.pulses  # the robust profile has more pulses (paper Fig. 2)


def test_fixed_N_mode_shrinks_T(nominal):
    N, rtol = 80, 1e-4
    d = min_time(nominal, N=N, rtol=rtol)
    assert d.feasible and d.N == N and d.mode == "fixed-N"
    assert lp.solve(nominal, N, d.T, backend="cvxpy").feasible
    below = lp.reach(nominal, N, d.T * (1 - 2 * rtol), backend="cvxpy")
    assert below.objective_value < nominal.theta_f


def _time_optimal_floating_oscillator():
    """Continuous time-optimal rest-to-rest move of m1 = m2 = k = 1, |u| <= 1, x = 1.

    Bang-bang, symmetric: +1 on [0, t1), -1 to tf/2, +1 to tf - t1, -1 to tf.
    Solved here by exact propagation, independent of the LP.
    """
    A, B = state_space(Parameters(J1=1, J2=1, k=1, fc=0, fs=0))
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4:] = A, B

    def final(z):
        t1, tf = z
        x = np.zeros(5)
        for s, dur in ((1, t1), (-1, tf / 2 - t1), (1, tf / 2 - t1), (-1, t1)):
            x[4] = s
            x = expm(M * dur) @ x
        return [x[0] - 1, x[2]]

    return fsolve(final, [1.0, 4.2], xtol=1e-12)


def test_classic_frictionless_time_optimal_result():
    t1, tf_opt = _time_optimal_floating_oscillator()
    assert 0 < t1 < tf_opt / 2
    p = Parameters(J1=1, J2=1, k=1, fc=0, fs=0)
    prob = DesignProblem(p, theta_f=1, umax=1, umin=-1, velocity_constraint=False)
    d = min_time(prob, N=400, rtol=1e-5)
    assert d.feasible
    # a zero-order-hold input is a continuous input: never faster than the optimum
    assert tf_opt <= d.tf <= tf_opt * 1.003
    assert d.lower_bound_tf == pytest.approx(2 * math.sqrt(2))  # rigid double integrator
    dT = min_time(prob, T=0.01)
    assert tf_opt <= dT.tf <= tf_opt + 0.02


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"umax": 1.0e-3}, "below the static friction fs"),
        ({"theta_f": -1.0}, "is not positive"),
        ({"theta_f": 0.0}, "is not positive"),
    ],
)
def test_infeasible_reasons(table1, changes, words):
    d = min_time(DesignProblem(table1, **{"theta_f": 1.0, "umax": 3.8e-3, **changes}), T=T)
    assert not d.feasible and words in d.reason and d.lp_solves == 0


def test_umax_below_coulomb(table1):
    p = table1.replace(fs=4.32e-4)
    d = min_time(DesignProblem(p, theta_f=1.0, umax=4.32e-4), T=T)  # breaks away (= fs) but cannot push
    assert not d.feasible and "not above the Coulomb friction" in d.reason


def test_no_decelerating_torque(table1):
    p = table1.replace(fc=0, fs=0)
    d = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3, velocity_constraint=False), T=T)
    assert not d.feasible and "no decelerating torque" in d.reason


def test_search_ceiling(nominal):
    d = min_time(nominal, T=T, tf_max=0.70)
    assert not d.feasible and "search ceiling" in d.reason and d.lp_solves >= 1


def test_T_and_N_exclusive(nominal):
    with pytest.raises(ValueError, match="not both"):
        min_time(nominal, T=T, N=10)


def test_design_outputs(tmp_path, robust):
    d = min_time(robust, T=T)
    df = d.to_frame()
    assert list(df.columns[:3]) == ["t", "u", "theta1"] and len(df) == d.N + 1
    assert df["spring_torque"].abs().max() > 0
    js = d.to_json()
    json.dumps(js)
    assert js["robust"] == ["k"] and len(js["u"]) == d.N and js["feasible"]
    d.to_csv(tmp_path / "p.csv")
    assert (tmp_path / "p.csv").read_text().startswith("t,u\n")
    axes = d.plot()
    assert len(axes) == 3 and axes[0].lines


def test_count_pulses():
    assert count_pulses(np.array([1, 1, 0, 0, 1, 0, 1]), 1.0) == 3
    assert count_pulses(np.array([0, 0.2, 0.1]), 1.0) == 0


def test_a_hint_changes_the_path_not_the_answer(table1):
    from twomass import DesignProblem, min_time

    plain = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    for hint in (0.5, plain.tf, plain.tf + 0.05, 2.0, float("nan")):
        d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3, tf_hint=hint)
        assert d.feasible and d.N == plain.N, hint
        assert np.allclose(d.u, plain.u, atol=1e-6 * 3.8e-3)


@pytest.mark.parametrize("case", ["nominal", "robust", "frictionless-bidirectional"])
def test_parallel_pair_solves_the_same_lps_in_the_same_order(table1, case):
    """The certifying pair side by side in two threads: the same history, the same profile."""
    prob = _cases(table1)[case]
    for kw in ({"T": 2e-3}, {"N": 60}):
        seq = min_time(prob, parallel=False, **kw)
        par = min_time(prob, parallel=True, **kw)
        assert par.feasible and seq.feasible
        steps = [(h.kind, h.N, h.T, h.feasible, h.reach) for h in seq.history]
        assert [(h.kind, h.N, h.T, h.feasible, h.reach) for h in par.history] == steps
        assert np.array_equal(par.u, seq.u) and par.certificate == seq.certificate
        assert seq.lp_rounds == seq.lp_solves  # one after the other
        pairs = sum(1 for a, b in zip(par.history[:-1], par.history[1:], strict=True) if a.round == b.round)
        assert par.lp_rounds == par.lp_solves - pairs and pairs >= 1


def test_a_pair_whose_design_adds_rows_lazily_runs_in_turn(table1, monkeypatch):
    """A design that takes its between-samples rows as it needs them is several solves in a row:
    its pair runs one LP after the other (no shared round), and the answer is the same."""
    from twomass.design.lp import solvers

    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3)
    side = min_time(prob, T=2e-3, parallel=True)
    monkeypatch.setattr(solvers, "LAZY_ROWS", 10)
    turn = min_time(prob, T=2e-3, parallel=True)
    assert side.lp_rounds < side.lp_solves  # a pair side by side
    assert turn.lp_rounds == turn.lp_solves  # one after the other
    assert turn.N == side.N and np.allclose(turn.u, side.u, atol=1e-5 * prob.umax)


def test_a_feasible_design_beside_an_optimistic_reach_is_kept(table1, monkeypatch):
    """A pair whose reach is feasible leaves its design as the upper end: never a second solve there."""
    import twomass.design.search as search

    monkeypatch.setattr(search.pair, "PAIR_WITHIN", 1.0)  # pair at every prediction, even from afar
    monkeypatch.setattr(search.probe, "COARSE_SAMPLES", 10**9)  # first probe on the grid itself
    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",))
    d = min_time(prob, T=2e-3)
    plain = min_time(prob, T=2e-3, parallel=False)
    assert d.feasible and d.N == plain.N
    designs = [h.N for h in d.history if h.kind == "design"]
    assert len(designs) == len(set(designs))  # no horizon designed twice
    assert any(h.kind == "design" and h.N > d.N and h.feasible for h in d.history)  # a kept upper end


def test_coarse_probes_locate_but_never_certify(table1, monkeypatch):
    """The coarse first probe and the coarse cascade change the path, not the answer or its proof."""
    import twomass.design.search as search

    prob = DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",))
    plain = min_time(prob, T=2e-3, parallel=False, tf_hint=0.8)  # a hint: no coarse probe
    probed = min_time(prob, T=2e-3, parallel=False)  # 359 samples: first probe on a 4 ms grid
    monkeypatch.setattr(search.minimum, "CASCADE_SAMPLES", 300)
    cascaded = min_time(prob, T=2e-3, parallel=False)  # a whole search on the 4 ms grid first
    for d in (probed, cascaded):
        assert d.feasible and d.N == plain.N and np.allclose(d.u, plain.u, atol=1e-6 * prob.umax)
        coarse = [h for h in d.history if h.kind == "coarse"]
        assert coarse and all(math.isclose(h.T, 4e-3) for h in coarse)
        fine = [h for h in d.history if h.kind != "coarse"]
        assert all(math.isclose(h.T, 2e-3) for h in fine)
        # the certificate: the fine design at N and a fine LP at N - 1 that failed
        assert any(h.kind == "design" and h.N == d.N and h.feasible for h in fine)
        assert any(h.N == d.N - 1 and not h.feasible for h in fine)
    assert len([h for h in probed.history if h.kind == "coarse"]) == 1
    assert any(h.kind == "coarse" and h.feasible for h in cascaded.history)


def test_predict_without_slopes_scales_like_tf_squared():
    """The cvxpy path gives no envelope slope: one point predicts by D ~ tf**2, not by growth."""
    from twomass.design.search.probe import _predict

    r = _predict([(0.6, 0.64, None)], 1.0, lo=0.5, hi=None, ceiling=10.0)
    assert r == pytest.approx(0.6 * math.sqrt(1.0 / 0.64))
    # with a bracket the secant is used as before
    r2 = _predict([(0.6, 0.64, None), (0.8, 1.21, None)], 1.0, lo=0.6, hi=0.8, ceiling=10.0)
    assert 0.6 < r2 < 0.8 and r2 == pytest.approx(0.6 + (1 - 0.8) * 0.2 / (1.1 - 0.8))
