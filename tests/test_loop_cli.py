"""``twomass loop`` on any plant: the drive's torque limit follows the design, a failed start leaves nothing."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.rig, pytest.mark.slow]

LIGHT = Path(__file__).resolve().parent.parent / "docs" / "examples" / "light_plant.toml"


def _loop(*args):
    return subprocess.run(
        [sys.executable, "-m", "twomass.cli", "loop", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def test_the_loop_runs_a_plant_whose_umax_is_above_table_1s(tmp_path):
    """8 mN·m, where Table I's 3.8 mN·m used to be the rig's torque limit: the first run was refused."""
    r = _loop("--virtual", LIGHT, "--params", LIGHT, "--rounds", "1", "--repeat", "3", "--out", tmp_path / "l")
    assert r.returncode == 0, r.stderr
    assert len(list((tmp_path / "l" / "round_1" / "maneuver").glob("run_*.csv"))) == 3


def test_a_port_that_is_no_rig_ends_in_one_line_and_leaves_nothing(tmp_path):
    r = _loop("--port", "/dev/null", "--params", LIGHT, "--rounds", "1", "--repeat", "3", "--out", tmp_path / "l")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "cannot open /dev/null" in r.stderr
    assert not (tmp_path / "l").exists()


def test_a_loop_that_fails_before_its_first_run_leaves_nothing_and_can_be_given_again(tmp_path):
    """Umax below the plant's break-away torque: refused before any work (it used to fail in round 1's
    design); nothing is left, and the same --out is accepted by the next command."""
    out = tmp_path / "l"
    r = _loop("--virtual", LIGHT, "--params", LIGHT, "--umax", "0.0019", "--rounds", "1", "--repeat", "3", "--out", out)
    assert r.returncode == 2 and "not above the static friction fs = 0.002 N·m" in r.stderr, r.stderr
    assert not out.exists()
    assert _loop("--virtual", LIGHT, "--params", LIGHT, "--rounds", "1", "--repeat", "3", "--out", out).returncode == 0


def test_a_stopped_loop_resumes_to_the_same_rounds(tmp_path):
    """A loop stopped in round 2 (its state remade here: round 2 after two maneuver runs) is
    continued by --resume with the options it was started with, and ends with the rounds of a loop
    that was never stopped: the same designs, runs and fits (lockstep rig, draws by run index)."""
    import json
    import shutil

    args = ["--virtual", LIGHT, "--params", LIGHT, "--rounds", "2", "--repeat", "3", "--seed", "4"]
    assert _loop(*args, "--out", tmp_path / "whole").returncode == 0
    stopped = tmp_path / "stopped"  # the same loop, then taken back to where a kill would leave it
    assert _loop(*args, "--out", stopped).returncode == 0
    for path in ["loop.json", "loop.md", "round_2/plant.toml", "round_2/design.json"]:
        (stopped / path).unlink()
    for folder in ["round_2/ramp", "round_2/ablation_a", "round_2/ablation_b"]:
        shutil.rmtree(stopped / folder, ignore_errors=True)
    for f in (stopped / "round_2" / "maneuver").glob("run_002.*"):
        f.unlink()
    refused = _loop("--resume", stopped, "--rounds", "3")
    assert refused.returncode == 2 and "give no other" in refused.stderr
    r = _loop("--resume", stopped)
    assert r.returncode == 0, r.stderr
    whole, resumed = (json.loads((tmp_path / n / "loop.json").read_text()) for n in ("whole", "stopped"))
    for a, b in zip(whole["rounds"], resumed["rounds"], strict=True):
        assert a["tf"] == b["tf"] and a["metrics"] == b["metrics"] and a["design"] == b["design"]
        assert a["learned"]["params"] == b["learned"]["params"]
    again = _loop("--resume", stopped)
    assert again.returncode == 2 and "complete" in again.stderr


def test_no_ablation_keeps_the_comparison_with_round_1(tmp_path):
    """--no-ablation plays no ablation step, but round 2's kept design is still compared with round
    1's on their runs: every measure's change, interval, verdict and Holm's line (issue 49)."""
    import json

    out = tmp_path / "l"
    r = _loop("--virtual", LIGHT, "--params", LIGHT, "--rounds", "2", "--repeat", "3", "--seed", "4",
              "--no-ablation", "--out", out)
    assert r.returncode == 0, r.stderr
    assert not (out / "round_2" / "ablation_a").exists()
    second = json.loads((out / "loop.json").read_text())["rounds"][1]
    assert second["ablation"] == [] and second["against_round_1"] is not None
    ch = second["against_round_1"]
    assert len(ch["measures"]) == 5 and all("estimand" in m for m in ch["measures"])
    assert all(m["verdict"] == "too few runs" for m in ch["measures"])  # 3 runs a set
    assert "Round 2 against round 1" in (out / "loop.md").read_text() and "Holm" in r.stdout


