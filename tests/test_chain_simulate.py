"""The exact stick–slip simulation of a chain, against two independent references.

* two disks with friction on disk 1: the two-mass simulator (:mod:`twomass.plant.simulate`, its own
  Taylor-series event location and chunked flows) — the same events and states to round-off;
* any chain, friction on any disk: a hybrid integration written here from DESIGN.md §6's equations,
  disk by disk, with :func:`scipy.integrate.solve_ivp` and its event location (no matrix
  exponential, no code of the tool's).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twomass import preset
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.plant.chain import Chain, read_chain
from twomass.plant.chain_simulate import simulate_chain
from twomass.plant.model import Parameters
from twomass.plant.simulate import simulate

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"
LIGHT = ROOT / "docs" / "examples" / "light_plant.toml"


# -- the reference: solve_ivp on the equations, one mode combination at a time -------------------
def _net_torque(chain, u, theta, omega, i):
    """Torque on disk i other than its Coulomb/static friction, from the equations."""
    n, out = chain.n, (u if i == 0 else 0.0) - chain.b[i] * omega[i]
    if i > 0:
        out += chain.k[i - 1] * (theta[i - 1] - theta[i]) + chain.c[i - 1] * (omega[i - 1] - omega[i])
    if i < n - 1:
        out += chain.k[i] * (theta[i + 1] - theta[i]) + chain.c[i] * (omega[i + 1] - omega[i])
    return out


def _reference(chain, u, T, t_end):
    """Hybrid integration: per held sample, solve_ivp in fixed modes with terminal events."""
    n = chain.n
    disks = [i for i in range(n) if chain.fs[i] > 0 or chain.fc[i] > 0]
    x, modes, t, kinds = np.zeros(2 * n), dict.fromkeys(disks, 0), 0.0, []

    def rhs(_, y, torque, modes):
        dy = np.r_[y[n:], np.zeros(n)]
        for i in range(n):
            if modes.get(i) == 0:
                dy[i] = dy[n + i] = 0.0
                continue
            dy[n + i] = (
                _net_torque(chain, torque, y[:n], y[n:], i) - modes.get(i, 0) * chain.fc[i]
            ) / chain.J[i]
        return dy

    def stuck_event(torque, i, sign):
        def event(_, y, *_args):
            return chain.fs[i] - sign * _net_torque(chain, torque, y[:n], y[n:], i)

        return event

    def slide_event(modes, i):
        def event(_, y, *_args):
            return modes[i] * y[n + i]

        return event

    def events(torque, modes):
        out = []
        for i in disks:
            for ev in (
                [stuck_event(torque, i, s) for s in (1, -1)] if modes[i] == 0 else [slide_event(modes, i)]
            ):
                ev.terminal, ev.direction = True, -1
                out.append((i, ev))
        return out

    edges = np.arange(0, t_end + 1e-12, T)
    for j in range(len(edges) - 1):
        torque, end = (u[j] if j < len(u) else 0.0), edges[j + 1]
        while t < end - 1e-13:
            for i in disks:  # a stuck disk whose torque reached fs breaks away
                tau = _net_torque(chain, torque, x[:n], x[n:], i)
                if modes[i] == 0 and abs(tau) >= chain.fs[i] and tau != 0:
                    modes[i] = 1 if tau > 0 else -1
                    kinds.append(("breakaway", i + 1))
            evs = events(torque, dict(modes))
            sol = solve_ivp(
                rhs,
                (t, end),
                x,
                args=(torque, dict(modes)),
                events=[e for _, e in evs],
                rtol=1e-12,
                atol=1e-14,
                method="DOP853",
            )
            x, t = sol.y[:, -1].copy(), sol.t[-1]
            fired = [k for k, te in enumerate(sol.t_events) if te.size]
            if not fired:
                continue
            i = evs[fired[0]][0]
            x[n + i] = 0.0
            tau = _net_torque(chain, torque, x[:n], x[n:], i)
            if modes[i] == 0:
                modes[i] = 1 if tau > 0 else -1
                kinds.append(("breakaway", i + 1))
            elif abs(tau) < chain.fs[i]:
                modes[i] = 0
                kinds.append(("stick", i + 1))
            else:
                modes[i] = -modes[i]
                kinds.append(("reversal", i + 1))
    return x, kinds


def _wobbly(fc, fs, n, seed):
    """A torque with sticks and reversals: noise about the Coulomb level, N·m."""
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal(fc, 1.5 * fs, n), -2 * fs, 3 * fs)


# -- two disks: the two-mass simulator ---------------------------------------------------------------
@pytest.mark.parametrize("plant", ["table1", "light"])
def test_two_disks_are_the_two_mass_simulation(plant):
    if plant == "table1":
        p = preset("table1")
    else:
        chain, _, _ = read_chain(LIGHT)
        p = chain.to_parameters()
    u, T = _wobbly(p.fc, p.fs, 600, seed=1), 1e-3
    a = simulate(p, u, T, t_end=0.8)
    b = simulate_chain(Chain.from_parameters(p), u, T, t_end=0.8)
    assert [e.kind for e in a.events] == [e.kind for e in b.events] and len(a.events) >= 4
    assert {e.kind for e in b.events} >= {"stick", "breakaway", "reversal"}
    assert np.allclose([e.t for e in a.events], [e.t for e in b.events], rtol=0, atol=1e-12)
    times = np.arange(0.0, 0.8, T)
    scale = np.r_[1.0, 1.0, 1.0 / T, 1.0 / T]  # 1e-9 rad, and 1e-9 rad per sample of velocity
    assert np.abs((a.at(times) - b.at(times)) / scale).max() < 1e-9


# -- any chain, friction on any disk: the hybrid solve_ivp reference ------------------------------------
CHAINS = {
    "three, friction on disk 1": Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03),
    "three, friction on disks 1 and 3": Chain(
        J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=(0.02, 0.0, 0.006), fs=(0.03, 0.0, 0.01)
    ),
    "four, damped, friction on disks 1 and 2": Chain(
        J=(2.4e-3, 1.9e-3, 1.6e-3, 1.2e-3),
        k=(2.7, 2.4, 2.0),
        c=(2e-4,) * 3,
        fc=(0.02, 0.004, 0, 0),
        fs=(0.03, 0.008, 0, 0),
    ),
}


@pytest.mark.parametrize("name", list(CHAINS))
def test_a_chain_matches_an_independent_hybrid_integration(name):
    chain, T = CHAINS[name], 2e-3
    u = _wobbly(chain.fc[0], chain.fs[0], 120, seed=3)
    tr = simulate_chain(chain, u, T, t_end=0.4)
    x_ref, kinds = _reference(chain, u, T, 0.4)
    assert [(e.kind, e.disk) for e in tr.events if e.kind != "touch"] == kinds
    assert len(kinds) >= 3
    if len([d for d in tr.friction_disks]) > 1:
        assert {e.disk for e in tr.events} == set(tr.friction_disks), "every friction disk changes mode"
    assert np.allclose(tr.x[-1], x_ref, rtol=0, atol=1e-10)


def test_a_stuck_disk_holds_its_angle_until_its_spring_torque_exceeds_fs():
    chain = CHAINS["three, friction on disks 1 and 3"]
    tr = simulate_chain(chain, np.full(100, 0.1), 2e-3, t_end=0.2)
    first = next(e for e in tr.events if e.disk == 3)
    assert first.kind == "breakaway"
    before = tr.t < first.t - 1e-12
    assert np.all(tr.x[before, 2] == 0.0) and np.all(tr.x[before, 5] == 0.0)
    torque3 = chain.k[1] * (first.x[1] - first.x[2])
    assert torque3 == pytest.approx(chain.fs[2], rel=1e-9)


# -- the designs, simulated exactly ---------------------------------------------------------------
@pytest.mark.parametrize("robust", [(), ("k",)])
def test_a_chain_design_ends_at_rest_at_the_target_in_the_exact_simulation(robust):
    chain, design, _ = read_chain(THREE)
    T = 5e-3  # the file's 2 ms gives the same answer in twice the time
    d = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"], robust=robust), T)
    tr = simulate_chain(chain, d.u, T, t_end=d.tf + 0.5)  # and it stays there
    n, theta_f = chain.n, design["theta_f"]
    assert np.abs(tr.x[-1, :n] - theta_f).max() / theta_f < 1e-9
    assert np.abs(tr.x[-1, n:]).max() * d.tf / theta_f < 1e-9
    assert [e.kind for e in tr.events if e.t < d.tf - 1e-9] == ["breakaway"], "disk 1 never stops before tf"
    assert d.check()["exact_final_error"] < 1e-9


def test_bad_input_is_refused():
    chain = CHAINS["three, friction on disk 1"]
    with pytest.raises(ValueError, match="T must be positive"):
        simulate_chain(chain, [0.1], 0.0)
    with pytest.raises(ValueError, match="u finite"):
        simulate_chain(chain, [np.nan], 1e-3)


def test_a_two_mass_parameters_chain_round_trips():
    p = Parameters(J1=3e-3, J2=2e-3, k=1.5, fc=0.01, fs=0.02, c=1e-4)
    assert Chain.from_parameters(p).to_parameters() == p


# -- twomass simulate --params CHAIN.toml ---------------------------------------------------------------
@pytest.fixture(scope="module")
def three_disk_profile(tmp_path_factory):
    """The three-disk plant's nominal design at 5 ms, as ``design --out`` writes it (CSV + record)."""
    from twomass.cli import main

    out = tmp_path_factory.mktemp("chain") / "p.csv"
    assert main(["design", "--params", str(THREE), "--T", "0.005", "--out", str(out)]) == 0
    return out


