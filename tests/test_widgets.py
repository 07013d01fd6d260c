import numpy as np
import pytest

from twomass import DesignProblem, Parameters, min_time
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
    assert not ex.robust_order.disabled
    robust_tf = ex.design.tf
    ex.robust_order.value = 2  # the second sensitivities vanish too, and the move is longer
    assert ex.design.problem.robust_order == 2 and ex.design.tf > robust_tf
    ex.robust.value = False  # nominal: no order, the choice greyed out
    assert ex.robust_order.disabled and ex.design.problem.robust_order == 1
    ex.robust.value = True
    ex.objective.value = "fuel"
    assert ex.design.problem.objective == "fuel" and ex.design.feasible
    ex.set("umax", 1.0e-3)  # N·m: below fs
    assert not ex.design.feasible and "cannot break away" in ex.status.value
    assert ex.seconds < 5


def test_the_explorer_draws_what_a_fresh_design_figure_shows(table1):
    """The explorer's image, after updates on its one reused figure and with its title at the fixed
    default height, is pixel for pixel a design figure drawn afresh the ordinary way (automatic
    title placement), for a nominal and a robust design."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    from twomass.analysis.plots import DESIGN_FIGSIZE, design_layout, plot_design

    def pixels(png):
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    ex = DesignExplorer(table1, theta_f=1.0, umax=3.8e-3, T=5e-3)
    for change in (lambda: ex.set("theta_f", 1.5), lambda: setattr(ex.robust, "value", True)):
        change()
        fig = Figure(figsize=DESIGN_FIGSIZE, dpi=72)
        FigureCanvasAgg(fig)
        plot_design(ex.design, ax=design_layout(fig))
        fig.canvas.draw()
        fresh = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        assert np.array_equal(pixels(ex.png), fresh)


@pytest.mark.parametrize(
    "params, theta_f, umax, T",
    [
        (Parameters(J1=2e-4, J2=5e-4, k=0.35, fc=1.2e-3, fs=1.6e-3), 2.0, 6e-3, 1e-2),  # heavier, stiffer
        (Parameters(J1=5e-6, J2=1e-5, k=0.05, fc=2e-4, fs=3e-4), 1.0, 2e-3, 2e-3),  # stiff and light
    ],
)
def test_the_explorer_starts_at_the_users_problem_whatever_its_plant(params, theta_f, umax, T):
    """Plants far from Table I (J1 15x, k 35x): the sliders' ranges are built around the given
    problem, so the first design is exactly the user's (no value clamped to Table I's ranges),
    a move from code is in SI units, and a value outside the range is refused, not clamped."""
    ex = DesignExplorer(params, theta_f=theta_f, umax=umax, T=T, draw=False)
    problem = ex.problem()
    assert problem.params == params and (problem.theta_f, problem.umax, ex.value("T")) == (theta_f, umax, T)
    assert (
        ex.design.feasible
        and ex.design.N == min_time(DesignProblem(params, theta_f=theta_f, umax=umax), T=T).N
    )
    for name, s in ex.sliders.items():
        assert s.min <= s.value <= s.max and s.min < s.max, name
    ex.set("k", 1.2 * params.k)
    assert ex.design.problem.params.k == 1.2 * params.k and ex.design.feasible
    with pytest.raises(ValueError, match="outside the explorer's range"):
        ex.set("J1", 100 * params.J1)
    assert ex.design.problem.params.J1 == params.J1  # nothing moved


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


def test_the_chain_explorer_redesigns_a_chain_on_every_slider_and_draws_it():
    """Three disks (not Table I): the explorer's design is the chain search's for the sliders' values,
    a spring moved alone changes it, the robust choices give the robust searches', and a value
    outside a slider's range is refused, not clamped."""
    from pathlib import Path

    from twomass.analysis.figure_check import check_figure
    from twomass.design.chain import ChainProblem, min_time_chain
    from twomass.lab.widgets import ChainExplorer
    from twomass.plant.chain import Chain, read_chain

    chain, design, _ = read_chain(Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml")
    ex = ChainExplorer(chain, theta_f=1.0, umax=design["umax"], T=10e-3)
    assert list(ex.sliders) == ["theta_f", "umax", "T", "k1", "k2"]
    assert ex.design.N == min_time_chain(ChainProblem(chain, 1.0, design["umax"]), 10e-3).N
    assert ex.png[:4] == b"\x89PNG" and "tf = 0.86 s" in ex.status.value
    assert [str(x) for x in check_figure(ex._figure)] == []
    ex.set("k2", 2.0)
    softer = Chain(J=chain.J, k=(chain.k[0], 2.0), fc=chain.fc, fs=chain.fs)
    assert ex.design.N == min_time_chain(ChainProblem(softer, 1.0, design["umax"]), 10e-3).N
    ex.robust.value = 2
    second = min_time_chain(ChainProblem(softer, 1.0, design["umax"], robust=("k",), robust_order=2), 10e-3)
    assert ex.design.N == second.N and ex.design.problem.robust == ("k1", "k2")
    with pytest.raises(ValueError, match="outside the explorer's range"):
        ex.set("k1", 100.0)
    with pytest.raises(ValueError, match="fs1"):
        ChainExplorer(chain, theta_f=1.0, umax=0.01, T=10e-3, draw=False)


def test_the_chain_explorer_moves_its_lines_to_what_a_fresh_drawing_shows():
    """A slider move redraws by moving the lines' data; the pixels are a fresh explorer's at the
    same values (another kind of design is drawn anew)."""
    import io
    from pathlib import Path

    import numpy as np
    from PIL import Image

    from twomass.lab.widgets import ChainExplorer
    from twomass.plant.chain import Chain, read_chain

    chain, design, _ = read_chain(Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml")
    moved = ChainExplorer(chain, theta_f=1.0, umax=design["umax"], T=10e-3)
    moved.set("theta_f", 1.3)
    moved.set("k2", 2.2)
    softer = Chain(J=chain.J, k=(chain.k[0], 2.2), fc=chain.fc, fs=chain.fs)
    fresh = ChainExplorer(softer, theta_f=1.3, umax=design["umax"], T=10e-3)  # drawn once, anew
    assert fresh.design.N == moved.design.N
    a, b = (np.asarray(Image.open(io.BytesIO(e.png))) for e in (moved, fresh))
    assert a.shape == b.shape and np.array_equal(a, b)
