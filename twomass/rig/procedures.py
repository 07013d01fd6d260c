"""The rig-side identification experiments: each from rest after homing, torque zero on every exit.

1. **break-away ramp** (:func:`ramp_breakaway`): torque rising slowly until inertia 1 moves;
2. **constant-torque steps** (:func:`torque_steps`) at two levels, then coasting.

Each returns :class:`Record` s (commands and readings) that :mod:`twomass.identification.identify` fits.
They use only the :class:`~twomass.rig.interface.Rig` interface and the runner's pacing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from twomass.rig.config import RigConfig
from twomass.rig.interface import Rig
from twomass.rig.runner import check_profile, resolve_clock, safe_stop, stream

__all__ = ["Record", "record", "ramp_breakaway", "torque_steps"]


@dataclass(frozen=True)
class Record:
    """One identification experiment: commands and readings (rig time, s; N·m; rad), every disk's
    angle in ``angles`` (disks 1 and 2 also as ``theta1``, ``theta2``)."""

    name: str
    t_cmd: np.ndarray
    t_read: np.ndarray
    u: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    angles: np.ndarray | None = None  # every disk's (samples × n, rad): a chain's third disk on


def record(rig: Rig, u, T: float, config: RigConfig, name: str, pause: float = 1.0, stop=None) -> Record:
    """Home, rest ``pause`` s, enable, play ``u`` at period ``T``, disable; zero torque on every exit.

    Paced as :func:`~twomass.rig.runner.resolve_clock` finds the rig: in lockstep on
    a virtual rig (no pause, no late samples), else on the wall clock, where a
    sample later than ``config.max_late_periods`` periods ends the experiment.

    ``stop(theta1, theta2, k)`` may end the experiment early (returns True).
    """
    check_profile(u, config)
    clock = resolve_clock(rig, T, config)
    rows = []
    try:
        rig.set_torque(0.0)
        rig.home()
        if clock == "wall":
            time.sleep(pause / config.time_factor)
        rig.enable()
        samples = stream(rig, u, T, config.time_factor, clock=clock, max_late=config.max_late_periods * T)
        for k, row in enumerate(samples):
            rows.append(row)
            if stop is not None and stop(row[2], row[3], k):
                break
    finally:
        safe_stop(rig)
    a = np.asarray(rows, dtype=float)
    n = a.shape[1] - 4  # (t_cmd, t_read, theta1 … thetan, u, lateness)
    return Record(name, a[:, 0], a[:, 1], a[:, 2 + n], a[:, 2], a[:, 3], a[:, 2 : 2 + n])


def ramp_breakaway(
    rig: Rig, config: RigConfig, T: float = 5e-3, duration: float = 2.0, top: float | None = None
) -> tuple[float, Record]:
    """Ramp the torque from 0 to ``top`` (N·m) over ``duration`` (s) until inertia 1 moves 3 counts.

    Returns the torque at the last sample before motion was seen (an upper bound
    on ``fs`` by the detection lag of a sample or two) and the record.
    """
    top = config.torque_limit if top is None else top
    n = int(round(duration / T))
    u = np.linspace(0.0, top, n)
    moved = {"k": None}
    lim = 3 * config.rad_per_count

    def stop(th1, th2, k):
        if moved["k"] is None and abs(th1) >= lim:
            moved["k"] = k
        return moved["k"] is not None and k >= moved["k"] + int(0.05 / T)

    rec = record(rig, u, T, config, "ramp", stop=stop)
    if moved["k"] is None:
        raise RuntimeError(
            f"inertia 1 did not move with torques up to {top:g} N·m: fs above the torque limit?"
        )
    return float(rec.u[max(moved["k"] - 1, 0)]), rec


def torque_steps(
    rig: Rig, config: RigConfig, levels=(0.6, 0.9), on: float = 0.25, coast: float = 0.75, T: float = 5e-3
) -> list[Record]:
    """Constant torque ``level * torque_limit`` for ``on`` s, then zero for ``coast`` s, per level."""
    recs = []
    for lv in levels:
        u = np.concatenate(
            [np.full(int(round(on / T)), lv * config.torque_limit), np.zeros(int(round(coast / T)))]
        )
        recs.append(record(rig, u, T, config, f"step {lv:g}"))
    return recs
