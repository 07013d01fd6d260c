"""The final error's spread split into the drawn friction's share and what model error adds."""

import pytest

from twomass import DesignProblem, min_time
from twomass.analysis.budget import error_budget
from twomass.plant.experiments import Variation, virtual_experiments


@pytest.fixture(scope="module")
def robust(table1):
    return min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3)


def test_on_the_model_itself_the_friction_is_the_whole_spread(tmp_path, table1, robust):
    """Runs on the design plant: replaying each run's draw on the model gives its final error
    again (up to one encoder count), and the budget says no open-loop profile narrows it."""
    rs = virtual_experiments(table1, robust.u, robust.T, theta_f=1.0, runs=8, seed=2, out=tmp_path / "r")
    b = error_budget(rs)
    assert b.runs == 8 and b.total > 1.0  # % of theta_f: 10 % friction scatter moves the end
    assert b.model < 0.1 and b.friction == pytest.approx(b.total, rel=0.02)
    assert "no open-loop profile of this duration can narrow it" in b.statement()


def test_a_wrong_model_adds_its_share(tmp_path, table1, robust):
    """The true spring 10 % softer and varying by 5 % from run to run: the model's part is no
    longer nothing, and the budget names it."""
    v = Variation(k_offset=-0.1, k_spread=0.05)
    rs = virtual_experiments(table1, robust.u, robust.T, theta_f=1.0, runs=8, seed=2, out=tmp_path / "r", variation=v)
    b = error_budget(rs)
    assert b.model > 0.5, b
    assert b.to_json()["model_std_pct"] == b.model


def test_runs_without_draws_have_no_budget(tmp_path, table1, robust):
    import json

    rs = virtual_experiments(table1, robust.u, robust.T, theta_f=1.0, runs=3, seed=2, out=tmp_path / "r")
    for r in rs.runs:  # as a real rig records them: no friction draw
        path = tmp_path / "r" / f"run_{r.index:03d}.json"
        meta = json.loads(path.read_text())
        meta.pop("friction")
        path.write_text(json.dumps(meta))
    from twomass.storage.runs import load

    assert error_budget(load(tmp_path / "r")) is None
