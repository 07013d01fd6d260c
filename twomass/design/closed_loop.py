"""A profile and a feedback law played together on the plant with friction: the exact stick–slip
stepper one sample at a time, the encoders read in whole counts, the law's one-sample delay, its
clamp and anti-windup (:mod:`twomass.design.feedback`); and run sets of such runs on the same
friction draws as the open-loop virtual runs (:func:`twomass.plant.experiments.draw_run`), so that
a profile with and without the law compare run by run."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twomass.design.feedback import COUNTS_PER_REV, FeedbackLaw
from twomass.plant.model import Parameters, state_space, zoh
from twomass.plant.simulate import Friction

__all__ = ["reference", "ClosedLoopRun", "Tracker", "play", "closed_loop_experiments", "law_record"]


def reference(params: Parameters, u, T: float, theta_f: float, samples: int) -> np.ndarray:
    """``x*`` at samples ``0`` to ``samples - 1`` (rad, rad/s): the exact stick–slip simulation of the
    profile on ``params`` with its nominal friction during the move, rest at ``theta_f`` after it."""
    from twomass.plant.simulate import simulate

    N = len(u)
    x = np.tile(np.array([theta_f, theta_f, 0.0, 0.0]), (samples, 1))
    traj = simulate(params, u, T, t_end=N * T)
    x[: N + 1] = traj.at(np.arange(N + 1) * T)[: samples]
    x[N:] = [theta_f, theta_f, 0.0, 0.0]
    return x


@dataclass
class ClosedLoopRun:
    """One run of profile plus law on a plant with friction (:func:`play`); arrays per sample.

    Attributes
    ----------
    t : ndarray
        Sample times, s.
    x : ndarray, shape (n, 4)
        True state at the samples, rad and rad/s.
    y : ndarray, shape (n, 2)
        What the encoders read, rad.
    u : ndarray
        Torque applied during each sample, N·m.
    u_star : ndarray
        The profile's part, N·m.
    tf : float
        End of the profile, s; the law is off from ``tf + settle``.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    u_star: np.ndarray
    tf: float
    settle: float

    @property
    def feedback_share(self) -> float:
        """The correction's share of the torque, ``sum |u - u*| / sum |u|`` (fraction)."""
        total = np.abs(self.u).sum()
        return float(np.abs(self.u - self.u_star).sum() / total) if total else 0.0


#: Readings of theta1 in a row that did not change after which the estimate of omega1 is zero: the
#: sliding model of the observer would otherwise have inertia 1 accelerate under a torque that
#: static friction holds, and its velocity estimate would cancel the integral action (3 samples of
#: 5 ms: inertia 1 slower than a count in 15 ms, 0.05 rad/s).
STUCK_READINGS = 3


class Tracker:
    """The law's sample loop, shared by the simulation (:func:`play`) and the rig
    (:func:`twomass.rig.runner.run_experiment`'s ``controller``): at sample ``k`` :meth:`torque` gives
    the torque to send (N·m), then :meth:`observe` takes the encoders' reading of that sample (rad)
    and computes the correction sent at ``k + 1``. While theta1's reading stays the same for
    :data:`STUCK_READINGS` samples the estimate of omega1 is held at zero (the one nonlinearity;
    :func:`twomass.design.feedback.assess` analyses the linear law).

    Parameters
    ----------
    law : FeedbackLaw
    u_star : array_like
        The profile, N·m per sample of the law's period.
    x_star : ndarray, shape (n, 4)
        The reference at samples ``0 .. n - 1`` (:func:`reference`); ``n`` is :attr:`samples`.
    limit : float, optional
        Torque clamp, N·m (default ``law.umax``; lower for an amplifier that saturates first).
    """

    def __init__(self, law: FeedbackLaw, u_star, x_star, limit: float | None = None):
        self.law = law
        self.x_star = np.asarray(x_star, dtype=float)
        self.samples = len(self.x_star)
        self.N = len(u_star)
        self.u_ff = np.zeros(self.samples)
        self.u_ff[: self.N] = u_star
        self.limit = law.umax if limit is None else min(law.umax, float(limit))
        self.off = self.N + math.ceil(law.settle / law.T - 1e-9)  # the first sample with the law off
        if self.samples < self.off:
            raise ValueError(
                f"x_star has {self.samples} samples; the profile and the law's hold need {self.off}"
            )
        self._Ad, self._Bd = zoh(*state_space(law.plant), law.T)
        self._p, self._d, self._q, self._applied, self._u = np.zeros(4), 0.0, 0.0, 0.0, 0.0
        self._last, self._same = math.nan, 0  # theta1's last reading, and how many readings it held

    def torque(self, k: int) -> float:
        """The torque of sample ``k``, N·m: the profile's plus the correction, clamped; zero once off."""
        if k >= self.off:
            self._u, self._applied = 0.0, 0.0
        else:
            self._u = float(np.clip(self.u_ff[k] + self._d, -self.limit, self.limit))
            self._applied = self._u - self.u_ff[k]
        return self._u

    def observe(self, k: int, theta1: float, theta2: float) -> None:
        """Take sample ``k``'s reading (rad) and compute the correction of sample ``k + 1``.

        A reading that is not finite raises ValueError: it never reaches the law."""
        if not (math.isfinite(theta1) and math.isfinite(theta2)):
            raise ValueError(f"encoder reading at sample {k} is not finite ({theta1!r}, {theta2!r})")
        law, xs = self.law, self.x_star[min(k, self.samples - 1)]
        innovation = np.array([theta1 - xs[0], theta2 - xs[1]]) - self._p[:2]
        e = self._p + law.L @ innovation  # the error estimate after this sample's reading
        self._same = self._same + 1 if theta1 == self._last else 0
        self._last = theta1
        if self._same >= STUCK_READINGS:  # inertia 1 is held by static friction: it does not move
            e[2] = -xs[2]
        v = -(law.K[:4] @ e + law.K[4] * self._applied + law.K[5] * self._q)
        if k < self.off and abs(self._u) < self.limit:  # anti-windup: no integration while clipped
            self._q += law.T * (theta1 - xs[0])  # the reading's error: the model's estimate drifts while stuck
        self._p = self._Ad @ e + self._Bd[:, 0] * self._applied
        self._d = v


