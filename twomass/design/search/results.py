"""What a minimum-time search returns: the :class:`Design` (profile, certificate, checks) and its
:class:`Trial` history; profiles as CSV."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twomass.core.errors import InfeasibleDesign
from twomass.core.profiles import Structure, structure
from twomass.design.lp import DesignProblem

__all__ = ["Trial", "Design", "save_profile"]


@dataclass(frozen=True)
class Trial:
    """One LP solve of the search.

    Attributes
    ----------
    tf : float
        Final time tried, s.
    N : int
        Samples.
    T : float
        Step, s.
    kind : str
        ``"reach"`` (largest reachable distance), ``"design"``, or ``"coarse"`` (a reach or
        design on a coarser grid that only locates the answer; ``T`` is its step).
    feasible : bool
        Whether ``theta_f`` is reachable in this horizon by this solve.
    reach : float or None
        Largest reachable distance, rad (reach solves only).
    seconds : float
        Wall time of the solve, s.
    engine : str
        Solver that answered.
    round : int
        Which round of the search asked for it (from 1); the two LPs of a
        certifying pair solved side by side share one.
    """

    tf: float
    N: int
    T: float
    kind: str
    feasible: bool
    reach: float | None
    seconds: float
    engine: str
    round: int = 0


@dataclass
class Design:
    """Result of a minimum-time design; plots itself.

    Attributes
    ----------
    problem : DesignProblem
    feasible : bool
        A design was found and passed the re-check.
    reason : str or None
        Why there is no design (when ``feasible`` is False).
    T : float or None
        Sample time, s.
    N : int or None
        Number of input samples.
    u : ndarray or None
        Torque profile, N·m, one value per sample (zero-order hold).
    x : ndarray or None
        Predicted states at the samples, shape (N+1, n), rad and rad/s.
    history : list of Trial
        Every LP solve of the search, in order.
    seconds : float
        Wall time of the whole search, s.
    lower_bound_tf : float
        Rigid-body lower bound on the final time, s.
    max_violation : float or None
        The re-check's worst violation as a fraction of its tolerance (1 or less: accepted).
    violations : dict
        Worst violation per constraint group, in its physical unit
        (:data:`twomass.design.lp.checks.UNITS`).
    tolerances : dict
        The acceptance of each group, same units (:func:`twomass.design.lp.acceptance`): it does
        not depend on theta_f, N or the velocity scale.
    objective_value : float or None
        Objective of the final design in its unit (see :class:`DesignProblem`).
    certificate : str
        How the next shorter horizon was shown infeasible.
    mode : str
        ``"fixed-T"`` or ``"fixed-N"``.
    omega1_min : float or None
        Smallest velocity of inertia 1 before the last sample, rad/s, from the
        exact stick–slip simulation of the design plant (16 points per sample
        as well as the samples).
    stops : int or None
        Times inertia 1 stops before the last sample in that simulation (a
        sound design: 0; the paper's sampled LP at 5 ms stops twice).
    friction_error_bound : float or None
        With a friction band: the final angle error of inertia 1 at the
        band's edge, rad, the same for any input of this horizon
        (:func:`twomass.design.lp.friction_error_bound`).
    band : list of dict or None
        With a friction band: the exact simulation at its four corners
        (:func:`twomass.design.band.band_check`).
    """

    problem: DesignProblem
    feasible: bool
    reason: str | None = None
    T: float | None = None
    N: int | None = None
    u: np.ndarray | None = None
    x: np.ndarray | None = None
    history: list[Trial] = field(default_factory=list)
    seconds: float = 0.0
    lower_bound_tf: float = math.nan
    max_violation: float | None = None
    violations: dict = field(default_factory=dict)
    tolerances: dict = field(default_factory=dict)
    objective_value: float | None = None
    certificate: str = ""
    mode: str = "fixed-T"
    omega1_min: float | None = None
    stops: int | None = None
    friction_error_bound: float | None = None
    band: list | None = None

    @property
    def tf(self) -> float | None:
        """Final time ``N*T``, s."""
        return None if self.N is None or self.T is None else self.N * self.T

    @property
    def lp_solves(self) -> int:
        """LPs solved by the search, coarse ones included."""
        return len(self.history)

    @property
    def lp_rounds(self) -> int:
        """Rounds of LPs, one after the other: a pair solved side by side counts once."""
        return len({t.round for t in self.history})

    @property
    def t(self) -> np.ndarray:
        """Sample times ``0, T, ..., N*T`` of the states, s."""
        return np.arange(self.N + 1) * self.T

    @property
    def structure(self) -> Structure | None:
        """Saturated pulses, coasts, creep segments and switch times of the profile (sampled)."""
        if self.u is None:
            return None
        return structure(self.u, self.T, self.problem.umin)

    @property
    def pulses(self) -> int:
        """Number of saturated torque pulses (see :func:`twomass.core.profiles.structure`)."""
        return self.structure.pulses if self.u is not None else 0

    @property
    def peak_torque(self) -> float | None:
        """Largest torque of the profile, N·m (``s* umax`` for a canonical profile)."""
        return None if self.u is None else float(np.max(self.u))

    def spring_torque(self) -> np.ndarray:
        """Predicted spring torque ``k (theta1 - theta2)`` at the samples, N·m."""
        return self.problem.params.k * (self.x[:, 0] - self.x[:, 1])

    def raise_if_infeasible(self) -> Design:
        if not self.feasible:
            raise InfeasibleDesign(self.reason or "no design")
        return self

    def to_json(self) -> dict:
        """Summary as plain JSON types (the ``twomass design --json`` contract)."""
        from twomass.design.lp.checks import unit_of

        st = self.structure
        return {
            "feasible": self.feasible,
            "reason": self.reason,
            "tf": self.tf,
            "N": self.N,
            "T": self.T,
            "mode": self.mode,
            "robust": list(self.problem.robust),
            "robust_order": self.problem.robust_order if self.problem.robust else None,
            "objective": self.problem.objective,
            "objective_value": self.objective_value,
            "lp_solves": self.lp_solves,
            "lp_rounds": self.lp_rounds,
            "seconds": self.seconds,
            "lower_bound_tf": self.lower_bound_tf,
            "max_violation": self.max_violation,
            "acceptance": {
                k: {"violation": self.violations.get(k), "tolerance": v, "unit": unit_of(k)}
                for k, v in self.tolerances.items()
            },
            "certificate": self.certificate,
            "pulses": 0 if st is None else st.pulses,
            "peak_torque": self.peak_torque,
            "creep_segments": None if st is None else len(st.creeps),
            "switch_times": None if st is None else st.switch_times,
            "segments": None if st is None else [g.to_json() for g in st.segments],
            "omega1_min": self.omega1_min,
            "stops": self.stops,
            "friction_range": self.problem.friction_range,
            "friction_error_bound": self.friction_error_bound,
            "band_stops": None if self.band is None else max(c["stops"] for c in self.band),
            "band": self.band,
            "spring_torque_max": self.problem.spring_torque_max,
            "peak_spring_torque": None if self.x is None else float(np.abs(self.spring_torque()).max()),
            "u": None if self.u is None else [float(v) for v in self.u],
        }

    def to_frame(self):
        """Samples as a pandas DataFrame: t (s), u (N·m), states, spring torque (N·m)."""
        import pandas as pd

        names = self.problem.state_names()
        df = pd.DataFrame(self.x, columns=names)
        df.insert(0, "t", self.t)
        df.insert(1, "u", np.append(self.u, 0.0))  # torque after tf is zero
        df["spring_torque"] = self.spring_torque()
        return df

    @property
    def kind(self) -> str:
        """The design in words: ``nominal``, ``robust to k``, with its friction band and spring
        torque cap if any."""
        pr = self.problem
        kind = f"robust to {', '.join(pr.robust)}" if pr.robust else "nominal"
        kind += " (second order)" if pr.robust_order == 2 else ""
        kind += f", friction band ±{pr.friction_range:g}" if pr.friction_range else ""
        return kind + (f", spring torque ≤ {pr.spring_torque_max:.4g} N·m" if pr.spring_torque_max else "")

    def intent(self, plant_source: str = "given in Python"):
        """What this design is for (:class:`twomass.design.intent.Intent`): plant, theta_f, Umax, T, kind."""
        from twomass.design.intent import Intent

        return Intent.of(self.problem, self.T, plant_source, self.kind)

    def to_csv(self, path, plant_source: str = "given in Python") -> None:
        """Write the profile as CSV, columns ``t`` (s) and ``u`` (N·m), and its intent beside it.

        The intent (``PROFILE.json``, :mod:`twomass.design.intent`) tells ``simulate``,
        ``rig run`` and ``analyze`` what the profile was designed for.
        """
        from twomass.design.intent import check_profile_path

        check_profile_path(path)  # before the CSV is written
        save_profile(path, self.u, self.T)
        self.intent(plant_source).save(path)

    def plot(self, ax=None, title: str | None = None, path=None):
        """Plot the profile, the predicted angles and the spring torque.

        Parameters
        ----------
        ax : sequence of 3 matplotlib Axes, optional
        title : str, optional
        path : path-like, optional
            Save the figure there.

        Returns
        -------
        twomass.analysis.plots.Plot
        """
        from twomass.analysis.plots import plot_design

        return plot_design(self, ax=ax, title=title, path=path)

    def __repr__(self) -> str:
        if not self.feasible:
            return f"Design(feasible=False, reason={self.reason!r})"
        from twomass.core.quantity import fmt

        return (
            f"Design(tf={fmt(self.tf, 's', 6)}, N={self.N}, T={fmt(self.T, 's', 6)}, "
            f"robust={list(self.problem.robust)}, objective={self.problem.objective!r}, "
            f"lp_solves={self.lp_solves}, pulses={self.pulses})"
        )


def save_profile(path, u, T: float) -> None:
    """A profile as CSV, columns ``t`` (s) and ``u`` (N·m): what ``twomass rig run --profile`` reads."""
    import pandas as pd

    u = np.asarray(u, dtype=float)
    pd.DataFrame({"t": np.arange(len(u)) * T, "u": u}).to_csv(path, index=False, float_format="%.10g")
