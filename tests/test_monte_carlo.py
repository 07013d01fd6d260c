"""``twomass monte-carlo`` and twomass.scale.montecarlo: the same plants for every profile, the same
numbers whatever the batches, the one-plant simulator's answers, clear refusals, Ctrl-C keeps work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from twomass import DesignProblem, min_time
from twomass.plant.simulate import simulate
from twomass.scale.montecarlo import Profile, draw_plants, monte_carlo

T = 5e-3


@pytest.fixture(scope="module")
def profiles(table1):
    out = []
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust), T=T)
        out.append(Profile(name, d.u, T, 1.0))
    return out


@pytest.fixture(scope="module")
def profile_files(tmp_path_factory, table1):
    """Two designs written by the design command's own code (CSV + intent JSON)."""
    root = tmp_path_factory.mktemp("profiles")
    paths = []
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust), T=T)
        path = root / f"{name}.csv"
        d.to_csv(path, plant_source="preset table1")
        paths.append(path)
    return paths


def test_every_profile_meets_the_same_plants_and_the_one_plant_answers(table1, profiles):
    mc = monte_carlo(profiles, table1, plants=30, seed=4, spread={"k": 0.05})
    assert len(mc.table) == 60 and list(mc.table.profile.unique()) == ["nominal", "robust"]
    plants = draw_plants(table1, 30, 4, {"k": 0.05})
    for p in profiles:
        rows = mc.table[mc.table.profile == p.name]
        assert list(rows.plant) == list(range(30))
        for i in (0, 7, 29):
            tr = simulate(plants.plant(i), p.u, T, t_end=p.tf + 1.0, friction=plants.friction(i))
            assert rows.error1_rad.iloc[i] == pytest.approx(tr.x[-1, 0] - 1.0, abs=1e-9)
            assert rows.sticks.iloc[i] == tr.stops_before(p.tf - T)
            smp = tr.resample(T)
            assert rows.residual_rad.iloc[i] == pytest.approx(np.ptp(smp.x[smp.t >= p.tf, 1]), abs=1e-9)
    assert np.array_equal(mc.plants.k.to_numpy(), plants.k)


@pytest.mark.parametrize("spread", [{}, {"k": 0.05, "J2": 0.05}])
def test_the_numbers_do_not_depend_on_the_batch_size(table1, profiles, spread):
    a = monte_carlo(profiles, table1, plants=50, seed=9, batch=50, spread=spread)
    b = monte_carlo(profiles, table1, plants=50, seed=9, batch=7, spread=spread)
    assert a.table.equals(b.table) and a.percentiles().equals(b.percentiles())  # to the bit


@pytest.mark.slow
def test_dask_gives_the_same_table(table1, profiles):
    serial = monte_carlo(profiles, table1, plants=40, seed=3, batch=10)
    cluster = monte_carlo(profiles, table1, plants=40, seed=3, batch=10, scheduler="local", n_workers=2)
    assert serial.table.equals(cluster.table)  # to the bit


def test_an_interruption_keeps_the_batches_done(table1, profiles):
    calls = []

    def stop_after_two(done, total):
        calls.append(done)
        if len(calls) == 2:
            raise KeyboardInterrupt

    mc = monte_carlo(profiles, table1, plants=50, seed=1, batch=10, progress=stop_after_two)
    assert not mc.complete and mc.batches_done == 2 and sorted(mc.table.plant.unique()) == list(range(20))
    assert mc.to_json()["complete"] is False


def test_bad_spreads_are_refused_by_name(table1, profiles):
    with pytest.raises(ValueError, match="unknown field"):
        monte_carlo(profiles, table1, plants=5, spread={"fc": 0.1})
    with pytest.raises(ValueError, match="k must be a relative deviation in"):
        monte_carlo(profiles, table1, plants=5, spread={"k": 2.0})


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "twomass.cli", "monte-carlo", *map(str, args)],
                          capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.slow
