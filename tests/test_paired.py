"""Common random numbers and paired comparisons: run i of every set of one seed meets one plant."""

import json
import math

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.analysis.paired import MIN_RUNS, changes, pairing
from twomass.plant.experiments import Variation, draw_run, run_rng, virtual_experiments
from twomass.rig import open_rig
from twomass.rig.runner import run_experiment
from twomass.storage.runs import being_written, load, writer_lock


@pytest.fixture(scope="module")
def designs(table1):
    return {
        "nominal": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3),
        "robust": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3),
    }


def _simulated(table1, designs, out, seed, runs=8, variation=None):
    return {
        name: virtual_experiments(
            table1, d.u, d.T, theta_f=1.0, runs=runs, seed=seed, out=out / name, variation=variation
        )
        for name, d in designs.items()
    }


def test_one_rig_session_gives_every_design_the_same_draws(tmp_path, table1, designs):
    """Two designs played one after the other on one virtual rig: run i of both met the same
    friction and plant, the same as ``virtual_experiments`` draws for its run i with that seed; the
    set records the rig's seed, model and true plant."""
    variation = Variation(k_offset=-0.1)
    sets = {}
    with open_rig(None, table1, seed=7, variation=variation) as s:
        for name, d in designs.items():
            sets[name] = run_experiment(
                s.rig, d.u, d.T, tmp_path / name, config=s.config, repeat=4, pause=0.1, settle=0.2,
                params=table1.as_dict(),
            )
    a, b = sets["nominal"], sets["robust"]
    assert [r.meta["friction"] for r in a.runs] == [r.meta["friction"] for r in b.runs]
    assert [r.meta["seed"] for r in a.runs] == [[7, i] for i in range(4)]
    expected = [draw_run(table1, variation, run_rng(7, i))[2] for i in range(4)]
    assert [r.meta["friction"] for r in a.runs] == expected
    assert len({r.meta["friction"]["fc"] for r in a.runs}) == 4  # fresh draws run to run
    rig = a.meta["virtual_rig"]
    assert rig["seed"] == 7 and rig["true_plant"]["k"] == pytest.approx(0.9 * table1.k)
    assert rig["model_plant"]["k"] == table1.k and rig["variation"]["k_offset"] == -0.1
    assert pairing(a, b)[0] == [0, 1, 2, 3]


def test_another_seed_draws_other_plants(tmp_path, table1, designs):
    with open_rig(None, table1, seed=8) as s:
        d = designs["nominal"]
        other = run_experiment(
            s.rig, d.u, d.T, tmp_path / "n", config=s.config, repeat=2, pause=0.1, settle=0.2,
            params=table1.as_dict(),
        )
    assert [r.meta["seed"] for r in other.runs] == [[8, 0], [8, 1]]
    assert other.runs[0].meta["friction"] != draw_run(table1, Variation(), run_rng(7, 0))[2]


def test_paired_sets_give_paired_intervals(tmp_path, table1, designs):
    """25 runs, as in the paper: the robust design's smaller residual vibration is a paired,
    significant change (it is smaller in most runs, not in all: friction decides the rest)."""
    sets = _simulated(table1, designs, tmp_path, seed=3, runs=25)
    c = changes(sets["nominal"], sets["robust"])
    assert c.paired and c.n_pairs == 25 and "25 pairs" in c.pairing_note
    residual = next(r for r in c.rows if r.measure.startswith("residual vibration"))
    assert residual.low <= residual.change <= residual.high
    assert residual.high < 0 and residual.p_value < 0.05 and residual.verdict == "better"
    again = changes(sets["nominal"], sets["robust"])  # a seeded bootstrap: the same interval
    assert [(r.low, r.high) for r in again.rows] == [(r.low, r.high) for r in c.rows]
    blob = json.dumps(c.to_json(), allow_nan=False)
    assert '"paired": true' in blob and "ci95" in blob


def test_other_draws_are_compared_unpaired(tmp_path, table1, designs):
    a = _simulated(table1, {"nominal": designs["nominal"]}, tmp_path / "a", seed=3)["nominal"]
    b = _simulated(table1, {"robust": designs["robust"]}, tmp_path / "b", seed=4)["robust"]
    c = changes(a, b)
    assert not c.paired and c.n_pairs == 0 and "different random draws" in c.pairing_note
    assert "Mann–Whitney" in c.method and all(r.estimand in ("hodges_lehmann_shift", "std_difference") for r in c.rows)
    with pytest.raises(ValueError, match="cannot pair"):
        changes(a, b, paired=True)


def test_paired_and_unpaired_intervals_on_the_same_runs(tmp_path, table1, designs):
    """On common draws the friction's share of the error cancels run by run: the paired interval of
    the final error's change is narrower than the unpaired one on the same runs."""
    sets = _simulated(table1, designs, tmp_path, seed=5, runs=12)
    p = changes(sets["nominal"], sets["robust"])
    u = changes(sets["nominal"], sets["robust"], paired=False)
    width = {name: {r.measure: r.high - r.low for r in c.rows} for name, c in (("p", p), ("u", u))}
    key = "|final error| of inertia 1 (median)"
    assert width["p"][key] < width["u"][key], width


