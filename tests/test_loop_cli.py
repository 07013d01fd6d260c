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
    """Umax below the plant's break-away torque: no design in round 1, so no run; the folder goes,
    and the same --out is accepted by the next command."""
    out = tmp_path / "l"
    r = _loop("--virtual", LIGHT, "--params", LIGHT, "--umax", "0.0019", "--rounds", "1", "--repeat", "3", "--out", out)
    assert r.returncode == 1 and "no run was recorded" in r.stderr and not out.exists(), r.stderr
    assert _loop("--virtual", LIGHT, "--params", LIGHT, "--rounds", "1", "--repeat", "3", "--out", out).returncode == 0
