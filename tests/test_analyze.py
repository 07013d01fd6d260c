"""`twomass analyze`: one or more run sets, complete runs only unless asked."""

import json
import math

import pytest

from twomass import DesignProblem, min_time
from twomass.plant.experiments import virtual_experiments
from twomass.storage.runs import RunWriter

pytestmark = [pytest.mark.slow]  # subprocesses of the CLI, or many LPs: not in `make test-fast`


@pytest.fixture(scope="module")
def sets(tmp_path_factory, table1):
    root = tmp_path_factory.mktemp("sets")
    out = {}
    for name, robust in (("nominal", ()), ("robust", ("k",)), ("other", ())):
        d = min_time(
            DesignProblem(table1, umax=3.8e-3, robust=robust, theta_f=1.0 if name != "other" else 0.8), T=5e-3
        )
        out[name] = virtual_experiments(table1, d.u, 5e-3, theta_f=1.0, runs=3, seed=1, out=root / name).path
    with RunWriter(out["nominal"], 3, ("t", "theta1", "theta2", "u")) as w:  # an aborted half-run
        w.extend([[0, 0, 0, 3.8e-3], [0.005, 0.5, 0.4, 0.0], [0.01, 0.6, 0.5, 0.0]])
        w.abort("RigError: serial fault")
    return out


def test_two_sets_keep_the_contract_and_leave_out_incomplete_runs(cli, sets):
    r = cli("analyze", sets["nominal"], sets["robust"], "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["nominal"] == str(sets["nominal"]) and out["robust"] == str(sets["robust"])
    assert out["runs"] == [3, 3] and out["table"] and len(out["comparisons"]) == 1
    budget = out["sets"][0].pop("error_budget")  # the runs record their draws: the budget is there
    assert budget["runs"] == 3 and budget["model_std_pct"] >= 0 and "friction" in budget["statement"]
    assert out["sets"][0] == {
        "path": str(sets["nominal"]),
        "runs_total": 4,
        "runs_complete": 3,
        "runs_used": 3,
        "theta_f": 1.0,  # the sets' own (virtual_experiments records it)
        "counts_per_rev": 8192,
        "resolution_rad": pytest.approx(2 * math.pi / 8192),
        "plant_source": None,
        "kind": None,
        "feedback": None,  # an open-loop set
    }
    r = cli("analyze", sets["nominal"], sets["robust"], "--json", "--include-incomplete")
    assert json.loads(r.stdout)["runs"] == [4, 3]
    text = cli("analyze", sets["nominal"], sets["robust"]).stdout
    assert "3/4 runs complete, 3 used" in text and "| quantity |" in text


def test_one_set_and_three_sets(cli, sets, tmp_path):
    one = json.loads(cli("analyze", sets["robust"], "--json").stdout)
    assert "table" not in one and one["summary"]["error1_pct_max"] >= one["summary"]["error1_pct_min"]
    r = cli("analyze", sets["nominal"], sets["robust"], sets["other"], "--json", "--figures", tmp_path / "f")
    three = json.loads(r.stdout)
    assert [c["against_first"] for c in three["comparisons"]] == [str(sets["robust"]), str(sets["other"])]
    assert {p.split("/")[-2] for p in three["figures"]} == {"robust", "other"}


def test_bad_sets_are_refused(cli, sets, tmp_path):
    r = cli("analyze", tmp_path / "none")
    assert r.returncode == 2 and "not a run set directory" in r.stderr


def test_runs_identify_left_out_are_left_out_and_named(cli, sets, tmp_path):
    """``--identified PLANT.toml``: the runs its fit left out (``[identified.left_out]``, labels
    ``SET/run_NNN``) are not analysed, and each is named with the fit's reason."""
    name = sets["nominal"].name
    plant = tmp_path / "plant.toml"
    plant.write_text(
        "J1 = 1.35e-5\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\n"
        "[identified]\nruns = 5\n"
        f'[identified.left_out]\n"{name}/run_001" = "rms residual 40 counts > 3.1"\n"other/run_000" = "did not converge"\n'
    )
    r = cli("analyze", sets["nominal"], "--identified", plant, "--json")
    assert r.returncode == 0, r.stderr
    st = json.loads(r.stdout)["sets"][0]
    assert st["runs_used"] == 2 and st["left_out_by_identify"] == {f"{name}/run_001": "rms residual 40 counts > 3.1"}
    text = cli("analyze", sets["nominal"], "--identified", plant).stdout
    assert f"left out, as identify did: {name}/run_001 (rms residual 40 counts > 3.1)" in text
    bare = tmp_path / "bare.toml"
    bare.write_text("J1 = 1.35e-5\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\n")
    refused = cli("analyze", sets["nominal"], "--identified", bare)
    assert refused.returncode == 2 and "no [identified] table" in refused.stderr
