"""The batched exact chain simulator against the one-chain one (twomass.plant.chain_batch), and the
chain Monte Carlo it serves (issues 47 and 51).

Chains drawn from wide spreads (friction ±30 % on disk 1 and, in one case, on disk 3 too; springs
±20 %, inertias ±10 %, damping): every state at every sample within 1e-9 of θf (rad, rad/s) and the
same events, kind and disk for kind and disk, at times within 1e-6 s. The 10^3-chain run of the
same check is ``benchmarks/bench_chain_batch.py``."""

from __future__ import annotations

import numpy as np
import pytest

from twomass.design.chain import ChainProblem, min_time_chain
from twomass.plant.chain import Chain
from twomass.plant.chain_batch import ChainBatch, simulate_chain_batch
from twomass.plant.chain_simulate import simulate_chain
from twomass.scale.chain_montecarlo import chain_monte_carlo, draw_chains
from twomass.scale.montecarlo import Profile

THREE = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03, c=(2e-3, 1e-3))


def _wide(chain: Chain, size: int, seed: int, friction_on_3: bool = False) -> ChainBatch:
    rng = np.random.default_rng(seed)
    n = chain.n
    fc0, fs0 = np.array(chain.fc), np.array(chain.fs)
    if friction_on_3:
        fc0[2], fs0[2] = 0.004, 0.006
    fc = fc0 * np.clip(1 + 0.3 * rng.standard_normal((size, n)), 0.2, None)
    fs = np.maximum(fc, fs0 * np.clip(1 + 0.3 * rng.standard_normal((size, n)), 0.2, None))
    k = np.array(chain.k) * np.clip(1 + 0.2 * rng.standard_normal((size, n - 1)), 0.3, None)
    J = np.array(chain.J) * np.clip(1 + 0.1 * rng.standard_normal((size, n)), 0.3, None)
    return ChainBatch.around(chain, J=J, k=k, fc=fc, fs=fs)


def _agree(batch: ChainBatch, u, T: float, t_end: float, theta_f: float) -> dict:
    out = simulate_chain_batch(batch, u, T, t_end=t_end, states=True, after=len(u) * T)
    worst, events, kinds = 0.0, 0, set()
    for i in range(len(batch)):
        tr = simulate_chain(batch.chain(i), u, T, t_end=t_end)
        worst = max(worst, float(np.abs(tr.at(out.t) - out.x[i]).max()) / theta_f)
        one = [(e.t, e.kind, e.disk) for e in tr.events]
        many = out.events_of(i)
        assert [e[1:] for e in one] == [e[1:] for e in many], (i, one, many)
        assert max([abs(a[0] - b[0]) for a, b in zip(one, many, strict=True)], default=0.0) <= 1e-6
        for d in range(1, batch.n + 1):
            assert out.reversed[i, d - 1] == tr.reversed(d)
        events += len(one)
        kinds |= {k for _, k, _ in one}
    return {"worst": worst, "events": events, "kinds": kinds, "out": out}


@pytest.fixture(scope="module")
def three_disk_move():
    chain = Chain(J=THREE.J, k=THREE.k, c=THREE.c, fc=0.02, fs=0.03)
    design = min_time_chain(ChainProblem(chain, 1.0, 0.5, robust=("k",)), 5e-3)
    assert design.feasible
    return design.u


@pytest.mark.parametrize("friction_on_3", [False, True], ids=["disk 1", "disks 1 and 3"])
def test_wide_three_disk_chains_agree_with_the_one_chain_simulator(three_disk_move, friction_on_3):
    batch = _wide(THREE, 40, seed=47, friction_on_3=friction_on_3)
    u, T = three_disk_move, 5e-3
    r = _agree(batch, u, T, t_end=len(u) * T + 0.4, theta_f=1.0)
    assert r["worst"] <= 1e-9
    assert {"breakaway", "stick"} <= r["kinds"]
    # the batch's own work carried most samples: only samples with an event go to the reference
    samples = len(r["out"].t) - 1
    assert r["out"].fallbacks < 0.1 * samples * len(batch)


def test_the_two_disk_chain_of_table_one_agrees(table1):
    chain = Chain.from_parameters(table1)
    from twomass import DesignProblem, min_time

    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    batch = _wide(chain, 30, seed=2)
    r = _agree(batch, d.u, 5e-3, t_end=d.tf + 0.5, theta_f=1.0)
    assert r["worst"] <= 1e-9 and "stick" in r["kinds"]


def test_a_chain_is_simulated_the_same_to_the_bit_in_any_batch(three_disk_move):
    batch = _wide(THREE, 12, seed=5, friction_on_3=True)
    u, T = three_disk_move[:60], 5e-3
    whole = simulate_chain_batch(batch, u, T, t_end=0.5, states=True, after=0.3)
    for sel in (slice(3, 4), slice(0, 7), np.array([11, 3, 8])):
        part = simulate_chain_batch(batch.take(sel), u, T, t_end=0.5, states=True, after=0.3)
        assert np.array_equal(part.x, whole.x[sel])
        for key in ("theta_last_p2p", "spring_p2p", "peak_spring"):
            assert np.array_equal(part.extra[key], whole.extra[key][sel])