def test_simulate_runs_a_chain_design_exactly_and_it_ends_at_rest(cli, three_disk_profile, tmp_path):
    import json

    r = cli(
        "simulate", "--params", THREE, "--profile", three_disk_profile, "--json", "--plot", tmp_path / "r.png"
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["n_disks"] == 3 and out["theta_f_source"].startswith("design record")
    assert max(abs(v) for v in out["final_error"].values()) < 1e-9
    assert out["residual_vibration"]["theta3_p2p"] < 1e-9
    assert out["sticks_before_tf"] == {"disk1": 0} and (tmp_path / "r.png").stat().st_size > 10_000
    assert out["designed_for"]["theta_f"] == 1.0
    text = cli("simulate", "--params", THREE, "--profile", three_disk_profile, "--theta", "0.8")
    assert (
        text.returncode == 0 and "3 disks" in text.stdout and "θ₃" in text.stdout and "--theta" in text.stdout
    )


def test_a_chain_figure_passes_the_figure_check():
    from twomass.analysis.figure_check import check_figure

    chain = CHAINS["three, friction on disks 1 and 3"]
    tr = simulate_chain(chain, _wobbly(chain.fc[0], chain.fs[0], 100, seed=2), 2e-3, t_end=0.3)
    plot = tr.plot(theta_f=0.1)
    assert check_figure(plot.figure) == []
    assert [t.get_text() for t in plot.axes[0].get_legend().get_texts()] == ["θ₁", "θ₂", "θ₃", "θf"]


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--plant-error", "k=0.1"], "--plant-error is not applied to a chain"),
        (["--feedback", "law.json"], "feedback law not found: law.json"),
        (["--settle", "-1"], "--settle"),
    ],
)
def test_simulate_refuses_what_a_chain_simulation_does_not_apply(cli, three_disk_profile, extra, words):
    r = cli("simulate", "--params", THREE, "--profile", three_disk_profile, *extra)
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_simulate_refuses_a_chain_without_a_target_and_a_profile_for_another_chain(
    cli, three_disk_profile, tmp_path
):
    bare = tmp_path / "bare.toml"
    bare.write_text("J = [2e-3, 2e-3, 2e-3]\nk = [2.0, 2.0]\nfc = 0.01\nfs = 0.02\n")
    alone = tmp_path / "alone.csv"
    alone.write_text(three_disk_profile.read_text())
    r = cli("simulate", "--params", bare, "--profile", alone)
    assert r.returncode == 2 and "--theta is not given" in r.stderr, r.stderr
    four = tmp_path / "four.toml"
    four.write_text("J = [2e-3, 2e-3, 2e-3, 2e-3]\nk = [2.0, 2.0, 2.0]\nfc = 0.01\nfs = 0.02\n")
    r = cli("simulate", "--params", four, "--profile", three_disk_profile)
    assert r.returncode == 2 and "designed for 3 disks" in r.stderr, r.stderr


