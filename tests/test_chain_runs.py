"""Virtual runs of a chain, their run sets and their analysis (every disk, every spring).

Cross-checks: a two-disk chain's virtual runs are the two-mass virtual runs (same draws, same
states) when the two-mass rig's warp is off; the chain's measures on two disks are the two-mass
measures; a set's median interval is the sign test's order statistics, counted here from the
binomial distribution.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from twomass import preset
from twomass.analysis.chain_runs import chain_run_measures, summarize_chain_set
from twomass.analysis.figure_check import check_figure
from twomass.analysis.inference import median_interval
from twomass.plant.chain import Chain, read_chain
from twomass.plant.chain_experiments import ChainVariation, chain_experiments, chain_of_set
from twomass.plant.experiments import Variation, virtual_experiments
from twomass.storage.runs import measure, measure_chain

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"
FRICTION_ON_TWO = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=(0.02, 0.0, 0.006), fs=(0.03, 0.0, 0.01))


@pytest.fixture(scope="module")
def designs(tmp_path_factory):
    """The three-disk plant's nominal and robust designs at 5 ms, as ``design --out`` writes them."""
    from twomass.cli import main

    folder = tmp_path_factory.mktemp("chain_designs")
    out = {}
    for name, extra in (("nominal", []), ("robust", ["--robust", "k"])):
        out[name] = folder / f"{name}.csv"
        assert main(["design", "--params", str(THREE), "--T", "0.005", "--out", str(out[name]), *extra]) == 0
    return out


def _profile(path):
    import pandas as pd

    return pd.read_csv(path)["u"].to_numpy()


def test_two_disk_chain_runs_are_the_two_mass_virtual_runs(tmp_path):
    p = preset("table1")
    from twomass import DesignProblem, min_time

    d = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3), T=5e-3)
    a = virtual_experiments(p, d.u, 5e-3, theta_f=1.0, runs=4, seed=7, variation=Variation(warp=0.0),
                            out=tmp_path / "two_mass")
    b = chain_experiments(Chain.from_parameters(p), d.u, 5e-3, theta_f=1.0, runs=4, seed=7, out=tmp_path / "chain")
    for ra, rb in zip(a.runs, b.runs, strict=True):
        assert ra.meta["friction"]["fc"] == rb.meta["friction"]["fc1"]
        assert ra.meta["friction"]["fs"] == rb.meta["friction"]["fs1"]
        for col in ("theta1_true", "theta2_true", "omega1", "omega2"):
            assert np.abs(ra.data[col].to_numpy() - rb.data[col].to_numpy()).max() < 1e-9, col
        ma = measure(ra, 1.0, a.tf, p.k, 8192)
        mb = measure_chain(rb, 1.0, b.tf, [p.k], 8192)
        assert mb["error1"] == pytest.approx(ma["error1"], abs=2e-3) and mb["theta2_p2p"] == pytest.approx(
            ma["theta2_p2p"], abs=2e-3)


def test_measure_chain_on_two_disks_is_measure(tmp_path):
    p = preset("table1")
    rs = chain_experiments(Chain.from_parameters(p), np.r_[np.full(40, 3.8e-3), np.zeros(60)], 5e-3, theta_f=0.1,
                           runs=2, seed=1, out=tmp_path / "s")
    for r in rs.runs:
        a, b = measure(r, 0.1, rs.tf, p.k, 8192), measure_chain(r, 0.1, rs.tf, [p.k], 8192)
        assert (a["error1"], a["error2"], a["theta2_p2p"], a["spring_p2p"], a["reversed"]) == (
            b["error1"], b["error2"], b["theta2_p2p"], b["spring1_p2p"], b["reversed"])


