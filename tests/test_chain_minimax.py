"""A chain's design over a range of chains (:mod:`twomass.design.chain_minimax`,
``design --params CHAIN --robust-range``): one torque, every sampled chain's floor, the nominal chain
at rest, the worst final stretch least or within a bound.

Checked: two disks against the two-mass minimax search; the residual recomputed here from the
equations (``expm`` of each sampled chain's matrices, written in the test); the exact stick–slip
simulation of every sampled chain; and against the nominal design on the same chains."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from twomass import DesignProblem
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.design.chain_minimax import chain_range_models, min_time_chain_minimax, parse_chain_range
from twomass.design.minimax import min_time_minimax
from twomass.plant.chain import Chain, read_chain

THREE = Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml"


def _final_state(chain: Chain, u, T: float) -> np.ndarray:
    """The chain's state after ``u`` from rest, written from the equations (not the tool's matrices)."""
    n = chain.n
    K = np.zeros((n, n))
    for i, k in enumerate(chain.k):
        K[i, i] += k
        K[i + 1, i + 1] += k
        K[i, i + 1] -= k
        K[i + 1, i] -= k
    M = np.zeros((2 * n + 1, 2 * n + 1))
    M[:n, n:2 * n] = np.eye(n)
    M[n:2 * n, :n] = -K / np.array(chain.J)[:, None]
    M[n, 2 * n] = 1.0 / chain.J[0]
    E = expm(M * T)
    x = np.zeros(2 * n + 1)
    for uj in u:
        x[2 * n] = uj - chain.fc[0]
        x = E @ x
    return x[:2 * n]


@pytest.fixture(scope="module")
def bounded():
    chain, _, _ = read_chain(THREE)
    return chain, min_time_chain_minimax(ChainProblem(chain, 1.0, 0.5), 5e-3, {"k": 0.2}, bound=1e-3)


def test_two_disks_are_the_two_mass_minimax(table1):
    two = min_time_minimax(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), 5e-3, {"k": 0.3}, bound=5e-3)
    chain = min_time_chain_minimax(ChainProblem(Chain.from_parameters(table1), 1.0, 3.8e-3), 5e-3, {"k": 0.3},
                                   bound=5e-3)
    assert chain.N == two.N and chain.beta <= 5e-3


def test_the_bound_holds_on_every_sampled_chain_by_the_equations(bounded):
    chain, res = bounded
    assert res.feasible and res.beta <= 1e-3 and len(res.models) == 5
    assert any(h["N"] == res.N - 1 and not (h["feasible"] and h["beta"] <= 1e-3) for h in res.history)
    worst = 0.0
    for _, model in chain_range_models(chain, {"k": 0.2})[1:]:
        x = _final_state(model, res.u, 5e-3)
        w1 = float(np.sort(np.abs(np.linalg.eigvals(np.diag(1 / np.array(model.J)) @ _K(model))))[1]) ** 0.5
        worst = max(worst, np.abs(np.diff(x[:3])).max(), np.abs(np.diff(x[3:])).max() / w1)
    assert worst == pytest.approx(res.beta, rel=1e-6)
    x = _final_state(chain, res.u, 5e-3)
    assert np.abs(x - np.r_[np.ones(3), np.zeros(3)]).max() < 1e-9  # the nominal chain at rest at θf
    assert np.all(res.u >= 0) and res.u.max() <= 0.5 and res.u[0] >= chain.fs[0]


def _K(chain):
    n = chain.n
    K = np.zeros((n, n))
    for i, k in enumerate(chain.k):
        K[i:i + 2, i:i + 2] += k * np.array([[1, -1], [-1, 1]])
    return K


def test_by_the_exact_simulation_it_beats_the_nominal_design_on_every_sampled_chain(bounded):
    chain, res = bounded
    exact = res.exact()
    assert all(e["stops"] == 0 for e in exact)
    nominal = min_time_chain(ChainProblem(chain, 1.0, 0.5), 5e-3)
    from twomass.plant.chain_simulate import simulate_chain

    for e, (_, model) in zip(exact, chain_range_models(chain, {"k": 0.2}), strict=True):
        if not any(e["errors"].values()):
            continue
        m = simulate_chain(model, nominal.u, 5e-3, t_end=nominal.tf + 1.0).measures(1.0, nominal.tf)
        assert e["residual"] < 0.5 * m["residual_vibration"]["theta3_p2p"], (e, m["residual_vibration"])


def test_chain_ranges_name_the_chain_s_own_springs_and_disks():
    assert parse_chain_range("k=0.2,J3=0.1", 3) == {"k": 0.2, "J3": 0.1}
    for text, match in (("J4=0.1", "J4=0.1"), ("k=1.2", "must lie in"), ("k2=0.1,k2=0.2", "given twice"),
                        ("k2", "NAME=FRACTION")):
        with pytest.raises(ValueError, match=match):
            parse_chain_range(text, 3)
    chain, _, _ = read_chain(THREE)
    models = chain_range_models(chain, {"k2": 0.2, "J": 0.1}, per_axis=3)
    assert len(models) == 9 and models[0][1] == chain
    errors, model = models[-1]
    assert errors == {"k2": 0.2, "J": 0.1}
    assert model.k == pytest.approx((2.7, 2.6 * 1.2)) and model.J == pytest.approx(tuple(j * 1.1 for j in chain.J))


def test_design_command_over_a_range_for_a_chain(cli, tmp_path):
    out = tmp_path / "mm.csv"
    r = cli("design", "--params", THREE, "--T", "0.005", "--robust-range", "k=0.2", "--residual-bound", "1e-3",
            "--json", "--out", out)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["N"] == 191 and got["beta"] <= 1e-3 and got["exact_stops"] == 0 and got["robust_range"] == {"k": 0.2}
    s = cli("simulate", "--params", THREE, "--profile", out, "--json")
    assert s.returncode == 0 and max(abs(v) for v in json.loads(s.stdout)["final_error"].values()) < 1e-9
    for option, message in ((["--robust-range", "J4=0.2"], "NAME in k, k1, k2, J, J1, J2, J3 (a chain of 3 disks)"),
                            (["--robust-range", "k=0.2", "--robust", "k"], "--robust and --robust-range"),
                            (["--residual-bound", "0.1"], "--residual-bound goes with --robust-range"),
                            (["--robust-range", "k=0.2", "--residual-bound", "-1"], "--residual-bound must be")):
        bad = cli("design", "--params", THREE, "--T", "0.005", *option)
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr, (option, bad.stderr)
