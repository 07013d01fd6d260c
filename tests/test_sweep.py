"""Sweeps and Monte Carlo: the same cells on a Dask LocalCluster as serially; resumable; failures kept."""

import json

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.scale.sweep import dask_client, monte_carlo, parse_grid, sweep

pytestmark = [pytest.mark.slow]

AXES = {"theta_f": [0.5, 1.0], "robust": ["", "k"]}
CONTRACT = ["theta_f", "robust", "N", "tf", "feasible", "reason"]


def test_parse_grid():
    assert parse_grid(["theta_f=0.5,1,2", "robust=,k+J2"]) == {
        "theta_f": [0.5, 1.0, 2.0],
        "robust": ["", "k+J2"],
    }
    assert parse_grid(["robust_order=1,2"]) == {"robust_order": [1, 2]}
    assert all(type(v) is int for v in parse_grid(["robust_order=1,2"])["robust_order"])
    for bad, words in (
        (["robust_order=1,3"], "must be 1 or 2, got 3"),
        (["speed=1"], "NAME in"),
        (["umax=a,b"], "must be numbers"),
        (["T=0.005", "T=0.001"], "given twice"),
    ):
        with pytest.raises(ValueError, match=words):
            parse_grid(bad)


def test_local_cluster_equals_serial_cell_for_cell(table1):
    serial = sweep(AXES, params=table1, base={"T": 5e-3, "umax": 3.8e-3}, serial=True)
    with dask_client(n_workers=2) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        # the workers loaded the design stack as they started, before any task (twomass.scale.worker)
        loaded = client.run(
            lambda: __import__("sys").modules.keys() >= {"twomass.design.search", "scipy.optimize"}
        )
        assert list(loaded.values()) == [True, True], loaded
        # the workers run without Dask's profiler thread and with glibc's own malloc thresholds
        settings = client.run(
            lambda: (
                __import__("dask").config.get("distributed.worker.profile.enabled"),
                "MALLOC_TRIM_THRESHOLD_" in __import__("os").environ,
                __import__("os").environ.get("OPENBLAS_NUM_THREADS"),
            )
        )
        assert list(settings.values()) == [(False, False, "1")] * 2, settings
        address = client.scheduler.address
        on_cluster = sweep(AXES, params=table1, base={"T": 5e-3, "umax": 3.8e-3}, scheduler=address)
    assert serial.frame[CONTRACT].equals(on_cluster.frame[CONTRACT])
    assert serial.frame["feasible"].all() and list(serial.frame["N"]) == [107, 115, 145, 154]


def test_resumable_and_failures_kept(tmp_path, table1):
    axes = {"theta_f": [1.0, 1e6]}
    first = sweep(axes, params=table1, base={"T": 5e-3, "umax": 3.8e-3}, out=tmp_path, serial=True)
    assert first.computed == 2
    bad = first.frame.iloc[1]
    assert not bad["feasible"] and "limit 100000 samples" in bad["reason"]
    with open(tmp_path / "cells.jsonl", "a") as f:
        f.write('{"_key": "cut off')  # an interrupted write
    again = sweep(
        {"theta_f": [1.0, 1e6, 0.5]},
        params=table1,
        base={"T": 5e-3, "umax": 3.8e-3},
        out=tmp_path,
        serial=True,
    )
    assert again.computed == 1 and len(again.frame) == 3
    assert (tmp_path / "sweep.parquet").exists() and (tmp_path / "sweep.csv").exists()
    assert (
        sweep(
            {"theta_f": [1.0, 0.5]},
            params=table1,
            base={"T": 5e-3, "umax": 3.8e-3},
            out=tmp_path,
            serial=True,
        ).computed
        == 0
    )  # the cut-off line was dropped, the file reads whole


def test_a_resumed_sweep_recomputes_cells_of_other_settings(tmp_path, table1):
    """Every input of a cell is its key: another plant, T or umax is another cell, never the old tf."""
    axes, base = {"theta_f": [0.5, 1.0]}, {"T": 5e-3, "umax": 3.8e-3}
    first = sweep(axes, params=table1, base=base, out=tmp_path, serial=True)
    heavier = sweep(axes, params=table1.replace(J1=2.7e-5), base=base, out=tmp_path, serial=True)
    assert heavier.computed == 2 and (heavier.frame["tf"] > first.frame["tf"]).all()
    coarser = sweep(axes, params=table1, base={**base, "T": 1e-2}, out=tmp_path, serial=True)
    assert coarser.computed == 2
    again = sweep(axes, params=table1, base=base, out=tmp_path, serial=True)
    assert again.computed == 0 and list(again.frame["tf"]) == list(first.frame["tf"])