def test_the_command_prints_writes_and_says_what_for(tmp_path, profile_files):
    nominal, robust = profile_files
    r = _cli("--profile", nominal, "--profile", robust, "--plants", 200, "--plant-spread", "k=0.03",
             "--seed", 5, "--json", "--out", tmp_path / "mc")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["plants"] == 200 and out["spread"] == {"k": 0.03} and out["complete"] is True
    assert out["plant_source"].startswith("intent of") and out["percentiles"] == [1, 5, 25, 50, 75, 95, 99]
    first = out["profiles"][0]
    assert first["profile"] == "nominal" and {m["measure"] for m in first["measures"]} >= {
        "final error of disk 1", "final error of disk 2", "residual vibration of disk 2, θ₂ p-p after tf"}
    table = pd.read_parquet(tmp_path / "mc" / "montecarlo.parquet")
    plants = pd.read_parquet(tmp_path / "mc" / "plants.parquet")
    assert len(table) == 400 and len(plants) == 200 and set(table.profile) == {"nominal", "robust"}
    meta = json.loads((tmp_path / "mc" / "montecarlo.json").read_text())
    assert meta["seed"] == 5 and meta["designed_for"]["nominal"]["k"] == pytest.approx(0.01)
    text = _cli("--profile", nominal, "--plants", 50)
    assert text.returncode == 0 and "| final error of disk 1 | % of theta_f |" in text.stdout
    assert "friction scatter fc 10 %" in text.stdout and "plant: intent of" in text.stdout


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["--plants", "0"], "--plants"),
        (["--plants", "10", "--plant-spread", "k=0.5"], "--plant-spread: k=0.5 is outside 0 .. 0.3"),
        (["--plants", "10", "--plant-spread", "fc=0.1"], "--plant-spread"),
        (["--plants", "10", "--settle", "-1"], "--settle"),
        (["--plants", "10", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "give one of them"),
        (["--plants", "2000000"], "--plants"),
    ],
)
def test_bad_input_is_refused_before_any_work(tmp_path, profile_files, args, message):
    r = _cli("--profile", profile_files[0], *args, "--out", tmp_path / "x")
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_an_existing_out_and_a_profile_without_intent_are_refused(tmp_path, profile_files):
    (tmp_path / "there").mkdir()
    r = _cli("--profile", profile_files[0], "--plants", 10, "--out", tmp_path / "there")
    assert r.returncode == 2 and "exists" in r.stderr
    bare = tmp_path / "bare.csv"
    bare.write_text(profile_files[0].read_text())
    r = _cli("--profile", bare, "--plants", 10)
    assert r.returncode == 2 and "no plant" in r.stderr
    r = _cli("--profile", bare, "--plants", 10, "--preset", "table1")
    assert r.returncode == 2 and "no target angle" in r.stderr and "--theta" in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_keeps_the_batches_done(tmp_path, profile_files, signum):
    """SIGINT or SIGTERM while batches run: the command ends at once with exit 1, saying how many
    batches it kept, and --out holds them as a loadable table."""
    out = tmp_path / "mc"
    proc = subprocess.Popen(
        [sys.executable, "-m", "twomass.cli", "monte-carlo", "--profile", str(profile_files[0]),
         "--plants", "400000", "--batch", "20000", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    first = proc.stderr.readline()  # the progress line after the first batch (no terminal: a line)
    assert first.startswith("monte-carlo plants: 20000 of 400000"), first
    proc.send_signal(signum)
    stdout, rest = proc.communicate(timeout=120)
    stderr = first + rest
    assert proc.returncode == 1, stderr
    assert "interrupted after" in stderr and "Traceback" not in stderr
    table = pd.read_parquet(out / "montecarlo.parquet")
    meta = json.loads((out / "montecarlo.json").read_text())
    assert meta["complete"] is False and 0 < len(table) < 400000 and len(table) % 20000 == 0