@pytest.mark.slow
def test_a_loop_killed_at_any_point_resumes_from_another_folder(tmp_path):
    """SIGKILL at points drawn at random (seeded), then --resume with a relative path from another
    working folder: the loop ends with every round, each set holding its runs complete (a run the
    kill cut short is kept, marked incomplete, and left out of the fits), round 1's design as the
    never-stopped loop's, and no run set left with a .lock. It used to refuse twice: the round's
    plant was named by a path that read differently from the new folder, and the cut run stopped the
    fit with advice to use an option the loop does not have (--skip-incomplete)."""
    import json
    import os
    import random
    import signal
    import time

    from twomass.storage.runs import load

    args = ["--virtual", LIGHT, "--params", LIGHT, "--rounds", "2", "--repeat", "3", "--seed", "4"]
    assert _loop(*args, "--out", tmp_path / "whole").returncode == 0
    whole = json.loads((tmp_path / "whole" / "loop.json").read_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for i, delay in enumerate(random.Random(7).uniform(1.0, 12.0) for _ in range(2)):
        name = f"killed_{i}"
        proc = subprocess.Popen([sys.executable, "-m", "twomass.cli", "loop", *map(str, args), "--out", name],
                                cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        if not (tmp_path / name / "loop_args.json").exists():
            continue  # killed before the loop began: nothing to resume, nothing left half-done
        if not (tmp_path / name / "loop.json").exists():
            r = subprocess.run([sys.executable, "-m", "twomass.cli", "loop", "--resume", f"../{name}"],
                               cwd=elsewhere, capture_output=True, text=True, timeout=300)
            assert r.returncode == 0, (delay, r.stderr)
        resumed = json.loads((tmp_path / name / "loop.json").read_text())
        assert len(resumed["rounds"]) == 2, delay
        assert resumed["rounds"][0]["tf"] == whole["rounds"][0]["tf"], delay
        assert resumed["rounds"][0]["design"] == whole["rounds"][0]["design"], delay
        for runset in (tmp_path / name).glob("round_*/*/runset.json"):
            assert len(load(runset.parent).complete_runs) == 3, (delay, runset)
        assert not list((tmp_path / name).rglob(".lock")), delay


@pytest.mark.parametrize("signum", [2, 15])  # SIGINT, SIGTERM
def test_a_loop_stopped_by_a_signal_says_the_motor_is_stopped_and_how_to_resume(tmp_path, signum):
    """SIGTERM during a round's runs ended the loop in a traceback (the runner's SIGTERM exception);
    now either signal ends it in one line: the drive's read-back stop, and --resume."""
    import time

    out = tmp_path / "l"
    proc = subprocess.Popen([sys.executable, "-m", "twomass.cli", "loop", "--virtual", str(LIGHT), "--params",
                             str(LIGHT), "--rounds", "2", "--repeat", "3", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.glob("round_1/maneuver/run_000.csv*")):
        time.sleep(0.05)
    proc.send_signal(signum)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert "stopped; torque 0 and disabled, acknowledged by the drive" in err
    assert f"twomass loop --resume {out} continues" in err
