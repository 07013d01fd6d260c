"""One way to print a physical quantity, and the unit slips said before any work."""

import math

import pytest

from twomass import Parameters
from twomass.core.quantity import fmt, fmt_range, number
from twomass.design.slips import unit_slips


def test_quantities_print_with_significant_digits_and_their_unit():
    assert fmt(0.0023393207015270003, "N·m") == "2.339 mN·m"  # torques in mN·m, as on the axes
    assert fmt(0.15569904996999995, "rad") == "0.1557 rad"
    assert fmt(0.009000000000000001, "N·m/rad") == "0.009 N·m/rad"
    assert fmt(-0.0, "rad") == "0 rad" and fmt(None, "rad") == "–" and fmt(math.nan, "s") == "–"
    assert fmt(0.72038426, "s", 6) == "0.720384 s"
    assert fmt_range(-0.182, 0.426, "%") == "-0.182 … +0.426 %"
    assert number(math.inf) == "inf" and number(3.0, signed=True) == "+3"


def test_a_plant_prints_its_units_and_keeps_every_digit_in_its_repr():
    p = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)
    assert str(p) == "J1 0.00031 N·m·s², J2 0.00016 N·m·s², k 0.035 N·m/rad, fc 1.2 mN·m, fs 2 mN·m"
    assert eval(repr(p), {"Parameters": Parameters}) == p


def test_degrees_and_milliseconds_are_warned_about(table1):
    light = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)
    assert unit_slips(light, 2.5, 8e-3, 4e-3) == []  # the light plant's own move: nothing to say
    deg = unit_slips(table1, 143.24, 3.8e-3, 1e-3)
    assert len(deg) == 1 and "degrees meant?" in deg[0] and "2.5 rad" in deg[0]
    ms = unit_slips(table1, 1.0, 3.8e-3, 4.0)
    assert len(ms) == 1 and "milliseconds meant?" in ms[0]
    assert unit_slips(table1, 1.0, 3.8e-3, 0.05) == []  # a coarse grid of 13 samples, not a slip
    assert len(unit_slips(table1, 1.0, 3.8e-3, 0.07)) == 1  # a tenth of the 0.666 s bound


def test_the_design_command_warns_before_any_work(cli):
    r = cli("design", "--theta", "1", "--umax", "3.8e-3", "--T", "0.2")
    assert "milliseconds meant?" in r.stderr and r.stderr.index("warning") < r.stderr.index("no design")


@pytest.mark.slow
@pytest.mark.parametrize("command", ["design", "compare", "feedback"])
def test_a_period_longer_than_any_move_is_refused_in_every_command(cli, command):
    """``--T 4`` (ms meant): four samples are more than the search ceiling; refused in one line
    saying what to give, before any work (it was "negative dimensions are not allowed" in compare)."""
    r = cli(command, "--umax", "3.8e-3", "--T", "4")
    assert r.returncode == 2 and "T = 4 s: a rest-to-rest move needs at least 4 samples" in r.stderr
    assert "for 4 ms give --T 0.004" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("args", [["compare"], ["design", "--shaper", "zv"], ["loop", "--virtual", "x.toml",
                                  "--rounds", "1", "--repeat", "1", "--out", "new"]])
def test_a_torque_limit_that_cannot_break_friction_loose_is_refused_before_any_design(cli, args):
    r = cli(*args, "--umax", "1.2e-3")  # Table I: fc 0.432 < 1.2 < fs 1.58 mN·m (a shaper used to exit 0, -100 %)
    assert r.returncode == 2 and "not above the static friction fs = 0.00158 N·m" in r.stderr, r.stderr


def test_degrees_and_a_far_too_soft_spring_are_warned_about_in_compare_too(table1):
    deg = unit_slips(table1, 90.0, 3.8e-3, 1e-3)
    assert len(deg) == 1 and "For 90° give 1.571 rad" in deg[0]
    soft = unit_slips(table1.replace(k=1e-9), 1.0, 3.8e-3, 1e-3)
    assert len(soft) == 1 and "vibration period 669 s" in soft[0] and "check k = 1e-09 N·m/rad" in soft[0]
