"""Experiment runner: stream a profile at the hardware period, log every sample, stay safe.

Before anything moves it checks the profile against the rig's torque limit and
the link's capacity (bytes per sample x 10 bits / baud against the period) and
refuses with the numbers; it also settles the clock (:func:`resolve_clock`):
a lockstep virtual rig is played as fast as the link answers, one period of
rig time per sample, anything else on the wall clock, where a sample later
than ``max_late_periods`` ends the run.  Every run is homed, paused for the
structure to settle, streamed, logged sample by sample to disk as it is
recorded, and ends with zero torque and the motor disabled — on a normal end,
an exception, Ctrl-C or SIGTERM.  Angle and velocity limits abort a run; so
does an encoder that reads a constant while the other one moves.
"""

from __future__ import annotations

import contextlib
import gc
import math
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twomass.core.errors import HostOverrun, RunRefused
from twomass.rig.config import RigConfig
from twomass.rig.interface import Rig, RigError
from twomass.storage.runs import RunSet, RunWriter, create_runset, load, next_index, writer_lock

__all__ = [
    "RunRefused",
    "HostOverrun",
    "check_profile",
    "check_link",
    "resolve_clock",
    "stream",
    "play_run",
    "run_experiment",
    "safe_stop",
    "StopReport",
    "signals_raise_once",
    "Terminated",
    "columns",
]

#: Fraction of the period the link may use.
LINK_BUDGET = 0.8

COLUMNS = ("t", "theta1", "theta2", "u", "t_read", "lateness")


def columns(disks: int = 2) -> tuple[str, ...]:
    """A rig run's CSV columns: ``t``, every disk's angle ``theta1 … thetan``, ``u``, ``t_read``,
    ``lateness`` (:data:`COLUMNS` for two disks)."""
    return ("t", *(f"theta{i}" for i in range(1, disks + 1)), "u", "t_read", "lateness")


def check_profile(u, config: RigConfig) -> None:
    """Refuse a profile outside the torque limit (before anything is enabled)."""
    u = np.asarray(u, dtype=float)
    if u.size == 0 or not np.all(np.isfinite(u)):
        raise RunRefused("profile must be a non-empty list of finite torques (N·m)")
    j = int(np.argmax(np.abs(u)))
    if abs(u[j]) > config.torque_limit:
        raise RunRefused(
            f"profile torque {u[j]:.4g} N·m at sample {j} exceeds the rig's torque_limit {config.torque_limit:.4g} N·m "
            "(torque_limit in the rig configuration file, twomass rig run --config RIG.toml; "
            "its default is the design's Umax when the profile records one)"
        )


def check_link(bytes_per_sample: int, baud: int, period: float) -> str:
    """Refuse a period the link cannot sustain; returns the budget in words."""
    if bytes_per_sample <= 0:
        return "link budget unknown for this rig"
    need = bytes_per_sample * 10 / baud
    text = (
        f"{bytes_per_sample} bytes per sample x 10 bits / {baud} baud = {need * 1e3:.2f} ms "
        f"of a {period * 1e3:.2f} ms period"
    )
    if need > LINK_BUDGET * period:
        raise RunRefused(
            f"link too slow: {text} (more than {LINK_BUDGET:.0%}); raise the baud rate or the period"
        )
    return text


class Terminated(Exception):
    """SIGTERM during an experiment (raised once, as Ctrl-C raises KeyboardInterrupt)."""


_signal_depth = [0]


@contextlib.contextmanager
def signals_raise_once():
    """Ctrl-C and SIGTERM raise once (KeyboardInterrupt, ``Terminated``); later ones are ignored.

    So a second Ctrl-C cannot interrupt the safe stop that the first one
    started.  Nested uses share the outermost handlers; main thread only
    (elsewhere a no-op).
    """
    if threading.current_thread() is not threading.main_thread() or _signal_depth[0]:
        _signal_depth[0] += 1
        try:
            yield
        finally:
            _signal_depth[0] -= 1
        return
    fired = []

    def handler(signum, frame):
        if fired:
            return  # already stopping: let the safe stop finish
        fired.append(signum)
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated("SIGTERM")

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    _signal_depth[0] += 1
    try:
        yield
    finally:
        _signal_depth[0] -= 1
        for sig, h in old.items():
            signal.signal(sig, h)


