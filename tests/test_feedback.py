"""Feedback beside the feedforward: the law's stability and margins checked against its own sample
loop, the hold that breaks stiction, anti-windup, the law file, the refusals, the virtual rig and the
simulation agreeing on the same draws, and the safe stop with the law on."""

import json
import math

import numpy as np
import pytest

from twomass import DesignProblem, Parameters, min_time
from twomass.design.closed_loop import Tracker, closed_loop_experiments, play, reference
from twomass.design.feedback import FeedbackLaw, Weights, check, design_law
from twomass.plant.experiments import Variation, virtual_experiments
from twomass.plant.model import state_space, zoh

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

T = 5e-3
LIGHT = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)


@pytest.fixture(scope="module")
def law(table1):
    return design_law(table1, T, 3.8e-3)


@pytest.fixture(scope="module")
def nominal(table1):
    return min_time(DesignProblem(table1, 1.0, 3.8e-3), T=T)


def _linear_decay(law, params, gain: float, steps: int = 4000) -> float:
    """The Tracker's own sample loop on the frictionless, unquantised ZOH plant from an initial
    error, the actuator's gain ``gain`` (the plant gets ``gain`` times the torque the law sends and
    believes): the error's growth per sample over the last 1000."""
    Ad, Bd = zoh(*state_space(params), law.T)
    unclamped = FeedbackLaw(law.T, 1e9, law.K, law.L, steps * law.T, law.plant, law.weights)  # on throughout
    tr = Tracker(unclamped, np.zeros(steps), np.zeros((2 * steps + 1, 4)))
    x = np.array([0.01, -0.01, 0.0, 0.0])
    norms = []
    for k in range(steps):
        u = tr.torque(k)
        tr.observe(k, x[0], x[1])
        x = Ad @ x + Bd[:, 0] * gain * u
        norms.append(np.abs(x).max())
    return (norms[-1] / norms[-1001]) ** (1 / 1000) if norms[-1001] > 0 else 0.0


def test_stable_with_margins_and_the_sample_loop_agrees(law, table1):
    a = check(law)
    assert a["stable"] and a["gain_margin"] >= 2 and a["phase_margin"] >= 30 and a["delay_samples"] >= 1
    assert set(a["spectral_radius"]) == {"nominal", "k-30%", "k+30%", "delay+1"}
    assert all(m["gain_margin"] >= 2 and m["phase_margin"] >= 30 for m in a["margins_off"].values())
    # the closed-loop poles (python-control's feedback of the state-space law) against the Tracker's
    # own loop: the same decay rate, and the gain margin where the loop really turns unstable
    assert _linear_decay(law, table1, 1.0) == pytest.approx(a["spectral_radius"]["nominal"], abs=2e-3)
    assert _linear_decay(law, table1, 0.95 * a["gain_margin"]) < 1.0
    assert _linear_decay(law, table1, 1.05 * a["gain_margin"]) > 1.0


def test_phase_margin_matches_python_controls_where_it_is_well_posed(table1):
    """On a single crossover python-control's stability_margins and ours agree."""
    import control

    from twomass.design.feedback import _controller, _phase_margin, _plant

    soft = design_law(table1, T, 3.8e-3, Weights(torque=1e4))
    G = -(_controller(soft) * _plant(soft.plant, soft.T))
    _, pm_ref, _, _, wc_ref, _ = control.stability_margins(G, method="frd")
    pm, wc, _ = _phase_margin(soft)
    assert wc == pytest.approx(wc_ref, rel=2e-3) and pm == pytest.approx(pm_ref, abs=0.2)


def test_the_margins_agree_with_python_controls_on_the_default_law_too(law):
    """Table I's default law crosses 1 at three frequencies: python-control's stability_margins on
    ``loop_gain`` (its frequency-response method) gives the same gain and phase margins as assess."""
    import control

    from twomass.design.feedback import assess, loop_gain

    G = loop_gain(law)
    assert G.dt == law.T and (G.ninputs, G.noutputs) == (1, 1)
    gm_ref, pm_ref, _, _, wc_ref, _ = control.stability_margins(G, method="frd")
    a = assess(law)
    assert a["gain_margin"] == pytest.approx(gm_ref, rel=1e-3)
    assert a["phase_margin"] == pytest.approx(pm_ref, abs=0.2) and a["crossover"] == pytest.approx(wc_ref, rel=2e-3)