def test_the_residual_and_springs_are_the_reference_measures(three_disk_move):
    batch = _wide(THREE, 4, seed=9)
    u, T = three_disk_move, 5e-3
    tf = len(u) * T
    out = simulate_chain_batch(batch, u, T, t_end=tf + 0.5, after=tf)
    for i in range(len(batch)):
        m = simulate_chain(batch.chain(i), u, T, t_end=tf + 0.5).measures(1.0, tf)
        assert out.extra["theta_last_p2p"][i] == pytest.approx(m["residual_vibration"]["theta3_p2p"], abs=1e-12)
        for s in (1, 2):
            assert out.extra["spring_p2p"][i, s - 1] == pytest.approx(m["residual_vibration"][f"spring{s}_p2p"],
                                                                      abs=1e-12)
        assert out.stops_before(tf - 1e-9)[i] == m["sticks_before_tf"]["disk1"]


def test_bad_batches_are_refused_naming_the_array():
    with pytest.raises(ValueError, match="k has shape"):
        ChainBatch.around(THREE, k=np.ones((3, 3)))
    with pytest.raises(ValueError, match="J must be positive"):
        ChainBatch.around(THREE, J=[[1e-3, -1e-3, 1e-3]])
    with pytest.raises(ValueError, match="fs must be at least fc"):
        ChainBatch.around(THREE, fs=[[0.01, 0.0, 0.0]])
    with pytest.raises(ValueError, match="unknown array"):
        ChainBatch.around(THREE, k1=[2.0])


def test_chain_draws_name_their_elements_and_do_not_depend_on_the_batch():
    a = draw_chains(THREE, 100, seed=3, spread={"k": 0.05, "J3": 0.02})
    b = draw_chains(THREE, 100, seed=3, spread={"k": 0.05, "J3": 0.02})
    assert np.array_equal(a.k, b.k) and np.array_equal(a.fc, b.fc)
    assert np.all(a.J[:, :2] == THREE.J[:2]) and np.std(a.J[:, 2]) > 0
    assert np.std(a.k[:, 0] / a.k[:, 1]) > 0  # every spring drawn apart
    assert np.all(a.fc[:, 1:] == 0) and np.all(a.fs[:, 0] >= a.fc[:, 0])
    with pytest.raises(ValueError, match="'J4' is not one of"):
        draw_chains(THREE, 10, seed=0, spread={"J4": 0.1})
    with pytest.raises(ValueError, match="k1 is given twice .k and k1 both name it"):
        draw_chains(THREE, 10, seed=0, spread={"k": 0.1, "k1": 0.1})
    with pytest.raises(ValueError, match="outside 0 .. 0.3"):
        draw_chains(THREE, 10, seed=0, spread={"k": 0.5})


def test_chain_monte_carlo_plays_every_profile_on_the_same_chains(three_disk_move):
    u, T = three_disk_move, 5e-3
    profiles = [Profile("robust", u, T, 1.0), Profile("late", np.r_[0.0, u], T, 1.0)]
    mc = chain_monte_carlo(profiles, THREE, plants=30, seed=1, spread={"k": 0.05}, batch=12)
    assert mc.complete and len(mc.table) == 60 and mc.batches_done == 3
    one = chain_monte_carlo(profiles[:1], THREE, plants=30, seed=1, spread={"k": 0.05}, batch=30)
    mine = mc.table[mc.table.profile == "robust"].reset_index(drop=True)
    assert np.array_equal(mine["error3_rad"].to_numpy(), one.table["error3_rad"].to_numpy())
    # the table is the one-chain simulator's on the same drawn chain
    drawn = draw_chains(THREE, 30, seed=1, spread={"k": 0.05})
    i = 17
    m = simulate_chain(drawn.chain(i), u, T, t_end=len(u) * T + 1.0).measures(1.0, len(u) * T)
    row = mine.iloc[i]
    assert row["error3_rad"] == pytest.approx(m["final_error"]["theta3"], abs=1e-9)
    assert row["residual_rad"] == pytest.approx(m["residual_vibration"]["theta3_p2p"], abs=1e-9)
    assert set(mc.plants.columns) >= {"J1", "J3", "k2", "fc1", "fs3"}
    text = mc.to_text()
    assert "final error of disk 3" in text and "residual torque of spring 2" in text and "disk 1" in text
    record = mc.to_json()
    assert record["n_disks"] == 3 and record["chain"]["k"] == list(THREE.k)


EXAMPLE = "docs/examples/three_disk.toml"


