"""System identification through the rig interface (same code on the virtual rig and a real one).

Experiments, each from rest after homing:

1. **break-away ramp**: torque rising slowly until inertia 1 moves: ``fs``;
2. **constant-torque steps** at two levels, then coasting: the rigid
   acceleration gives ``J1 + J2`` and ``fc``; after inertia 1 sticks, inertia 2
   swings on the spring alone at ``sqrt(k/J2)``; while both slide the
   deflection swings at ``sqrt(k (1/J1 + 1/J2))``;
3. a **least-squares fit** of all five parameters to every recorded
   trajectory (exact stick–slip simulation of the recorded commands at their
   recorded times, :func:`scipy.optimize.least_squares`), with 95 % confidence
   intervals from the Jacobian.

The experiments themselves live with the rig (:mod:`twomass.rig.procedures`); this
module holds the regression, the fit and :func:`identify`, which chains them.  The result
is a :class:`~twomass.plant.model.Parameters` the design tools take directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from twomass.core.threads import single_threaded
from twomass.plant.model import Parameters
from twomass.plant.simulate import simulate
from twomass.rig.config import RigConfig
from twomass.rig.interface import Rig
from twomass.rig.procedures import Record, ramp_breakaway, record, torque_steps

__all__ = [
    "Record",
    "record",
    "ramp_breakaway",
    "torque_steps",
    "initial_estimates",
    "fit",
    "Identification",
    "identify",
]

FIELDS = ("J1", "J2", "k", "fc", "fs")


def initial_estimates(fs_ramp: float, steps: list[Record], window: int = 9, span: int = 8) -> dict:
    """Parameters from the equations of motion by linear regression (starting point of the fit).

    Integrated over short spans (impulse = change of momentum), which needs only
    velocities (Savitzky–Golay first derivatives), far less noisy than accelerations:
    while inertia 1 slides forward ``J1 dw1 + J2 dw2 + fc dt = int u dt`` (unknowns J1, J2,
    fc), and always ``J2 dw2 = k int (theta1 - theta2) dt`` (unknown k / J2).
    """
    from scipy.signal import savgol_filter

    rows, rhs, spring_x, spring_y = [], [], [], []
    for r in steps:
        # readings come at slightly irregular times: put them on a uniform grid first
        dt = float(np.median(np.diff(r.t_cmd)))
        t = np.arange(r.t_read[0], r.t_read[-1], dt)
        th1, th2 = np.interp(t, r.t_read, r.theta1), np.interp(t, r.t_read, r.theta2)
        u = r.u[np.clip(np.searchsorted(r.t_cmd, t, side="right") - 1, 0, len(r.u) - 1)]
        w1 = savgol_filter(th1, window, 2, deriv=1, delta=dt)
        w2 = savgol_filter(th2, window, 2, deriv=1, delta=dt)
        U = np.concatenate([[0.0], np.cumsum(u[:-1] * dt)])  # int u dt
        D = np.concatenate([[0.0], np.cumsum(0.5 * (th1[1:] - th2[1:] + th1[:-1] - th2[:-1]) * dt)])
        i = np.arange(window, len(t) - window - span)
        j = i + span
        sliding = np.array([np.all(w1[a : b + 1] > 0.2) for a, b in zip(i, j, strict=True)])
        rows.append(np.column_stack([w1[j] - w1[i], w2[j] - w2[i], (t[j] - t[i])])[sliding])
        rhs.append((U[j] - U[i])[sliding])
        spring_x.append(D[j] - D[i])
        spring_y.append(w2[j] - w2[i])
    (J1, J2, fc), *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    x, y = np.concatenate(spring_x), np.concatenate(spring_y)
    k_over_J2 = float(x @ y / (x @ x))
    J1, J2 = abs(J1), abs(J2)
    return {
        "J1": J1,
        "J2": J2,
        "k": k_over_J2 * J2,
        "fc": max(float(fc), 1e-7),
        "fs": max(fs_ramp, float(fc)),
    }


def _predict(p: Parameters, r: Record, lag: float = 0.0) -> np.ndarray:
    """Angles the model predicts at the read times; ``lag`` (s): readings taken that much earlier."""
    dur = np.diff(np.append(r.t_cmd, r.t_cmd[-1] + np.median(np.diff(r.t_cmd))))
    tr = simulate(p, r.u, float(np.median(dur)), durations=dur, t_end=float(r.t_read[-1]) + 1e-9)
    return tr.at(np.clip(r.t_read - lag, 0, tr.t_end))


@dataclass
class Identification:
    """Identified parameters with 95 % confidence intervals (same units as the fields)."""

    params: Parameters
    ci95: dict
    initial: dict
    records: list = field(default_factory=list)
    rms_counts: float = math.nan
    nfev: int = 0
    lags: tuple = (0.0, 0.0)  # reading lag of encoder 1 and 2 behind the logged read time, s

    def to_toml(self, path=None) -> str:
        extra = {"source": "twomass identify", "rms_residual_counts": f"{self.rms_counts:.3g}"}
        extra.update({f"ci95_{k}": f"{v:.3g}" for k, v in self.ci95.items()})
        return self.params.to_toml(path, **extra)

    def table(self) -> str:
        rows = ["| parameter | value | ± 95 % | relative |", "|---|---|---|---|"]
        for k in FIELDS:
            v = getattr(self.params, k)
            rows.append(f"| {k} | {v:.4g} | {self.ci95[k]:.2g} | {100 * self.ci95[k] / v:.2g} % |")
        return "\n".join(rows)


@single_threaded
def fit(records: list[Record], initial: dict, counts_per_rev: int = 8192) -> Identification:
    """Least-squares fit of J1, J2, k, fc, fs to all records (residuals in encoder counts)."""
    q = 2 * math.pi / counts_per_rev
    # the five parameters in log space, and the reading lag (ms) of each encoder: the two are
    # read one after the other, some time after the set-point went out
    x0 = np.concatenate([np.log([initial[k] for k in FIELDS]), [0.0, 0.0]])

    def params_of(x):
        v = dict(zip(FIELDS, np.exp(x[:5]), strict=True))
        v["fs"] = max(v["fs"], v["fc"])
        return Parameters(**v)

    def residuals(x):
        p = params_of(x)
        out = []
        for r in records:
            x1 = _predict(p, r, x[5] * 1e-3)[:, 0]
            x2 = _predict(p, r, x[6] * 1e-3)[:, 1]
            out += [(x1 - r.theta1) / q, (x2 - r.theta2) / q]
        return np.concatenate(out)

    sol = least_squares(residuals, x0, diff_step=1e-4, xtol=1e-10, ftol=1e-10, max_nfev=200)
    p = params_of(sol.x)
    m, n = sol.fun.size, sol.x.size
    s2 = float(sol.fun @ sol.fun) / max(m - n, 1)
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        rel = 1.96 * np.sqrt(np.clip(np.diag(cov), 0, None))  # in log space: relative
    except np.linalg.LinAlgError:
        rel = np.full(n, np.inf)
    ci = {k: float(getattr(p, k) * r) for k, r in zip(FIELDS, rel[:5], strict=True)}
    res = Identification(p, ci, initial, records, float(np.sqrt(np.mean(sol.fun**2))), int(sol.nfev))
    res.lags = (float(sol.x[5] * 1e-3), float(sol.x[6] * 1e-3))
    return res


def identify(rig: Rig, config: RigConfig, T: float = 5e-3) -> Identification:
    """Run the experiments on ``rig`` and fit; returns parameters with confidence intervals."""
    fs0, ramp = ramp_breakaway(rig, config, T)
    steps = torque_steps(rig, config, T=T)
    init = initial_estimates(fs0, steps)
    return fit([ramp, *steps], init, config.counts_per_rev)