def test_an_unstable_law_is_refused_with_its_numbers(law):
    hot = FeedbackLaw(law.T, law.umax, law.K * 5, law.L, law.settle, law.plant, law.weights)
    with pytest.raises(ValueError, match=r"refused: nominal: spectral radius \d+\.\d+ >= 1"):
        check(hot)


def test_the_law_beats_the_friction_floor_on_the_same_draws(law, table1, nominal):
    """25 runs on the draws of the open-loop runs: every final error within 2 % of theta_f with the
    law (open loop: up to tens of %), the torque within its range in every sample."""
    var = Variation(settle=1.0)
    open_rs = virtual_experiments(table1, nominal.u, T, theta_f=1.0, runs=25, seed=1, variation=var)
    closed = closed_loop_experiments(law, table1, nominal.u, theta_f=1.0, runs=25, seed=1, variation=var)
    for a, b in zip(open_rs.runs, closed.runs, strict=True):
        assert a.meta["friction"] == b.meta["friction"]  # paired: the same draw
    open_err = np.array([r.theta1[-1] - 1.0 for r in open_rs.runs])
    err1 = np.array([r.data["theta1_true"].iloc[-1] - 1.0 for r in closed.runs])
    assert np.abs(open_err).max() > 0.1
    assert np.abs(err1).max() < 0.02
    assert max(np.abs(r.u).max() for r in closed.runs) <= law.umax
    assert closed.meta["feedback"]["K"] == law.K.tolist()


def test_the_hold_breaks_static_friction(law, table1):
    """Inertia 1 at rest 3 mrad short of where the law holds it: the proportional torque (0.1 mN·m)
    cannot break fs = 1.58 mN·m, so the integral builds torque until inertia 1 breaks away, and
    again after each stop, until it rests within two encoder counts of the target."""
    target, count = 0.003, 2 * math.pi / 8192
    assert abs(law.K[0] * target) < 0.1 * table1.fs
    xs = np.tile([target, target, 0.0, 0.0], (400, 1))
    r = play(law, table1, np.zeros(1), target, x_star=xs, after=1.9)
    moving = np.abs(np.diff(r.x[:, 0])) > 1e-12
    starts = np.nonzero(np.diff(moving.astype(int)) == 1)[0] + 1
    assert starts.size >= 1 and r.t[starts[0]] > 0.1  # not at once: the integral had to build
    assert np.all(np.abs(r.u[starts]) > 0.9 * table1.fs)  # each break-away at static friction
    assert abs(r.x[-1, 0] - target) <= 2 * count


def test_anti_windup_holds_the_integral_while_clipped(law):
    tr = Tracker(FeedbackLaw(law.T, 1e-4, law.K, law.L, 1.0, law.plant), np.zeros(10), np.zeros((400, 4)))
    tr.torque(0)
    tr.observe(0, -0.5, -0.5)  # far behind: the first sample's torque was 0, not clipped, so it integrates
    q0 = tr._q
    for k in range(1, 50):
        assert tr.torque(k) == pytest.approx(1e-4)  # clipped from here on
        tr.observe(k, -0.5, -0.5)
    assert q0 != 0 and tr._q == q0  # not integrated while clipped


def test_garbage_never_reaches_the_law(law):
    tr = Tracker(law, np.zeros(10), np.zeros((300, 4)))
    tr.torque(0)
    with pytest.raises(ValueError, match="not finite"):
        tr.observe(0, float("nan"), 0.0)


def test_off_after_the_settle_window(law, table1, nominal):
    r = play(law, table1, nominal.u, 1.0, after=2.0)
    off = r.t >= r.tf + law.settle - 1e-12
    assert np.all(r.u[off] == 0.0) and np.any(r.u[(r.t >= r.tf) & ~off] != 0.0)