def test_sets_of_other_sizes_are_named(tmp_path, table1, designs):
    a = _simulated(table1, {"nominal": designs["nominal"]}, tmp_path / "a", seed=3)["nominal"]
    b = _simulated(table1, {"robust": designs["robust"]}, tmp_path / "b", seed=3, runs=6)["robust"]
    c = changes(a, b)
    assert c.paired and c.n_pairs == 6
    assert "8 runs" in c.pairing_note and "6 runs" in c.pairing_note


def test_too_few_runs_get_no_verdict(tmp_path, table1, designs):
    sets = _simulated(table1, designs, tmp_path, seed=3, runs=MIN_RUNS - 1)
    c = changes(sets["nominal"], sets["robust"])
    assert {r.verdict for r in c.rows} == {"too few runs"}


def test_a_set_against_itself_shows_no_change(tmp_path, table1, designs):
    a = _simulated(table1, {"nominal": designs["nominal"]}, tmp_path, seed=3)["nominal"]
    c = changes(a, load(a.path))
    location = [r for r in c.rows if r.estimand != "std_difference"]
    assert all(r.change == 0 and r.low == 0 and r.high == 0 for r in location)
    assert {r.verdict for r in location} == {"no clear change"}
    spread = next(r for r in c.rows if r.estimand == "std_difference")  # 8 runs: no interval is calibrated
    assert spread.change == 0 and math.isnan(spread.low) and spread.verdict == "too few runs"
    assert "no interval; a spread's needs 20 paired runs" in c.to_markdown()


def test_analyze_shows_the_paired_table_and_refuses_a_set_being_written(tmp_path, table1, designs, cli):
    sets = _simulated(table1, designs, tmp_path, seed=3)
    r = cli("analyze", sets["nominal"].path, sets["robust"].path, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    ch = out["changes"][0]
    assert ch["paired"] and ch["pairs"] == 8 and len(ch["measures"]) == 5
    location = [m for m in ch["measures"] if m["estimand"] == "median_paired_difference"]
    assert len(location) == 4 and all(isinstance(v, float) for m in location for v in m["ci95"])
    spread = next(m for m in ch["measures"] if m["estimand"] == "std_difference")
    assert spread["ci95"] == [None, None] and spread["verdict"] == "too few runs"  # 8 runs: none calibrated
    assert all(m["verdict"] in ("better", "worse") or m["holm"] == "–" for m in ch["measures"])
    assert ch["family"]["adjustment"] == "holm" and ch["family"]["measures"] == 5
    assert all(isinstance(row["nominal"], list) for row in out["table"] if row["quantity"].endswith("range"))
    text = cli("analyze", sets["nominal"].path, sets["robust"].path).stdout
    assert "95 % interval" in text and "paired" in text and "median of paired differences B − A" in text
    assert "Holm's adjustment" in text
    with writer_lock(sets["robust"].path):
        assert being_written(sets["robust"].path) is not None
        r = cli("analyze", sets["nominal"].path, sets["robust"].path)
        assert r.returncode == 2 and "still being written" in r.stderr and str(sets["robust"].path) in r.stderr
        assert cli("analyze", sets["nominal"].path, sets["robust"].path, "--while-recording").returncode == 0
    assert being_written(sets["robust"].path) is None
    un = json.loads(cli("analyze", sets["nominal"].path, sets["robust"].path, "--json", "--unpaired").stdout)
    assert not un["changes"][0]["paired"]


def test_paired_interval_covers_a_known_shift():
    """The paired machinery on numbers with a known answer: B = A - 1 exactly gives -1 with a zero-width
    interval; noise around a shift of -1 gives an interval that holds -1."""
    from twomass.analysis.paired import paired_change

    rng = np.random.default_rng(0)
    x = rng.normal(5.0, 1.0, 30)
    exact = paired_change("v", "rad", x, x - 1.0)
    assert exact.change == pytest.approx(-1.0) and exact.low == pytest.approx(-1.0) and exact.high == pytest.approx(-1.0)
    c = paired_change("v", "rad", x, x - 1.0 + rng.normal(0, 0.2, x.size))
    assert c.low < -1.0 < c.high and c.verdict == "better" and c.estimand == "median_paired_difference"


def test_both_sets_torques_come_from_one_stiffness(tmp_path, table1, designs):
    """Sets recorded for different model plants (a loop's rounds): the spring torque of both is
    k (theta1 - theta2) with one k, A's unless given, never each set's own model's."""
    import numpy as np

    from twomass.analysis.paired import run_measures

    soft = table1.replace(k=0.85 * table1.k)
    d = designs["nominal"]
    a = virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=6, seed=3, out=tmp_path / "a")
    b = virtual_experiments(soft, d.u, d.T, theta_f=1.0, runs=6, seed=3, out=tmp_path / "b")
    peak = {r.measure: r for r in changes(a, b).rows}["peak spring torque (median)"]
    with_a = np.median([m["peak_spring"] for m in run_measures(b, k=table1.k).values()])
    with_own = np.median([m["peak_spring"] for m in run_measures(b).values()])
    assert peak.b == pytest.approx(with_a) and peak.b != pytest.approx(with_own)
    given = {r.measure: r for r in changes(a, b, k=soft.k).rows}["peak spring torque (median)"]
    assert given.b == pytest.approx(with_own)
