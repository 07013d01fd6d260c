"""Learning the plant from recorded runs (twomass.identification.runfit), designing for it, and the loop (twomass.identification.loop)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.identification.runfit import breakaway_profile, learn, segments, spread_ranges
from twomass.plant.experiments import Variation, virtual_experiments
from twomass.plant.model import identified_table

TABLE1 = preset("table1")
#: A hidden plant that is not Table I: k -15 %, J2 +10 %, fc and fs +20 %.
HIDDEN = dataclasses.replace(
    TABLE1, k=0.85 * TABLE1.k, J2=1.10 * TABLE1.J2, fc=1.2 * TABLE1.fc, fs=1.2 * TABLE1.fs
)
T = 5e-3


@pytest.fixture(scope="module")
def design():
    return min_time(DesignProblem(TABLE1, theta_f=1.0, umax=3.8e-3), T=T)


def _sets(tmp, design, seed, n=12, variation=None):
    man = virtual_experiments(
        HIDDEN, design.u, T, theta_f=1.0, runs=n, seed=seed, out=tmp / f"m{seed}", variation=variation
    )
    ramp = virtual_experiments(
        HIDDEN,
        breakaway_profile(TABLE1.fs, T, 3.8e-3),
        T,
        theta_f=1.0,
        runs=n,
        seed=1000 + seed,
        out=tmp / f"r{seed}",
        variation=variation,
    )
    return man, ramp


def test_recovers_a_hidden_plant_from_maneuvers_and_ramps(tmp_path, design):
    man, ramp = _sets(tmp_path, design, seed=3)
    learned = learn([man, ramp], start=TABLE1)
    for k, tol in (("J1", 0.02), ("J2", 0.02), ("k", 0.02), ("fc", 0.05), ("fs", 0.05)):
        assert getattr(learned.params, k) == pytest.approx(getattr(HIDDEN, k), rel=tol), k
    assert learned.fs_identified
    assert not learned.left_out
    # per run: each run's own friction draw is found (the virtual runs record theirs)
    fc_true = [r.meta["friction"]["fc"] for r in man.runs]
    fc_fit = [f.values["fc"] for f in learned.runs[: len(man.runs)]]
    assert np.allclose(fc_fit, fc_true, rtol=0.06)


def test_the_exact_simulation_replays_the_runs_on_the_learned_plant(tmp_path, design):
    """Every kept run, simulated exactly on the learned plant with its own friction, lies within a
    few counts of its record (the warped disk, not modelled, is most of what is left); the same
    runs on a plant 2 % stiffer are several times farther off, so the check can fail."""
    from twomass.identification.runfit import _replays, run_data

    man, ramp = _sets(tmp_path, design, seed=3)
    learned = learn([man, ramp], start=TABLE1)
    summary = learned.replay_summary()
    assert summary["runs"] == len(learned.kept) == len(learned.replays)
    assert summary["median_rms_counts"] < 4, summary  # the worst (a ramp's grazing stop) is named
    assert summary["max_rms_counts"] == max(r.rms_counts for r in learned.replays)
    runs = [r for r, f in zip(run_data([man, ramp]), learned.runs, strict=True) if f.why_left_out is None]
    fcs = [f.values["fc"] for f in learned.kept]
    stiffer = dataclasses.replace(learned.params, k=1.02 * learned.params.k)
    off = np.median([r.rms_counts for r in _replays(runs, learned.kept, stiffer, fcs)])
    assert off > 4 * summary["median_rms_counts"], (off, summary)
    text = learned.to_toml()
    assert "[identified.replay]" in text and f'worst_run = "{summary["worst_run"]}"' in text
    assert identified_table_of(text, tmp_path)["replay"]["runs"] == summary["runs"]


def identified_table_of(text: str, tmp_path):
    path = tmp_path / "learned.toml"
    path.write_text(text)
    Parameters.from_toml(path)  # the plant file with its replay table is still a plant the tools read
    return identified_table(path)


def test_fs_is_a_bound_when_no_run_excites_it(tmp_path, design):
    man, _ = _sets(tmp_path, design, seed=4, n=6)
    learned = learn([man], start=TABLE1)
    assert not learned.fs_identified
    low, high = learned.fs_bound
    assert low < HIDDEN.fs < high  # the truth lies in the bound the maneuvers give
    # not measured: the prior value is kept (inside the bound), never the bound passed off as a value
    assert learned.params.fs == min(max(TABLE1.fs, low), high)
    assert "fs" not in learned.spread and "fs_identified = false" in learned.to_toml()


def test_intervals_cover_the_truth_over_seeds(tmp_path, design):
    """Coverage of the 95 % intervals over 20 seeds (small sets, 8 + 8 runs): at least 16 of 20 for
    every parameter. A calibrated interval misses that in 0.3 % of such tests (binomial, 95 %); the
    read-at-the-first-count fs interval covered 0-10 %. The 90-98 % target over 50 seeds on three
    plants is benchmarks/bench_coverage.py's."""
    hits = {k: 0 for k in ("J1", "J2", "k", "fc", "fs")}
    seeds = range(20)
    for seed in seeds:
        man, ramp = _sets(tmp_path, design, seed=100 + seed, n=8)
        learned = learn([man, ramp], start=TABLE1)
        for k in hits:
            hits[k] += abs(getattr(learned.params, k) - getattr(HIDDEN, k)) <= learned.ci95[k]
        shutil.rmtree(man.path)
        shutil.rmtree(ramp.path)
    assert all(v >= 16 for v in hits.values()), hits