def test_law_file_round_trip_and_refusals(law, tmp_path):
    p = tmp_path / "law.toml"
    p.write_text(law.to_toml())
    back = FeedbackLaw.from_toml(p)
    assert np.array_equal(back.K, law.K) and np.array_equal(back.L, law.L) and back.T == law.T
    assert back.plant == law.plant and back.weights == law.weights
    bad = tmp_path / "bad.toml"
    bad.write_text(law.to_toml().replace("[law]", "[law]\ngain = 2"))
    with pytest.raises(ValueError, match=r"unknown key \[law\] gain"):
        FeedbackLaw.from_toml(bad)
    with pytest.raises(ValueError, match="weights must be NAME=VALUE"):
        Weights.parse("speed=3")
    odd = tmp_path / "odd.toml"
    odd.write_text(law.to_toml().replace("[plant]", "[plant]\nmass = 3"))
    with pytest.raises(ValueError, match=r"unknown key \[plant\] mass"):
        FeedbackLaw.from_toml(odd)


def test_a_plant_that_is_not_table1(nominal):
    law = design_law(LIGHT, 4e-3, 8e-3)
    assert check(law)["stable"]
    d = min_time(DesignProblem(LIGHT, 2.5, 8e-3), T=4e-3)
    rs = closed_loop_experiments(law, LIGHT, d.u, theta_f=2.5, runs=10, seed=2)
    assert max(abs(r.data["theta1_true"].iloc[-1] - 2.5) for r in rs.runs) < 0.02 * 2.5


def test_virtual_rig_in_lockstep_plays_the_law_as_the_simulation(tmp_path, law, table1, nominal):
    """The rig's sample loop with the law, on the lockstep virtual rig, meets the same draws as the
    simulation and lands where it does (the rig rounds torques to its command units, so the hold's
    break-aways may come a sample apart)."""
    from twomass.rig.config import RigConfig
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import run_experiment
    from twomass.rig.virtual_rig import VirtualRig

    cfg = RigConfig()
    xs = reference(table1, nominal.u, T, 1.0, len(nominal.u) + math.ceil((law.settle + 0.5) / T))
    with VirtualRig(table1, cfg, seed=3) as vr, MvpRig(vr.port, cfg) as rig:
        rig_rs = run_experiment(rig, nominal.u, T, tmp_path / "rig", config=cfg, repeat=2, settle=0.5,
                                controller=lambda: Tracker(law, nominal.u, xs))
        assert vr.u == 0.0 and not vr.enabled
    sim = closed_loop_experiments(law, table1, nominal.u, theta_f=1.0, runs=2, seed=3,
                                  variation=Variation(settle=0.5), out=tmp_path / "sim")
    q = cfg.rad_per_count
    for a, b in zip(rig_rs.runs, sim.runs, strict=True):
        assert a.meta["friction"] == b.meta["friction"] and len(a.t) == len(b.t)
        assert abs(a.theta1[-1] - b.theta1[-1]) <= 2 * q + 1e-12  # they end where the other does
        assert np.abs(a.theta1 - b.theta1).max() <= 8 * q + 1e-12  # and never part by more than 8 counts


def test_safe_stop_with_the_law_on(tmp_path, law, table1, nominal):
    from twomass.rig.config import RigConfig
    from twomass.rig.interface import RigError
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import run_experiment
    from twomass.rig.virtual_rig import Faults, VirtualRig
    from twomass.storage.runs import load

    cfg = RigConfig()
    xs = reference(table1, nominal.u, T, 1.0, len(nominal.u) + 400)
    with VirtualRig(table1, cfg, seed=1, faults=Faults(stuck_encoder=40)) as vr, MvpRig(vr.port, cfg) as rig:
        with pytest.raises(RigError, match="stuck encoder"):
            run_experiment(rig, nominal.u, T, tmp_path / "s", config=cfg, repeat=1, settle=0.5,
                           controller=lambda: Tracker(law, nominal.u, xs))
        assert vr.u == 0.0 and not vr.enabled
    run = load(tmp_path / "s").runs[0]
    assert not run.complete and "stuck encoder" in run.meta["reason"]


