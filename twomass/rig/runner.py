"""Experiment runner: stream a profile at the hardware period, log every sample, stay safe.

Before anything moves it checks the profile against the rig's torque limit and
the link's capacity (bytes per sample x 10 bits / baud against the period) and
refuses with the numbers.  Every run is homed, paused for the structure to
settle, streamed, logged sample by sample to disk as it is recorded, and ends
with zero torque and the motor disabled — on a normal end, an exception,
Ctrl-C or SIGTERM.  Angle and velocity limits abort a run; so does an encoder
that reads a constant while the other one moves.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from pathlib import Path

import numpy as np

from ..runs import RunSet, RunWriter, create_runset, load
from .config import RigConfig
from .interface import Rig, RigError

__all__ = ["RunRefused", "check_profile", "check_link", "stream", "run_experiment"]

#: Fraction of the period the link may use.
LINK_BUDGET = 0.8

COLUMNS = ("t", "theta1", "theta2", "u", "t_read", "lateness")


class RunRefused(ValueError):
    """The experiment was refused before the motor was enabled."""


def check_profile(u, config: RigConfig) -> None:
    """Refuse a profile outside the torque limit (before anything is enabled)."""
    u = np.asarray(u, dtype=float)
    if u.size == 0 or not np.all(np.isfinite(u)):
        raise RunRefused("profile must be a non-empty list of finite torques (N·m)")
    j = int(np.argmax(np.abs(u)))
    if abs(u[j]) > config.torque_limit:
        raise RunRefused(
            f"profile torque {u[j]:.4g} N·m at sample {j} exceeds the rig's torque_limit {config.torque_limit:.4g} N·m"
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


class _Terminate(Exception):
    pass


@contextlib.contextmanager
def _sigterm_raises():
    """Turn SIGTERM into an exception in the main thread (Ctrl-C already is one)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    fired = []

    def handler(signum, frame):
        if not fired:  # once: a second SIGTERM must not interrupt the safe stop
            fired.append(signum)
            raise _Terminate("SIGTERM")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _safe_stop(rig: Rig) -> str | None:
    """Zero torque and disable; returns what went wrong doing so, if anything."""
    problems = []
    for action in (lambda: rig.set_torque(0.0), rig.disable):
        try:
            action()
        except Exception as exc:  # noqa: BLE001 - keep trying the next safety step
            problems.append(str(exc))
    return "; ".join(problems) or None


def _sleep_until(t_wall: float) -> None:
    while True:
        left = t_wall - time.monotonic()
        if left <= 0:
            return
        time.sleep(left if left > 2e-3 else left / 2 if left > 2e-4 else 0)


