"""The batched exact simulator against the one-plant one (twomass.plant.batch, issue 51).

On 10^3 plants drawn from wide spreads (friction ±30 %, stiffness and inertias ±20 %, a warped
disk), on Table I and on a plant that is not Table I: every state at every sample within 1e-9
(rad, rad/s, relative to theta_f) and the same events, kind for kind, at times within 1e-6 s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twomass import DesignProblem, Parameters, min_time
from twomass.plant.batch import PlantBatch, simulate_batch
from twomass.plant.simulate import simulate

LIGHT = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)


def _wide(params: Parameters, n: int, seed: int, damped: bool = False) -> PlantBatch:
    rng = np.random.default_rng(seed)
    fc = params.fc * np.clip(1 + 0.3 * rng.standard_normal(n), 0.2, None)
    fs = np.maximum(fc, params.fs * np.clip(1 + 0.3 * rng.standard_normal(n), 0.2, None))
    extra = {f: getattr(params, f) * np.clip(1 + 0.2 * rng.standard_normal(n), 0.3, None) for f in ("k", "J1", "J2")}
    if damped:
        extra |= {"c": 2e-5 * rng.uniform(0, 1, n), "b1": 1e-5 * rng.uniform(0, 1, n)}
    return PlantBatch.around(params, fc=fc, fs=fs, warp=0.05, phase=rng.uniform(0, 2 * math.pi, n), **extra)


def _agree(plants: PlantBatch, u, T: float, t_end: float, theta_f: float) -> dict:
    out = simulate_batch(plants, u, T, t_end=t_end)
    worst, events, kinds = 0.0, 0, set()
    for i in range(len(plants)):
        tr = simulate(plants.plant(i), u, T, t_end=t_end, friction=plants.friction(i))
        worst = max(worst, float(np.abs(tr.at(out.t) - out.x[i]).max()) / theta_f)
        one = [(e.t, e.kind) for e in tr.events]
        many = out.events_of(i)
        assert [k for _, k in one] == [k for _, k in many], (i, one, many)
        # a slow crossing (|usum| grazing fs) moves its time more than the states: 1e-6 s is far
        # below a sample, and the states after it are held to 1e-9 above
        t_gap = max([abs(a - b) for (a, _), (b, _) in zip(one, many, strict=True)], default=0.0)
        assert t_gap <= 1e-6, (i, one, many)
        assert out.reversed()[i] == tr.reversed() and out.events_count()[i] == len(one)
        events += len(one)
        kinds |= {k for _, k in one}
    return {"worst": worst, "events": events, "kinds": kinds, "fallbacks": out.fallbacks}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["table1", "light", "light damped, robust"])
def test_a_thousand_plants_agree_with_the_one_plant_simulator(case, table1):
    params, theta_f, umax, T = {
        "table1": (table1, 1.0, 3.8e-3, 5e-3),
        "light": (LIGHT, 2.5, 8e-3, 4e-3),
        "light damped, robust": (LIGHT, 2.5, 8e-3, 4e-3),
    }[case]
    robust = ("k",) if "robust" in case else ()
    d = min_time(DesignProblem(params, theta_f=theta_f, umax=umax, robust=robust), T=T)
    plants = _wide(params, 1000, seed=51, damped="damped" in case)
    got = _agree(plants, d.u, T, len(d.u) * T + 0.5, theta_f)
    assert got["worst"] <= 1e-9, got
    # the draws are wide enough to meet the hard cases: plants that stop, reverse and stick mid-move
    assert {"breakaway", "stick", "reversal"} <= got["kinds"], got
    assert got["events"] >= 2 * len(plants), got  # a break-away and a stick each, at least


def test_a_stiff_plant_falls_back_to_the_one_plant_simulator_and_still_agrees():
    """A sample too long for the Taylor series (spectral radius x T above its bound): those events
    are the one-plant simulator's own, and the result is the same."""
    stiff = Parameters(J1=2e-6, J2=3e-6, k=0.5, fc=2e-4, fs=3e-4)
    u = np.concatenate([np.full(10, 1.5e-3), np.zeros(40), np.full(10, 6e-4)])
    plants = _wide(stiff, 40, seed=3)
    got = _agree(plants, u, 2e-3, 0.3, 1.0)
    assert got["worst"] <= 1e-9 and got["fallbacks"] > 0, got


