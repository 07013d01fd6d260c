"""Plant error in virtual experiments: the true stiffness and inertias differ from the design model."""

import dataclasses

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.plant.experiments import Variation, true_plant, virtual_experiments, virtual_run
from twomass.plant.simulate import Friction, simulate


@pytest.fixture(scope="module")
def design(table1):
    return min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)


def test_an_offset_is_the_same_plant_in_every_run(table1, design):
    v = dataclasses.replace(Variation.none(), k_offset=-0.1, J2_offset=0.05)
    assert true_plant(table1, v) == table1.replace(k=0.9 * table1.k, J2=1.05 * table1.J2)
    traj, drawn = virtual_run(table1, design.u, design.T, v, np.random.default_rng(0))
    ref = simulate(
        true_plant(table1, v),
        design.u,
        design.T,
        t_end=design.tf + v.settle,
        friction=Friction(table1.fc, table1.fs, 0.0, drawn["phase"]),
    )
    assert np.array_equal(traj.x[-1], ref.x[-1])  # exactly the offset plant's simulation
    assert drawn["k"] == pytest.approx(0.9 * table1.k)
    nominal, _ = virtual_run(table1, design.u, design.T, Variation.none(), np.random.default_rng(0))

    def residual(tr):  # peak-to-peak spring deflection after the move, rad
        smp = tr.resample(1e-3)
        after = smp.t >= design.tf
        return np.ptp(smp.x[after, 0] - smp.x[after, 1])

    assert residual(nominal) < 1e-6 < 1e-3 < residual(traj)  # a 10 % softer spring: it vibrates


def test_without_plant_error_a_set_draws_what_it_drew_before(table1, design, tmp_path):
    """Plant scatter is drawn after the friction: with none, the friction draws are unchanged."""
    a = virtual_experiments(table1, design.u, design.T, theta_f=1.0, runs=3, seed=5, out=tmp_path / "a")
    b = virtual_experiments(
        table1,
        design.u,
        design.T,
        theta_f=1.0,
        runs=3,
        seed=5,
        out=tmp_path / "b",
        variation=Variation(k_spread=0.05),
    )
    for ra, rb in zip(a.runs, b.runs, strict=True):
        assert ra.meta["friction"]["fc"] == rb.meta["friction"]["fc"]  # same friction draws
        assert "k" not in ra.meta["friction"] and rb.meta["friction"]["k"] != table1.k
    ks = [r.meta["friction"]["k"] for r in b.runs]
    assert len(set(ks)) == 3 and all(abs(k / table1.k - 1) < 0.3 for k in ks)  # scattered per run


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"k_offset": -0.95}, "k_offset must be a relative error in (-0.9, 10]"),
        ({"J1_spread": 0.5}, "J1_spread must be a relative deviation in [0, 0.3]"),
        ({"J2_offset": float("nan")}, "J2_offset"),
    ],
)
def test_bad_plant_errors_are_refused(kw, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace("[", r"\[").replace("]", r"\]")):
        Variation(**kw)


def test_the_virtual_rig_runs_the_true_plant(table1):
    from twomass.rig.virtual_rig import VirtualRig

    rig = VirtualRig(table1, variation=Variation(k_offset=-0.1, k_spread=0.02), seed=1)
    try:
        assert rig.plant.k != table1.k
        first = rig.plant
        rig._home("")  # each run (homing) draws its own plant around the offset
        assert rig.plant != first and abs(rig.plant.k / (0.9 * table1.k) - 1) < 0.1
    finally:
        rig.stop()


@pytest.mark.slow
def test_cli_plant_error_options(cli, tmp_path):
    assert cli("design", "--T", "0.005", "--out", tmp_path / "n.csv").returncode == 0
    r = cli("simulate", "--profile", tmp_path / "n.csv", "--runs", "2", "--plant-error", "k=-0.1", "--json")
    assert r.returncode == 0, r.stderr
    for args, words in (
        (("--runs", "2", "--plant-error", "k=-0.1,k=0.1"), "is repeated"),
        (("--runs", "2", "--plant-error", "c=0.1"), "P one of k, J1, J2"),
        (("--runs", "2", "--plant-spread", "k=0.5"), "k_spread must be"),
        (("--plant-error", "k=-0.1"), "go with --runs"),
    ):
        r = cli("simulate", "--profile", tmp_path / "n.csv", *args)
        assert r.returncode == 2 and words in r.stderr, r.stderr


def test_the_paper_rig_is_the_searched_deviation_and_rig_sim_serves_it():
    """Variation.paper(): the spring 10 % softer, 5 % friction scatter (scripts/search_paper_rig.py);
    rig-sim --paper-rig serves it and refuses a second setting of the same thing."""
    import subprocess
    import sys

    from twomass.plant.experiments import Variation

    v = Variation.paper()
    assert (v.k_offset, v.fc_spread, v.fs_spread, v.warp) == (-0.1, 0.05, 0.05, 0.05)

    def sim(*args):
        return subprocess.run(
            [sys.executable, "-m", "twomass.cli", "rig-sim", *args, "--duration", "0.3"],
            capture_output=True, text=True, timeout=60,
        )

    served = sim("--paper-rig").stdout.splitlines()[1]
    assert "plant error: k -10 %" in served and "fc ±5 %" in served
    for other in (("--no-variation",), ("--plant-error", "k=-0.2")):
        r = sim("--paper-rig", *other)
        assert r.returncode == 2 and "--paper-rig" in r.stderr