def test_a_law_beyond_the_rigs_torque_limit_is_refused_before_enable(tmp_path, law, table1, nominal):
    from twomass.rig.config import RigConfig
    from twomass.rig.mvp import MvpRig
    from twomass.rig.runner import RunRefused, run_experiment
    from twomass.rig.virtual_rig import VirtualRig

    cfg = RigConfig(torque_limit=3.5e-3)
    small = nominal.u * 3.4 / 3.8
    xs = reference(table1, small, T, 1.0, len(small) + 400)
    with VirtualRig(table1, cfg, seed=1) as vr, MvpRig(vr.port, cfg) as rig:
        with pytest.raises(RunRefused, match="exceeds the rig's torque_limit"):
            run_experiment(rig, small, T, tmp_path / "x", config=cfg, repeat=1,
                           controller=lambda: Tracker(law, small, xs))
        assert not vr.enabled


def test_commands(cli, tmp_path):
    law_path = tmp_path / "law.toml"
    out = cli("feedback", "--out", str(law_path), "--json")
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["T"] == 5e-3 and got["stable"] and got["plant_source"].startswith("preset table1")
    again = cli("feedback", "--out", str(law_path))
    assert again.returncode == 2 and "exists" in again.stderr
    hot = cli("feedback", "--weights", "observer=100")  # an observer too fast for one sample of delay
    assert hot.returncode == 1 and "feedback law refused" in hot.stderr
    profile = tmp_path / "nom.csv"
    assert cli("design", "--T", "0.005", "--out", str(profile)).returncode == 0
    sim = cli("simulate", "--profile", str(profile), "--feedback", str(law_path), "--runs", "5", "--json",
              "--out", str(tmp_path / "fb"))
    assert sim.returncode == 0, sim.stderr
    runs = json.loads(sim.stdout)["runs"]
    assert max(abs(r["error1"]) for r in runs) < 0.02
    seen = cli("analyze", str(tmp_path / "fb"), "--json")
    assert seen.returncode == 0, seen.stderr
    fb = json.loads(seen.stdout)["sets"][0]["feedback"]
    assert fb["hold_s"] == 1.0 and 0 < fb["share_median"] <= fb["share_max"] < 1 and 0 < fb["active_s_max"] <= 1.0
    assert "with a feedback law: the correction is" in cli("analyze", str(tmp_path / "fb")).stdout
    slow = tmp_path / "slow.csv"
    assert cli("design", "--T", "0.01", "--out", str(slow)).returncode == 0
    wrong = cli("simulate", "--profile", str(slow), "--feedback", str(law_path))
    assert wrong.returncode == 2 and "period of 0.005 s, the profile's is 0.01 s" in wrong.stderr
    # a PID in place of the LQR: written with its gains, played by simulate, its budget replayed with it
    pid_path = tmp_path / "pid.toml"
    pid = cli("feedback", "--pid", "0.002,0.003,0.001", "--out", str(pid_path), "--json")
    assert pid.returncode == 0, pid.stderr
    got = json.loads(pid.stdout)
    assert got["form"] == "pid" and got["pid"] == [0.002, 0.003, 0.001] and got["K"][5] == 0.003
    assert "pid = [0.002, 0.003, 0.001]" in pid_path.read_text()
    sim = cli("simulate", "--profile", str(profile), "--feedback", str(pid_path), "--runs", "3", "--json",
              "--out", str(tmp_path / "pid_runs"))
    assert sim.returncode == 0, sim.stderr
    seen = json.loads(cli("analyze", str(tmp_path / "pid_runs"), "--json").stdout)["sets"][0]
    assert seen["error_budget"]["closed_loop"] and seen["feedback"]["hold_s"] == 1.0
    for args, code, words in (
        (["--pid", "0.04,0.1,0.004"], 1, "spectral radius"),
        (["--pid", "0.04,0.1"], 2, "three finite non-negative numbers"),
        (["--pid", "0.002,0.003,0.001", "--weights", "angle=1"], 2, "only the observer weight"),
    ):
        bad = cli("feedback", *args)
        assert bad.returncode == code and words in bad.stderr, bad.stderr