def test_a_chain_run_set_has_one_encoder_per_disk_and_is_reproducible(tmp_path, designs):
    chain, _, _ = read_chain(THREE)
    u = _profile(designs["nominal"])
    a = chain_experiments(FRICTION_ON_TWO, u, 5e-3, theta_f=1.0, runs=3, seed=4, out=tmp_path / "a")
    b = chain_experiments(FRICTION_ON_TWO, u, 5e-3, theta_f=1.0, runs=3, seed=4, out=tmp_path / "b")
    assert list(a.runs[0].data.columns)[:5] == ["t", "theta1", "theta2", "theta3", "u"]
    assert [r.meta["sha256"] for r in a.runs] == [r.meta["sha256"] for r in b.runs]
    assert set(a.runs[0].meta["friction"]) == {"fc1", "fs1", "fc3", "fs3"}, "disk 2 has no friction to draw"
    assert chain_of_set(a) == FRICTION_ON_TWO and a.meta["n_disks"] == 3
    assert a.meta["params"]["k2"] == 2.6 and a.meta["params"]["fs3"] == 0.01
    step = 2 * np.pi / 8192
    angles = a.runs[0].data[["theta1", "theta2", "theta3"]].to_numpy()
    assert np.allclose(angles / step, np.round(angles / step), atol=1e-6), "every encoder reads whole counts"
    more = chain_experiments(FRICTION_ON_TWO, u, 5e-3, theta_f=1.0, runs=2, seed=4, out=tmp_path / "a")
    assert [r.index for r in more.runs] == [0, 1, 2, 3, 4], "a set of the same profile gets runs after its last"
    with pytest.raises(ValueError, match="theta_f"):
        chain_experiments(chain, u, 5e-3, theta_f=0.0, runs=1, seed=0, out=tmp_path / "c")
    with pytest.raises(ValueError, match="counts_per_rev"):
        ChainVariation(counts_per_rev=-1)


def test_chain_runs_are_the_one_chain_simulation_whatever_runs_share_their_batch(tmp_path, designs):
    from twomass.plant.chain_simulate import simulate_chain

    u, T = _profile(designs["nominal"]), 5e-3
    whole = chain_experiments(FRICTION_ON_TWO, u, T, theta_f=1.0, runs=5, seed=8, out=tmp_path / "whole")
    chain_experiments(FRICTION_ON_TWO, u, T, theta_f=1.0, runs=2, seed=8, out=tmp_path / "parts")
    parts = chain_experiments(FRICTION_ON_TWO, u, T, theta_f=1.0, runs=3, seed=8, out=tmp_path / "parts")
    assert [r.meta["sha256"] for r in parts.runs] == [r.meta["sha256"] for r in whole.runs]
    cols = ["theta1_true", "theta2_true", "theta3_true", "omega1", "omega2", "omega3"]
    for r in whole.runs[:2]:
        f = r.meta["friction"]
        tr = simulate_chain(FRICTION_ON_TWO, u, T, t_end=len(u) * T + 1.0,
                            fc=(f["fc1"], 0.0, f["fc3"]), fs=(f["fs1"], 0.0, f["fs3"]))
        t, x = tr.resample(T)
        assert np.abs(r.data[cols].to_numpy() - x).max() < 1e-9
        assert r.meta["events"] == len(tr.events)
        assert r.meta["stops_before_tf_true"] == {f"disk{d}": tr.sticks(d, before=len(u) * T - 1e-9) for d in (1, 3)}


def test_a_set_summary_gives_the_sign_test_interval_of_every_disk(tmp_path, designs):
    chain, _, _ = read_chain(THREE)
    rs = chain_experiments(chain, _profile(designs["nominal"]), 5e-3, theta_f=1.0, runs=25, seed=0,
                           out=tmp_path / "s")
    s = summarize_chain_set(rs)
    errors = np.sort([m["error3_pct"] for m in chain_run_measures(rs).values()])
    k = max(j for j in range(1, 13) if 2 * stats.binom.cdf(j - 1, 25, 0.5) <= 0.05)  # 8 for 25 runs
    assert (s.errors[2].low, s.errors[2].high) == (errors[k - 1], errors[25 - k])
    assert s.errors[2].estimate == np.median(errors) and s.n == 3 and s.runs == 25
    assert median_interval(errors).confidence == pytest.approx(1 - 2 * stats.binom.cdf(k - 1, 25, 0.5))
    assert len(s.springs) == 2 and s.residual.estimate > 0
    assert "θ₃" in "\n".join(s.lines())


