"""A design re-checked by the plain recursion, independent of the LP's transcription."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twomass.design.lp.assembly import _scales
from twomass.design.lp.problem import DesignProblem, simulate_discrete, sub_grid, velocity_floors

__all__ = ["Check", "verify", "CHECK_TOL"]


#: Tolerance of the re-check, in scaled units (fraction of theta_f, of umax, ...):
#: 1e-5 of theta_f is 10 µrad per rad, some 80 times finer than one encoder
#: count (7.7e-4 rad); the solvers typically land at 1e-9 to 1e-6.
CHECK_TOL = 1e-5


@dataclass(frozen=True)
class Check:
    """Re-check of a design against every constraint of its LP.

    Attributes
    ----------
    violations : dict
        Worst violation of each constraint group, scaled: terminal error as a
        fraction of ``|theta_f|`` (angles) or of the velocity scale; torque
        bounds as a fraction of ``umax``; velocity as a fraction of the
        velocity scale.
    max_violation : float
        Largest of them.
    tol : float
        Tolerance the design must meet.
    x : ndarray
        Predicted states at the samples (discrete recursion), shape (N+1, n).
    """

    violations: dict
    max_violation: float
    tol: float
    x: np.ndarray

    @property
    def ok(self) -> bool:
        return self.max_violation <= self.tol


def verify(problem: DesignProblem, T: float, u: np.ndarray, tol: float = CHECK_TOL) -> Check:
    """Simulate the discrete model from ``u`` and measure every constraint.

    Independent of the LP: a plain recursion, then each constraint evaluated
    in its own units and scaled as described in :class:`Check`.
    """
    u = np.asarray(u, dtype=float)
    N = len(u)
    x = simulate_discrete(problem, T, u)
    S = _scales(problem, N, T)
    err = np.abs(x[-1, :4] - problem.target()) / S[:4]
    viol = {
        "terminal_angle": float(err[:2].max()),
        "terminal_velocity": float(err[2:4].max()),
        "umax": float(max(0.0, (u - problem.umax).max()) / problem.umax),
        "umin": float(max(0.0, (problem.umin - u).max()) / problem.umax),
        "u1>=fs": float(max(0.0, problem.fs_first - u[0]) / problem.umax),
    }
    for i, p in enumerate(problem.robust):
        b = 4 * (i + 1)
        dth = abs(x[-1, b] - x[-1, b + 1]) / S[b]
        dom = abs(x[-1, b + 2] - x[-1, b + 3]) / S[b + 2]
        viol[f"terminal_vibration_sensitivity_{p}"] = float(max(dth, dom))
    if problem.velocity_constraint and N > 1:
        at, floor = velocity_floors(problem, N, T)
        viol["omega1>=eps"] = float(max(0.0, (at - x[1:N, 2]).max()) / S[2])
        g = sub_grid(problem, T)
        if g.tau.size:
            inside = x[1:N, :4] @ g.phi.T + np.outer(u[1:N] - problem.params.fc, g.gam)
            short = floor - inside
            viol["omega1>=eps between samples"] = float(max(0.0, short.max()) / S[2])
    return Check(viol, max(viol.values()), tol, x)
