"""The in-memory line to the virtual rig (twomass.rig.loopback): the same bytes and runs as the
pseudo-terminal, refused where it cannot be the same."""

from __future__ import annotations

import filecmp

import numpy as np
import pytest

from twomass import DesignProblem, preset
from twomass.design.search import min_time
from twomass.plant.chain import Chain
from twomass.plant.experiments import Variation
from twomass.rig.config import RigConfig
from twomass.rig.loopback import Loopback
from twomass.rig.mvp import MvpRig
from twomass.rig.runner import run_experiment
from twomass.rig.session import IN_MEMORY, open_rig
from twomass.rig.virtual_rig import Faults, VirtualRig

CHAIN = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03)  # not Table I


def _record(plant, u, T, out, link: str, disks: int, config: RigConfig):
    vr = VirtualRig(plant, config, seed=3, variation=Variation(warp=0.0) if disks > 2 else None)
    if link == "pty":
        vr.start()
        rig = MvpRig(vr.port, config, disks=disks)
    else:
        rig = MvpRig(IN_MEMORY, config, disks=disks, transport=Loopback(vr))
    try:
        run_experiment(rig, u, T, out, config=config, repeat=2, settle=0.3, pause=0.0)
    finally:
        rig.__exit__(None, None, None)
        vr.stop()
    return vr.frames


@pytest.mark.rig
@pytest.mark.parametrize("chain", [False, True])
def test_a_run_set_is_the_same_byte_for_byte_over_either_line(tmp_path, chain):
    if chain:
        plant, u, T, disks = CHAIN, np.r_[np.full(40, 0.2), np.zeros(40)], 5e-3, 3
        config = RigConfig(torque_limit=0.5, volts_per_newton_metre=18.0, more_encoder_commands=("POS3",))
    else:
        plant, disks = preset("table1"), 2
        d = min_time(DesignProblem(plant, theta_f=1.0, umax=3.8e-3), T=5e-3)
        u, T, config = d.u, d.T, RigConfig()
    frames = {link: _record(plant, u, T, tmp_path / link, link, disks, config) for link in ("pty", "memory")}
    # a loaded machine can make the driver resend a frame over the pty (a read that timed out): more
    # frames there, never fewer, and the same runs
    assert frames["pty"] >= frames["memory"] > 100 * (len(u) // 10)
    csvs = sorted(p.name for p in (tmp_path / "pty").glob("*.csv"))
    assert csvs == ["profile.csv", "run_000.csv", "run_001.csv"]
    assert all(filecmp.cmp(tmp_path / "pty" / f, tmp_path / "memory" / f, shallow=False) for f in csvs)


def test_open_rig_serves_the_lockstep_virtual_rig_in_memory_and_the_wall_clock_on_a_pty():
    with open_rig(None, preset("table1"), seed=1) as s:
        assert s.port == IN_MEMORY and "virtual rig on an in-memory line (lockstep clock)" in s.describe()
        assert s.rig.read_angles() == (0.0, 0.0)
    with open_rig(None, preset("table1"), seed=1, clock="wall") as s:
        assert s.port.startswith("/dev/") and s.virtual.clock == "wall"


def test_the_line_refuses_what_needs_a_real_line_and_a_closed_line_says_so():
    with pytest.raises(ValueError, match="lockstep clock only"):
        Loopback(VirtualRig(preset("table1"), clock="wall"))
    with pytest.raises(ValueError, match="carries no faults"):
        Loopback(VirtualRig(preset("table1"), faults=Faults(drop_byte=0.1)))
    vr = VirtualRig(preset("table1"))
    line = Loopback(vr)
    rig = MvpRig(IN_MEMORY, vr.cfg, transport=line)
    rig.reconnect()  # closes and reopens the same line, and sets the link up again
    assert line.is_open and rig.read_angles() == (0.0, 0.0)
    line.close()
    with pytest.raises(OSError, match="closed"):
        line.write(b"POS\r")
    vr.stop()