@dataclass(frozen=True)
class StopReport:
    """What a safe stop achieved, in words a person can act on.

    Attributes
    ----------
    verified : bool
        Torque 0 and disable were sent and the drive's status word reads
        motor power off.
    message : str
    """

    verified: bool
    message: str

    def __str__(self) -> str:
        return self.message


def safe_stop(rig: Rig) -> StopReport:
    """Zero the torque, disable, and read back the drive's status; nothing interrupts it.

    Signals are held for the duration (they act afterwards) and every
    exception is caught, so each step is tried whatever happens.
    """
    from twomass.storage.runs import signals_deferred

    with signals_deferred():
        problems = []
        for what, action in (("torque 0", lambda: rig.set_torque(0.0)), ("disable", rig.disable)):
            try:
                action()
            except BaseException as exc:  # noqa: BLE001 - keep trying the next safety step
                problems.append(f"{what}: {type(exc).__name__}: {exc}")
        if problems:
            return StopReport(False, f"link lost ({'; '.join(problems)}): the drive's watchdog must stop it")
        try:
            st = rig.status()
        except BaseException as exc:  # noqa: BLE001
            return StopReport(
                False, f"torque 0 and disable sent, status not readable ({exc}): check the drive"
            )
        if st.enabled:
            return StopReport(False, f"torque 0 and disable sent, but the drive still reports enabled ({st})")
        return StopReport(True, f"torque 0 and disabled, acknowledged by the drive (status {st})")


def _safe_stop(rig: Rig) -> str | None:
    """The runner's use of :func:`safe_stop`: what went wrong, if anything."""
    report = safe_stop(rig)
    return None if report.verified else report.message


def _sleep_until(t_wall: float) -> None:
    while True:
        left = t_wall - time.monotonic()
        if left <= 0:
            return
        time.sleep(left if left > 2e-3 else left / 2 if left > 2e-4 else 0)


def resolve_clock(rig: Rig, T: float, config: RigConfig) -> str:
    """How to pace this rig: ``"lockstep"`` or ``"wall"``; refuses a mismatch it can see.

    Declares the period ``T`` (s) to a virtual rig (:meth:`Rig.virtual_clock`)
    and compares what it reports with ``config.clock``.
    """
    reported = rig.virtual_clock(T)
    wanted = config.clock
    if wanted == "lockstep" and reported is None:
        raise RunRefused(
            "clock lockstep: this rig reports no lockstep clock (a real rig runs on the wall clock); "
            "use clock = wall, or a virtual rig started with 'twomass rig-sim --clock lockstep'"
        )
    if wanted == "lockstep" and reported == 0:
        raise RunRefused(
            "clock lockstep, but the virtual rig runs on the wall clock (rig-sim --clock wall); "
            "use clock = wall or restart rig-sim with --clock lockstep"
        )
    if wanted == "wall" and reported:
        raise RunRefused(
            "clock wall, but the virtual rig steps in lockstep (its time would not follow the wall); "
            "use clock = lockstep or restart rig-sim with --clock wall"
        )
    if reported and abs(reported - T) > 1e-6 * T + 0.5e-6:
        raise RunRefused(
            f"the virtual rig steps {reported * 1e3:.4g} ms per sample (rig-sim --period), "
            f"the profile's period is {T * 1e3:.4g} ms: restart rig-sim without --period, or with --period {T:g}"
        )
    return "lockstep" if reported else "wall"