def test_the_study_compares_rows_on_the_same_draws(table1, law):
    from twomass.analysis.feedback import ROWS, rigid_body_reference, study
    from twomass.analysis.paired import paired_change

    s = study(table1, 1.0, 3.8e-3, T, law, runs=8, k_errors=(0.0,), plant="preset table1")
    assert list(s.measures[0.0]) == list(ROWS)
    ch = s.changes("open-loop robust", "robust + feedback")
    by = {r.measure: r for r in ch.rows}
    assert by["|final error of inertia 1|"].verdict == "better" and by["|final error of inertia 1|"].high < 0
    assert by["residual vibration, theta2 p-p"].verdict == "better"
    assert by["torque used, integral of |u|"].verdict == "worse"  # the law's work is not free
    assert s.median(0.0, "robust + feedback", "move_time") == pytest.approx(s.tf["robust"] + law.settle)
    assert "| nominal + feedback |" in s.table(0.0)
    # the open-loop rows are the profiles alone: the torque is the profile's, sample for sample
    r = s.runs[0.0]["open-loop nominal"][0]
    assert np.array_equal(r.u[: len(r.u_star)], r.u_star)
    x = rigid_body_reference(1.0, 0.5, 0.01, 60)
    assert x[0, 0] == 0 and x[-1, 0] == pytest.approx(1.0) and x[-1, 2] == 0 and np.all(np.diff(x[:, 0]) >= 0)
    with pytest.raises(ValueError, match="pairs need the same runs"):
        paired_change("x", "rad", [1, 2], [1, 2, 3])
    plot = s.plot("nominal + feedback")
    assert len(plot.axes) == 2 and plot.lines


def test_rig_run_and_loop_with_the_law(cli, rig_sim, tmp_path):
    """``rig run --feedback`` in one process against ``rig-sim`` in another; ``loop --feedback`` on a
    virtual rig; both record the law; a law for another period is refused before the port opens."""
    law_path, profile, slow = tmp_path / "law.toml", tmp_path / "nom.csv", tmp_path / "slow.csv"
    assert cli("feedback", "--out", str(law_path)).returncode == 0
    assert cli("design", "--T", "0.005", "--out", str(profile)).returncode == 0
    assert cli("design", "--T", "0.01", "--out", str(slow)).returncode == 0
    port = rig_sim("--seed", "3")
    r = cli("rig", "run", "--port", port, "--profile", profile, "--feedback", law_path, "--repeat", 2,
            "--out", tmp_path / "runs", "--pause", 0.1, "--settle", 0.3, timeout=120)
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "runs" / "runset.json").read_text())
    assert meta["feedback"]["file"] == str(law_path) and meta["feedback"]["settle"] == 1.0
    from twomass.storage.runs import load

    runs = load(tmp_path / "runs").complete_runs
    assert len(runs) == 2 and all(abs(run.theta1[-1] - 1.0) < 0.02 for run in runs)
    wrong = cli("rig", "run", "--port", "/dev/null", "--profile", slow, "--feedback", law_path,
                "--out", tmp_path / "never")
    assert wrong.returncode == 2 and "period of 0.005 s" in wrong.stderr and not (tmp_path / "never").exists()
    loop = cli("loop", "--virtual", str(_table1_file()), "--rounds", "1", "--repeat", "3", "--out",
               str(tmp_path / "loop"), "--feedback", str(law_path), "--json", timeout=300)
    assert loop.returncode == 0, loop.stderr
    man = json.loads((tmp_path / "loop" / "round_1" / "maneuver" / "runset.json").read_text())
    ramp = json.loads((tmp_path / "loop" / "round_1" / "ramp" / "runset.json").read_text())
    assert "feedback" in man and "feedback" not in ramp  # the ramps are open loop


def _table1_file():
    from twomass.plant.model import preset_path

    return preset_path("table1")


