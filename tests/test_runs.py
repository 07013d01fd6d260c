import json

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.analysis.stats import per_run
from twomass.plant.experiments import Variation, virtual_experiments
from twomass.storage.runs import RunSetError, RunWriter, create_runset, load


@pytest.fixture(scope="module")
def profiles(table1):
    return {
        "nominal": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3),
        "robust": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3),
    }


@pytest.fixture(scope="module")
def profiles_1ms(table1):
    return {
        "nominal": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=1e-3),
        "robust": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=1e-3),
    }


def test_virtual_runs_are_reproducible_and_on_disk(tmp_path, table1, profiles):
    d = profiles["nominal"]
    a = virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=4, seed=7, out=tmp_path / "a")
    b = virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=4, seed=7, out=tmp_path / "b")
    c = virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=4, seed=8, out=tmp_path / "c")
    assert len(a) == 4 and all(r.complete for r in a.runs)
    for ra, rb in zip(a.runs, b.runs, strict=True):
        assert ra.data.equals(rb.data)
    assert not a.runs[0].data.equals(c.runs[0].data)
    files = sorted(p.name for p in (tmp_path / "a").iterdir() if not p.name.startswith("."))
    assert files[:3] == ["profile.csv", "run_000.csv", "run_000.json"] and "runset.json" in files
    meta = json.loads((tmp_path / "a" / "runset.json").read_text())
    assert meta["source"] == "virtual" and meta["profile"]["samples"] == d.N


def test_quantisation_to_encoder_counts(tmp_path, table1, profiles):
    d = profiles["nominal"]
    rs = virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=1, seed=1, out=tmp_path / "q")
    counts = rs.runs[0].theta1 / (2 * np.pi / 8192)
    assert np.allclose(counts, np.round(counts), atol=1e-6)


def test_no_variation_reproduces_the_design(tmp_path, table1, profiles):
    d = profiles["nominal"]
    rs = virtual_experiments(
        table1, d.u, d.T, theta_f=1.0, runs=2, variation=Variation.none(), out=tmp_path / "n"
    )
    m = per_run(rs)
    assert abs(m[0]["error1"]) < 2e-3 and m[0] == {**m[1], "index": 0}


def test_robust_design_has_less_residual_vibration(tmp_path, table1, profiles_1ms):
    """The paper's claim, on 25 virtual runs with friction scatter (1 ms designs played
    at 1 ms; with 5 ms designs the friction scatter dominates and the two are alike)."""
    vib = {}
    for name, d in profiles_1ms.items():
        rs = virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=25, seed=3, out=tmp_path / name)
        vib[name] = np.median([r["spring_p2p"] for r in per_run(rs)])
    assert vib["robust"] < 0.7 * vib["nominal"]


def test_jitter_and_saturation(tmp_path, table1, profiles):
    d = profiles["robust"]
    rs = virtual_experiments(
        table1,
        d.u,
        d.T,
        theta_f=1.0,
        runs=2,
        seed=2,
        out=tmp_path / "j",
        variation=Variation(jitter=0.05, saturation=3.0e-3),
    )
    assert rs.runs[0].u.max() <= 3.0e-3 + 1e-15
    assert not rs.runs[0].data.equals(rs.runs[1].data)


def test_bad_variation():
    with pytest.raises(ValueError, match="fc_spread must be a non-negative"):
        Variation(fc_spread=-1)
    with pytest.raises(ValueError, match="warp must be below 1"):
        Variation(warp=1.5)


def _small_set(tmp_path):
    path = create_runset(
        tmp_path / "s", source="rig", profile_t=[0, 0.005], profile_u=[1e-3, 0], T=5e-3, params={"k": 0.01}
    )
    with RunWriter(path, 0) as w:
        w.extend([[0, 0, 0, 1e-3], [0.005, 0.01, 0.0, 0.0]])
        w.finish()
    return path


def test_aborted_run_is_kept_and_marked(tmp_path):
    path = _small_set(tmp_path)
    with pytest.raises(RuntimeError), RunWriter(path, 1) as w:
        w.append([0, 0, 0, 1e-3])
        raise RuntimeError("serial fault")
    rs = load(path)
    run = rs.runs[1]
    assert not run.complete and "serial fault" in run.meta["reason"] and len(run.data) == 1
    with pytest.raises(RunSetError, match="incomplete"):
        load(path, allow_incomplete=False)


@pytest.mark.parametrize(
    "damage, words",
    [
        (
            lambda p: (p / "run_000.csv").write_text("t,theta1,theta2,u\n0,0,0,0.001\n0.005,0.0"),
            "empty value|rows",
        ),
        (lambda p: (p / "run_000.csv").write_text("t,theta1\n0,0\n"), "missing column"),
        (lambda p: (p / "run_000.json").write_text("{not json"), "not valid JSON"),
        (lambda p: (p / "runset.json").unlink(), "runset.json: missing"),
        (lambda p: (p / "profile.csv").write_text("t,u\n0,1\n"), "sha256"),
        (
            lambda p: (p / "run_000.csv").write_text("t,theta1,theta2,u\n0,0,0,0.001\n0.005,0.02,0,0\n"),
            "sha256",
        ),
        (
            lambda p: (p / "run_000.csv").write_text("t,theta1,theta2,u\n0,0,0,x\n0.005,0,0,0\n"),
            "not numeric",
        ),
    ],
)
def test_corrupt_files_give_clear_errors(tmp_path, damage, words):
    path = _small_set(tmp_path)
    damage(path)
    with pytest.raises(RunSetError, match=words):
        load(path)


def test_empty_aborted_run_loads(tmp_path):
    path = _small_set(tmp_path)
    w = RunWriter(path, 1)
    w.abort("SIGTERM before the first sample")
    run = load(path).runs[1]
    assert len(run.data) == 0 and not run.complete


def test_refuses_to_mix_profiles(tmp_path):
    path = _small_set(tmp_path)
    with pytest.raises(RunSetError, match="another profile"):
        create_runset(path, source="rig", profile_t=[0], profile_u=[2e-3], T=5e-3, params={})