def test_segments_cut_at_stops_and_reversals(tmp_path, design):
    _, ramp = _sets(tmp_path, design, seed=5, n=1)
    from twomass.identification.runfit import run_data

    rd = run_data([ramp])[0]
    segs = segments(rd)
    assert segs[0].kind == "stuck" and segs[0].first == 2  # at rest until the ramp breaks it away
    assert {s.direction for s in segs if s.kind == "slide"} == {1, -1}  # the coast turns back: both signs
    c1 = np.round(rd.theta1 / rd.q)
    for s in segs:
        steps = np.diff(c1[s.first : s.last + 1])
        if s.kind == "stuck":
            assert np.all(steps == 0)
        else:
            assert np.all(s.direction * steps >= 0)


def test_the_toml_is_a_plant_the_design_commands_read(tmp_path, design):
    man, ramp = _sets(tmp_path, design, seed=6, n=6)
    learned = learn([man, ramp], start=TABLE1)
    path = tmp_path / "plant.toml"
    learned.to_toml(path)
    p = Parameters.from_toml(path)
    assert p == learned.params
    table = identified_table(path)
    assert table["spread"]["k"]["n"] == len(learned.kept)
    assert table["fs_identified"] is True
    note = spread_ranges(path)
    assert note["applied"] in ("robust_range", "friction_range")
    assert note["friction_range"] == pytest.approx(
        min(0.3, 2 * max(learned.relative_spread("fc"), learned.relative_spread("fs"))), abs=1e-4
    )


# -- bad data: a one-line reason, exit 1, nothing written ---------------------------------
def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "twomass.cli", *map(str, args)], capture_output=True, text=True
    )


def test_cli_loop_refuses_a_seed_it_would_not_use(tmp_path):
    """--seed seeds a virtual rig: with a real port it is refused before the port is opened."""
    r = _cli(
        "loop",
        "--port",
        tmp_path / "no-such-port",
        "--seed",
        3,
        "--preset",
        "table1",
        "--theta",
        1,
        "--umax",
        3.8e-3,
        "--T",
        5e-3,
        "--rounds",
        1,
        "--repeat",
        1,
        "--out",
        tmp_path / "loop",
    )
    assert r.returncode == 2 and "--seed" in r.stderr and "--virtual" in r.stderr, r.stderr
    assert not (tmp_path / "loop").exists()


