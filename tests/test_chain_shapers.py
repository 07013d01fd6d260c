"""Input shapers for a chain (twomass.design.chain_shapers): one per mode, convolved, checked exactly.

The modal check is written here from the equations (mass and stiffness matrices, an exact ZOH, the
mass-normalised modes of ``K φ = ω² M φ``), not from the tool's matrices.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import eigh, expm

from twomass import DesignProblem, Parameters
from twomass.design.chain_shapers import chain_shaped_move, mode_shapers
from twomass.design.shapers import (
    Shaper,
    convolve,
    residual_factor,
    rigid_body_times,
    sampled,
    shaped_move,
    shaper,
)
from twomass.plant.chain import Chain, read_chain
from twomass.plant.model import natural_frequencies

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"
THREE = EXAMPLES / "three_disk.toml"
FOUR = EXAMPLES / "four_disk.toml"


def _modal_amplitudes(J, k, net, T) -> np.ndarray:
    """Each vibration mode's amplitude after the net torque ``net`` (N·m per sample of ``T`` s) on
    disk 1 of the frictionless linear chain: ``hypot(q, q̇/ω)`` of its mass-normalised coordinate."""
    n = len(J)
    K = np.zeros((n, n))
    for i, ki in enumerate(k):
        K[i : i + 2, i : i + 2] += ki * np.array([[1.0, -1.0], [-1.0, 1.0]])
    M = np.diag(J)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), np.zeros((n, n))]])
    B = np.zeros(2 * n)
    B[n] = 1.0 / J[0]
    E = expm(np.block([[A, B[:, None]], [np.zeros((1, 2 * n + 1))]]) * T)
    x = np.zeros(2 * n)
    for v in net:
        x = E[: 2 * n, : 2 * n] @ x + E[: 2 * n, -1] * v
    w2, phi = eigh(K, M)
    q, qd = phi.T @ M @ x[:n], phi.T @ M @ x[n:]
    return np.hypot(q[1:], qd[1:] / np.sqrt(w2[1:]))


def _unshaped(chain, theta_f, umax, T) -> np.ndarray:
    fc = sum(chain.fc)
    t_acc, t_dec = rigid_body_times(sum(chain.J), fc, umax, 0.0, theta_f)
    return sampled(fc, umax, 0.0, Shaper("none", (0.0,), (1.0,)), t_acc, t_dec, T)


def test_convolving_two_zv_shapers_gives_the_four_impulse_closed_form():
    w1, w2 = 30.0, 70.0
    sh = convolve(shaper("zv", w1), shaper("zv", w2))
    h1, h2 = math.pi / w1, math.pi / w2
    assert sh.times == pytest.approx((0.0, h2, h1, h1 + h2))
    assert sh.amplitudes == pytest.approx((0.25,) * 4)
    assert sh.duration == pytest.approx(h1 + h2)
    assert residual_factor(sh, w1) < 1e-12 and residual_factor(sh, w2) < 1e-12
    assert convolve(shaper("zvd", w1)) == shaper("zvd", w1)
    # coincident impulses merge: ZV twice on one mode is ZVD
    twice = convolve(shaper("zv", w1), shaper("zv", w1))
    assert twice.times == pytest.approx(shaper("zvd", w1).times)
    assert twice.amplitudes == pytest.approx(shaper("zvd", w1).amplitudes)


def test_the_chains_modes_are_its_natural_frequencies_and_the_damped_two_mass_closed_form():
    chain, _, _ = read_chain(THREE)
    omega, zeta = chain.modes()
    assert omega == pytest.approx(chain.natural_frequencies(), rel=1e-12) and not zeta.any()
    J1, J2, k, c = 3.1e-4, 1.6e-4, 0.035, 4e-5  # not Table I
    two = Chain(J=(J1, J2), k=(k,), c=(c,), fc=1.2e-3, fs=2e-3)
    w = math.sqrt(k * (1 / J1 + 1 / J2))
    (omega,), (zeta,) = two.modes()
    assert omega == pytest.approx(w, rel=1e-12)
    assert zeta == pytest.approx(c * (1 / J1 + 1 / J2) / (2 * w), rel=1e-10)


@pytest.mark.parametrize("name", ["zv", "zvd"])
def test_a_shaper_per_mode_damps_every_mode_and_one_mode_is_not_enough(name):
    """Three disks: shaping both modes leaves each below 1e-3 of the unshaped move's vibration in the
    linear chain, and the exact stick–slip simulation ends every disk at rest at θf; shaping mode 1
    alone leaves mode 2 as the unshaped move does."""
    chain, design, _ = read_chain(THREE)
    theta_f, umax, T = design["theta_f"], design["umax"], design["T"]
    fc = sum(chain.fc)
    unshaped = _modal_amplitudes(chain.J, chain.k, _unshaped(chain, theta_f, umax, T) - fc, T)
    both = chain_shaped_move(chain, theta_f, umax, T, name)
    first = chain_shaped_move(chain, theta_f, umax, T, name, modes=(1,))
    assert both.mode_numbers == (1, 2) and first.mode_numbers == (1,)
    assert np.all(_modal_amplitudes(chain.J, chain.k, both.u - fc, T) < 1e-3 * unshaped)
    left = _modal_amplitudes(chain.J, chain.k, first.u - fc, T)
    assert left[0] < 1e-3 * unshaped[0] and left[1] > 0.5 * unshaped[1]
    # the exact simulation, friction and all: at rest at θf, disk 1 never stops before tf
    assert both.stops == 0 and not both.measures["reversed"]["disk1"]
    assert max(abs(e) for e in both.measures["final_error"].values()) < 1e-4 * theta_f
    assert both.residual < 1e-3 * theta_f < 0.05 * theta_f < first.residual
    assert min(u for u in both.u) >= 0.0 and max(both.u) <= umax * (1 + 1e-12)


def test_on_two_disks_it_is_the_two_mass_shaper():
    p = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)  # the light plant, not Table I
    two = chain_shaped_move(Chain.from_parameters(p), 2.5, 8e-3, 1e-3, "zvd")
    ref = shaped_move(DesignProblem(p, theta_f=2.5, umax=8e-3), 1e-3, "zvd")
    assert two.omega[0] == pytest.approx(float(natural_frequencies(p)[1]), rel=1e-12)
    np.testing.assert_allclose(two.u, ref.u, rtol=0, atol=1e-15)
    assert two.measures["final_error"]["theta1"] == pytest.approx(ref.final_error, abs=1e-9)
    assert two.stops == ref.stops


def test_ei_on_a_damped_mode_is_used_within_its_tolerance_and_refused_past_it():
    chain, design, _ = read_chain(FOUR)  # damped springs: ζ about 0.001–0.003
    numbers, shapers = mode_shapers(chain, "ei")
    omega, zeta = chain.modes()
    assert numbers == (1, 2, 3) and all(z > 0 for z in zeta)
    assert all(residual_factor(sh, w, z) <= 0.05 for sh, w, z in zip(shapers, omega, zeta, strict=True))
    heavy = Chain(J=chain.J, k=chain.k, c=(0.02, 0.02, 0.02), fc=chain.fc, fs=chain.fs)
    with pytest.raises(ValueError, match=r"mode 1 \(damping ratio .*above its tolerance 5 %"):
        mode_shapers(heavy, "ei")
    numbers, shapers = mode_shapers(heavy, "zvd")  # ZVD places its impulses for the damping
    omega, zeta = heavy.modes()
    assert all(residual_factor(sh, w, z) < 1e-12 for sh, w, z in zip(shapers, omega, zeta, strict=True))


def test_design_shaper_on_a_chain_writes_what_simulate_reads(cli, tmp_path):
    out = tmp_path / "z.csv"
    r = cli("design", "--params", THREE, "--shaper", "zvd", "--out", out, "--plot", tmp_path / "z.png")
    assert r.returncode == 0, r.stderr
    assert "input shaper ZVD on every mode for three_disk (3 disks" in r.stdout
    assert "modes 5.61 Hz (ζ 0), 10.1 Hz (ζ 0)" in r.stdout and "disk 1 never stops" in r.stdout
    assert (tmp_path / "z.png").stat().st_size > 10_000
    record = json.loads(out.with_suffix(".chain.json").read_text())
    assert record["n_disks"] == 3 and record["shaper"] == "zvd" and record["theta_f"] == 1.0
    r = cli("simulate", "--params", THREE, "--profile", out, "--json")
    assert r.returncode == 0, r.stderr
    sim = json.loads(r.stdout)
    assert sim["theta_f_source"].startswith("design record")
    assert max(abs(v) for v in sim["final_error"].values()) < 1e-4
    r = cli("design", "--params", THREE, "--shaper", "zv", "--json")
    data = json.loads(r.stdout)
    assert [m["shaped"] for m in data["modes"]] == [True, True] and len(data["impulse_times"]) == 4


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (["--robust", "k"], "--robust does not combine with --shaper"),
        (["--T", "0.06"], "--shaper zvd: the ZVD shaper of mode 2 (10.1 Hz) has impulses 49.4 ms apart"),
        (["--umax", "0.01"], "--shaper zvd: shaped move: no rigid-body move, umax - fc"),
        (["--T", "1e-6"], "the design needs at least 1.08e+06 samples (the shaped move's 1.081 s over the step)"),
    ],
)
def test_design_shaper_on_a_chain_refuses_in_one_line_and_writes_nothing(cli, tmp_path, extra, said):
    out = tmp_path / "z.csv"
    r = cli("design", "--params", THREE, "--shaper", "zvd", *extra, "--out", out)
    assert r.returncode == 2 and said in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


def test_the_example_states_its_modes():
    """The three-disk example's comment gives its modes; they are the chain's."""
    text = THREE.read_text()
    stated = [float(v) for v in re.search(r"Modes ([\d.]+) and ([\d.]+) Hz", text).groups()]
    omega, _ = read_chain(THREE)[0].modes()
    assert stated == pytest.approx(omega / (2 * math.pi), abs=0.05)


def test_compare_on_a_chain_puts_its_lp_designs_and_shapers_on_one_trade_off(cli, tmp_path):
    """``compare --params CHAIN.toml``: the chain's three LP designs and three shapers, each played
    by the exact simulation on 9 chains per range; the worst residual is the largest of those plays
    (one recomputed here), dominance is as defined, and order 2 buys robustness at ±10 %."""
    from twomass.analysis.chain_robustness import scaled_springs
    from twomass.design.chain import ChainProblem, min_time_chain
    from twomass.plant.chain_simulate import simulate_chain

    r = cli("compare", "--params", THREE, "--T", "0.01", "--json", "--plot", tmp_path / "t.png", timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    designs = {d["name"]: d for d in out["designs"]}
    assert list(designs) == ["nominal", "robust k", "robust k, order 2", "minimax k ±10 %", "ZV", "ZVD", "EI"]
    assert designs["minimax k ±10 %"]["valid"]
    assert (tmp_path / "t.png").stat().st_size > 20_000
    lp = [designs[n] for n in ("nominal", "robust k", "robust k, order 2")]
    assert all(d["valid"] and d["stops"] == 0 for d in lp)
    assert lp[0]["tf"] < lp[1]["tf"] < lp[2]["tf"]
    assert lp[2]["worst_residual"]["0.1"] < 0.5 * lp[1]["worst_residual"]["0.1"] < lp[0]["worst_residual"]["0.1"]
    for r_, dominated in out["dominated"].items():
        for name, by in dominated.items():
            for other in by:
                a, b = designs[name], designs[other]
                assert b["valid"] and b["tf"] <= a["tf"] and b["worst_residual"][r_] <= a["worst_residual"][r_]
    chain, design, _ = read_chain(THREE)
    nominal = min_time_chain(ChainProblem(chain, 1.0, design["umax"]), 0.01)
    assert len(nominal.u) * 0.01 == pytest.approx(designs["nominal"]["tf"])
    plays = []
    for e in np.linspace(-0.1, 0.1, 9):
        tr = simulate_chain(scaled_springs(chain, e), nominal.u, 0.01, t_end=nominal.tf + 3 * 2 * math.pi / chain.modes()[0][0])
        t, x = tr.resample(0.01)
        plays.append(np.ptp(x[t >= nominal.tf - 1e-12, 2]))
    assert max(plays) == pytest.approx(designs["nominal"]["worst_residual"]["0.1"], rel=1e-9)


def test_compare_on_a_chain_refuses_what_it_does_not_build(cli):
    for option, said in ((["--residual-max", "0.01"], "--residual-max is not applied to a chain"),
                         (["--k", "3"], "--k is not applied to a chain")):
        r = cli("compare", "--params", THREE, *option)
        assert r.returncode == 2 and said in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