def test_a_reference_shorter_than_the_hold_is_refused(law):
    with pytest.raises(ValueError, match="x_star has 100 samples; the profile and the law's hold need 210"):
        Tracker(law, np.zeros(10), np.zeros((100, 4)))


def test_the_record_a_set_keeps_reads_back_as_the_law(law):
    from twomass.design.closed_loop import law_record

    back = FeedbackLaw.from_record(law_record(law))
    assert np.array_equal(back.K, law.K) and np.array_equal(back.L, law.L)
    assert (back.T, back.umax, back.settle, back.plant, back.weights) == (
        law.T, law.umax, law.settle, law.plant, law.weights)
    with pytest.raises(ValueError, match="plant must be a table"):
        FeedbackLaw.from_record({**law_record(law), "plant": "table1"})
    with pytest.raises(ValueError, match=r"\[law\] K is missing"):
        FeedbackLaw.from_record({k: v for k, v in law_record(law).items() if k != "K"})
    with pytest.raises(ValueError, match="must be a table"):
        FeedbackLaw.from_record("a law")
    for key, value in (("settle", -0.5), ("T", 0.0), ("umax", -1.0)):  # a negative hold was let through
        with pytest.raises(ValueError, match=rf"\[law\] {key} = {value!r}: must be (non-negative|positive)"):
            FeedbackLaw.from_record({**law_record(law), key: value})


def test_a_pid_law_is_checked_played_and_kept_like_the_lqr(law, table1, nominal, tmp_path):
    """``pid_law``: K is [kp, 0, kd, 0, 0, ki] beside the Kalman observer; gains that keep the margins
    pass, gains that do not are refused with their numbers. On the open-loop runs' draws the PID
    narrows the worst final error (open loop: over 10 %) and the LQR law narrows it further.
    The file and the run set's record read back as the same PID; a K that is not the PID's, or an
    LQR weight in a PID file, is refused."""
    from twomass.design.closed_loop import law_record
    from twomass.design.feedback import assess, pid_law

    pid = pid_law(table1, T, 3.8e-3, 0.002, 0.003, 0.001)
    assert pid.K.tolist() == [0.002, 0.0, 0.001, 0.0, 0.0, 0.003] and np.array_equal(pid.L, law.L)
    a = check(pid)
    assert a["gain_margin"] > 2 and a["phase_margin"] > 30
    assert a["spectral_radius"]["nominal"] > assess(law)["spectral_radius"]["nominal"]  # slower than the LQR
    with pytest.raises(ValueError, match="spectral radius"):
        check(pid_law(table1, T, 3.8e-3, 0.04, 0.1, 0.004))
    with pytest.raises(ValueError, match="kp and ki are both 0"):
        pid_law(table1, T, 3.8e-3, 0.0, 0.0, 0.001)

    var = Variation(settle=1.0)
    runs = 10
    open_rs = virtual_experiments(table1, nominal.u, T, theta_f=1.0, runs=runs, seed=3, variation=var)
    worst = {"open": max(abs(r.theta1[-1] - 1.0) for r in open_rs.runs)}
    for name, lw in (("pid", pid), ("lqr", law)):
        rs = closed_loop_experiments(lw, table1, nominal.u, theta_f=1.0, runs=runs, seed=3, variation=var)
        worst[name] = max(abs(r.data["theta1_true"].iloc[-1] - 1.0) for r in rs.runs)
        assert max(np.abs(r.u).max() for r in rs.runs) <= lw.umax
    assert worst["open"] > 0.1 and worst["pid"] < 0.5 * worst["open"] and worst["lqr"] < worst["pid"], worst

    path = tmp_path / "pid.toml"
    path.write_text(pid.to_toml())
    back = FeedbackLaw.from_toml(path)
    assert back.pid == (0.002, 0.003, 0.001) and np.array_equal(back.K, pid.K)
    assert FeedbackLaw.from_record(law_record(pid)).pid == pid.pid
    text = pid.to_toml()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("K = [0.002,", "K = [0.003,"))
    with pytest.raises(ValueError, match="is not the PID's"):
        FeedbackLaw.from_toml(bad)
    (tmp_path / "bad2.toml").write_text(text.replace("[weights]\n", "[weights]\nangle = 1.0\n"))
    with pytest.raises(ValueError, match="only the observer weight"):
        FeedbackLaw.from_toml(tmp_path / "bad2.toml")


