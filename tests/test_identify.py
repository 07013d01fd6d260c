import json

import pytest

from twomass.identification.identify import identify
from twomass.plant.experiments import Variation
from twomass.plant.model import Parameters
from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.virtual_rig import VirtualRig

pytestmark = [pytest.mark.rig, pytest.mark.slow]


def test_identification_recovers_the_virtual_rig(table1):
    cfg = RigConfig(time_factor=1.0)  # real time: CPU hiccups of a busy CI machine matter less
    with VirtualRig(table1, cfg, variation=Variation.none()) as vr, MvpRig(vr.port, cfg) as rig:
        res = identify(rig, cfg)
    for k in ("J1", "J2", "k"):
        assert getattr(res.params, k) == pytest.approx(getattr(table1, k), rel=0.03), k
    for k in ("fc", "fs"):
        assert getattr(res.params, k) == pytest.approx(getattr(table1, k), rel=0.10), k
    assert all(v > 0 for v in res.ci95.values())
    assert "| J1 |" in res.table()


def test_identify_command_writes_toml(tmp_path, table1, rig_sim, cli):
    port = rig_sim("--no-variation")  # lockstep: a --time-factor here was ignored, and is refused now
    out = tmp_path / "params.toml"
    r = cli("identify", "--port", port, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    got = Parameters.from_toml(out)
    assert got.k == pytest.approx(table1.k, rel=0.03) and got.J2 == pytest.approx(table1.J2, rel=0.03)
    assert json.loads(r.stdout)["out"] == str(out)