@pytest.mark.parametrize(
    "line",
    ['{"a": 1}', "not json at all", '{"_key": "x", "N": 1, "tf": 1, "feasible": true, "reason": null}'],
)
def test_a_foreign_cells_file_is_refused_not_trusted(tmp_path, table1, line):
    (tmp_path / "cells.jsonl").write_text(line + "\n")
    with pytest.raises(ValueError, match="line 1 is not a twomass sweep cell"):
        sweep({"theta_f": [1.0]}, params=table1, base={"T": 5e-3, "umax": 3.8e-3}, out=tmp_path, serial=True)
    assert (tmp_path / "cells.jsonl").read_text() == line + "\n"  # never appended to


def test_cli_json_contract(cli, tmp_path):
    r = cli(
        "sweep", "--grid", "theta_f=0.5,1", "--grid", "umax=3.0e-3,3.8e-3", "--serial", "--json", timeout=300
    )
    assert r.returncode == 0, r.stderr
    cells = json.loads(r.stdout)["cells"]
    assert len(cells) == 4
    for c in cells:
        assert {"theta_f", "umax", "N", "tf", "feasible", "reason"} <= set(c) and c["feasible"]
    assert [(c["theta_f"], c["umax"]) for c in cells] == [
        (0.5, 3e-3),
        (0.5, 3.8e-3),
        (1.0, 3e-3),
        (1.0, 3.8e-3),
    ]
    bad = cli("sweep", "--grid", "speed=1")
    assert bad.returncode == 2 and "grid axis must be NAME=V1,V2" in bad.stderr


def test_monte_carlo_is_the_same_on_a_cluster(table1):
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    designs = {"nominal": (d.u, d.T)}
    spread = {"fc": 0.05, "fs": 0.05, "k": 0.05}
    serial = monte_carlo(designs, table1, spread, theta_f=1.0, plants=40, seed=3, serial=True)
    with dask_client(n_workers=2) as client:
        cluster = monte_carlo(
            designs,
            table1,
            spread,
            theta_f=1.0,
            plants=40,
            seed=3,
            batch=10,
            scheduler=client.scheduler.address,
        )
    cols = ["plant", "fc", "k", "error1", "spring_p2p", "stops"]
    assert np.allclose(
        serial.frame[cols].to_numpy(dtype=float),
        cluster.frame[cols].to_numpy(dtype=float),
        rtol=0,
        atol=1e-12,
    )
    s = serial.summary()
    assert (
        s.loc["nominal", "plants"] == 40
        and s.loc["nominal", "error1_pct_p5"] < s.loc["nominal", "error1_pct_p95"]
    )
    with pytest.raises(ValueError, match="unknown field"):
        monte_carlo(designs, table1, {"mass": 0.1}, theta_f=1.0, plants=2, serial=True)


@pytest.mark.slow
def test_a_scheduler_that_never_answers_ends_within_the_connect_timeout(cli):
    """A listener on the loopback that accepts and says nothing: a one-line error, not a hang."""
    import socket
    import time

    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        t0 = time.monotonic()
        r = cli(
            "sweep",
            "--grid",
            "theta_f=1",
            "--T",
            "0.005",
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--connect-timeout",
            "2",
            timeout=60,
        )
        took = time.monotonic() - t0
    assert r.returncode == 1 and "did not answer within 2 s (--connect-timeout)" in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]  # after the progress bar: one line, no traceback
    assert took < 30 and last.startswith("twomass sweep: scheduler") and "Traceback" not in r.stderr


def test_the_dearest_cells_are_started_first(table1):
    """The cluster starts cells by expected cost (samples at the rigid-body time, times the
    sensitivity blocks), so the last cells even out the workers; a bad cell costs 0 (it reports
    itself when it runs)."""
    from twomass.scale.sweep import _cost

    params, base = table1.as_dict(), {"T": 5e-3, "umax": 3.8e-3}
    nominal = _cost({"theta_f": 1.0, "robust": ""}, params, base)
    assert _cost({"theta_f": 1.0, "robust": "k"}, params, base) == pytest.approx(2 * nominal)
    assert _cost({"theta_f": 2.0, "robust": ""}, params, base) > nominal > 0
    assert _cost({"theta_f": 1.0, "umax": 3.0e-3, "robust": ""}, params, base) > nominal
    assert _cost({"theta_f": "x"}, params, base) == 0.0