def test_a_pid_law_on_a_plant_that_is_not_table1():
    """The light plant at 4 ms: gains that keep the margins there (found on a grid of 75) pass."""
    from twomass.design.feedback import pid_law

    a = check(pid_law(LIGHT, 4e-3, 6e-3, 0.01, 0.01, 0.005))
    assert a["stable"] and a["gain_margin"] > 2 and a["phase_margin"] > 30


def test_the_study_adds_a_row_per_further_law(table1, law):
    """``study(others={"PID": ...})``: a row ``robust + PID`` on the same draws as the others; a
    further law with another hold is refused (every row is logged over the same window)."""
    from twomass.analysis.feedback import study
    from twomass.design.feedback import pid_law

    pid = pid_law(table1, T, 3.8e-3, 0.002, 0.003, 0.001)
    s = study(table1, 1.0, 3.8e-3, T, law, runs=4, k_errors=(0.0,), rows=("robust + feedback",),
              others={"PID": pid})
    assert list(s.measures[0.0]) == ["robust + feedback", "robust + PID"]
    a, b = s.runs[0.0]["robust + feedback"][0], s.runs[0.0]["robust + PID"][0]
    assert np.array_equal(a.u_star, b.u_star) and not np.array_equal(a.u, b.u)
    assert "| robust + PID |" in s.table(0.0)
    slow = pid_law(table1, T, 3.8e-3, 0.002, 0.003, 0.001, settle=2.0)
    with pytest.raises(ValueError, match="PID: the law holds 2 s"):
        study(table1, 1.0, 3.8e-3, T, law, runs=2, k_errors=(0.0,), others={"PID": slow})


def test_tune_pid_finds_the_fastest_pid_on_its_grid_that_keeps_the_margins(table1):
    """On Table I and on the light plant: the answer passes check, no faster stable candidate of the
    grid does, and it is the same when asked again (the grid and its order are fixed)."""
    from twomass.design.feedback import PID_GRID, _pid_K, _radius, assess, tune_pid

    for plant, step, umax in ((table1, T, 3.8e-3), (LIGHT, 4e-3, 8e-3)):
        pid = tune_pid(plant, step, umax)
        a = check(pid)
        assert pid.pid is not None and np.array_equal(pid.K, _pid_K(*pid.pid))
        assert a["gain_margin"] >= 2 and a["phase_margin"] >= 30
        again = tune_pid(plant, step, umax)
        assert again.pid == pid.pid
        # one grid step faster in each gain (where there is one) is either unstable or refused
        lqr = design_law(plant, step, umax)
        r = _radius(pid, plant)
        for i in range(3):
            faster = list(pid.pid)
            faster[i] *= 2
            if faster[i] > [lqr.K[0] + lqr.K[1], lqr.K[5], lqr.K[2] + lqr.K[3]][i] * PID_GRID[0] * (1 + 1e-12):
                continue
            law = FeedbackLaw(step, umax, _pid_K(*faster), pid.L, pid.settle, plant, pid.weights, "", tuple(faster))
            if _radius(law, plant) < r:
                fig = assess(law)
                refused = (not fig["stable"] or fig["gain_margin"] < 2 or fig["phase_margin"] < 30
                           or any(m["gain_margin"] < 2 or m["phase_margin"] < 30 for m in fig["margins_off"].values()))
                assert refused, (plant, faster)


def test_tune_pid_says_when_its_grid_has_no_pid_that_keeps_the_margins(table1, monkeypatch):
    from twomass.design import feedback

    monkeypatch.setattr(feedback, "PID_GRID", (1.0,))  # the LQR's own scale only: too fast for a PID
    with pytest.raises(ValueError, match="no PID on the grid keeps the margins"):
        feedback.tune_pid(table1, T, 3.8e-3)
