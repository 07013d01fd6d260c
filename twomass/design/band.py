"""The check of a friction-band design at its band's corners, by exact stick–slip simulation.

A design with ``DesignProblem.friction_range = delta`` promises that inertia 1
keeps sliding until the landing window for any constant friction within
``fc (1 +- delta)``, ``fs (1 +- delta)``; :func:`band_check` simulates the four
corners to confirm it (:func:`twomass.design.search.min_time` calls it).
"""

from __future__ import annotations

import numpy as np

from twomass.design.lp import landing_samples
from twomass.plant.simulate import simulate

__all__ = ["band_check"]


def band_check(problem, T: float, u, settle: float = 1.0) -> list[dict]:
    """Exact simulation of a design at the corners of its friction band.

    For ``fc (1 +- delta)`` with ``fs (1 +- delta)`` (all four corners):
    ``fc``, ``fs`` (N·m), ``stops`` (times inertia 1 sticks before the
    landing window, which a band design promises is 0), ``omega1_min``
    (rad/s, before the window) and ``final_error`` (rad, at rest).
    """
    d = problem.friction_range
    p = problem.params
    u = np.asarray(u, dtype=float)
    N = len(u)
    end = (N - landing_samples(problem, N)) * T
    out = []
    for a in (-1, 1):
        for b in (-1, 1):
            fc = p.fc * (1 + a * d)
            q = p.replace(fc=fc, fs=max(p.fs * (1 + b * d), fc))  # a plant keeps fs >= fc
            tr = simulate(q, u, T, t_end=N * T + settle)
            times = np.linspace(0.0, end, 16 * max(1, N) + 1)[1:]
            out.append(
                {
                    "fc": q.fc,
                    "fs": q.fs,
                    "stops": tr.stops_before(end),
                    "omega1_min": float(tr.at(times)[:, 2].min()),
                    "final_error": float(tr.x[-1, 0] - problem.theta_f),
                }
            )
    return out