def test_states_off_keeps_the_final_state_and_events_only(table1):
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    plants = _wide(table1, 50, seed=1)
    full = simulate_batch(plants, d.u, 5e-3, t_end=1.0)
    lean = simulate_batch(plants, d.u, 5e-3, t_end=1.0, states=False)
    assert lean.x is None and np.array_equal(lean.final, full.x[:, -1]) and np.array_equal(lean.final, full.final)
    assert np.array_equal(lean.event_t, full.event_t) and np.array_equal(lean.stops_before(0.7), full.stops_before(0.7))


def test_a_t_end_inside_the_profile_and_off_the_grid(table1):
    """t_end before the profile's end and between two samples: the last sample is cut there."""
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    plants = _wide(table1, 20, seed=2)
    out = simulate_batch(plants, d.u, 5e-3, t_end=0.3123)
    assert out.t[-1] == pytest.approx(0.3123) and out.x.shape == (20, out.t.size, 4)
    for i in range(20):
        tr = simulate(plants.plant(i), d.u, 5e-3, t_end=0.3123, friction=plants.friction(i))
        assert np.abs(tr.x[-1] - out.final[i]).max() <= 1e-9


def test_bad_batches_are_refused_by_name(table1):
    with pytest.raises(ValueError, match="fs must be at least fc"):
        PlantBatch.around(table1, fc=[1e-3, 1e-3], fs=[2e-3, 5e-4])
    with pytest.raises(ValueError, match="k must be positive"):
        PlantBatch.around(table1, k=[0.01, -0.01])
    with pytest.raises(ValueError, match="unknown field"):
        PlantBatch.around(table1, spring=[1.0])
    with pytest.raises(ValueError, match="fc has 3 values where J1 has 2"):
        PlantBatch(**{f: np.ones(2) for f in ("J1", "J2", "k", "c", "b1", "fs", "warp", "phase")},
                   fc=np.ones(3))


@pytest.mark.parametrize("variation", ["default", "paper, saturated, plant scatter"])
def test_virtual_runs_simulated_together_are_the_runs_simulated_one_by_one(tmp_path, table1, variation, monkeypatch):
    """virtual_experiments plays a large set's runs by the batched simulator where it can (no jitter,
    logged at the period; the size threshold lowered here): the files hold what the one-by-one path writes — the same draws, the readings in
    the same counts, the true states within 1e-9, the same event counts."""
    import pandas as pd

    import twomass.plant.experiments as ex
    from twomass.plant.experiments import Variation, virtual_experiments

    v = Variation() if variation == "default" else Variation(
        fc_spread=0.05, fs_spread=0.05, k_offset=-0.1, k_spread=0.05, J2_spread=0.05, saturation=3.0e-3)
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    monkeypatch.setattr(ex, "BATCHED_RUNS", 1)
    together = virtual_experiments(table1, d.u, 5e-3, theta_f=1.0, runs=12, seed=7, variation=v, out=tmp_path / "b")
    monkeypatch.setattr(ex, "_batchable", lambda *a: False)
    apart = virtual_experiments(table1, d.u, 5e-3, theta_f=1.0, runs=12, seed=7, variation=v, out=tmp_path / "o")
    for a, b in zip(together.runs, apart.runs, strict=True):
        assert a.meta["friction"] == b.meta["friction"] and a.meta["seed"] == b.meta["seed"]
        fa, fb = pd.read_csv(tmp_path / "b" / f"run_{a.index:03d}.csv"), pd.read_csv(tmp_path / "o" / f"run_{b.index:03d}.csv")
        assert list(fa.columns) == list(fb.columns) and len(fa) == len(fb)
        assert np.array_equal(fa.t, fb.t) and np.array_equal(fa.u, fb.u)
        for col in ("theta1_true", "theta2_true", "omega1", "omega2"):
            assert np.abs(fa[col] - fb[col]).max() <= 1e-9, col
        count = 2 * math.pi / 8192
        assert np.abs(fa.theta1 - fb.theta1).max() <= count * 1.01  # a reading on a count's edge may differ by one
        assert a.meta["events"] == b.meta["events"] and a.meta["reversed_true"] == b.meta["reversed_true"]