def play(
    law: FeedbackLaw, true: Parameters, u_star, theta_f: float, *, friction: Friction | None = None,
    counts_per_rev: int = COUNTS_PER_REV, after: float = 1.0, x_star=None, saturation: float | None = None,
) -> ClosedLoopRun:
    """Profile ``u_star`` (N·m per sample of the law's period) plus the law on the plant ``true`` with
    ``friction``, by the exact stick–slip stepper one sample at a time; the encoders read whole
    counts; logged ``after`` s past the profile's end (at least the settle window). ``x_star``:
    the reference (:func:`reference`, computed when not given); ``saturation`` (N·m): an amplifier
    limit below the law's clamp."""
    from twomass.plant.experiments import quantize
    from twomass.plant.stepper import Stepper

    T, N = law.T, len(u_star)
    n = N + max(1, math.ceil((max(after, law.settle)) / T))
    xs = reference(law.plant, u_star, T, theta_f, n) if x_star is None else np.asarray(x_star)[:n]
    tracker = Tracker(law, u_star, xs, saturation)
    stepper = Stepper(true)
    x = np.zeros(4)
    X, Y, U = np.zeros((n, 4)), np.zeros((n, 2)), np.zeros(n)
    for k in range(n):
        y = quantize(x[:2], counts_per_rev)
        X[k], Y[k] = x, y
        U[k] = tracker.torque(k)
        tracker.observe(k, float(y[0]), float(y[1]))
        x = stepper.advance(x, U[k], T, friction)
    return ClosedLoopRun(np.arange(n) * T, X, Y, U, tracker.u_ff, N * T, law.settle)


def law_record(law: FeedbackLaw) -> dict:
    """What a run set records of the law it was played with (plain JSON types, SI units)."""
    from dataclasses import asdict

    return {
        "T": law.T, "umax": law.umax, "settle": law.settle, "K": law.K.tolist(), "L": law.L.tolist(),
        "weights": asdict(law.weights) if law.pid is None else {"observer": law.weights.observer},
        "source": law.source, "plant": law.plant.as_dict(),
        **({"pid": list(law.pid)} if law.pid is not None else {}),
    }


def closed_loop_experiments(
    law: FeedbackLaw, params: Parameters, u, *, theta_f: float, runs: int = 25, seed: int = 0,
    variation=None, out=None, name: str | None = None, existing: str = "refuse", intent: dict | None = None,
    progress: bool = False,
):
    """The profile ``u`` (N·m per sample of the law's period) with the law, ``runs`` times on the virtual
    plant: run ``i`` meets the friction and plant of run ``i`` of
    :func:`twomass.plant.experiments.virtual_experiments` with the same seed and variation.

    Each run is logged for the law's hold and then the variation's ``settle`` (s) with the law off.
    The run set (:mod:`twomass.storage.runs`) logs at the law's period: ``theta1``, ``theta2`` as the
    encoders read them (rad), ``u`` the torque applied (N·m), ``u_profile`` the profile's part, and
    the true states; its metadata records the law (``feedback``: :func:`law_record`). Timing jitter
    is refused (the law's sample loop is the clock), and the variation's saturation clips the torque
    as on the open-loop runs."""
    import tempfile
    from pathlib import Path

    from twomass.plant.experiments import (
        Variation,
        _check_set,
        draw_run,
        new_run_indices,
        run_rng,
        virtual_set_meta,
    )
    from twomass.storage.runs import RunWriter, create_runset, load, writer_lock

    variation = variation or Variation()
    if variation.jitter:
        raise ValueError("jitter must be 0 with a feedback law: its sample loop is the clock")
    _check_set(theta_f, runs, intent)
    u = np.asarray(u, dtype=float)
    out = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="twomass-closed-loop-"))
    T = law.T
    create_runset(
        out, name=name, source="virtual", profile_t=np.arange(len(u)) * T, profile_u=u, T=T,
        params=params.as_dict(),
        extra={**virtual_set_meta(variation, seed, theta_f, len(u) * T, T, runs, intent), "feedback": law_record(law)},
        existing=existing,
    )
    cols = ("t", "theta1", "theta2", "u", "u_profile", "theta1_true", "theta2_true", "omega1", "omega2")
    after = law.settle + variation.settle  # the hold, then the variation's settle with the law off
    x_star = reference(law.plant, u, T, theta_f, len(u) + max(1, math.ceil(after / T)))
    with writer_lock(out):
        for i in new_run_indices(out, runs, progress, name):
            fr, plant, drawn = draw_run(params, variation, run_rng(seed, i))
            r = play(law, plant, u, theta_f, friction=fr, counts_per_rev=variation.counts_per_rev,
                     after=after, x_star=x_star, saturation=variation.saturation)
            with RunWriter(out, i, cols, meta={"seed": [seed, i], "friction": drawn}) as w:
                w.extend(np.column_stack([r.t, r.y, r.u, r.u_star, r.x]))
                w.finish({"reversed_true": bool((np.maximum.accumulate(r.x[:, 0]) - r.x[:, 0]).max() > 0),
                          "feedback_share": r.feedback_share, "hold_s": law.settle})
    return load(out)
