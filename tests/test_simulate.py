import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.design.lp import simulate_discrete
from twomass.plant.simulate import Friction, hold_average, keep_every, simulate, simulate_ivp


@pytest.fixture(scope="module")
def designs(table1):
    return {
        "nominal": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=1e-3),
        "robust": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=1e-3),
    }


@pytest.mark.parametrize("which", ["nominal", "robust"])
def test_reproduces_lp_prediction(table1, designs, which):
    d = designs[which]
    tr = simulate(table1, d.u, d.T, t_end=d.tf + 0.01)
    x_lp = simulate_discrete(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), d.T, d.u)
    x_sim = tr.at(np.arange(d.N + 1) * d.T)
    scale = np.abs(x_lp).max(axis=0)
    assert np.all(np.abs(x_sim - x_lp) <= 1e-9 * scale)
    assert [e.kind for e in tr.events] == ["breakaway", "stick"]  # no stop until the end
    assert tr.events[-1].t == pytest.approx(d.tf, abs=1e-9)


@pytest.mark.parametrize(
    "change",
    [{"fc": 1.2}, {"fc": 0.8, "fs": 0.9}, {"k": 0.9}, {"c": None}],
)
def test_agrees_with_solve_ivp(table1, designs, change):
    """Off-design plants stick, slip and reverse; both integrators must agree."""
    kw = {n: getattr(table1, n) * f for n, f in change.items() if f is not None}
    if "c" in change:
        kw["c"] = 2e-5
    p = table1.replace(**kw)
    u = designs["nominal"].u
    tr = simulate(p, u, 1e-3, t_end=1.2)
    t_ref, x_ref, ev_ref = simulate_ivp(p, u, 1e-3, t_end=1.2)
    assert [e.kind for e in tr.events] == [k for _, k in ev_ref]
    assert np.allclose([e.t for e in tr.events], [t for t, _ in ev_ref], atol=1e-9)
    x = tr.at(t_ref)
    assert np.all(np.abs(x - x_ref) <= 1e-6 * np.abs(x_ref).max(axis=0) + 1e-12)
    assert len(tr.events) > 2  # something happened besides start and stop