def test_cli_identify_from_runs_writes_the_plant_and_json(tmp_path, design):
    man, ramp = _sets(tmp_path, design, seed=8, n=5)
    out = tmp_path / "plant.toml"
    r = _cli("identify", "--from-runs", man.path, ramp.path, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert set(got) >= {
        "params",
        "ci95",
        "spread",
        "fs_identified",
        "fs_bound",
        "runs_used",
        "left_out",
        "out",
        "replay",
    }
    assert got["runs_used"] == 10 and Parameters.from_toml(out).k == pytest.approx(got["params"]["k"])
    assert got["replay"]["runs"] == 10 and got["replay"]["median_rms_counts"] < 4
    # lockstep runs are read at their samples: no delay for either encoder, said in both files
    assert got["read_delay_s"] == [0.0, 0.0] and identified_table(out)["read_delay"] == [0.0, 0.0]
    text = _cli("identify", "--from-runs", man.path, ramp.path, "--out", tmp_path / "again.toml")
    assert text.returncode == 0 and "replayed by the exact stick–slip simulation" in text.stdout, text.stderr
    d = _cli("design", "--params", out, "--for-spread", "--theta", 1, "--umax", 3.8e-3, "--T", T, "--json")
    assert d.returncode == 0, d.stderr
    dj = json.loads(d.stdout)
    assert dj["for_spread"]["applied"] in ("robust_range", "friction_range") and dj["feasible"]
    both = _cli(
        "design",
        "--params",
        out,
        "--for-spread",
        "--friction-range",
        0.1,
        "--theta",
        1,
        "--umax",
        3.8e-3,
        "--T",
        T,
    )
    assert both.returncode == 2 and "--friction-range" in both.stderr
    plain = _cli("design", "--preset", "table1", "--for-spread", "--T", T)
    assert plain.returncode == 2 and "--params" in plain.stderr


def _incomplete(tmp_path, man):
    bad = tmp_path / "cut"
    shutil.copytree(man.path, bad)
    meta = json.loads((bad / "run_001.json").read_text())
    meta.update(complete=False, reason="link lost")
    (bad / "run_001.json").write_text(json.dumps(meta))
    return bad


def test_cli_bad_data_each_a_reason_exit_1_nothing_written(tmp_path, design):
    man, ramp = _sets(tmp_path, design, seed=9, n=4)
    out = tmp_path / "plant.toml"
    # an incomplete run
    cut = _incomplete(tmp_path, man)
    r = _cli("identify", "--from-runs", cut, "--out", out)
    assert r.returncode == 1 and "incomplete" in r.stderr and "--skip-incomplete" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    # a set from another plant configuration (other encoder resolution)
    other = virtual_experiments(
        HIDDEN,
        design.u,
        T,
        theta_f=1.0,
        runs=2,
        seed=1,
        out=tmp_path / "other",
        variation=Variation(counts_per_rev=4096),
    )
    r = _cli("identify", "--from-runs", man.path, other.path, "--out", out)
    assert r.returncode == 1 and "counts_per_rev" in r.stderr and not out.exists()
    # a profile that never breaks away
    weak = virtual_experiments(
        HIDDEN, np.full(100, 0.5 * HIDDEN.fs), T, theta_f=1.0, runs=2, seed=1, out=tmp_path / "weak"
    )
    r = _cli("identify", "--from-runs", weak.path, "--out", out)
    assert r.returncode == 1 and "never breaks away" in r.stderr and not out.exists()
    # a fit that diverges: runs of another plant than the data (torque scaled tenfold)
    wild = tmp_path / "wild"
    shutil.copytree(man.path, wild)
    for f in wild.glob("run_*.csv"):
        import pandas as pd

        df = pd.read_csv(f)
        df["u"] = 10 * df["u"]
        df.to_csv(f, index=False)
        meta = json.loads(f.with_suffix(".json").read_text())
        import hashlib

        meta["sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
        f.with_suffix(".json").write_text(json.dumps(meta))
    r = _cli("identify", "--from-runs", wild, "--out", out)
    assert r.returncode == 1 and "diverged" in r.stderr and not out.exists(), r.stderr
    # runs read late (as on the wall clock) beside runs read at their samples: one delay cannot fit both
    late = tmp_path / "late"
    shutil.copytree(man.path, late)
    for f in late.glob("run_*.csv"):
        import hashlib

        import pandas as pd

        df = pd.read_csv(f)
        df["t_read"] = df["t"] + 2.3e-3
        df.to_csv(f, index=False)
        meta = json.loads(f.with_suffix(".json").read_text())
        meta["sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
        f.with_suffix(".json").write_text(json.dumps(meta))
    r = _cli("identify", "--from-runs", man.path, late, "--out", out)
    assert r.returncode == 1 and "not one timing" in r.stderr and not out.exists(), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    # --skip-incomplete leaves the cut run out, and the plant is written
    r = _cli("identify", "--from-runs", cut, ramp.path, "--out", out, "--skip-incomplete", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["runs_used"] == 7 and out.exists()


def test_options_of_the_rig_are_refused_with_from_runs(tmp_path, design):
    man, _ = _sets(tmp_path, design, seed=10, n=2)
    r = _cli("identify", "--from-runs", man.path, "--out", tmp_path / "p.toml", "--clock", "wall")
    assert r.returncode == 2 and "--clock" in r.stderr


@pytest.mark.slow
def test_the_loop_halves_error_and_residual_on_a_seeded_virtual_rig(tmp_path):
    from twomass.identification.loop import run_loop, spring_cap
    from twomass.rig import open_rig

    session = open_rig(None, HIDDEN, seed=7, variation=Variation())
    try:
        res = run_loop(
            session,
            TABLE1,
            theta_f=1.0,
            umax=3.8e-3,
            T=T,
            out=tmp_path / "loop",
            rounds=2,
            repeat=25,
            pause=0.0,
            plant_source="preset table1",
        )
    finally:
        session.close()
    m1, m2 = res.rounds[0].metrics, res.rounds[1].metrics
    assert m2["median_abs_error_pct"] <= 0.5 * m1["median_abs_error_pct"], (m1, m2)
    assert m2["median_residual_rad"] <= 0.5 * m1["median_residual_rad"], (m1, m2)
    assert m2["runs_stopped"] <= m1["runs_stopped"]
    # nothing worse on the shaft: round 2 is capped at what round 1's design puts on the learned plant
    assert res.rounds[0].spring_torque_max is None
    assert res.rounds[1].spring_torque_max == pytest.approx(
        spring_cap(DesignProblem(res.rounds[0].learned.params, theta_f=1.0, umax=3.8e-3), res.rounds[0].u, T),
        rel=1e-12,
    )
    assert "spring torque ≤" in res.rounds[1].design_kind
    # the cap holds on the learned model at the samples; on the runs (the true plant, friction drawn
    # afresh, between samples) round 2 peaks 2.2 % above round 1 on the same draws (2.080 against
    # 2.034 mN·m, seed 7): the runs are not held to the cap, so the bound here is a margin, not <=
    assert m2["peak_spring_torque"] <= 1.05 * m1["peak_spring_torque"], (m1, m2)
    first = res.rounds[0].learned.params
    for k, tol in (("J1", 0.02), ("J2", 0.02), ("k", 0.02), ("fc", 0.05), ("fs", 0.05)):
        assert getattr(first, k) == pytest.approx(getattr(HIDDEN, k), rel=tol), k
    assert (tmp_path / "loop" / "loop.json").exists() and (
        tmp_path / "loop" / "round_2" / "plant.toml"
    ).exists()
    assert "| 2 |" in res.table()
    # the redesign taken apart on round 1's draws: (a) the identified plant, (b) + band, (c) kept
    steps = [a["step"] for a in res.rounds[1].ablation]
    assert steps[0] == "(a)" and steps[-1] == "(c)" and all(a["paired"] for a in res.rounds[1].ablation)
    assert "The loop keeps (c)" in res.ablation_table()
    # the kept design against round 1's, paired, whatever the ablation: the residual is clearly smaller
    vs = res.rounds[1].against_first
    assert vs.paired and vs.n_pairs == 25 and "Round 2 against round 1" in res.comparison_table()
    residual = next(r for r in vs.rows if r.measure.startswith("residual vibration"))
    assert residual.verdict == "better" and residual.high < 0 and residual.estimand == "median_paired_difference"


def test_for_spread_designs_for_the_plant_range_and_the_friction_band_together(tmp_path, design):
    """A plant whose stiffness varies by 3 % from run to run and whose friction scatters: the
    learned spread gives a k range of 2 % or more and a friction band, and --for-spread applies
    both (minimax over k, the band on every sampled plant), as its JSON says; so does the loop's
    redesign."""
    from twomass.identification.loop import _design

    man, ramp = _sets(tmp_path, design, seed=11, n=10, variation=Variation(k_spread=0.03))
    path = tmp_path / "plant.toml"
    learn([man, ramp], start=TABLE1).to_toml(path)
    note = spread_ranges(path)
    assert note["applied"] == "robust_range+friction_range", note["why"]
    assert note["robust_range"]["k"] >= 0.02 and note["friction_range"] > 0
    assert "on every plant of the range" in note["why"]["applied"]
    d = _cli("design", "--params", path, "--for-spread", "--theta", 1, "--umax", 3.8e-3, "--T", T, "--json")
    assert d.returncode == 0, d.stderr
    dj = json.loads(d.stdout)
    assert dj["feasible"] and dj["robust_range"] == note["robust_range"]
    assert dj["friction_range"] == note["friction_range"] and dj["band_stops"] == 0
    assert dj["for_spread"]["applied"] == "robust_range+friction_range"
    res, kind, _, problem = _design(Parameters.from_toml(path), path, 1.0, 3.8e-3, T)
    assert res.N == dj["N"] and res.band_stops == 0 and problem.friction_range == note["friction_range"]
    assert kind.startswith("minimax k ±") and "friction band" in kind
    # the loop's round 2: the same, its spring torque capped at what round 1 put on the learned
    # plant. No sampled plant of the range carries more than the cap (the LP's rows); and here
    # none carries more than round 1 gave it either (the minimax move is gentler: 1.39-1.47
    # against 1.86-1.97 mN·m), which the cap alone does not promise where round 1 stayed under it
    from twomass.design.search import sampled_spring_torque
    from twomass.identification.loop import spring_cap

    capped, kind, _, problem = _design(Parameters.from_toml(path), path, 1.0, 3.8e-3, T, previous_u=design.u)
    assert capped.feasible and "spring torque ≤" in kind and kind.startswith("minimax k ±")
    assert problem.spring_torque_max == spring_cap(problem, design.u, T)
    assert len(capped.models) >= 3
    for errors in capped.models:
        plant = dataclasses.replace(
            problem.params, **{k: getattr(problem.params, k) * (1 + e) for k, e in errors.items()}
        )
        on = problem.replace(params=plant)
        peak = np.abs(sampled_spring_torque(on, capped.u, T)).max()
        assert peak <= problem.spring_torque_max * (1 + 1e-6), errors
        assert peak <= np.abs(sampled_spring_torque(on, design.u, T)).max() * (1 + 1e-6), errors


def test_reads_that_lag_their_samples_are_fitted_with_the_read_delays(design):
    """On the wall clock the angles of row j are read after u[j] went out (2.4 ms at 5 ms on the
    virtual rig), encoder 2 one query after encoder 1: fitted as if read at the sample, J1 comes
    out 3.5 % low on a run read 1.5 ms late; with each encoder's read delay learned beside J1, J2,
    k, within 0.3 % and the delays within 0.2 ms (encoder 2's, on its slower swing, is the looser:
    1.37 ms for 1.5 on this one run). With encoder 2 read 0.7 ms after encoder 1, one
    delay for both left J2 -0.57 %, k -0.75 %, fc +1.4 % (the wall-clock rig's bias): two find
    them. Reads at their samples (lockstep) are fitted without one, as before."""
    import math

    from twomass.identification.runfit import RunData, fit_run, replay
    from twomass.plant.simulate import Friction, simulate

    u = np.concatenate([design.u, np.zeros(100)])  # the maneuver and 0.5 s of free swing
    q = 2 * math.pi / 4000

    def run(d1, d2, lag):
        at = np.arange(len(u)) * T
        tr = simulate(HIDDEN, u, T, t_end=at[-1] + d2, friction=Friction(HIDDEN.fc, HIDDEN.fs))
        th1 = np.round(tr.at(at + d1)[:, 0] / q) * q  # the encoders' counts, each at its read
        th2 = np.round(tr.at(at + d2)[:, 1] / q) * q
        return RunData("synthetic/run_000", T, u, at + lag, th1, th2, q)

    at_sample = fit_run(run(1.5e-3, 1.5e-3, 0.0), TABLE1)  # read late, recorded as if at the sample
    assert at_sample.read_delay == (0.0, 0.0) and at_sample.values["J1"] / HIDDEN.J1 - 1 < -0.02
    late = run(1.5e-3, 1.5e-3, 2.4e-3)  # the record says the reads lag (t_read): the delays are fitted
    fit = fit_run(late, TABLE1)
    assert fit.converged and fit.read_delay == pytest.approx((1.5e-3, 1.5e-3), abs=2e-4)
    for k in ("J1", "J2", "k"):
        assert fit.values[k] == pytest.approx(getattr(HIDDEN, k), rel=3e-3), k
    p = dataclasses.replace(HIDDEN, **{k: fit.values[k] for k in ("J1", "J2", "k")})
    with_delay = replay(late, p, fit.values["fc"], HIDDEN.fs, fit.read_delay).rms_counts
    at_samples = replay(late, p, fit.values["fc"], HIDDEN.fs).rms_counts  # the same plant, read at the sample
    assert with_delay < 1.0 and with_delay < 0.7 * at_samples  # 0.81 against 1.64 counts
    apart = fit_run(run(0.3e-3, 1.0e-3, 2.4e-3), TABLE1)  # encoder 2 read one query after encoder 1
    assert apart.converged and apart.read_delay == pytest.approx((0.3e-3, 1.0e-3), abs=2e-4)
    for k in ("J1", "J2", "k"):
        assert apart.values[k] == pytest.approx(getattr(HIDDEN, k), rel=3e-3), k
    assert apart.values["fc"] == pytest.approx(HIDDEN.fc, rel=5e-3)
    assert fit_run(run(0.0, 0.0, 0.0), TABLE1).read_delay == (0.0, 0.0)


def test_sets_of_two_plants_are_refused_naming_the_one_that_disagrees(tmp_path, design):
    """The issue's case: sets from two plants (J2 16 % apart) used to be pooled into a plant of
    neither; now the pooled replay names the sets that miss, and nothing is learned."""
    from twomass.identification.runfit import FitError

    man, ramp = _sets(tmp_path, design, seed=3, n=6)
    other = dataclasses.replace(HIDDEN, J2=0.84 * HIDDEN.J2)
    far = virtual_experiments(other, design.u, T, theta_f=1.0, runs=6, seed=9, out=tmp_path / "other_plant")
    with pytest.raises(FitError, match="cannot be one plant") as exc:
        learn([man, ramp, far], start=TABLE1)
    assert "other_plant" in str(exc.value) and "m3 (" not in str(exc.value)


def test_a_set_of_a_spring_5_percent_stiffer_is_refused_by_the_runs_own_fits(tmp_path, design):
    """Sets whose replays stay under the old fixed 25 counts: the runs' own fits of k differ, and the
    rank test (Holm over every set and parameter, 1 % family-wise) names the stiffer set's k first
    (its offset is against the other sets' runs, the stiffer set's own among them)."""
    from twomass.identification.runfit import FitError

    man, ramp = _sets(tmp_path, design, seed=3, n=6)
    stiffer = dataclasses.replace(HIDDEN, k=1.05 * HIDDEN.k)
    far = virtual_experiments(stiffer, design.u, T, theta_f=1.0, runs=6, seed=9, out=tmp_path / "stiffer")
    with pytest.raises(FitError, match="the runs' own fits differ") as exc:
        learn([man, ramp, far], start=TABLE1)
    named = str(exc.value).split("other sets' (")[1]
    assert named.startswith("stiffer: k +") and "refused 1 % of the time" in str(exc.value)


def test_a_set_given_twice_counts_once_and_few_runs_are_said(tmp_path, design):
    man, ramp = _sets(tmp_path, design, seed=3, n=4)
    once = learn([man, ramp], start=TABLE1)
    twice = learn([man, ramp, man], start=TABLE1)
    assert twice.ci95 == once.ci95 and twice.params == once.params  # not sqrt(2) too narrow
    assert any("more than once: counted once" in n for n in twice.notes)
    assert any("only" in n and "runs fitted" in n for n in once.notes) is (len(once.kept) < 5)


def test_identify_from_two_plants_sets_exits_1_in_one_line(tmp_path, design):
    man, ramp = _sets(tmp_path, design, seed=3, n=6)
    other = dataclasses.replace(HIDDEN, J2=0.84 * HIDDEN.J2)
    far = virtual_experiments(other, design.u, T, theta_f=1.0, runs=6, seed=9, out=tmp_path / "other_plant")
    r = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "identify", "--from-runs", str(man.path), str(ramp.path), str(far.path)]
        + ["--out", str(tmp_path / "learned.toml")],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot be one plant" in lines[0] and "other_plant" in lines[0]
    assert not (tmp_path / "learned.toml").exists()
