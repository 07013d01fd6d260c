import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.lab.widgets import DesignExplorer, RunBrowser
from twomass.plant.experiments import virtual_experiments


def test_design_explorer_redesigns_on_slider_change(table1):
    ex = DesignExplorer(table1, theta_f=1.0, umax=3.8e-3, T=5e-3)
    assert ex.design.feasible and ex.design.N == 145
    first = ex.png
    assert first.startswith(b"\x89PNG")
    ex.sliders["theta_f"].value = 2.0  # rad
    assert ex.design.problem.theta_f == pytest.approx(2.0)
    assert ex.design.tf > 0.9 and "tf =" in ex.status.value
    assert ex.png != first  # redrawn
    ex.robust.value = True
    # robust: its k-sensitivity states vanish at tf (the pulse count depends on the LP vertex)
    assert ex.design.problem.robust == ("k",) and np.allclose(ex.design.x[-1, 4:] * table1.k, 0, atol=1e-5)
    ex.objective.value = "fuel"
    assert ex.design.problem.objective == "fuel" and ex.design.feasible
    ex.sliders["umax"].value = 1.0  # mN·m: below fs
    assert not ex.design.feasible and "cannot break away" in ex.status.value
    assert ex.seconds < 5


def test_run_browser(tmp_path, table1):
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    virtual_experiments(table1, d.u, d.T, theta_f=1.0, runs=3, out=tmp_path / "nominal")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "runset.json").write_text("{")
    br = RunBrowser(tmp_path)
    assert br.set_choice.options == ("broken", "nominal")
    assert "cannot load" in br.info.value  # the broken one first, with its reason
    br.set_choice.value = "nominal"
    assert br.run_choice.max == 2 and "complete" in br.info.value
    png = br.png
    br.run_choice.value = 2
    assert br.info.value.startswith("run 2") and br.png != png and br.png.startswith(b"\x89PNG")