@pytest.mark.parametrize("fc", [1.0, 1.2])
def test_samples_held_in_pieces_move_as_the_whole_samples(table1, designs, fc):
    """Each 1 ms sample played as equal pieces (4 of 0.25 ms, 3 of 1/3 ms, or whole, in runs):
    the non-uniform schedule, whose runs of equal pieces share one stacked flow, gives the
    uniform simulation's motion, events included (at +20 % friction inertia 1 sticks and slips)."""
    p = table1.replace(fc=table1.fc * fc)
    u = designs["nominal"].u
    split = np.resize([4, 4, 4, 3, 3, 1, 1, 1, 1, 1], len(u))  # runs of each kind of piece
    split[: len(u) // 3] = 4
    pieces_u = np.repeat(u, split)
    pieces_d = np.repeat(1e-3 / split, split)
    whole = simulate(p, u, 1e-3, t_end=1.2)
    cut = simulate(p, pieces_u, 1e-3, t_end=1.2, durations=pieces_d)
    assert [e.kind for e in cut.events] == [e.kind for e in whole.events]
    assert np.allclose([e.t for e in cut.events], [e.t for e in whole.events], atol=1e-12)
    t = np.linspace(0.0, 1.2, 2401)
    x, x_whole = cut.at(t), whole.at(t)
    assert np.all(np.abs(x - x_whole) <= 1e-11 * np.abs(x_whole).max(axis=0) + 1e-15)
    if fc != 1.0:
        assert len(whole.events) > 2  # a stop and a break-away inside the move


def test_torque_below_stiction_moves_nothing(table1):
    tr = simulate(table1, np.full(300, 0.99 * table1.fs), 1e-3)
    assert tr.events == [] and np.all(tr.x == 0) and np.all(tr.mode == 0)


def test_slow_ramp_breaks_away_at_fs(table1):
    T = 1e-3
    u = np.linspace(0, 2 * table1.fs, 2001)
    tr = simulate(table1, u, T)
    first = tr.events[0]
    assert first.kind == "breakaway"
    j = int(round(first.t / T))
    assert u[j] >= table1.fs > u[j - 1]


def test_breakaway_inside_a_sample_from_the_spring(table1):
    """Stuck inertia 1, a swinging inertia 2: the spring alone breaks it loose."""
    x0 = [0.0, 0.3, 0.0, 0.0]  # the spring pulls inertia 1 forward with 3e-3 N·m > fs
    tr = simulate(table1, np.zeros(50), 1e-3, x0=x0)
    assert tr.events[0].kind == "breakaway" and tr.events[0].t == 0.0 and tr.mode[0] == 1
    tr = simulate(table1, np.zeros(50), 1e-3, x0=[0.0, -0.3, 0.0, 0.0])
    assert tr.mode[0] == -1
    x0 = [0.0, 0.1, 0.0, 3.0]  # 1e-3 N·m now, growing as theta2 swings away
    tr = simulate(table1, np.zeros(300), 1e-3, x0=x0)
    e = tr.events[0]
    assert e.kind == "breakaway" and 0 < e.t < 0.3
    assert abs(table1.k * (e.x[0] - e.x[1])) == pytest.approx(table1.fs, rel=1e-9)


def test_free_motion_conserves_momentum_and_energy(table1):
    """Frictionless, undamped: momentum and energy are constants of the motion."""
    p = table1.replace(fc=0, fs=0)
    x0 = [0.0, 0.05, 0.5, 0.0]
    tr = simulate(p, np.zeros(1000), 1e-3, x0=x0)
    x = tr.resample(1e-3).x
    mom = p.J1 * x[:, 2] + p.J2 * x[:, 3]
    energy = 0.5 * (p.J1 * x[:, 2] ** 2 + p.J2 * x[:, 3] ** 2 + p.k * (x[:, 0] - x[:, 1]) ** 2)
    assert np.ptp(mom) <= 1e-12 * abs(mom[0])
    assert np.ptp(energy) <= 1e-10 * energy[0]


def test_friction_dissipates_energy_until_it_sticks(table1):
    """Coasting: friction takes energy while inertia 1 slides; once it sticks the
    (undamped) inertia 2 keeps swinging on the spring with constant energy."""
    tr = simulate(table1, np.zeros(2000), 1e-3, x0=[0, 0, 2.0, 2.0])
    smp = tr.resample(1e-3)
    x = smp.x
    energy = 0.5 * (table1.J1 * x[:, 2] ** 2 + table1.J2 * x[:, 3] ** 2 + table1.k * (x[:, 0] - x[:, 1]) ** 2)
    assert np.all(np.diff(energy) <= 1e-15 * energy[0])
    assert tr.mode[-1] == 0 and tr.events[-1].kind == "stick"
    held = smp.t > tr.events[-1].t
    assert np.ptp(energy[held]) <= 1e-9 * energy[0] and energy[-1] < 0.5 * energy[0]


def test_warp_chunked_equals_sequential(table1, designs):
    fr = Friction(table1.fc, table1.fs, 0.1, 0.7)
    a = simulate(table1, designs["nominal"].u, 1e-3, t_end=1.5, friction=fr)
    b = simulate(table1, designs["nominal"].u, 1e-3, t_end=1.5, friction=fr, chunk=1)
    assert [e.kind for e in a.events] == [e.kind for e in b.events]
    assert np.allclose(a.x[-1], b.x[-1], atol=1e-12)


def test_trajectory_outputs(table1, designs):
    tr = simulate(table1, designs["robust"].u, 1e-3, t_end=1.0)
    df = tr.to_frame()
    assert {"t", "u", "theta1", "omega1", "mode", "spring_torque"} <= set(df.columns)
    smp = tr.resample(2e-3)
    assert smp.t[1] == pytest.approx(2e-3) and smp.x.shape == (len(smp.t), 4)
    assert len(tr.plot()) == 3
    with pytest.raises(ValueError, match="times must lie"):
        tr.at([2.0])


def test_bad_input(table1):
    with pytest.raises(ValueError, match="T must be a positive step"):
        simulate(table1, [1e-3], 0)
    with pytest.raises(ValueError, match="u must be finite"):
        simulate(table1, [np.nan], 1e-3)


def _residual(table1, u, T):
    tr = simulate(table1, u, T, t_end=len(u) * T + 1.0)
    smp = tr.resample(1e-3)
    after = smp.t >= len(u) * T
    return abs(smp.x[after, 1].mean() - 1.0), np.ptp(smp.x[after, 1])


@pytest.mark.parametrize("robust", [(), ("k",)])
def test_hardware_period_profiles(table1, robust):
    """A 1 ms design played at 5 ms: keeping every 5th sample (the paper) or averaging
    each block leaves vibration and error; designing at 5 ms directly, with omega1 kept
    positive between the samples too, lands on the target exactly."""
    d1 = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust), T=1e-3)
    d5 = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust), T=5e-3)
    err_keep, vib_keep = _residual(table1, keep_every(d1.u, 5), 5e-3)
    err_avg, vib_avg = _residual(table1, hold_average(d1.u, 5), 5e-3)
    err_d5, vib_d5 = _residual(table1, d5.u, 5e-3)
    assert err_d5 < 0.1 * min(err_keep, err_avg)
    assert vib_d5 < 0.1 * min(vib_keep, vib_avg)
    assert err_d5 < 1e-9  # rad: inertia 1 never stops before tf, so the LP's model holds
    # the paper's shortcut misses by more than 1 %; averaging depends on the vertex the 1 ms LP
    # returned (measured 1.4 % nominal, 0.01 % robust), so it is not asserted
    assert err_keep > 0.01


def test_profile_resampling_helpers():
    u = np.arange(12.0)
    assert keep_every(u, 5).tolist() == [0, 5, 10]
    assert hold_average(u, 5).tolist() == [2.0, 7.0, (10 + 11) / 5]
    with pytest.raises(ValueError, match="positive integer"):
        keep_every(u, 0)


@pytest.mark.parametrize("plant", ["table1", "stiff"])
def test_one_off_flows_are_the_matrix_exponential(table1, plant):
    """An event's flow (the Taylor sum) is expm's to rounding, on Table I and a stiff, light plant."""
    from scipy.linalg import expm

    from twomass.plant.simulate import ONCE_RADIUS, _flows

    p = table1 if plant == "table1" else table1.replace(J1=table1.J1 / 4, J2=table1.J2 / 4, k=4 * table1.k)
    flows = _flows(p)
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = flows.A, flows.B
    longest = ONCE_RADIUS / flows.radius
    for tau in (0.0, 1e-9, 0.37 * longest, longest, 3 * longest):  # the last is expm's own
        E = expm(M * tau)
        Phi, gam = flows.slide_once(tau)
        assert np.abs(Phi - E[:4, :4]).max() <= 1e-14 * np.abs(E[:4, :4]).max()
        assert np.abs(gam - E[:4, 4]).max() <= 1e-14 * np.abs(E[:4, 4]).max()
        Es = expm(flows.As * tau)
        assert np.abs(flows.stuck_once(tau) - Es).max() <= 1e-14 * np.abs(Es).max()