def stream(rig: Rig, u, T: float, time_factor: float = 1.0):
    """Play ``u`` (N·m) at period ``T`` (s, rig time) and read both angles each sample.

    Yields ``(t_cmd, t_read, theta1, theta2, u, lateness)`` per sample: the rig
    times (s, from the first sample) of the set-point and of the read, the angles
    (rad) and how late the set-point went out (s).  Pacing keeps the schedule:
    a late sample does not shift the ones after it.
    """
    F = time_factor
    t0 = time.monotonic()
    for k, uk in enumerate(np.asarray(u, dtype=float)):
        target = t0 + k * T / F
        _sleep_until(target)
        t_cmd = time.monotonic()
        rig.set_torque(float(uk))
        th1, th2 = rig.read_angles()
        yield (t_cmd - t0) * F, (time.monotonic() - t0) * F, th1, th2, float(uk), (t_cmd - target) * F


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
        Limits, conversions and ``time_factor`` (virtual rigs).
    repeat : int
        Number of runs.
    pause : float
        Rest before each run, s (after homing), for the structure to settle.
    settle : float
        Logging after the profile ends (torque zero), s.
    progress : callable, optional
        ``progress(run_index, sample, samples_per_run)`` now and then.
    stuck_window : float
        An encoder constant for this long while the other moved 50 counts aborts, s.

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
    F = config.time_factor
    out = Path(out)
    n_settle = int(round(settle / T))
    n_total = len(u) + n_settle
    create_runset(
        out,
        name=name,
        source="rig",
        profile_t=np.arange(len(u)) * T,
        profile_u=u,
        T=T,
        params=params or {},
        extra={
            "rig_config": config.as_dict(),
            "link": link,
            "runs_planned": repeat,
            "pause": pause,
            "settle": settle,
            **(extra_meta or {}),
        },
    )
    window = max(2, int(round(stuck_window / T)))
    stuck_counts = 50 * config.rad_per_count
    with _sigterm_raises():
        for i in range(repeat):
            _safe_stop(rig)
            rig.home()
            time.sleep(pause / F)
            lateness, times = [], []
            with RunWriter(out, i, COLUMNS, meta={"link": link}) as w:
                try:
                    rig.enable()
                    prev = None
                    hist1, hist2 = [], []
                    u_all = np.concatenate([u, np.zeros(n_settle)])
                    for k, (t_cmd, t_read, th1, th2, uk, late) in enumerate(stream(rig, u_all, T, F)):
                        w.append([t_cmd, th1, th2, uk, t_read, late])
                        lateness.append(late)
                        times.append(t_cmd)
                        if max(abs(th1), abs(th2)) > config.angle_limit:
                            raise RigError(
                                f"angle limit: |theta| = {max(abs(th1), abs(th2)):.3f} rad "
                                f"> {config.angle_limit} rad at t = {t_cmd:.3f} s"
                            )
                        if prev is not None:
                            # a retry inside read_angles makes theta1's reading older than t_read:
                            # the span between commands bounds the time between the two readings
                            dt = max(t_read - prev[0], t_cmd - prev[1], 1e-9)
                            v = max(abs(th1 - prev[2]), abs(th2 - prev[3])) / dt
                            if v > config.velocity_limit:
                                raise RigError(
                                    f"velocity limit: {v:.1f} rad/s > {config.velocity_limit} rad/s at t = {t_read:.3f} s"
                                )
                        prev = (t_read, t_cmd, th1, th2)
                        hist1.append(th1)
                        hist2.append(th2)
                        # inertia 1 may stick for good reason; inertia 2 hangs on the spring and
                        # cannot stay put while inertia 1 moves 50 counts
                        if (
                            k >= window
                            and abs(hist1[-1] - hist1[-window]) > stuck_counts
                            and len(set(hist2[-window:])) == 1
                        ):
                            raise RigError(
                                f"encoder 2 reads a constant for {stuck_window} s while encoder 1 "
                                f"moved {abs(hist1[-1] - hist1[-window]):.3f} rad: stuck encoder?"
                            )
                        if progress and k % 50 == 0:
                            progress(i, k, n_total)
                    problem = _safe_stop(rig)
                    if problem:
                        raise RigError(f"could not stop cleanly: {problem}")
                    late = np.asarray(lateness)
                    periods = np.diff(np.asarray(times))
                    w.finish(
                        {
                            "overruns": int(np.sum(late > T)),
                            "lateness_max": float(late.max()),
                            "lateness_mean": float(late.mean()),
                            "period_mean": float(periods.mean()),
                            "period_std": float(periods.std()),
                        }
                    )
                except BaseException as exc:
                    stop_problem = _safe_stop(rig)
                    late = np.asarray(lateness) if lateness else np.zeros(1)
                    reason = (
                        f"{type(exc).__name__}: {exc}"
                        if not isinstance(exc, KeyboardInterrupt)
                        else "interrupted (Ctrl-C)"
                    )
                    if stop_problem:
                        reason += (
                            f"; stopping the motor also failed ({stop_problem}); the controller watchdog must"
                        )
                    w.abort(reason, {"overruns": int(np.sum(late > T))})
                    raise
            if progress:
                progress(i, n_total, n_total)
    return load(out)