@pytest.fixture(scope="module")
def chain_profiles(tmp_path_factory):
    """The three-disk example's nominal and robust designs at 5 ms, as ``design --out`` writes them."""
    from twomass.cli import main

    where = tmp_path_factory.mktemp("chain_mc")
    for name, extra in (("nominal", []), ("robust", ["--robust", "k"])):
        assert main(["design", "--params", EXAMPLE, "--T", "0.005", *extra, "--out", str(where / f"{name}.csv")]) == 0
    return where / "nominal.csv", where / "robust.csv"


def test_monte_carlo_command_plays_a_chain_and_keeps_its_files(cli, chain_profiles, tmp_path):
    import json

    import pandas as pd

    out = tmp_path / "mc"
    r = cli("monte-carlo", "--params", EXAMPLE, "--profile", chain_profiles[0], "--profile", chain_profiles[1],
            "--plants", 40, "--plant-spread", "k=0.03,J3=0.02", "--plant-error", "k2=-0.05", "--seed", 4,
            "--batch", 15, "--out", out)
    assert r.returncode == 0, r.stderr
    assert "40 chains of 3 disks drawn (seed 4)" in r.stdout and "offsets: k2 -5 %" in r.stdout
    assert "final error of disk 3" in r.stdout and "residual torque of spring 2" in r.stdout
    table = pd.read_parquet(out / "montecarlo.parquet")
    assert len(table) == 80 and {"error3_pct", "spring2_p2p", "sticks"} <= set(table.columns)
    plants = pd.read_parquet(out / "plants.parquet")
    assert np.allclose(plants["k2"].mean(), 2.6 * 0.95, rtol=0.03) and plants["J1"].nunique() == 1
    record = json.loads((out / "montecarlo.json").read_text())
    assert record["n_disks"] == 3 and record["offset"] == {"k2": -0.05} and record["batch"] == 15
    assert record["designed_for"]["robust"]["robust"] == ["k1", "k2"]
    # the same seed, the same numbers: --json against the folder's table
    again = cli("monte-carlo", "--params", EXAMPLE, "--profile", chain_profiles[0], "--profile", chain_profiles[1],
                "--plants", 40, "--plant-spread", "k=0.03,J3=0.02", "--plant-error", "k2=-0.05", "--seed", 4,
                "--json")
    mine = json.loads(again.stdout)
    assert mine["profiles"] == record["profiles"]


@pytest.mark.parametrize(("option", "message"), [
    (["--plant-spread", "J4=0.1"], "'J4=0.1' is not P=R with P one of k, k1, k2, J, J1, J2, J3"),
    (["--plant-spread", "k=0.5"], "--plant-spread: k=0.5 is outside 0 .. 0.3"),
    (["--plant-error", "k=0.1,k1=0.1"], "k1 is given twice"),
    (["--J1", "0.1"], "--J1 is not applied to a chain"),
    (["--theta", "nan"], "--theta"),
])
def test_monte_carlo_command_refuses_what_a_chain_does_not_take(cli, chain_profiles, tmp_path, option, message):
    out = tmp_path / "mc"
    r = cli("monte-carlo", "--params", EXAMPLE, "--profile", chain_profiles[0], "--plants", 5, "--out", out, *option)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def test_a_chain_the_reference_gives_up_on_stops_alone_and_the_monte_carlo_says_so(monkeypatch, three_disk_move):
    """The one-chain simulator refuses a sample with too many events (a chattering disk); in a batch
    that chain alone goes NaN, is named in ``failed``, and the Monte Carlo leaves it out and counts it."""
    from twomass.plant import chain_simulate

    batch = _wide(THREE, 8, seed=47, friction_on_3=True)
    u, T = three_disk_move, 5e-3
    clean = simulate_chain_batch(batch, u, T, t_end=len(u) * T + 0.4, states=True)
    monkeypatch.setattr(chain_simulate, "MAX_EVENTS_PER_SAMPLE", 0)  # any second event in a sample: refused
    out = simulate_chain_batch(batch, u, T, t_end=len(u) * T + 0.4, states=True)
    assert out.failed and all("friction events in one sample" in why for why in out.failed.values())
    for i in range(len(batch)):
        if i in out.failed:
            assert np.isnan(out.final[i]).all()
        else:
            assert np.array_equal(out.x[i], clean.x[i])
    mc = chain_monte_carlo([Profile("p", u, T, 1.0)], THREE.__class__(J=THREE.J, k=THREE.k, fc=(0.02, 0, 0.004),
                           fs=(0.03, 0, 0.006), c=THREE.c), plants=8, seed=47, batch=8)
    failed = mc.failed()["p"]
    assert failed == int(mc.table["failed"].sum()) and failed > 0
    assert np.isfinite(mc.percentiles()["p50"]).all() == (failed < 8)  # NaN only with no plant left
    assert f"{failed} the simulator gave up on" in mc.to_text()
