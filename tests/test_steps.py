"""The named steps of the long procedures, one at a time (simulate, the search, the runner)."""

import numpy as np
import pytest

from twomass import DesignProblem
from twomass.core.errors import RigError, RunRefused
from twomass.design.search import Design
from twomass.design.search.pair import _Search
from twomass.design.search.probe import _Grid
from twomass.plant.simulate import _Schedule
from twomass.rig.config import RigConfig
from twomass.rig.interface import Rig
from twomass.rig.runner import _Limits, _timing_summary, resolve_clock


def test_schedule_pads_with_zeros_to_t_end():
    s = _Schedule.of(np.array([1e-3, 2e-3]), 0.01, 0.045, None)
    assert s.uu.tolist() == [1e-3, 2e-3, 0, 0, 0] and s.uniform
    assert s.edges[-1] == pytest.approx(0.05) and s.t_end == pytest.approx(0.045)
    jit = _Schedule.of(np.array([1e-3, 2e-3]), 0.01, None, [0.011, 0.009])
    assert not jit.uniform and jit.edges.tolist() == pytest.approx([0, 0.011, 0.02])
    with pytest.raises(ValueError, match="durations must be positive"):
        _Schedule.of(np.array([1e-3]), 0.01, None, [-1.0])
    with pytest.raises(ValueError, match="t_end must be non-negative"):
        _Schedule.of(np.array([1e-3]), 0.01, -1.0, None)


def test_search_steps(table1):
    problem = DesignProblem(table1, theta_f=1.0, umax=3.8e-3)
    search = _Search(
        problem, _Grid(5e-3, None, 1e-4), Design(problem, False), 0.6655, 6.6, 60, ("highs", "auto", None)
    )
    assert search.lo < 0.6655 and search.lo_why == "rigid-body bound"
    search.lo, search.hi = 0.72, 0.725  # a bracket one sample wide: certified, design at hi
    assert search.next_action() == ("design", 0.725)
    search.lo, search.hi, search.lo_why = 0.6655, None, "rigid-body bound"
    for tf in (0.68, 0.70):  # two real reach probes below the answer (0.725 s)
        [(res, trial)] = search.solve_all([("reach", tf)])
        search.record_reach(tf, res, trial)
    assert (
        search.lo == pytest.approx(0.70) and search.lo_why == "reach LP" and len(search.design.history) == 2
    )
    kind, tf = search.next_action()  # sqrt(D) nearly linear in tf: the next probe lands next to 0.725 s
    assert abs(tf - 0.725) <= 0.0101, (kind, tf)
    assert kind == "reach"  # predicted from 3.5 % away, beyond PAIR_WITHIN: a probe, not the pair
    search.record_reach(0.715, search.solve_all([("reach", 0.715)])[0][0], search.design.history[-1])
    assert search.next_action() == ("pair", pytest.approx(0.725))  # from 1.4 % away: the certifying pair
    assert search.coarse_step(0.72) is None  # 144 samples of 5 ms: no coarser grid to locate on
    assert search.coarse_step(7.2) == pytest.approx(9 * 5e-3)  # 1440 samples: a 45 ms grid of 160
    assert "search ceiling" in search._stop_reason(7.0)


def test_limits_of_a_run():
    cfg = RigConfig()
    lim = _Limits(cfg, 5e-3, stuck_window=0.02)
    lim.check(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(RigError, match="velocity limit"):
        lim.check(0.005, 0.005, 1.0, 0.0)  # 1 rad in 5 ms: 200 rad/s
    with pytest.raises(RigError, match="angle limit"):
        _Limits(cfg, 5e-3, 0.02).check(0.0, 0.0, 11.0, 0.0)
    stuck = _Limits(cfg, 5e-3, stuck_window=0.02)
    with pytest.raises(RigError, match="stuck encoder"):
        for k in range(10):
            stuck.check(k * 5e-3, k * 5e-3, k * 0.05, 0.0)  # encoder 2 never moves
    late = _Limits(cfg, 5e-3, stuck_window=0.02)
    for k in range(4):  # inertia 1 breaks away in the window's last sample: not yet stuck
        late.check(k * 5e-3, k * 5e-3, 0.0 if k < 3 else 0.05, 0.0)
    s = _timing_summary([0.0, 0.006, 0.001], [0.0, 0.005, 0.01], 5e-3)
    assert s["overruns"] == 1 and s["lateness_max"] == pytest.approx(0.006)


class _FakeRig(Rig):
    """A rig injected in place of a driver (the runner only uses the interface)."""

    def __init__(self, clock):
        self.clock = clock

    def virtual_clock(self, period):
        return self.clock

    enable = disable = close = home = status = read_angles = lambda self, *a: None  # noqa: E731

    def set_torque(self, torque):
        pass


@pytest.mark.parametrize(
    "reported, wanted, result",
    [
        (None, "auto", "wall"),
        (5e-3, "auto", "lockstep"),
        (0.0, "wall", "wall"),
        (None, "lockstep", "no lockstep clock"),
        (0.0, "lockstep", "runs on the wall clock"),
        (5e-3, "wall", "steps in lockstep"),
        (1e-3, "auto", "steps 1 ms per sample"),
    ],
)
def test_resolve_clock(reported, wanted, result):
    rig, cfg = _FakeRig(reported), RigConfig(clock=wanted)
    if result in ("wall", "lockstep"):
        assert resolve_clock(rig, 5e-3, cfg) == result
    else:
        with pytest.raises(RunRefused, match=result):
            resolve_clock(rig, 5e-3, cfg)


def test_the_progress_bar_is_drawn_before_a_run_not_in_its_first_period(tmp_path):
    """A bar's first draw takes milliseconds (tqdm sets up its monitor): on the wall clock at 5 ms
    it made sample 1 go out 10-17 ms late and aborted most runs. The runner draws it before each
    run (before the motor is enabled) and then every 50 samples, never at sample 0."""
    from twomass.rig.runner import run_experiment

    calls = []

    class Recording(_FakeRig):
        def enable(self):
            calls.append(("enable",))

        def set_torque(self, torque):
            calls.append(("torque", torque))

        def read_angles(self):
            return 0.0, 0.0

        def bytes_per_sample(self):
            return 30

        def status(self):
            from twomass.rig.interface import RigStatus

            return RigStatus.decode(1 << 8)  # motor power off: the stop is verified

    rig = Recording(5e-3)  # a lockstep clock: no pacing in the test
    run_experiment(
        rig,
        [1e-3] * 120,
        5e-3,
        tmp_path / "set",
        config=RigConfig(),
        repeat=2,
        settle=0.0,
        progress=lambda run, k, n: calls.append(("progress", run, k)),
    )
    enables = [i for i, c in enumerate(calls) if c[0] == "enable"]
    assert len(enables) == 2
    for run, at in enumerate(enables):
        assert calls[at - 1] == ("progress", run, 0)  # drawn before the motor is enabled
    during = [c for c in calls if c[0] == "progress" and c[2] not in (0, 120)]
    assert [c[2] for c in during] == [50, 100, 50, 100]