def test_a_bad_design_record_beside_the_profile_is_refused_naming_the_key(cli, three_disk_profile, tmp_path):
    import json

    profile = tmp_path / "p.csv"
    profile.write_text(three_disk_profile.read_text())
    record = json.loads(three_disk_profile.with_suffix(".chain.json").read_text())
    for key, value, words in (("n_disks", "three", "n_disks = 'three'"), ("T", -1, "T = -1: must be positive")):
        profile.with_suffix(".chain.json").write_text(json.dumps({**record, key: value}))
        r = cli("simulate", "--params", THREE, "--profile", profile)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_chain_says_every_disk_with_friction_and_its_damping():
    """What a chain was computed for travels in its one-line description: friction on another disk
    and the springs' damping are named, not left out."""
    chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), c=(1e-4, 0.0), fc=(0.02, 0.0, 0.006), fs=(0.03, 0.0, 0.01))
    said = chain.describe()
    assert said.startswith("3 disks: J 0.0024 N·m·s², 0.0019 N·m·s², 0.0019 N·m·s²; k 2.7 N·m/rad, 2.6 N·m/rad")
    assert "c 0.0001 N·m·s/rad, 0 N·m·s/rad" in said
    assert said.endswith("fc 20 mN·m, fs 30 mN·m on disk 1, fc 6 mN·m, fs 10 mN·m on disk 3")
    assert "on disk 2" not in said and "b " not in said
