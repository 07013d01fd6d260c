"""Robustness of a profile to plant errors, by exact stick–slip simulation.

Residual vibration against a stiffness (or inertia) error
(:func:`robustness_curve`), final angle error against a friction error
(:func:`friction_curve`). The check of a design over its friction band is a
design check: :func:`twomass.design.band.band_check`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twomass.plant.model import Parameters
from twomass.plant.simulate import simulate

__all__ = [
    "RobustnessCurve",
    "robustness_curve",
    "residual_vibration",
    "FrictionCurve",
    "friction_curve",
    "final_error",
]


def residual_vibration(params: Parameters, u, T: float, settle: float = 1.0) -> float:
    """Peak-to-peak spring torque after the profile ends, N·m (exact stick–slip simulation)."""
    tf = len(u) * T
    tr = simulate(params, u, T, t_end=tf + settle)
    smp = tr.resample(min(T, 1e-3))
    after = smp.t >= tf
    return float(np.ptp(smp.spring_torque()[after]))


@dataclass(frozen=True)
class RobustnessCurve:
    """Residual vibration (N·m peak-to-peak spring torque) of each profile against a relative error."""

    parameter: str
    errors: np.ndarray  # relative error of the parameter, e.g. -0.2 .. 0.2
    vibration: dict  # name -> ndarray

    def plot(self, ax=None):
        from twomass.analysis.plots import plot_robustness_curve

        return plot_robustness_curve(self, ax=ax)


def robustness_curve(
    params: Parameters, profiles: dict, parameter: str = "k", errors=None, settle: float = 1.0
) -> RobustnessCurve:
    """Residual vibration of each profile ``{name: (u, T)}`` when ``parameter`` is off by ``errors``."""
    errors = np.linspace(-0.3, 0.3, 25) if errors is None else np.asarray(errors, dtype=float)
    base = getattr(params, parameter)
    vib = {}
    for name, (u, T) in profiles.items():
        vib[name] = np.array(
            [residual_vibration(params.replace(**{parameter: base * (1 + e)}), u, T, settle) for e in errors]
        )
    return RobustnessCurve(parameter, errors, vib)


def final_error(params: Parameters, u, T: float, theta_f: float, settle: float = 1.0) -> float:
    """Angle of inertia 1 at ``tf + settle`` (s), minus ``theta_f``, rad (exact stick–slip simulation).

    For a move that has come to rest by then, its steady-state error.
    """
    tr = simulate(params, u, T, t_end=len(u) * T + settle)
    return float(tr.x[-1, 0] - theta_f)


@dataclass(frozen=True)
class FrictionCurve:
    """Final angle error of inertia 1 (rad) of each profile against a relative friction error.

    Both ``fc`` and ``fs`` are scaled by ``1 + error``.  ``floor`` is the
    input-independent part of the error at each profile's horizon, ``-error
    fc G_theta1(tf)`` (rad, :func:`twomass.design.lp.friction_error_bound`): what
    sliding to the end gives; the difference is stick–slip.
    """

    errors: np.ndarray
    final_error: dict  # name -> ndarray, rad
    floor: dict  # name -> ndarray, rad
    theta_f: float  # rad, the move the profiles were designed for

    def plot(self, ax=None):
        from twomass.analysis.plots import plot_friction_curve

        return plot_friction_curve(self, ax=ax)


def friction_curve(
    params: Parameters, profiles: dict, errors=None, *, theta_f: float, settle: float = 1.0
) -> FrictionCurve:
    """Final error of each profile ``{name: (u, T)}`` (N·m, s) when friction is off by ``errors`` (relative)."""
    from twomass.design.lp import friction_response

    errors = np.linspace(-0.2, 0.2, 17) if errors is None else np.asarray(errors, dtype=float)
    out, floor = {}, {}
    for name, (u, T) in profiles.items():
        plants = [
            params.replace(fc=params.fc * (1 + e), fs=params.fs * (1 + e)) for e in errors
        ]  # fs/fc kept
        out[name] = np.array([final_error(q, u, T, theta_f, settle) for q in plants])
        G = friction_response(params, len(u), T)[-1, 0]
        floor[name] = -errors * params.fc * G
    return FrictionCurve(errors, out, floor, theta_f)
