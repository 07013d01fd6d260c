"""What proves and checks an answer: sizes refused before work, infeasibility explained, the
plain re-check and the exact stick–slip simulation of the design found."""

from __future__ import annotations

import math

import numpy as np

from twomass.core import limits
from twomass.design import lp as _lp
from twomass.design.lp import DesignProblem, LPResult
from twomass.design.lp.checks import unit_of
from twomass.design.search.results import Design
from twomass.plant.model import rigid_body_time

__all__ = ["explain_infeasible", "exact_stops", "check_size", "sampled_spring_torque"]


def explain_infeasible(problem: DesignProblem) -> str | None:
    """Reasons, known before any LP, why no design can exist; None if none."""
    p = problem.params
    if problem.velocity_constraint:
        if problem.theta_f <= 0:
            return (
                f"theta_f = {problem.theta_f:g} rad is not positive: with the velocity constraint "
                "omega1 >= eps inertia 1 only moves forward"
            )
        if problem.umax < problem.fs_first:
            band = f" (1 + friction_range {problem.friction_range:g})" if problem.friction_range else ""
            return (
                f"umax = {problem.umax:g} N·m is below the static friction fs{band} = "
                f"{problem.fs_first:g} N·m: inertia 1 cannot break away (u(1) >= fs)"
            )
    elif problem.theta_f == 0:
        return "theta_f = 0 rad: there is nothing to move"
    if problem.umax <= p.fc:
        return (
            f"umax = {problem.umax:g} N·m is not above the Coulomb friction fc = {p.fc:g} N·m: "
            "no net torque accelerates the inertias"
        )
    if p.fc - problem.umin <= 0:
        return (
            f"no decelerating torque: fc - umin = {p.fc - problem.umin:g} N·m; with umin = "
            f"{problem.umin:g} N·m and fc = {p.fc:g} N·m the inertias cannot be brought to rest"
        )
    return None


def exact_stops(problem: DesignProblem, T: float, u, per_sample: int = 16) -> tuple[float, int]:
    """Smallest omega1 (rad/s) and number of stops of inertia 1 before the last sample.

    From the exact stick–slip simulation (:func:`twomass.plant.simulate.simulate`) of
    the design plant under ``u`` (N·m, step ``T`` s) — not the LP's model.
    """
    from twomass.plant.simulate import simulate

    u = np.asarray(u, dtype=float)
    end = (len(u) - 1) * T
    if end <= 0:
        return math.nan, 0
    tr = simulate(problem.params, u, T, t_end=len(u) * T)
    times = np.linspace(0.0, end, (len(u) - 1) * per_sample + 1)[1:]
    return float(tr.at(times)[:, 2].min()), tr.stops_before(end)


def sampled_spring_torque(problem: DesignProblem, u, T: float) -> np.ndarray:
    """Spring torque ``k (theta1 - theta2)`` (N·m) at samples 1..N+1 of ``problem``'s plant under
    ``u`` (N·m, step ``T`` s), inertia 1 sliding (friction the bias ``fc``;
    :func:`twomass.design.lp.simulate_discrete`): what the LP's spring torque cap
    (``DesignProblem.spring_torque_max``) bounds."""
    x = _lp.simulate_discrete(problem.replace(robust=()), T, u)
    return problem.params.k * (x[:, 0] - x[:, 1])


def check_size(problem: DesignProblem, T=None, N=None, tf_max=None, tf_lb: float | None = None) -> None:
    """Refuse horizons beyond :data:`twomass.core.limits.MAX_DESIGN_SAMPLES` before any LP is built.

    ``tf_lb`` (s) is the rigid-body bound when the caller has it already.
    """
    if tf_lb is None:
        tf_lb = rigid_body_time(problem.params, abs(problem.theta_f), problem.umax, problem.umin)
    if tf_max is not None and not (math.isfinite(tf_max) and tf_max > 0):
        raise ValueError(f"tf_max must be a positive time (s), got {tf_max!r}")
    if N is not None:
        limits.check_design_horizon("N", N, N, "as given")
        return
    if not math.isfinite(tf_lb) and explain_infeasible(problem) is None:  # overflow, not infeasibility
        p = problem.params
        raise limits.SizeLimitError(
            f"theta_f = {problem.theta_f!r} rad with J1 = {p.J1!r}, J2 = {p.J2!r} N·m·s²: the rigid-body "
            f"time of the move is not finite (it overflows); limit {limits.MAX_DESIGN_SAMPLES} samples"
        )
    if math.isfinite(tf_lb) and T is not None:  # an infinite bound is explained by explain_infeasible
        limits.check_design_horizon(
            "theta_f, T", (problem.theta_f, T), tf_lb / T, f"rigid-body bound {tf_lb:.4g} s over the step"
        )


def _finish(design: Design, best: LPResult, certificate: str) -> None:
    """The found horizon's design, re-checked by the plain recursion and the exact stick–slip simulation."""
    problem = design.problem
    design.N, design.T = best.N, best.T
    design.u, design.objective_value = best.u, best.objective_value
    design.certificate = certificate
    check = _lp.verify(problem, best.T, best.u)
    design.x = check.x
    design.max_violation, design.violations = check.max_violation, check.violations
    design.omega1_min, design.stops = exact_stops(problem, best.T, best.u)
    if problem.friction_range:
        from twomass.design.band import band_check

        design.friction_error_bound = _lp.friction_error_bound(problem, best.N, best.T)
        design.band = band_check(problem, best.T, best.u)
    design.tolerances = check.tolerances
    if check.ok:
        design.feasible = True
    else:
        worst = check.worst
        design.reason = (
            f"re-check failed: {worst} {check.violations[worst]:.3g} against the acceptance "
            f"{check.tolerances[worst]:.3g} ({unit_of(worst)})"
        )
