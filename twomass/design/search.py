"""Minimum-time search over the horizon (paper §II-A, "bisection on the final time").

Two modes:

fixed step ``T`` (a lab's loop period)
    Search the integer number of samples ``N``; the answer is certified:
    feasible at ``N`` and infeasible at ``N - 1`` (by an LP, or by the
    rigid-body bound when ``N - 1`` lies under it).
fixed ``N`` (the paper's mode)
    Shrink the step ``T`` until the feasible and infeasible final times are
    within ``rtol`` of each other.

Rather than plain bisection the search uses the *reach* LP
(:func:`twomass.design.lp.reach`): the largest rest-to-rest distance ``D(tf)``
reachable in a horizon, which grows roughly like ``tf**2``.  Interpolating
``sqrt(D)`` predicts the minimum time from one or two solves; the prediction is
then confirmed by an infeasible reach just below it and a feasible design at
it — the certifying pair, solved side by side in two threads.  The first probe
goes to a physical prior (:func:`first_probe`) and, on long horizons, is taken
on a coarse grid that only locates.  Typical cost: 2-5 LP solves, 2-3 rounds per
design (``benchmarks/bench_design.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from twomass.core import limits
from twomass.core.errors import InfeasibleDesign
from twomass.core.profiles import Structure, count_pulses, structure
from twomass.core.threads import single_threaded
from twomass.design import lp as _lp
from twomass.design.lp import DesignProblem, LPResult
from twomass.plant.model import natural_frequencies, rigid_body_time

__all__ = [
    "Trial",
    "Design",
    "explain_infeasible",
    "exact_stops",
    "min_time",
    "count_pulses",
    "save_profile",
    "check_size",
]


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
        Worst scaled constraint violation found by the re-check.
    violations : dict
        Worst violation per constraint group.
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
        st = self.structure
        return {
            "feasible": self.feasible,
            "reason": self.reason,
            "tf": self.tf,
            "N": self.N,
            "T": self.T,
            "mode": self.mode,
            "robust": list(self.problem.robust),
            "objective": self.problem.objective,
            "objective_value": self.objective_value,
            "lp_solves": self.lp_solves,
            "lp_rounds": self.lp_rounds,
            "seconds": self.seconds,
            "lower_bound_tf": self.lower_bound_tf,
            "max_violation": self.max_violation,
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
        """The design in words: ``nominal``, ``robust to k``, with its friction band if any."""
        pr = self.problem
        kind = f"robust to {', '.join(pr.robust)}" if pr.robust else "nominal"
        return kind + (f", friction band +-{pr.friction_range:g}" if pr.friction_range else "")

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
        return (
            f"Design(tf={self.tf:.6g} s, N={self.N}, T={self.T:.6g} s, robust={list(self.problem.robust)}, "
            f"objective={self.problem.objective!r}, lp_solves={self.lp_solves}, pulses={self.pulses})"
        )


def save_profile(path, u, T: float) -> None:
    """A profile as CSV, columns ``t`` (s) and ``u`` (N·m): what ``twomass rig run --profile`` reads."""
    import pandas as pd

    u = np.asarray(u, dtype=float)
    pd.DataFrame({"t": np.arange(len(u)) * T, "u": u}).to_csv(path, index=False, float_format="%.10g")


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


class _Grid:
    """Final times that can be tried: multiples of T (fixed-T) or any (fixed-N)."""

    def __init__(self, T: float | None, N: int | None, rtol: float):
        self.T, self.N, self.rtol = T, N, rtol

    def horizon(self, tf: float) -> tuple[int, float]:
        if self.T is not None:
            return int(round(tf / self.T)), self.T
        return self.N, tf / self.N

    def up(self, r: float) -> float:
        if self.T is not None:
            return math.ceil(r / self.T - 1e-9) * self.T
        return r * (1 + self.rtol / 2)

    def below(self, a: float) -> float:
        """The horizon just under ``a`` whose infeasibility would make ``a`` the answer."""
        if self.T is not None:
            return a - self.T
        return a / (1 + self.rtol)

    def next_above(self, lo: float) -> float:
        """The shortest horizon that would be the answer if feasible, given infeasible ``lo``."""
        if self.T is not None:
            return lo + self.T
        return lo * (1 + self.rtol)

    def converged(self, lo: float, hi: float) -> bool:
        if self.T is not None:
            return round((hi - lo) / self.T) <= 1
        return hi - lo <= self.rtol * hi * (1 + 1e-9)

    def same(self, a: float, b: float) -> bool:
        return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-12)


def _curved(valid, i, y_star, newton):
    """Newton step from point ``i`` corrected by the curvature another point shows.

    Fits ``y(t) = y_i + s_i d + c d**2`` (``d = t - t_i``, ``y = sqrt(D)``) with ``c``
    from the next nearest point, and returns its root nearest ``t_i``.
    """
    t1, y1, s1 = valid[i]
    others = [p for j, p in enumerate(valid) if j != i and p[0] != t1]
    if not others:
        return newton
    t2, y2, _ = others[0]
    g = s1 / (2 * y1)  # d sqrt(D) / dt
    h = t2 - t1
    c = (y2 - y1 - g * h) / h**2
    disc = g * g + 4 * c * (y_star - y1)
    if abs(c) < 1e-300 or disc < 0:
        return newton
    roots = [(-g + sg * math.sqrt(disc)) / (2 * c) for sg in (1.0, -1.0)]
    return t1 + min(roots, key=abs)


def _predict(points, target, lo, hi, ceiling) -> float:
    """Predict the final time where the reachable distance equals ``target``.

    ``points`` holds ``(tf, D, dD/dtf)``; ``sqrt(D)`` is nearly linear in
    ``tf``, so Newton steps on it are taken from the points nearest the
    target when the slope is known (envelope theorem, see
    :func:`twomass.design.lp.reach`); the first one that lands inside the bracket
    ``(lo, hi)`` is used, else a secant across the bracket, else bisection
    (or, without an upper end, growth by half).
    """
    y_star = math.sqrt(target)
    top = hi if hi is not None else ceiling

    def inside(r):
        return r is not None and math.isfinite(r) and lo < r <= top

    valid = [(t, math.sqrt(D), s) for t, D, s in points if D is not None and D > 0]
    valid.sort(key=lambda p: abs(p[1] - y_star))
    below = [(t, y) for t, y, _ in valid if y < y_star and t <= lo * (1 + 1e-9)]
    above = [(t, y) for t, y, _ in valid if y >= y_star and hi is not None and t >= hi * (1 - 1e-9)]
    secant = None
    if below and above:
        (t1, y1), (t2, y2) = max(below), min(above)
        if y2 > y1:
            secant = t1 + (y_star - y1) * (t2 - t1) / (y2 - y1)
    for i, (t, y, s) in enumerate(valid):
        if s is not None and s > 0:
            r = t + (y_star - y) * 2 * y / s
            r = _curved(valid, i, y_star, r)
            if len(valid) == 1 and y < y_star:
                r = min(r, t * y_star / y)  # first step: no longer than D ~ tf**2 says
            if inside(r):
                return r
    if secant is None and valid and all(s is None for _, _, s in valid):  # no slopes (the cvxpy path)
        t, y, _ = valid[0]
        r = t * y_star / y  # D ~ tf**2 from the point nearest the target
        if inside(r):
            return r
    if inside(secant):
        return secant
    if hi is not None:
        return 0.5 * (lo + hi)
    return min(lo * 1.5, ceiling)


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


@single_threaded
def min_time(
    problem: DesignProblem,
    T: float | None = None,
    N: int | None = None,
    *,
    backend: str = "highs",
    engine: str = "auto",
    solver: str | None = None,
    tf_max: float | None = None,
    rtol: float = 1e-4,
    max_solves: int = 60,
    tf_hint: float | None = None,
    parallel: bool | None = None,
) -> Design:
    """Shortest feasible maneuver.

    Parameters
    ----------
    problem : DesignProblem
    T : float, optional
        Fixed sample time, s: search the integer ``N``.  Default 1e-3 s when
        neither ``T`` nor ``N`` is given.
    N : int, optional
        Fixed number of samples: shrink ``T`` (the paper's mode) to ``rtol``.
    backend : {"highs", "cvxpy"}
        LP path (see :mod:`twomass.design.lp`).
    engine : str
        Fast-path solver (see :func:`twomass.design.lp.solve`).
    solver : str, optional
        cvxpy solver for the reference path.
    tf_max : float, optional
        Search ceiling, s (default 10 times the rigid-body bound).
    rtol : float
        Relative tolerance on ``tf`` in fixed-N mode.
    max_solves : int
        Give up after this many LP solves.
    tf_hint : float, optional
        A guess of the answer, s (e.g. the previous design of an explorer):
        the first probe goes there instead of to the rigid-body bound.  It
        changes the path, never the answer (every answer is certified).
    parallel : bool, optional
        Solve the certifying pair — the reach just below the predicted
        answer and the design at it — at the same time in two threads
        (default :data:`PARALLEL`).  The same LPs, recorded in the same
        order, so the same answer; only the wall time changes.  Off where the
        caller already keeps every core busy (a sweep's workers).

    Returns
    -------
    Design
        ``feasible`` False with a ``reason`` when no design exists.
    """
    if T is not None and N is not None:
        raise ValueError("give T (search N) or N (search T), not both")
    if N is not None:
        N, _ = _lp.check_horizon(N, 1.0)
        mode = "fixed-N"
    else:
        T = 1e-3 if T is None else T
        _, T = _lp.check_horizon(1, T)
        mode = "fixed-T"
    if not (rtol > 0):
        raise ValueError(f"rtol must be positive, got {rtol!r}")
    t_start = time.perf_counter()
    tf_lb = rigid_body_time(problem.params, abs(problem.theta_f), problem.umax, problem.umin)
    check_size(problem, T, N, tf_max, tf_lb)
    design = Design(problem, False, lower_bound_tf=tf_lb, mode=mode)
    design.reason = explain_infeasible(problem)
    if design.reason is None:
        ceiling = tf_max if tf_max is not None else 10.0 * tf_lb
        if T is not None:  # the search never builds an LP longer than the limit
            ceiling = min(ceiling, limits.MAX_DESIGN_SAMPLES * T)
        parallel = PARALLEL if parallel is None else bool(parallel)
        solver_args = (backend, engine, solver)
        parallel = parallel and backend == "highs"
        if tf_hint is None and T is not None:
            tf_hint = _coarse_hint(problem, T, design, tf_lb, ceiling, max_solves, solver_args, parallel)
        search = _Search(
            problem, _Grid(T, N, rtol), design, tf_lb, ceiling, max_solves, solver_args, parallel=parallel
        )
        search.loop(tf_hint)
        if search.certified():
            _finish(design, search.best, search.lo_why)
        elif search.best is not None and design.reason:
            design.reason += (
                f"; a design exists at tf = {search.best_tf:.6g} s, but no shorter horizon was shown "
                "infeasible next to it"
            )
        elif search.reach_ok_designs_failed and design.reason:
            design.reason += (
                "; the largest reachable distance exceeded theta_f but the design LP was infeasible: "
                "theta_f is below the least rest-to-rest distance the constraints allow"
            )
    design.seconds = time.perf_counter() - t_start
    return design


#: Where the first probe goes: the rigid-body bound plus this many periods of the flexible mode,
#: twice as many for a robust design (a prior: the time-optimal move pays part of a period over the
#: rigid body to leave no vibration, and more to leave none under a parameter error — 0.08-0.29
#: periods nominal and 0.32-0.48 robust over the benchmark spread; the frictionless classic 0.31 and
#: 0.68).  Chosen on the benchmark spread and checked on two others it was not chosen on: LP solves
#: per design 3.49 -> 3.37, 4.02 -> 3.46 and 4.17 -> 3.77 against 1.08 times the bound.  It
#: changes the path, never the answer.
FIRST_PROBE_PERIODS = 0.2

#: Without a hint, a search whose first probe would have this many samples times two or more
#: takes that probe on a grid of about this many samples instead (a step that is a multiple of
#: ``T``): it only locates the answer for the first prediction — it bounds nothing, the certificate
#: is always on the fine grid — and costs a fraction of a fine LP (0.1 ms steps: 8 ms against 0.5 s).
COARSE_SAMPLES = 150

#: Default of ``min_time(parallel=...)``: the last two LPs of a search (the reach that shows the
#: horizon below the prediction infeasible and the design at the prediction) run side by side.
#: Clarabel releases the GIL while it factors, so on two cores the pair takes 0.08 s against
#: 0.11 s (robust, 1 ms) and 1.09 s against 1.46 s (robust, 0.1 ms).  When the reach turns out
#: feasible the design is still a feasible design at a known horizon, kept as the upper end.
PARALLEL = True

#: Longer pairs are solved one after the other: two LPs at once would double the peak memory
#: (a robust LP of 100 000 samples takes about 2.5 GB).
PARALLEL_MAX_SAMPLES = 20_000

#: The design at a prediction is solved with the reach below it only when the prediction comes
#: from a reach within this fraction of it (Newton from 2 % away lands within 0.2 %; from
#: farther the step is a probe, and a design there would mostly be wasted).
PAIR_WITHIN = 0.02


#: A fixed-T search whose first probe would have this many samples or more first finds the
#: minimum on a grid of about :data:`COARSE_SAMPLES` samples (a step that is a multiple of T) and
#: starts from its answer (0.1 ms, same run: nominal 1.0 s against 1.3 s with one coarse probe
#: only, robust 1.9 s either way; benchmarks/bench_design.py).
CASCADE_SAMPLES = 1500


def _coarse_hint(problem, T, design, tf_lb, ceiling, max_solves, solver_args, parallel) -> float | None:
    """The minimum time on a coarser grid, s, as the fine search's first probe; None when not worth it.

    Its LPs are logged in ``design.history`` as kind ``"coarse"``; its answer bounds nothing on
    the fine grid (the certificate is always the fine search's).
    """
    first = first_probe(problem, tf_lb)
    if first / T < CASCADE_SAMPLES:
        return None
    step = _coarse_step(T, first)
    scratch = Design(problem, False)
    coarse = _Search(
        problem, _Grid(step, None, 0.0), scratch, tf_lb, ceiling, max_solves, solver_args, parallel
    )
    coarse.loop()
    design.history.extend(replace(t, kind="coarse") for t in scratch.history)
    return coarse.best_tf if coarse.certified() else None


def _coarse_step(T: float, tf: float) -> float | None:
    """A multiple of ``T`` (s) giving about :data:`COARSE_SAMPLES` samples over ``tf`` (s); None below two."""
    m = int(tf / T) // COARSE_SAMPLES
    return m * T if m >= 2 else None


def first_probe(problem: DesignProblem, tf_lb: float) -> float:
    """Where the search probes first without a hint, s (see :data:`FIRST_PROBE_PERIODS`).

    ``tf_lb`` is the rigid-body bound, s.
    """
    period = 2 * math.pi / natural_frequencies(problem.params)[1]
    return tf_lb + FIRST_PROBE_PERIODS * period * (2 if problem.robust else 1)


class _Search:
    """The search's state and its named steps: solve, record a reach, record a design, choose the next.

    ``lo`` is the longest horizon known infeasible (``lo_why`` says how), ``hi``
    the shortest known feasible; ``points`` are the reach results (tf, |D|, slope).
    Reach probes leave out the between-samples velocity rows: a relaxation, so a
    horizon they find too short stays too short; designs carry every row. Where a
    relaxed reach was optimistic the design at that horizon fails and the search
    probes in full from then on.
    """

    def __init__(self, problem, grid, design, tf_lb, ceiling, max_solves, solver_args, parallel=False):
        self.problem, self.grid, self.design = problem, grid, design
        self.parallel = parallel
        self.tf_lb, self.ceiling, self.max_solves = tf_lb, ceiling, max_solves
        self.backend, self.engine, self.solver = solver_args
        self.target = abs(problem.theta_f)
        self.lo = grid.up(tf_lb) - grid.T if grid.T is not None else tf_lb * (1 - 1e-12)
        self.lo_why = "rigid-body bound"  # under the bound: infeasible without an LP
        self.hi: float | None = None
        self.points: list = []
        self.coarse: list = []  # (tf, |D|, slope) of a first probe on a coarser grid
        self.rounds = max((t.round for t in design.history), default=0)  # a pair side by side is one
        self.best: LPResult | None = None  # the shortest feasible design so far
        self.best_tf: float | None = None
        self.reach_ok_designs_failed: list = []
        self.widths: list = []
        self.relaxed = grid.T is not None and _lp.sub_grid(problem, grid.T).tau.size > 0
        self.probe_problem = problem.replace(intersample_step=0.0)

    def loop(self, hint: float | None = None) -> None:
        first = min(first_probe(self.problem, self.tf_lb), self.ceiling)
        if hint is not None and math.isfinite(hint) and self.tf_lb < hint <= self.ceiling:
            first = hint
        action = ("reach", self.grid.up(first) if self.grid.T is not None else first)
        if hint is None and self.coarse_step(first) is not None:
            action = ("coarse", first)
        while action is not None:
            kind, tf = action
            steps = [("reach", self.grid.below(tf)), ("design", tf)] if kind == "pair" else [action]
            self.design.reason = self._stop_reason(steps[-1][1], len(steps))
            if self.design.reason:
                return
            try:
                results = self.solve_all(steps)
            except _lp.SolverError as exc:
                at = " and ".join(f"{tf:.6g} s" for _, tf in steps)
                self.design.reason = f"solver failure at tf = {at}: {exc}"
                return
            for (kind, tf), (res, trial) in zip(steps, results, strict=True):
                if kind == "coarse":
                    self.record_coarse(trial.tf, res, trial)
                elif kind == "reach":
                    self.record_reach(tf, res, trial)
                else:
                    self.record_design(tf, res)
            if self.certified():
                return
            action = self.next_action()

    def certified(self) -> bool:
        """A design is known at the shortest horizon not shown infeasible."""
        return self.best is not None and self.grid.converged(self.lo, self.best_tf)

    def _stop_reason(self, tf: float, solves: int = 1) -> str | None:
        if tf > self.ceiling * (1 + 1e-9):
            return (
                f"no feasible horizon up to the search ceiling tf_max = {self.ceiling:.6g} s "
                f"(rigid-body bound {self.tf_lb:.6g} s)"
            )
        if self.design.lp_solves + solves > self.max_solves:
            return f"search gave up after {self.max_solves} LP solves (bracket {self.lo:.6g}..{self.hi} s)"
        return None

    def solve_all(self, steps) -> list[tuple[LPResult, Trial]]:
        """The LPs of ``steps`` (``(kind, tf)`` pairs), side by side when parallel; logged in order."""
        parallel = len(steps) > 1 and self.parallel
        parallel = parallel and self.grid.horizon(steps[-1][1])[0] <= PARALLEL_MAX_SAMPLES
        if parallel:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(len(steps) - 1) as pool:
                later = [pool.submit(self._lp, *step) for step in steps[1:]]
                results = [self._lp(*steps[0])] + [f.result() for f in later]
        else:
            results = [self._lp(*step) for step in steps]
        first = self.rounds + 1  # a pair side by side shares its round
        rounds = [first] * len(steps) if parallel else list(range(first, first + len(steps)))
        self.rounds = rounds[-1]
        return [
            (res, self.log(kind, res, r)) for (kind, _), res, r in zip(steps, results, rounds, strict=True)
        ]

    def coarse_step(self, tf: float) -> float | None:
        """The step of a first probe on a coarser grid (s), None where the grid is short already."""
        return None if self.grid.T is None else _coarse_step(self.grid.T, tf)

    def _lp(self, kind: str, tf: float) -> LPResult:
        """One LP (reach, design, or a reach on the coarse grid) at ``tf``."""
        if kind == "coarse":
            step = self.coarse_step(tf)
            n = max(1, round(tf / step))
        else:
            n, step = self.grid.horizon(tf)
        fn = _lp.solve if kind == "design" else _lp.reach
        which = self.probe_problem if (kind != "design" and self.relaxed) else self.problem
        return fn(which, n, step, backend=self.backend, solver=self.solver, engine=self.engine)

    def log(self, kind: str, res: LPResult, round_: int) -> Trial:
        """Note a solve in the design's history."""
        n, step = res.N, res.T
        reached = res.objective_value if (kind != "design" and res.feasible) else None
        if kind == "design":
            ok = res.feasible
        else:
            ok = reached is not None and reached * np.sign(self.problem.theta_f or 1) >= self.target
        trial = Trial(n * step, n, step, kind, bool(ok), reached, res.seconds, res.backend, round_)
        self.design.history.append(trial)
        return trial

    def _point(self, tf: float, res: LPResult, trial: Trial) -> tuple:
        """``(tf, |D|, d|D|/dtf)`` of a reach solve, for the predictor (None where unknown)."""
        D = trial.reach
        slope = res.extra.get("dD_dT") if D is not None else None
        if slope is not None:
            slope = slope * math.copysign(1.0, self.problem.theta_f or 1.0) / res.N  # d|D|/dtf
        return (tf, None if D is None else abs(D), slope)

    def record_reach(self, tf: float, res: LPResult, trial: Trial) -> None:
        self.points.append(self._point(tf, res, trial))
        if trial.feasible:
            self.hi = tf if self.hi is None else min(self.hi, tf)
        elif tf > self.lo:
            self.lo, self.lo_why = tf, "reach LP"

    def record_coarse(self, tf: float, res: LPResult, trial: Trial) -> None:
        """A coarse probe only locates: its distance and slope feed the first prediction, no bracket."""
        self.coarse.append(self._point(tf, res, trial))

    def record_design(self, tf: float, res: LPResult) -> None:
        """Note a design solve: a new upper end, or a horizon shown infeasible."""
        if res.feasible:
            if self.best is None or tf < self.best_tf:
                self.best, self.best_tf = res, tf
            self.hi = tf if self.hi is None else min(self.hi, tf)
            return
        if any(self.grid.same(tf, t) and D is not None and D >= self.target for t, D, _ in self.points):
            self.reach_ok_designs_failed.append(tf)
            if self.relaxed:  # the relaxed probes were optimistic here: probe in full from now on
                self.relaxed = False
                self.points.clear()
                self.hi = self.best_tf
        self.lo, self.lo_why = tf, "design LP"
        if self.hi is not None and self.grid.same(self.hi, tf):
            self.hi = self.best_tf  # the relaxed reach was optimistic: back to the known design

    def next_action(self) -> tuple[str, float]:
        """The next solve: a design where the answer must be, else a reach just below the prediction."""
        grid, lo, hi = self.grid, self.lo, self.hi
        if hi is not None and grid.converged(lo, hi):
            return ("design", hi)
        model = self.points if len(self.points) >= 2 else self.points + self.coarse
        r = _predict(model, self.target, lo, hi, self.ceiling)
        if hi is not None:
            self.widths.append(hi - lo)
            if len(self.widths) >= 3 and self.widths[-1] > 0.5 * self.widths[-3]:
                r = 0.5 * (lo + hi)  # the model is not converging: bisect
                self.widths.clear()
        a = grid.up(r)
        first = grid.next_above(lo)  # the answer if feasible, everything shorter being infeasible
        if r <= first * (1 + 1e-12):
            return ("design", min(first, hi) if hi is not None else first)
        if hi is not None and a > hi:
            a = hi
        if self.best is not None and grid.same(a, self.best_tf):
            return ("reach", grid.below(a))  # the design there is known
        near = min((abs(t - a) for t, _, _ in self.points + self.coarse), default=math.inf) <= PAIR_WITHIN * a
        bracketed = hi is not None and grid.T is not None  # sample-accurate inside a bracket
        if near or bracketed:  # the design at the prediction is likely the answer
            return ("pair", a)
        return ("reach", grid.below(a))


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
    if check.ok:
        design.feasible = True
    else:
        worst = max(check.violations, key=check.violations.get)
        design.reason = (
            f"re-check failed: worst violation {check.max_violation:.3g} (scaled) in {worst}, "
            f"tolerance {check.tol:g}"
        )
