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
    # the parts add up to what was measured: friction, the rest and their interaction (issue 49)
    assert b.friction**2 + b.model**2 + b.interaction == pytest.approx(b.total**2, rel=1e-9)
    assert b.friction_share + b.model_share + b.interaction_share == pytest.approx(1.0, rel=1e-9)
    assert "their interaction" in b.statement() and "add up to 100 %" in b.statement()


def test_a_friction_share_above_one_is_shown_with_its_cancelling_interaction():
    """Friction alone gives more variance than was measured (the rest cancels part of it): the
    statement shows the share above 100 % and a negative interaction, never a capped 100 %."""
    from twomass.analysis.budget import ErrorBudget

    b = ErrorBudget("s", 25, total=1.0, friction=1.2, model=0.5, interaction=1.0 - 1.44 - 0.25)
    assert b.friction_share == pytest.approx(1.44) and b.interaction_share == pytest.approx(-0.69)
    text = b.statement()
    assert "friction alone 144 %" in text and "interaction -69 %" in text and "144 % of the measured" in text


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


def test_a_set_played_with_a_law_is_replayed_with_it(tmp_path, table1):
    """Runs of profile plus law on the design plant: the budget replays each draw with the same law
    (from the set's record), gets each final error again within two encoder counts, and does not
    tell the reader that feedback would narrow the spread. Replayed open loop, the friction alone
    would claim a spread over fifty times what the runs show (73 times here)."""
    import math

    from twomass.analysis.budget import ErrorBudget, friction_alone
    from twomass.design.closed_loop import closed_loop_experiments
    from twomass.design.feedback import design_law

    nominal = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    law = design_law(table1, 5e-3, 3.8e-3)
    rs = closed_loop_experiments(law, table1, nominal.u, theta_f=1.0, runs=6, seed=4, out=tmp_path / "fb")
    b = error_budget(rs)
    assert isinstance(b, ErrorBudget) and b.closed_loop and b.runs == 6
    count = 100 * 2 * math.pi / 8192  # one encoder count, % of theta_f = 1 rad
    assert b.model < 2 * count, b
    assert "what the law leaves" in b.statement() or "model error" in b.statement()
    assert "feedback can" not in b.statement()
    for r in rs.complete_runs:  # run by run, not only the spread
        again = friction_alone(rs, r.meta["friction"], float(r.t[-1]), 1.0)
        assert abs(again - float(r.theta1[-1])) <= 2 * 2 * math.pi / 8192
    open_loop = rs.meta.pop("feedback")  # what the budget said before: the profile alone
    naive = error_budget(rs)
    rs.meta["feedback"] = open_loop
    assert not naive.closed_loop and naive.friction > 50 * b.total
