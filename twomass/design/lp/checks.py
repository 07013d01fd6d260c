"""A design re-checked by the plain recursion, independent of the LP's transcription, against
acceptance stated in physical units."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twomass.design.lp.problem import DesignProblem, simulate_discrete, sub_grid, velocity_floors

__all__ = ["Check", "verify", "acceptance", "sensitivity_groups", "unit_of", "UNITS", "TARGET_TOL", "REST_TOL", "FLOOR_TOL", "TORQUE_TOL"]


#: A design reaches its target when both inertias end within this of theta_f, rad, whatever
#: theta_f, N or the speeds on the way (an encoder count of 8192 a turn is 7.7e-4 rad). For each
#: robust parameter p, ``p |d(theta1 - theta2)/dp|`` at tf must be under it too (rad of residual
#: vibration per unit relative error of p).
TARGET_TOL = 1e-5
#: ... and ends at rest: both velocities within this of zero, rad/s (``p |d(omega1 - omega2)/dp|``
#: likewise).
REST_TOL = 1e-5
#: ... holding the velocity floor of inertia 1 at the samples and between them within this, rad/s,
#: or within 1 % of the floor where that is less.
FLOOR_TOL = 1e-5
#: ... and its torques within the bounds (and the first at fs or above) by this fraction of
#: Umax (N·m: 3.8e-9 for Table I).
TORQUE_TOL = 1e-6


def acceptance(problem: DesignProblem) -> dict:
    """The tolerance of each re-checked constraint group, in its physical unit (:data:`UNITS`)."""
    floor = min(FLOOR_TOL, 0.01 * problem.eps) if problem.eps > 0 else FLOOR_TOL
    torque = TORQUE_TOL * problem.umax
    tol = {
        "terminal_angle": TARGET_TOL,
        "terminal_velocity": REST_TOL,
        "umax": torque,
        "umin": torque,
        "u1>=fs": torque,
    }
    for _, _, angle, rate in sensitivity_groups(problem):
        tol[angle] = TARGET_TOL
        tol[rate] = REST_TOL
    if problem.velocity_constraint:
        tol["omega1>=eps"] = floor
        tol["omega1>=eps between samples"] = floor
    return tol


def sensitivity_groups(problem: DesignProblem) -> list[tuple[int, float, str, str]]:
    """Each sensitivity block's first state, its scale ``p**order`` and the names of its two
    groups: ``terminal_vibration_sensitivity[_rate]_p`` at order 1,
    ``terminal_vibration_second_sensitivity[_rate]_p`` at order 2 (``p² |d²(theta1-theta2)/dp²|``:
    rad per unit relative change squared)."""
    out = []
    for i, (p, q) in enumerate(problem.blocks, start=1):
        kind = "terminal_vibration_sensitivity" if q == 1 else "terminal_vibration_second_sensitivity"
        out.append((4 * i, getattr(problem.params, p) ** q, f"{kind}_{p}", f"{kind}_rate_{p}"))
    return out


#: Unit of each constraint group's violation and tolerance.
UNITS = {
    "terminal_angle": "rad",
    "terminal_velocity": "rad/s",
    "umax": "N·m",
    "umin": "N·m",
    "u1>=fs": "N·m",
    "terminal_vibration_sensitivity": "rad per unit relative change of the parameter",
    "terminal_vibration_sensitivity_rate": "rad/s per unit relative change of the parameter",
    "terminal_vibration_second_sensitivity": "rad per unit relative change of the parameter, squared",
    "terminal_vibration_second_sensitivity_rate": "rad/s per unit relative change of the parameter, squared",
    "omega1>=eps": "rad/s",
    "omega1>=eps between samples": "rad/s",
}


def unit_of(group: str) -> str:
    """The unit of a constraint group's violation (``terminal_vibration_sensitivity_k``: its kind's)."""
    return UNITS.get(group) or next((u for k, u in sorted(UNITS.items(), reverse=True) if group.startswith(k)), "")


@dataclass(frozen=True)
class Check:
    """Re-check of a design against every constraint of its LP, in physical units.

    Attributes
    ----------
    violations : dict
        Worst violation of each constraint group in its unit (:data:`UNITS`): terminal angle error
        of either inertia, rad; terminal velocity, rad/s; torque beyond a bound, N·m; for each
        robust parameter ``p``, ``p |d(theta1 - theta2)/dp|`` at tf, rad, and the same of the
        velocities, rad/s (at order 2 also ``p² |d²(theta1 - theta2)/dp²|``); how far omega1 falls under its floor at and between the samples, rad/s.
    tolerances : dict
        The acceptance of each group, same units (:func:`acceptance`).
    max_violation : float
        The largest violation as a fraction of its tolerance: 1 or less passes.
    x : ndarray
        Predicted states at the samples (discrete recursion), shape (N+1, n).
    """

    violations: dict
    tolerances: dict
    max_violation: float
    x: np.ndarray

    @property
    def ok(self) -> bool:
        return self.max_violation <= 1.0

    @property
    def worst(self) -> str:
        """The constraint group furthest beyond its tolerance."""
        return max(self.violations, key=lambda k: self.violations[k] / self.tolerances[k])


def verify(problem: DesignProblem, T: float, u: np.ndarray) -> Check:
    """Simulate the discrete model from ``u`` and measure every constraint in its physical unit.

    Independent of the LP: a plain recursion, then each constraint evaluated in its own units
    against :func:`acceptance`, which does not depend on theta_f, N or the velocity scale.
    """
    u = np.asarray(u, dtype=float)
    N = len(u)
    x = simulate_discrete(problem, T, u)
    err = np.abs(x[-1, :4] - problem.target())
    viol = {
        "terminal_angle": float(err[:2].max()),
        "terminal_velocity": float(err[2:4].max()),
        "umax": float(max(0.0, (u - problem.umax).max())),
        "umin": float(max(0.0, (problem.umin - u).max())),
        "u1>=fs": float(max(0.0, problem.fs_first - u[0])),
    }
    for b, scale, angle, rate in sensitivity_groups(problem):
        viol[angle] = float(abs(x[-1, b] - x[-1, b + 1]) * scale)
        viol[rate] = float(abs(x[-1, b + 2] - x[-1, b + 3]) * scale)
    if problem.velocity_constraint:
        viol["omega1>=eps"] = viol["omega1>=eps between samples"] = 0.0
        if N > 1:
            at, floor = velocity_floors(problem, N, T)
            viol["omega1>=eps"] = float(max(0.0, (at - x[1:N, 2]).max()))
            g = sub_grid(problem, T)
            if g.tau.size:
                inside = x[1:N, :4] @ g.phi.T + np.outer(u[1:N] - problem.params.fc, g.gam)
                viol["omega1>=eps between samples"] = float(max(0.0, (floor - inside).max()))
    tol = acceptance(problem)
    worst = max(viol[k] / tol[k] for k in viol)
    return Check(viol, tol, float(worst), x)