def stream(
    rig: Rig,
    u,
    T: float,
    time_factor: float = 1.0,
    clock: str = "wall",
    max_late: float | None = None,
    controller=None,
):
    """Play ``u`` (N·m) at period ``T`` (s, rig time) and read both angles each sample.

    With a ``controller`` (:class:`twomass.design.closed_loop.Tracker`) the torque of sample ``k``
    is its ``torque(k)`` instead of ``u[k]`` (``u`` then only sets the number of samples); the
    caller hands it each reading (``observe``) after checking it.

    Yields ``(t_cmd, t_read, theta1, …, thetan, u, lateness)`` per sample: the rig
    times (s, from the first sample) of the set-point and of the read, every disk's angle
    (rad; two for the paper's plant) and how late the set-point went out (s).

    On the wall clock, pacing keeps the schedule (a late sample does not shift
    the ones after it) and a sample later than ``max_late`` (s) raises
    :class:`HostOverrun` before it is sent.  In lockstep the rig's time is the
    schedule itself: samples go out as fast as the link answers, every time is
    ``k * T`` and no sample is late.
    """
    u = np.asarray(u, dtype=float)
    torque = controller.torque if controller is not None else None
    if clock == "lockstep":
        for k, uk in enumerate(u):
            rig.begin_sample(k)  # the rig's clock moves on here, once per sample, resends or not
            uk = torque(k) if torque is not None else uk
            rig.set_torque(float(uk))
            yield k * T, k * T, *rig.read_angles(), float(uk), 0.0
        return
    F = time_factor
    t0 = time.monotonic()
    for k, uk in enumerate(u):
        uk = torque(k) if torque is not None else uk  # before the pacing: the law's work is not late
        target = t0 + k * T / F
        _sleep_until(target)
        t_cmd = time.monotonic()
        late = (t_cmd - target) * F
        if max_late is not None and late > max_late:
            raise HostOverrun(
                f"host overrun: sample {k} would go out {late * 1e3:.1f} ms late "
                f"(bound {max_late * 1e3:.3g} ms = {max_late / T:g} periods) at t = {k * T:.3f} s"
            )
        rig.set_torque(float(uk))
        angles = rig.read_angles()
        yield (t_cmd - t0) * F, (time.monotonic() - t0) * F, *angles, float(uk), late