@pytest.mark.slow
def test_simulate_runs_and_analyze_compare_two_chain_designs(cli, designs, tmp_path):
    for name in ("nominal", "robust"):
        r = cli("simulate", "--params", THREE, "--profile", designs[name], "--runs", "12", "--seed", "3",
                "--out", tmp_path / name, "--json")
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert out["summary"]["n_disks"] == 3 and out["summary"]["runs"] == 12
    r = cli("analyze", tmp_path / "nominal", tmp_path / "robust", "--json", "--figures", tmp_path / "fig")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["n_disks"] == 3 and len(out["sets"]) == 2 and len(out["changes"]) == 1
    rows = {row["measure"]: row for row in out["changes"][0]["measures"]}
    assert out["changes"][0]["paired"] is True and out["changes"][0]["pairs"] == 12
    assert {"|final error| of disk 3 (median)", "residual torque of spring 2 p-p (median)"} <= set(rows)
    for row in rows.values():  # the verdict is the interval's, as for two-mass sets
        low, high = row["ci95"]
        if low is None or high is None:  # a spread of 12 pairs gets no interval (under-covers)
            assert row["verdict"] == "too few runs" and row["statistic"] == "std"
        else:
            assert (row["verdict"] == "no clear change") == (low <= 0 <= high), row
    assert len(out["figures"]) == 4 and all(Path(f).stat().st_size > 10_000 for f in out["figures"])
    text = cli("analyze", tmp_path / "nominal", tmp_path / "robust")
    assert text.returncode == 0 and "final error of θ₃" in text.stdout and "spring 2" in text.stdout


@pytest.mark.slow
def test_analyze_refuses_chain_sets_with_what_it_does_not_apply(cli, designs, tmp_path):
    assert cli("simulate", "--params", THREE, "--profile", designs["nominal"], "--runs", "2", "--out",
               tmp_path / "chain").returncode == 0
    p = preset("table1")
    from twomass import DesignProblem, min_time

    d = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3), T=5e-3)
    virtual_experiments(p, d.u, 5e-3, theta_f=1.0, runs=2, seed=0, out=tmp_path / "two_mass")
    r = cli("analyze", tmp_path / "chain", tmp_path / "two_mass")
    assert r.returncode == 2 and "different chains" in r.stderr and "3 disks" in r.stderr, r.stderr
    r = cli("analyze", tmp_path / "chain", "--allow-mismatch")
    assert r.returncode == 2 and "--allow-mismatch is not applied to chain" in r.stderr, r.stderr


def test_the_chain_error_figure_passes_the_figure_check(tmp_path, designs):
    from twomass.analysis.plots import plot_chain_errors

    chain, _, _ = read_chain(THREE)
    sets = [chain_experiments(chain, _profile(designs[name]), 5e-3, theta_f=1.0, runs=6, seed=0,
                              out=tmp_path / name) for name in ("nominal", "robust")]
    plot = plot_chain_errors(sets, 1.0)
    assert check_figure(plot.figure) == [] and len(plot.axes) == 3


def test_a_chain_set_s_extreme_runs_and_spring_envelopes_are_its_runs_own(tmp_path, designs):
    from twomass.analysis.chain_runs import chain_extremes, chain_spring_envelopes

    rs = chain_experiments(FRICTION_ON_TWO, _profile(designs["nominal"]), 5e-3, theta_f=1.0, runs=5, seed=3,
                           out=tmp_path / "s")
    final = {r.index: float(r.data["theta3"].to_numpy()[-1]) - 1.0 for r in rs.runs}
    ex = chain_extremes(rs, 1.0)
    assert ex["largest"] == max(final, key=final.get) and ex["smallest"] == min(final, key=final.get)
    assert ex["best"] == min(final, key=lambda i: abs(final[i]))
    springs = chain_spring_envelopes(rs)
    assert len(springs) == 2
    j = int(np.searchsorted(springs[1].t, 0.3))
    torque = [abs(2.6 * (np.interp(springs[1].t[j], r.t, r.data["theta2"]) - np.interp(springs[1].t[j], r.t, r.data["theta3"])))
              for r in rs.runs]
    assert springs[1].maximum[j] == pytest.approx(max(torque), rel=1e-9)
    assert springs[1].mean[j] == pytest.approx(np.mean(torque), rel=1e-9)
