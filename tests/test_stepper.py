"""The one-step plant of the virtual rig against the whole-profile simulator."""

import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.plant.simulate import Friction, simulate
from twomass.plant.stepper import Stepper


def _step_through(params, u, T, friction):
    st = Stepper(params)
    x = np.zeros(4)
    xs = [x]
    for uk in u:
        x = st.advance(x, uk, T, friction)
        xs.append(x)
    return np.array(xs)


def test_design_from_rest_matches_simulate(table1):
    d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3)
    u = np.concatenate([d.u, np.zeros(100)])
    for fr in (Friction.of(table1), Friction(table1.fc * 1.1, table1.fs * 0.9, warp=0.05, phase=0.3)):
        ref = simulate(table1, u, 5e-3, friction=fr).at(np.arange(len(u) + 1) * 5e-3)
        assert np.abs(_step_through(table1, u, 5e-3, fr) - ref).max() < 1e-11


@pytest.mark.parametrize("T", [1e-3, 5e-3])
def test_random_profiles_with_sticks_and_reversals(table1, T):
    rng = np.random.default_rng(7)
    kinds = set()
    for _ in range(8):
        u = rng.uniform(-3.8e-3, 3.8e-3, 200) * (rng.random(200) < 0.5)
        fr = Friction(
            table1.fc * rng.uniform(0.8, 1.2),
            table1.fs * rng.uniform(0.8, 1.2),
            warp=rng.uniform(0, 0.1),
            phase=rng.uniform(0, 6),
        )
        tr = simulate(table1, u, T, friction=fr)
        kinds |= {e.kind for e in tr.events}
        ref = tr.at(np.arange(len(u) + 1) * T)
        assert np.abs(_step_through(table1, u, T, fr) - ref).max() < 1e-10
    assert {"stick", "breakaway", "reversal"} <= kinds  # the profiles did exercise every event


def test_long_and_uneven_steps(table1):
    """Wall-clock rigs advance by arbitrary spans (a stalled host: half a second at once)."""
    st = Stepper(table1)
    x0 = np.array([0.1, 0.05, 0.8, 0.2])
    for D in (1e-5, 3.7e-3, 0.5):
        tr = simulate(table1, [2e-3], D, x0=x0)
        assert np.abs(st.advance(x0, 2e-3, D) - tr.x[-1]).max() < 1e-10
    # a long coast ends stuck (inertia 1 stops and stays, no input)
    x = st.advance(x0, 0.0, 0.5)
    assert x[2] == 0.0 and any(kind == "stick" for _, kind in st.events)


def test_bad_duration_refused(table1):
    with pytest.raises(ValueError, match="D must be a positive duration"):
        Stepper(table1).advance(np.zeros(4), 0.0, 0.0)


def test_static_friction_equal_to_coulomb_does_not_chatter():
    """A run whose drawn fs was clipped to its fc (the virtual rig does so when the draw falls
    below): after the profile the spring winds |usum| up through fs = fc at zero velocity. The
    step used to chatter there between stick and break-away (more than 64 events in one 5 ms step,
    the rig's thread died); it slides on, as the whole-profile simulator does."""
    from twomass import Parameters

    plant = Parameters(J1=2e-4, J2=5.35e-4, k=0.308, fc=1.38e-3, fs=1.73e-3)  # not Table I: heavy
    d = min_time(DesignProblem(Parameters(J1=2e-4, J2=5e-4, k=0.35, fc=1.2e-3, fs=1.6e-3), theta_f=2.0, umax=6e-3), T=5e-3)
    u = np.concatenate([d.u, np.zeros(200)])
    fr = Friction(0.001365166295012226, 0.001365166295012226, warp=0.05, phase=0.7692409499564071)
    ref = simulate(plant, u, 5e-3, friction=fr).at(np.arange(len(u) + 1) * 5e-3)
    assert np.abs(_step_through(plant, u, 5e-3, fr) - ref).max() < 1e-10
