"""Robustness curve: residual vibration of a profile against a stiffness (or other) error."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import Parameters
from .simulate import simulate

__all__ = ["RobustnessCurve", "robustness_curve", "residual_vibration"]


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
        from .plots import plot_robustness_curve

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
