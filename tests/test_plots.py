"""One plotting contract: every plot function takes ax=, returns a Plot with figure, axes, lines."""

import inspect

import matplotlib.pyplot as plt
import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.analysis import plots
from twomass.analysis.figure_check import check_figure
from twomass.analysis.paired import changes
from twomass.analysis.robustness import friction_curve, robustness_curve
from twomass.analysis.stats import box_over_time, per_run, spring_torque_envelope
from twomass.plant.experiments import virtual_experiments
from twomass.plant.simulate import simulate
from twomass.scale.sweep import sweep

pytestmark = [pytest.mark.slow]  # subprocesses of the CLI, or many LPs: not in `make test-fast`


@pytest.fixture(scope="module")
def things(table1, tmp_path_factory):
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    rs = virtual_experiments(
        table1, d.u, 5e-3, theta_f=1.0, runs=3, seed=1, out=tmp_path_factory.mktemp("r") / "set"
    )
    return d, rs


def _classic_exact():
    from twomass.design.exact import refine
    from twomass.plant.model import Parameters

    classic = Parameters(J1=1.0, J2=1.0, k=1.0, fc=0.0, fs=0.0)
    problem = DesignProblem(classic, theta_f=1.0, umax=1.0, umin=-1.0, velocity_constraint=False)
    return refine(min_time(problem, T=0.05), certify=False)


def _loop_result(rs):
    """Two rounds made of one run set (a loop's plot needs rounds, not a rig)."""
    from twomass.identification.loop import LoopResult, Round, round_metrics
    from twomass.identification.runfit import learn

    learned = learn([rs])
    metrics = round_metrics(rs, 1.0, learned.params.k)
    rounds = [Round(i, "nominal", rs.tf, rs.path, rs.path, rs.path, learned, metrics) for i in (1, 2)]
    return LoopResult(rounds, theta_f=1.0)


def _chain():
    """A three-disk chain's exact response and a virtual chain set of it (for the chain figures)."""
    import tempfile
    from pathlib import Path

    from twomass.plant.chain import Chain
    from twomass.plant.chain_experiments import chain_experiments
    from twomass.plant.chain_simulate import simulate_chain

    chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=(0.02, 0.0, 0.006), fs=(0.03, 0.0, 0.01))
    u = np.r_[np.full(30, 0.2), np.zeros(20), np.full(10, 0.05)]
    out = Path(tempfile.mkdtemp(prefix="twomass-plots-")) / "chain"
    return simulate_chain(chain, u, 5e-3, t_end=0.5), chain_experiments(chain, u, 5e-3, theta_f=0.5, runs=3, seed=0,
                                                                           out=out)


def _residual_map(run):
    """A 3 × 3 residual map of two profiles on the plot chain (18 short exact simulations)."""
    from twomass.analysis.chain_robustness import residual_map

    profiles = {"pulses": (run.u, run.T), "half": (0.5 * run.u, run.T)}
    return residual_map(run.chain, profiles, 0.5, errors=(-0.1, 0.0, 0.1))


def _chain_design():
    """The three-disk example's nominal design at a coarse step (a few LPs)."""
    from twomass.design.chain import ChainProblem, min_time_chain
    from twomass.plant.chain import Chain

    chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03)
    return min_time_chain(ChainProblem(chain, 1.0, 0.5), 10e-3)


def _cases(table1, d, rs):
    exact = _classic_exact()
    loop = _loop_result(rs)
    chain_run, chain_set = _chain()
    return {
        "plot_chain_trajectory": (lambda ax: plots.plot_chain_trajectory(chain_run, theta_f=0.5, ax=ax), 3),
        "plot_chain_errors": (lambda ax: plots.plot_chain_errors([chain_set], 0.5, ax=ax), 3),
        "plot_chain_extremes": (lambda ax: plots.plot_chain_extremes(chain_set, 0.5, ax=ax), 3),
        "plot_chain_springs": (lambda ax: plots.plot_chain_springs(chain_set, ax=ax), 2),
        "plot_chain_residual_map": (lambda ax: plots.plot_chain_residual_map(_residual_map(chain_run), ax=ax), 2),
        "plot_chain_design": (lambda ax: plots.plot_chain_design(_chain_design(), ax=ax), 3),
        "plot_learned": (lambda ax: plots.plot_learned(loop.rounds[0].learned, truth=table1, ax=ax), 1),
        "plot_loop": (lambda ax: plots.plot_loop(loop, truth=table1, ax=ax), 3),
        "plot_exact": (lambda ax: plots.plot_exact(exact, ax=ax), 1),
        "plot_design": (lambda ax: plots.plot_design(d, ax=ax), 3),
        "plot_trajectory": (lambda ax: plots.plot_trajectory(simulate(table1, d.u, d.T), ax=ax), 3),
        "plot_profiles": (lambda ax: plots.plot_profiles({"n": (d.u, d.T)}, ax=ax), 1),
        "plot_extremes": (lambda ax: plots.plot_extremes(rs, ax=ax), 2),
        "plot_box_evolution": (lambda ax: plots.plot_box_evolution(box_over_time(rs, "theta1"), ax=ax), 1),
        "plot_spring_torque": (lambda ax: plots.plot_spring_torque(spring_torque_envelope(rs), ax=ax), 1),
        "plot_robustness_curve": (
            lambda ax: plots.plot_robustness_curve(
                robustness_curve(table1, {"n": (d.u, d.T)}, errors=[0, 0.1]), ax=ax
            ),
            1,
        ),
        "plot_friction_curve": (
            lambda ax: plots.plot_friction_curve(
                friction_curve(table1, {"n": (d.u, d.T)}, errors=[0, 0.1], theta_f=1.0), ax=ax
            ),
            1,
        ),
        "plot_reversal": (lambda ax: plots.plot_reversal(_reversal(table1), table1, ax=ax), 2),
        "plot_omega1": (
            lambda ax: plots.plot_omega1(table1, {"n": (d.u, d.T)}, ax=ax, floor=1e-3, landing=0.5),
            1,
        ),
        "plot_spread": (lambda ax: plots.plot_spread({"n": per_run(rs)}, ax=ax), 1),
        "plot_run": (lambda ax: plots.plot_run(rs, 0, ax=ax), 3),
        "plot_runs": (lambda ax: plots.plot_runs(rs, ax=ax), 2),
        "plot_changes": (lambda ax: plots.plot_changes(changes(rs, rs), ax=ax), 1),
        "plot_search_history": (lambda ax: plots.plot_search_history(d, ax=ax), 1),
        "plot_experiments": (lambda ax: plots.plot_experiments(_records(rs), ax=ax), 2),
        "plot_loop_gain": (lambda ax: plots.plot_loop_gain(*_law(table1), ax=ax), 2),
        "plot_predicted_measured": (
            lambda ax: plots.plot_predicted_measured(_monte_carlo(table1, d), {"n": [0.1, -0.2, 0.3]}, ax=ax), 1
        ),
        "plot_sweep": (
            lambda ax: plots.plot_sweep(
                sweep({"theta_f": [0.5, 1.0]}, params=table1, base={"T": 1e-2, "umax": 3.8e-3}, serial=True),
                ax=ax,
            ),
            1,
        ),
    }