class _Limits:
    """The software limits of one run: angle, velocity, a stuck encoder past the first (raise RigError)."""

    def __init__(self, config: RigConfig, T: float, stuck_window: float):
        self.cfg = config
        self.window = max(2, int(round(stuck_window / T)))
        self.stuck_window = stuck_window
        self.stuck_counts = 50 * config.rad_per_count
        self.prev = None
        self.history: list[tuple] = []

    def check(self, t_cmd: float, t_read: float, *angles: float) -> None:
        """Every disk's angle (rad) of one sample against the limits."""
        self._angle(t_cmd, angles)
        self._velocity(t_cmd, t_read, angles)
        self._stuck(angles)

    def _angle(self, t_cmd, angles) -> None:
        worst = max(abs(a) for a in angles)
        if worst > self.cfg.angle_limit:
            raise RigError(
                f"angle limit: |theta| = {worst:.3f} rad > {self.cfg.angle_limit} rad at t = {t_cmd:.3f} s"
            )

    def _velocity(self, t_cmd, t_read, angles) -> None:
        prev, self.prev = self.prev, (t_read, t_cmd, angles)
        if prev is None:
            return
        # a retry inside read_angles makes theta1's reading older than t_read:
        # the span between commands bounds the time between the two readings
        dt = max(t_read - prev[0], t_cmd - prev[1], 1e-9)
        v = max(abs(a - b) for a, b in zip(angles, prev[2], strict=True)) / dt
        if v > self.cfg.velocity_limit:
            raise RigError(
                f"velocity limit: {v:.1f} rad/s > {self.cfg.velocity_limit} rad/s at t = {t_read:.3f} s"
            )

    def _stuck(self, angles) -> None:
        # disk 1 may stick for good reason; the next disk hangs on the spring and cannot stay put
        # for half a window after disk 1 moved 50 counts (a break-away at the window's end is not
        # enough: the spring needs time to pull it); each further disk the same after the one before
        self.history.append(angles)
        w = self.window
        if len(self.history) <= w:
            return
        window = self.history[-w:]
        for i in range(1, len(angles)):
            moved = abs(self.history[-(w // 2) - 1][i - 1] - window[0][i - 1])
            if moved > self.stuck_counts and len({a[i] for a in window}) == 1:
                raise RigError(
                    f"encoder {i + 1} reads a constant for {self.stuck_window} s while encoder {i} "
                    f"moved {moved:.3f} rad: stuck encoder?"
                )


def _timing_summary(lateness, times, T: float) -> dict:
    late = np.asarray(lateness, dtype=float) if len(lateness) else np.zeros(1)
    periods = np.diff(np.asarray(times, dtype=float)) if len(times) > 1 else np.zeros(1)
    return {
        "overruns": int(np.sum(late > T)),
        "lateness_max": float(late.max()),
        "lateness_mean": float(late.mean()),
        "period_mean": float(periods.mean()),
        "period_std": float(periods.std()),
    }


def _abort_reason(exc: BaseException, stop_problem: str | None) -> str:
    reason = (
        f"{type(exc).__name__}: {exc}" if not isinstance(exc, KeyboardInterrupt) else "interrupted (Ctrl-C)"
    )
    if stop_problem:
        reason += f"; stopping the motor also failed ({stop_problem}); the controller watchdog must"
    return reason


@contextlib.contextmanager
def collector_held(clock: str):
    """On the wall clock, Python's cyclic garbage collector runs before the run and is held off
    during it (re-enabled however the run ends).

    A full collection in a long-lived process stops every thread for a while: after 50 lockstep
    runs and a fit in the same process, a wall-clock run paused 175–184 ms mid-maneuver, twice,
    and ended as a host overrun (the bound: 2 periods of 5 ms); with the collector held, the same
    sequence ran clean. Reference counting still frees everything that forms no cycle. In lockstep
    nothing waits on the clock, and the collector is left alone.
    """
    if clock != "wall" or not gc.isenabled():
        yield
        return
    gc.collect()
    try:  # disabled inside the try: a signal raised at any point leaves it enabled again
        gc.disable()
        yield
    finally:
        gc.enable()


def play_run(
    rig: Rig,
    u_all: np.ndarray,
    T: float,
    writer: RunWriter,
    *,
    config: RigConfig,
    clock: str,
    limits: _Limits,
    on_sample=None,
    controller=None,
) -> None:
    """Enable, stream ``u_all`` (or ``controller``'s torques), log each sample to ``writer``, stop;
    the run finished or aborted.

    Every exit zeroes the torque and disables the motor; an exception marks the
    run incomplete with its reason (and is raised again). On the wall clock the garbage
    collector is held off for the run (:func:`collector_held`).
    """
    with collector_held(clock):
        _play(rig, u_all, T, writer, config=config, clock=clock, limits=limits, on_sample=on_sample,
              controller=controller)


def _play(rig: Rig, u_all, T: float, writer: RunWriter, *, config, clock, limits, on_sample, controller=None) -> None:
    lateness, times = [], []
    max_late = config.max_late_periods * T
    try:
        rig.enable()
        samples = stream(rig, u_all, T, config.time_factor, clock=clock, max_late=max_late, controller=controller)
        for k, (t_cmd, t_read, *angles, uk, late) in enumerate(samples):
            writer.append([t_cmd, *angles, uk, t_read, late])
            lateness.append(late)
            times.append(t_cmd)
            limits.check(t_cmd, t_read, *angles)
            if controller is not None:  # only a reading the limits passed reaches the law
                controller.observe(k, *angles)
            if on_sample is not None:
                on_sample(k)
        problem = _safe_stop(rig)
        if problem:
            raise RigError(f"could not stop cleanly: {problem}")
        writer.finish(_timing_summary(lateness, times, T))
    except BaseException as exc:
        stop_problem = _safe_stop(rig)
        writer.abort(
            _abort_reason(exc, stop_problem), {"overruns": _timing_summary(lateness, times, T)["overruns"]}
        )
        raise


def _with_controller(controller, u, T: float, settle: float, config: RigConfig, disks: int = 2) -> np.ndarray:
    """Check a feedback controller before anything is enabled: a law for as many disks as the rig
    reads (a two-mass law's tracker has no ``disks``: two), its clamp within the rig's torque limit,
    its law for the profile's period and length. Returns the run's samples as zeros: the tracker's
    (the profile, the law's hold, then ``settle`` with the law off), at least the profile's and
    ``settle``."""
    probe = controller()
    if getattr(probe, "disks", 2) != disks:
        raise RunRefused(f"the feedback law is for {getattr(probe, 'disks', 2)} disks; this rig reads {disks} disks")
    if probe.limit > config.torque_limit * (1 + 1e-12):
        raise RunRefused(
            f"the feedback law's torque range ±{probe.limit:.4g} N·m exceeds the rig's torque_limit "
            f"{config.torque_limit:.4g} N·m (design the law with --umax within it)"
        )
    if abs(probe.law.T - T) > 1e-9 * T or probe.N != len(u):
        raise RunRefused(f"the feedback law is for {probe.N} samples of {probe.law.T:g} s, the profile has "
                         f"{len(u)} of {T:g} s")
    return np.zeros(max(probe.samples, len(u) + int(round(settle / T))))


def _create_set(out: Path, u, T: float, config: RigConfig, name, params, meta: dict, existing: str) -> None:
    """The run set's folder and metadata, before the first run (refused if ``out`` holds another profile)."""
    create_runset(
        out,
        name=name,
        source="rig",
        profile_t=np.arange(len(u)) * T,
        profile_u=u,
        T=T,
        params=params or {},
        extra={"rig_config": config.as_dict(), **meta},
        existing=existing,
    )


def _identity(rig: Rig) -> dict | None:
    """What a virtual rig says it serves (None: a real rig). A link fault in this exchange is not
    the set's end: the set records that the identity could not be read, and the first run's
    exchanges meet the fault again, inside that run's record (kept incomplete, the fault named)."""
    try:
        return rig.virtual_identity()
    except RigError as exc:
        return {"unavailable": str(exc)}


def _start_run(rig: Rig, index: int) -> dict:
    """Home the rig for run ``index`` of its set; a virtual rig is told the index first, so the run
    draws run ``index``'s friction and plant (common random numbers), and what it drew is returned
    for the run's JSON (``seed``, ``friction``); a real rig: nothing."""
    rig.declare_run(index)
    rig.home()
    return rig.virtual_draw() or {}


def run_experiment(
    rig: Rig,
    u,
    T: float,
    out,
    *,
    config: RigConfig,
    repeat: int = 25,
    pause: float = 2.0,
    settle: float = 1.0,
    params: dict | None = None,
    name: str | None = None,
    progress=None,
    stuck_window: float = 0.25,
    extra_meta: dict | None = None,
    existing: str = "append",
    controller=None,
) -> RunSet:
    """Play ``u`` (N·m, step ``T`` s) ``repeat`` times and store the run set in ``out``.

    Parameters
    ----------
    rig : Rig
    u : array_like
        Profile torques, N·m, one per period ``T``.
    T : float
        Hardware period, s.
    out : path-like
        Run set directory (created; refuses another profile's runs).
    config : RigConfig
        Limits, conversions, the clock mode and ``time_factor`` (virtual rigs).
    repeat : int
        Number of runs.
    pause : float
        Rest before each run, s (after homing), for the structure to settle;
        no wall time in lockstep, where no rig time passes without set-points.
    settle : float
        Logging after the profile ends (torque zero), s.
    progress : callable, optional
        ``progress(run_index, sample, samples_per_run)`` now and then.
    stuck_window : float
        An encoder constant for this long while the other moved 50 counts aborts, s.
    existing : {"append", "refuse"}
        A set of this profile already in ``out``: add the new runs after its
        last one, or refuse.  No run is ever replaced; one writer at a time
        holds the set (a lock), a second is refused.
    controller : callable, optional
        Feedback: a fresh :class:`twomass.design.closed_loop.Tracker` per run, sent instead of ``u``.

    Returns
    -------
    RunSet
        Loaded back from disk (validated).
    """
    u = np.asarray(u, dtype=float)
    check_profile(u, config)
    if not (math.isfinite(T) and T > 0):
        raise RunRefused(f"T must be a positive period (s), got {T!r}")
    link = check_link(rig.bytes_per_sample(), config.baud, T)
    clock = resolve_clock(rig, T, config)
    out = Path(out)
    u_all = np.concatenate([u, np.zeros(int(round(settle / T)))])
    u_all = u_all if controller is None else _with_controller(controller, u, T, settle, config, rig.disks)
    n_total = len(u_all)
    meta = {"clock": clock, "link": link, "runs_planned": repeat, "pause": pause, "settle": settle}
    identity = _identity(rig)
    if identity is not None:
        meta["virtual_rig"] = identity
    _create_set(out, u, T, config, name, params, {**meta, **(extra_meta or {})}, existing)
    with writer_lock(out), signals_raise_once():
        first = next_index(out)
        for i in range(repeat):
            _safe_stop(rig)

            def on_sample(k, i=i):
                if progress and k and k % 50 == 0:
                    progress(i, k, n_total)

            with RunWriter(out, first + i, columns(rig.disks), meta={"link": link, "clock": clock}) as w:
                # inside the run's record: a link fault from here on is this run's, named in its JSON
                w.meta.update(_start_run(rig, first + i))
                if clock == "wall":
                    time.sleep(pause / config.time_factor)
                if progress:  # before the run, not in its first period: a bar's first draw takes ms
                    progress(i, 0, n_total)
                play_run(
                    rig,
                    u_all,
                    T,
                    w,
                    config=config,
                    clock=clock,
                    limits=_Limits(config, T, stuck_window),
                    on_sample=on_sample,
                    controller=controller() if controller is not None else None,
                )
            if progress:
                progress(i, n_total, n_total)
    return load(out)