def test_a_server_that_answers_garbage_is_named_for_what_it_is(cli):
    """A listener that answers with bytes no Dask scheduler sends: refused when its answer is,
    and the message says so (it used to name the 30 s timeout after 3 s)."""
    import socket
    import threading

    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        server.settimeout(20)

        def answer_garbage():
            for _ in range(5):  # a bounded number of connections
                try:
                    conn, _ = server.accept()
                except OSError:
                    return
                with conn:
                    conn.sendall(b"HTTP/1.0 200 OK\r\n\r\nnot dask" * 10)

        threading.Thread(target=answer_garbage, daemon=True).start()
        r = cli("sweep", "--grid", "theta_f=1", "--T", "0.005", "--scheduler", f"tcp://127.0.0.1:{port}",
                "--connect-timeout", "20", timeout=60)
    assert r.returncode == 1 and "is not a Dask scheduler" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_the_robust_cells_at_second_order_and_what_every_cell_was_for(cli, tmp_path, table1):
    """``--robust-order 2``: the robust cells are the order-2 designs, the nominal cells unchanged;
    the JSON and ``sweep.json`` say what every cell shares (plant, T, theta_f, umax, the order)."""
    r = cli("sweep", "--T", "0.005", "--theta", "1", "--umax", "3.8e-3", "--grid", "robust=,k",
            "--robust-order", "2", "--serial", "--json", "--out", str(tmp_path / "s"), timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    by = {c["robust"]: c for c in out["cells"]}
    problem = DesignProblem(table1, theta_f=1.0, umax=3.8e-3)
    assert by[""]["N"] == min_time(problem, T=5e-3).N
    assert by["k"]["N"] == min_time(problem.replace(robust=("k",), robust_order=2), T=5e-3).N
    assert by["k"]["N"] > min_time(problem.replace(robust=("k",)), T=5e-3).N  # order 2 costs time
    assert out["base"] == {"T": 0.005, "theta_f": 1.0, "umax": 3.8e-3, "robust_order": 2}
    assert out["params"]["k"] == table1.k and "table1" in out["plant_source"]
    record = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert record["base"] == out["base"] and record["axes"] == {"robust": ["", "k"]}
    for args, words in (
        (["--robust-order", "2"], "no cell here is robust"),
        (["--grid", "robust_order=1,2"], "no cell here is robust"),
        (["--robust", "k", "--robust-order", "2", "--grid", "robust_order=1,2"], "give one of them"),
    ):
        bad = cli("sweep", "--T", "0.005", "--theta", "1", "--umax", "3.8e-3", "--grid", "theta_f=1", *args)
        assert bad.returncode == 2 and words in bad.stderr, bad.stderr


@pytest.mark.parametrize("signum", [2, 15])  # SIGINT, SIGTERM
def test_a_stopped_sweep_keeps_its_cells_says_how_to_continue_and_continues(tmp_path, signum):
    """SIGINT or SIGTERM while cells run (on the local cluster): exit 1 in a few seconds, one line
    saying how to continue and no worker's log of the cluster closing under it; the same command
    then computes only the cells that were not kept."""
    import os
    import subprocess
    import sys
    import time

    out = tmp_path / "sw"
    grid = ["--grid", "theta_f=0.5,1,1.5,2,2.5,3,3.5,4", "--grid", "k=0.008,0.009,0.01,0.011,0.012",
            "--grid", "robust=,k"]
    command = [sys.executable, "-m", "twomass.cli", "sweep", *grid, "--out", str(out)]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "cells.jsonl").is_file():
        time.sleep(0.1)
    while time.monotonic() < deadline and len((out / "cells.jsonl").read_text().splitlines()) < 3:
        time.sleep(0.1)
    t0 = time.monotonic()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and time.monotonic() - t0 < 10, err
    assert f"the same command with --out {out} computes only the rest" in err
    assert "Traceback" not in err and "distributed" not in err, err
    kept = len((out / "cells.jsonl").read_text().splitlines())
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"80 cells, 80 with a design, {80 - kept} computed now" in again.stderr, (kept, again.stderr)


def test_a_chain_sweep_gives_the_chain_searchs_least_horizons_and_resumes(cli, tmp_path):
    """``sweep --params CHAIN.toml``: every cell is the chain search's proved least horizon for its
    values; a second run with the same --out computes nothing; plant axes are refused for a chain."""
    import json
    from pathlib import Path

    from twomass.design.chain import ChainProblem, min_time_chain
    from twomass.plant.chain import read_chain

    three = Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml"
    args = ("sweep", "--params", three, "--grid", "theta_f=0.5,2", "--grid", "robust=+k", "--T", "0.01",
            "--serial", "--json", "--out", tmp_path / "s")
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["params"]["chain"]["J"] == [2.4e-3, 1.9e-3, 1.9e-3] and out["plant_source"].startswith("three_disk")
    chain, design, _ = read_chain(three)
    for cell in out["cells"]:
        robust = tuple(x for x in cell["robust"].split("+") if x)
        d = min_time_chain(ChainProblem(chain, cell["theta_f"], design["umax"], robust=robust), 0.01)
        assert cell["N"] == d.N and cell["feasible"] and cell["stops"] == 0 and "least" in cell["reason"]
    again = cli(*args)
    assert again.returncode == 0 and "0 computed now" in again.stderr
    for extra, said in ((["--grid", "k=1,2"], "a chain's sweep varies theta_f, umax, T, robust, robust_order"),
                        (["--grid", "theta_f=1", "--J1", "0.001"], "--J1 is not applied to a chain")):
        bad = cli("sweep", "--params", three, *extra, "--serial")
        assert bad.returncode == 2 and said in bad.stderr, bad.stderr