def _records(rs):
    """Two identification records made of runs (their readings are what the figure draws)."""
    from twomass.rig.procedures import Record

    return [Record(f"run {r.index}", r.t, r.t, r.u, r.theta1, r.theta2) for r in rs.runs[:2]]


def _law(table1):
    from twomass.design.feedback import assess, design_law

    law = design_law(table1, 5e-3, 3.8e-3)
    return law, assess(law)


def _monte_carlo(table1, d):
    from twomass.scale.sweep import monte_carlo

    return monte_carlo({"n": (d.u, d.T)}, table1, {"fc": 0.05}, theta_f=1.0, plants=8, serial=True)


def _reversal(table1):
    from twomass.design.reversal import min_time_reversal

    return min_time_reversal(
        DesignProblem(table1, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, intersample_step=0.025), 0.05
    )


def test_every_plot_function_keeps_the_contract(table1, things, tmp_path):
    d, rs = things
    cases = _cases(table1, d, rs)
    public = {n for n in plots.__all__ if n.startswith("plot_")}
    assert public - set(cases) == {"plot_monte_carlo"}  # drawn in test_monte_carlo_plot below
    for name, (draw, panels) in cases.items():
        assert "ax" in inspect.signature(getattr(plots, name)).parameters, name
        p = draw(None)
        assert isinstance(p, plots.Plot) and len(p.axes) == panels and p.lines, name
        assert [str(x) for x in check_figure(p.figure)] == [], name
        assert all(a.figure is p.figure for a in p.axes), name
        p.savefig(tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
        # drawn into given axes, nothing new created
        fig, axes = plt.subplots(panels, 1, squeeze=False)
        q = draw(axes[:, 0] if panels > 1 else axes[0, 0])
        assert q.figure is fig, name
        plt.close("all")


def test_monte_carlo_plot(table1, things):
    from twomass.scale.sweep import monte_carlo

    d, _ = things
    mc = monte_carlo({"n": (d.u, d.T)}, table1, {"fc": 0.05}, theta_f=1.0, plants=4, serial=True)
    p = mc.plot()
    assert isinstance(p, plots.Plot) and p.lines and np.atleast_1d(p.axes).size == 1
    assert check_figure(p.figure) == []


def test_a_design_figure_names_the_design_kind(table1):
    """The title and the torque's legend say what the design is (Design.kind): a friction-band
    design says its band, not only "nominal" (they were built apart from Design.kind before)."""
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, friction_range=0.1), T=5e-3)
    art = plots.plot_design(d)
    try:
        title = art.axes[0].get_title()
        assert title.startswith(d.kind + ":") and "friction band ±0.1" in title
        assert art.lines[0].get_label() == d.kind
    finally:
        plt.close(art.figure)


def test_one_colour_per_design_kind_whatever_the_order(table1, things):
    """A design keeps its colour from figure to figure, in whatever order the designs come."""
    from matplotlib.colors import to_hex

    d, _ = things
    first = plots.plot_profiles({"nominal": (d.u, d.T), "robust k": (d.u, d.T)})
    second = plots.plot_omega1(table1, {"robust k": (d.u, d.T), "nominal": (d.u, d.T)})
    try:
        for p in (first, second):
            shown = {line.get_label(): to_hex(line.get_color()) for line in p.lines}
            assert shown["nominal"] == to_hex(plots.design_colour("nominal"))
            assert shown["robust k"] == to_hex(plots.design_colour("robust")) != shown["nominal"]
    finally:
        plt.close("all")
