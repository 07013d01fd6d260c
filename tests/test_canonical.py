"""Canonical profiles: the same pulse train from every solver, and its structure."""

from __future__ import annotations

import numpy as np
import pytest

from twomass import DesignProblem, min_time, preset
from twomass.core.profiles import structure
from twomass.design import lp as _lp


def test_structure_splits_a_switch_sample_at_its_impulse():
    T = 1e-3
    u = np.array([1.0, 1.0, 0.25, 0.0, 0.0, 0.4, 0.3, 0.0, 0.5, 1.0, 0.0])
    st = structure(u, T)
    kinds = [s.kind for s in st.segments]
    assert kinds == ["pulse", "coast", "creep", "coast", "pulse", "coast"]
    assert st.pulses == 2 and len(st.creeps) == 1
    # pulse -> coast inside sample 2 at a = 0.25; coast -> pulse inside sample 8 at 1 - a = 0.5
    assert st.switch_times[0] == pytest.approx(2.25e-3)
    assert st.switch_times[3] == pytest.approx(8.5e-3)
    assert st.creeps[0].level == pytest.approx(0.35)
    # the pieces keep the profile's impulse
    impulse = sum(s.level * s.duration for s in st.segments)
    assert impulse == pytest.approx(u.sum() * T)
    assert st.segments[-1].end == pytest.approx(u.size * T)


@pytest.fixture(scope="module")
def designs():
    out = {}
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        problem = DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=robust)
        out[name] = (problem, min_time(problem, T=1e-3))
    return out


@pytest.mark.parametrize("name", ["nominal", "robust"])
def test_every_solver_returns_the_same_profile(designs, name):
    problem, d = designs[name]
    profiles = [_lp.solve(problem, d.N, d.T, engine=e).u for e in ("highs-ds", "highs-ipm", "clarabel")]
    profiles.append(_lp.solve(problem, d.N, d.T, backend="cvxpy").u)
    for u in profiles:
        assert np.abs(u - d.u).max() <= 1e-4 * problem.umax
        assert structure(u, d.T).pulses == d.pulses


def test_table1_pulse_counts(designs):
    # the paper's Fig. 2: two pulses with a creep segment between them (nominal); the robust
    # design has more ramp-up periods (the paper counts four, ours has five, one 1.9 ms wide)
    problem, nominal = designs["nominal"]
    _, robust = designs["robust"]
    assert nominal.pulses == 2 and robust.pulses == 5
    first_creep = nominal.structure.creeps[0]
    assert first_creep.duration > 0.1  # the long creep between the pulses, s
    assert nominal.structure.segments[0].kind == "pulse"
    # the canonical profile is the time-optimal one of a motor at s* umax, s* a little under 1
    for d in (nominal, robust):
        assert 0.9 < d.peak_torque / problem.umax <= 1.0 + 1e-9


def test_creep_holds_inertia1_at_its_floor(designs):
    # the paper's "linearly falling" segment: inertia 1 creeps at its velocity floor
    # (the floor binds between samples, so the samples sit a little above it)
    problem, d = designs["nominal"]
    creep = d.structure.creeps[0]
    j = np.flatnonzero((d.t > creep.start + d.T) & (d.t < creep.end - d.T))
    assert np.all(d.x[j, 2] >= problem.eps) and np.all(d.x[j, 2] <= 1.5 * problem.eps)
    u = d.u[j[:-1]]
    assert np.all(np.diff(u) < 0)  # falling
    fit = np.polyval(np.polyfit(j[:-1], u, 1), j[:-1])
    assert np.abs(u - fit).max() < 0.1 * np.ptp(u)  # nearly linear (an arc of the spring torque: 7 %)


def test_peak_lp_brackets_the_minimum_horizon(designs):
    # the least peak torque is at most umax at the minimum N and above it one sample shorter;
    # its envelope slope matches a finite difference in the step
    problem, d = designs["nominal"]
    at, below = _lp.peak(problem, d.N, d.T), _lp.peak(problem, d.N - 1, d.T)
    assert at.objective_value <= problem.umax < below.objective_value
    assert at.objective_value == pytest.approx(d.peak_torque, rel=1e-6)
    h = 1e-8
    fd = (
        _lp.peak(problem, d.N, d.T + h).objective_value - _lp.peak(problem, d.N, d.T - h).objective_value
    ) / (2 * h)
    assert at.extra["dpeak_dT"] == pytest.approx(fd, rel=0.05)  # one-sided where the vertex changes
    ref = _lp.peak(problem, d.N, d.T, backend="cvxpy")
    assert ref.objective_value == pytest.approx(at.objective_value, rel=1e-5)
