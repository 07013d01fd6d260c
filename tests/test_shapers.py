"""Input shapers (twomass.design.shapers): closed forms, the shaped move, the exact simulation's verdict."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from twomass import DesignProblem, Parameters, preset
from twomass.design.shapers import rigid_body_move, shaped_move, shaper
from twomass.plant.model import natural_frequencies, rigid_body_time
from twomass.plant.simulate import simulate

LIGHT = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)  # not Table I
LIGHT_MOVE = dict(theta_f=2.5, umax=8e-3)


def _residual(sh, omega):
    """The undamped oscillator's residual after the impulses, relative to one unit impulse's."""
    return abs(sum(a * np.exp(1j * omega * t) for t, a in zip(sh.times, sh.amplitudes, strict=True)))


@pytest.mark.parametrize("zeta", [0.0, 0.1])
def test_zv_and_zvd_closed_forms_cancel_the_mode(zeta):
    w = 18.0
    wd = w * math.sqrt(1 - zeta**2)
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    zv, zvd = shaper("zv", w, zeta), shaper("zvd", w, zeta)
    assert zv.times == pytest.approx((0.0, math.pi / wd))
    assert zv.amplitudes == pytest.approx((1 / (1 + K), K / (1 + K)))
    assert zvd.times == pytest.approx((0.0, math.pi / wd, 2 * math.pi / wd))
    assert sum(zvd.amplitudes) == pytest.approx(1.0) and sum(zv.amplitudes) == pytest.approx(1.0)
    # the damped residual: sum A_i exp(zeta w t_i) exp(i wd t_i) vanishes (and, ZVD, its derivative in w)
    for sh in (zv, zvd):
        amp = [a * math.exp(zeta * w * t) for t, a in zip(sh.times, sh.amplitudes, strict=True)]
        assert abs(sum(a * np.exp(1j * wd * t) for t, a in zip(sh.times, amp, strict=True))) < 1e-12
    if zeta == 0.0:
        h = 1e-6 * w
        slope = (_residual(zvd, w + h) - _residual(zvd, w - h)) / (2 * h)
        assert abs(slope) < 1e-6 and _residual(zv, w) < 1e-12


def test_ei_leaves_its_tolerance_at_the_mode_and_less_around_it():
    w = 18.0
    ei = shaper("ei", w)
    assert ei.amplitudes == pytest.approx((1.05 / 4, 0.95 / 2, 1.05 / 4))
    assert _residual(ei, w) == pytest.approx(0.05)
    # its two zeros lie either side of w: wider insensitivity than ZVD at +-10 %
    zvd = shaper("zvd", w)
    assert max(_residual(ei, w * (1 + d)) for d in (-0.1, 0.1)) < max(
        _residual(zvd, w * (1 + d)) for d in (-0.1, 0.1)
    )
    with pytest.raises(ValueError, match="shaper must be one of"):
        shaper("zvdd", w)


def test_shaped_move_on_a_light_plant_lands_at_rest_and_zvd_is_less_sensitive():
    prob = DesignProblem(LIGHT, **LIGHT_MOVE)
    w = float(natural_frequencies(LIGHT)[1])
    moves = {name: shaped_move(prob, 4e-3, name) for name in ("zv", "zvd")}
    for name, m in moves.items():
        assert m.stops == 0 and m.omega1_min > 0, name
        assert abs(m.final_error) < 1e-4 and m.residual < 1e-4, (name, m.final_error, m.residual)
        assert m.u.max() <= prob.umax + 1e-15 and m.u.min() >= prob.umin - 1e-15
        # the rigid-body bound, plus the shaper's length, on the sample grid
        t_rb = rigid_body_time(LIGHT, prob.theta_f, prob.umax, prob.umin)
        assert sum(rigid_body_move(prob)) == pytest.approx(t_rb)
        assert t_rb + m.shaper.duration <= m.tf < t_rb + m.shaper.duration + 4e-3
    assert moves["zvd"].shaper.duration == pytest.approx(2 * math.pi / w)

    def worst(m):  # residual theta2 p-p over k -10 % and +10 %, exact simulation
        out = []
        for d in (-0.1, 0.1):
            p = LIGHT.replace(k=LIGHT.k * (1 + d))
            settle = 3 * 2 * math.pi / float(natural_frequencies(p)[1])
            tr = simulate(p, m.u, m.T, t_end=m.tf + settle)
            out.append(np.ptp(tr.at(np.linspace(m.tf, m.tf + settle, 2001))[:, 1]))
        return max(out)

    assert worst(moves["zvd"]) < worst(moves["zv"])


def test_the_shaper_failing_on_table1_is_shown():
    """Table I: the heavy load and fs = 3.7 fc make inertia 1 stick and turn back between the
    impulses; the move says so rather than passing as a design."""
    m = shaped_move(DesignProblem(preset("table1"), theta_f=1.0, umax=3.8e-3), 1e-3, "zv")
    assert m.stops > 0 and m.omega1_min < 0
    assert m.residual > 0.01


def test_design_shaper_command(tmp_path):
    out = tmp_path / "zvd.csv"
    args = ["--J1", "3.1e-4", "--J2", "1.6e-4", "--k", "0.035", "--fc", "1.2e-3", "--fs", "2e-3"]
    args += ["--theta", "2.5", "--umax", "8e-3", "--T", "4e-3", "--shaper", "zvd"]
    r = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "design", *args, "--json", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["shaper"] == "zvd" and j["stops"] == 0 and j["theta_f"] == 2.5 and len(j["u"]) == j["N"]
    assert j["intent"]["kind"] == "input shaper ZVD"
    assert out.is_file() and out.with_suffix(".json").is_file()
    bad = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "design", *args, "--robust"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "--shaper does not combine with --robust" in bad.stderr


def test_a_shaper_whose_impulses_are_closer_than_a_sample_is_refused(cli):
    """k = 6 N·m/rad at T = 5 ms: EI's impulses would be 4.3 ms apart, so the sampled shaper cancels
    nothing (it was played: 4 stops, no word). Refused in one line saying which T would do."""
    r = cli("design", "--shaper", "ei", "--k", "6", "--T", "0.005")
    assert r.returncode == 2 and "impulses are 4.32 ms apart" in r.stderr and "at most 0.00432 s" in r.stderr
    assert cli("design", "--shaper", "ei", "--k", "6", "--T", "0.004").returncode == 0
