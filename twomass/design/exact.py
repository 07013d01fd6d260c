"""Continuous minimum time: the LP's pulse train refined to exact switch times.

The LP answers on a sample grid; its profile says which *structure* the
time-optimal input has — saturated pulses at ``umax``, coasts at ``umin`` and
creep arcs on which inertia 1 is held at its velocity floor (see
:func:`twomass.core.profiles.structure`).  Given that structure, the continuous
optimum is a small nonlinear programme in the segment durations only (the
switch-time parametrisation of time-optimal control, as in Kim, Kased and
Singh's time-optimal control with friction):

* on a pulse or a coast the torque is constant and the (augmented) state
  flows as an affine LTI system, so the end of a segment is one matrix
  exponential;
* on a creep arc the torque is whatever keeps ``omega1`` constant,
  ``u = fc - (A[2] @ x) / B[2]`` (N·m), a linear state feedback on the design
  model — again one matrix exponential, and the arc must start at
  ``omega1 = eps``.  The sensitivity states see that torque as the fixed
  open-loop input it is on the real plant;
* minimise ``tf = sum(d)`` (SLSQP, with the exact Jacobians of every
  constraint: one pass of the flows carries the derivatives with respect to
  all durations) subject to rest at the target (and zero vibration
  sensitivities when robust), the creep entry conditions, ``omega1 >= eps``
  on pulses and coasts (``>= 0`` on the last) and ``umin <= u <= umax`` on
  creep arcs at 16 points per segment and at least one per millisecond, ``d >= 0`` — solved by SLSQP from the
  LP's durations.

The structure is read from a design fine enough (:data:`START_SAMPLES` over the
move or :data:`PERIOD_SAMPLES` per flexible period): a coarser one is designed
again at a whole fraction of its step first.  The
answer is checked twice: the LP at a horizon ``1e-4`` shorter (with as
many samples as that design) must be infeasible — a sampled input is a
special case of a continuous one, so the LP can never beat ``tf*`` — and the
exact stick–slip simulation (:func:`twomass.plant.simulate.simulate`, creep arcs as
0.1 ms held pieces of the same impulse) must end at rest at the target
without inertia 1 stopping before ``tf``.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm
from scipy.optimize import minimize

from twomass.core.threads import single_threaded
from twomass.design import lp as _lp
from twomass.design.lp.assembly import _scales as _lp_scales
from twomass.plant.model import natural_frequencies, sensitivity_system, state_space
from twomass.plant.taylor import DEGREE, SUM_RADIUS, scaled_powers, series_sum

__all__ = ["ExactDesign", "refine", "CERTIFY_MARGIN"]

#: The certificate's LP is solved at ``tf* (1 - CERTIFY_MARGIN)``.
CERTIFY_MARGIN = 1e-4

#: Path constraints are imposed at this many points per segment at least ...
PATH_POINTS = 16

#: ... and at least one per this span of the segment's initial duration, s.
PATH_SPACING = 1e-3

#: Points of the dense grid on which each segment's least omega1 is first located (:func:`segment_minima`).
MINIMUM_GRID = 65
#: The floor holds over a segment when its least omega1 is at most this fraction of eps under it
#: (the LP's acceptance, twomass.design.lp.checks.FLOOR_TOL, is 1 % of the default floor) ...
FLOOR_SLACK = 0.01
#: ... else the path points are multiplied by this and the programme solved again, at most
#: FLOOR_ROUNDS times.
FLOOR_DENSER = 4
FLOOR_ROUNDS = 3

#: A segment shorter than this fraction of the move (0.77 µs on Table I, where a drive's period is
#: 1 ms) is dropped: when SLSQP does not converge with it, the programme is solved again without
#: it; when it did, the answer without it stands if it is still converged (else a short polish).
#: At 1e-8 Table I robust's answer kept a 16 ns pulse and a 74 ns coast (14 switch times, three
#: the same to 6 digits; the same tf* to 2e-12 without them).
COLLAPSED = 1e-6

#: Solves after the continuation at most, each after dropping collapsed segments.
POLISH_ROUNDS = 2

#: SLSQP iterations of a polish that only tidies a converged answer (drops its collapsed
#: segments): it starts at the optimum, so it converges in a few iterations or not at all (Table
#: I robust at 1 ms, 1 to 55 over the benchmarks' cases; theta_f 0.9 wandered 200 and was not
#: converged at 2.5 s); past them the converged answer stands.
POLISH_ITER = 60

#: SLSQP's iterates have stalled at an answer when for this many iterations the shortest one
#: feasible to its tolerance has not become shorter by more than it (:class:`_Stall`).
STALL_ITER = 10

#: The largest residual (scaled) of a converged answer.
CONVERGED_RESIDUAL = 1e-6

#: SLSQP tolerance and iterations of the continuation's stages before the last (the stage at
#: umax is solved to ``tol``): they only move the start (200 iterations at 1e-10 each took Table
#: I robust 10 s, 1.4 s this way).
CONTINUATION_TOL = 1e-6
CONTINUATION_ITER = 30

#: The structure (which segments, in which order) is read from an LP design fine enough in one
#: of two senses: at least START_SAMPLES samples over the move, or at least PERIOD_SAMPLES per
#: period of the flexible mode. On a coarser grid the canonical profile's samples between umin
#: and umax read as many short pulse-coast pairs and the creep arcs are lost: Table I at 5 ms
#: (145 samples, 42 a period) gave 30 segments and no creep arc, 8.4 s to refine nominal, and
#: robust 17 s for a local optimum 0.3 % long, not certified; from 1 ms, 0.35 s and 1.1 s, both
#: certified at the 1 ms design's answers.
START_SAMPLES = 600
PERIOD_SAMPLES = 200

#: Creep arcs are played to the exact simulation as held pieces of at most this length, s.
CREEP_PIECE = 1e-4


@dataclass
class ExactDesign:
    """A continuous-time minimum-time profile (see :func:`refine`).

    Attributes
    ----------
    tf : float
        Continuous minimum time, s.
    kinds : tuple of str
        Segment kinds, ``pulse`` (u = umax), ``coast`` (u = umin), ``creep``.
    durations : ndarray
        Segment durations, s.
    sampled_tf : float
        The final time, s, of the LP design the structure was read from, for comparison.
    converged : bool
        SLSQP met every constraint to its tolerance.
    residual : float
        Worst scaled constraint violation at the answer.
    certificate : str
        What shows that nothing shorter works.
    final_error : float
        Largest terminal error of the exact stick–slip simulation, rad or rad/s.
    stops : int
        Stops of inertia 1 before ``tf`` in that simulation.
    seconds : float
        Wall time of the refinement, s (the given LP design not included; the finer one it
        starts from, when it needs one, included).
    stopped : bool
        The refinement ended at its ``time_limit`` (:func:`refine`), not by converging.
    start_T : float
        Sample step, s, of the LP design the structure was read from: the given design's, or a
        whole fraction of it (:data:`START_SAMPLES`; the certificate's LP has that design's
        samples), or after a restart the design the answer came from.
    start_N : int
        Its number of samples.
    """

    tf: float
    kinds: tuple[str, ...]
    durations: np.ndarray
    sampled_tf: float
    converged: bool
    residual: float
    certificate: str = ""
    final_error: float = math.nan
    stops: int = -1
    seconds: float = 0.0
    stopped: bool = False
    start_T: float = math.nan
    start_N: int = 0
    pieces: tuple = field(default=(), repr=False)  # (u, duration) held pieces, N·m and s
    #: rad/s: how far omega1 falls under its floor inside any segment but the last, found at each
    #: segment's exact minimum (:func:`floor_dip`), not at the path points only
    floor_dip: float = math.nan

    @property
    def certified(self) -> bool:
        """Converged, and the LP at ``tf* (1 - CERTIFY_MARGIN)`` falls short (:func:`refine`)."""
        return self.converged and self.certificate.startswith("LP infeasible")

    @property
    def switch_times(self) -> list[float]:
        """Times between segments, s (segments of zero length dropped)."""
        keep = self.durations > 1e-12 * self.tf
        return [float(t) for t in np.cumsum(self.durations[keep])[:-1]]

    def to_json(self) -> dict:
        return {
            "tf_exact": self.tf,
            "switch_times": self.switch_times,
            "segments": [
                {"kind": k, "duration": float(d)} for k, d in zip(self.kinds, self.durations, strict=True)
            ],
            "exact_converged": self.converged,
            "exact_certificate": self.certificate,
            "exact_final_error": self.final_error,
            "exact_stops": self.stops,
            "exact_floor_dip": self.floor_dip,
            "exact_seconds": self.seconds,
            "exact_stopped": self.stopped,
            "exact_start_T": self.start_T,
            "exact_start_N": self.start_N,
        }

    def to_csv(self, path) -> None:
        """The continuous profile as CSV: one row per held piece, ``t_start`` and ``duration`` (s)
        and the torque ``u`` (N·m) held over it (a creep arc is its pieces). The switch times are
        where ``u`` changes; a rig that plays samples plays the LP profile instead."""
        import pandas as pd

        u = np.array([p[0] for p in self.pieces], dtype=float)
        d = np.array([p[1] for p in self.pieces], dtype=float)
        start = np.concatenate([[0.0], np.cumsum(d)[:-1]])
        pd.DataFrame({"t_start": start, "duration": d, "u": u}).to_csv(path, index=False, float_format="%.17g")

    def plot(self, ax=None, title: str | None = None, path=None):
        """The refined torque profile (N·m) over time (s) as a :class:`twomass.analysis.plots.Plot`."""
        from twomass.analysis.plots import plot_exact

        return plot_exact(self, ax=ax, title=title, path=path)


class _Flows:
    """Affine flows of the (augmented) design model per segment kind."""

    def __init__(self, problem: _lp.DesignProblem, peak: float | None = None):
        p = problem.params
        self.peak = problem.umax if peak is None else float(peak)
        A4, B4 = state_space(p)
        if problem.robust:
            A, B = sensitivity_system(p, problem.robust, problem.robust_order)
        else:
            A, B = A4, B4
        n = A.shape[0]
        self.n, self.problem = n, problem
        self.w1, self.fc = 2, p.fc  # omega1's index in the state, and the friction bias, N·m
        b = B[:, 0]
        # creep: w = u - fc = -(A4[2] @ x) / B4[2], feedback on the physical states only
        K = np.zeros(n)
        K[:4] = -A4[2] / B4[2, 0]
        self._segments(A, b, K, problem.umin)

    def _segments(self, A: np.ndarray, b: np.ndarray, K: np.ndarray, umin: float) -> None:
        """Each kind's augmented matrix (pulse at ``peak``, coast at ``umin``, creep the feedback
        ``K``), its spectral radius and its Taylor series: what the passes read."""
        n = A.shape[0]
        self.K = K
        self.M = {}
        for kind, w in (("pulse", self.peak - self.fc), ("coast", umin - self.fc)):
            M = np.zeros((n + 1, n + 1))
            M[:n, :n], M[:n, n] = A, b * w
            self.M[kind] = M
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = A + np.outer(b, K)
        self.M["creep"] = M
        self.radius = {kind: float(np.abs(np.linalg.eigvals(M)).max()) for kind, M in self.M.items()}
        self.series = {kind: scaled_powers(M).reshape(DEGREE + 1, -1) for kind, M in self.M.items()}

    def steps(self, kinds, taus) -> np.ndarray:
        """The flows over ``taus[j]`` (s) on segments of ``kinds[j]``, stacked: the Taylor series'
        sum within :data:`~twomass.plant.taylor.SUM_RADIUS` (:func:`~twomass.plant.taylor.series_sum`),
        else ``expm``."""
        n1 = self.n + 1
        out = np.empty((len(kinds), n1, n1))
        for kind in set(kinds):
            idx = np.array([j for j, k in enumerate(kinds) if k == kind])
            near = self.radius[kind] * taus[idx] <= SUM_RADIUS
            out[idx[near]] = series_sum(self.series[kind], taus[idx[near], None]).reshape(-1, n1, n1)
            for j in idx[~near]:
                out[j] = expm(self.M[kind] * taus[j])
        return out

    def torque(self, kind: str, z: np.ndarray) -> np.ndarray:
        """Torque, N·m, on a segment at states ``z`` (rows)."""
        p = self.problem
        if kind == "pulse":
            return np.full(len(z), self.peak)
        if kind == "coast":
            return np.full(len(z), p.umin)
        return self.fc + z[:, : self.n] @ self.K

    def scales(self, tf: float) -> np.ndarray:
        """The state's scales (angles θf, velocities θf/tf, sensitivities over their parameter)."""
        return _lp_scales(self.problem, 1, tf)

    def final_rows(self, z, value: bool, S: np.ndarray) -> list:
        """Rest at the target and vanishing vibration sensitivities at tf, scaled: values, or their
        derivatives (``z`` then carries one column per duration)."""
        col = (slice(None),) if value else (slice(None), None)
        target = self.problem.target()
        rows = [(z[:4] - (target if value else 0.0)) / S[:4][col]]
        for i in range(len(self.problem.blocks)):
            b = 4 * (i + 1)
            rows += [((z[b] - z[b + 1]) / S[b])[None], ((z[b + 2] - z[b + 3]) / S[b + 2])[None]]
        return rows

    def run_sensitive(self, kinds, d, counts) -> _Pass:
        """States at the segment starts, at ``counts[j]`` equal steps through each segment and at
        the end, with their derivatives with respect to the durations (:class:`_Pass`).

        A segment's end moves with its own duration as ``M z_end`` and with the earlier ones
        through the flow: one pass, where finite differences need one per duration.  The path
        points are ``step**k`` (:func:`_powers`) times the segment's start, written segment
        after segment into one array (the path rows read it without gathering the segments).
        """
        nseg, n1 = len(kinds), self.n + 1
        Z = np.zeros((n1, 1 + nseg))  # [z | dz/dd]
        Z[-1, 0] = 1.0
        starts, dstarts = [], []
        points = np.empty((sum(counts) + nseg, n1, 1 + nseg))
        powers = _powers(self.steps(kinds, np.maximum(d, 0.0) / np.asarray(counts)), counts)
        a = 0
        for j, (kind, m, P) in enumerate(zip(kinds, counts, powers, strict=True)):
            starts.append(Z[:, 0].copy())
            dstarts.append(Z[:, 1:].copy())
            pts = points[a : a + m + 1]
            np.matmul(P.reshape(-1, n1), Z, out=pts.reshape(-1, 1 + nseg))
            # own duration: the point at fraction k/m of the segment moves as (k/m) M p (at d = 0
            # too: the derivative from above, the side the bound d >= 0 leaves open)
            pts[:, :, 1 + j] += _fractions(m) * (pts[:, :, 0] @ self.M[kind].T)
            Z = pts[-1]
            a += m + 1
        return _Pass(starts, dstarts, points, Z[:, 0], Z[:, 1:])


@functools.lru_cache(maxsize=256)
def _fractions(m: int) -> np.ndarray:
    """``k / m`` for k = 0..m as a column, read-only (a segment's path points, as fractions of it)."""
    out = (np.arange(m + 1) / m)[:, None]
    out.flags.writeable = False
    return out


@dataclass
class _Pass:
    """One pass of the flows (:meth:`_Flows.run_sensitive`) over a switch-time profile.

    Attributes
    ----------
    starts, dstarts : list of ndarray
        The (augmented) state at each segment's start, ``(n+1,)``, and its derivatives with
        respect to the durations, ``(n+1, nseg)`` (rad, rad/s and their sensitivities; per s).
    points : ndarray
        Every path point, segment after segment (``counts[j] + 1`` each, both ends included):
        ``(points, n+1, 1 + nseg)``, the state then its derivatives.
    z, dz : ndarray
        The state at the end and its derivatives.
    """

    starts: list
    dstarts: list
    points: np.ndarray
    z: np.ndarray
    dz: np.ndarray

    @property
    def paths(self) -> np.ndarray:
        """The states at the path points, ``(points, n+1)``."""
        return self.points[:, :, 0]

    @property
    def dpaths(self) -> np.ndarray:
        """Their derivatives with respect to the durations, ``(points, n+1, nseg)``."""
        return self.points[:, :, 1:]


def _powers(steps: np.ndarray, counts) -> list[np.ndarray]:
    """``steps[j]**k`` for k = 0..counts[j], one ``(counts[j]+1, n, n)`` array per segment: by
    doubling, the powers so far stacked into one tall matrix times the last, one product per
    segment per doubling (the same dot products as one matrix at a time: on this machine the same
    values to the bit over 200 random profiles, so SLSQP's path is the same)."""
    counts = np.asarray(counts)
    order = np.argsort(-counts, kind="stable")  # the segments that need the most powers first
    need = counts[order]
    nseg, n, _ = steps.shape
    m = int(need[0])
    P = np.empty((nseg, m + 1, n, n))
    P[:, 0] = np.eye(n)
    P[:, 1] = steps[order]
    have = 2
    while have < m + 1:  # the powers so far times step**(have-1) (powers commute): the next ones
        take = min(have - 1, m + 1 - have)
        rows = int(np.count_nonzero(need >= have))  # a prefix: the others have all they need
        np.matmul(
            P[:rows, 1 : 1 + take].reshape(rows, take * n, n),
            P[:rows, have - 1],
            out=P[:rows, have : have + take].reshape(rows, take * n, n),
        )
        have += take
    at = np.empty(nseg, dtype=int)
    at[order] = np.arange(nseg)
    return [P[at[j], : c + 1] for j, c in enumerate(counts)]


def _scales(problem: _lp.DesignProblem, tf: float) -> np.ndarray:
    return _lp_scales(problem, 1, tf)


def _counts(d0) -> list[int]:
    """Path points per segment: PATH_POINTS, or one per PATH_SPACING of the initial duration."""
    return [max(PATH_POINTS, math.ceil(dur / PATH_SPACING)) for dur in d0]


def _constraints(flows: _Flows, kinds, tf0: float, counts=None):
    """Equality and inequality functions of the scaled durations ``y = d / tf0``."""
    problem = flows.problem
    S = flows.scales(tf0)
    w1 = flows.w1

    counts = [PATH_POINTS] * len(kinds) if counts is None else counts
    creeps = [j for j, k in enumerate(kinds) if k == "creep"] if problem.velocity_constraint else []

    def eq_rows(starts, z, value: bool):
        """Rest at the target, vanishing sensitivities, creep entries at eps: values, or their
        derivatives (``z`` and ``starts`` then carry one column per duration)."""
        rows = flows.final_rows(z, value, S)
        rows += [((starts[j][w1] - (problem.eps if value else 0.0)) / S[w1])[None] for j in creeps]
        return np.concatenate(rows)

    last_pass: dict = {}

    def run(y):
        """One pass of the flows at ``y`` for all four functions: SLSQP asks for the values and
        then the derivatives at the same point, and sees one consistent model (a values-only pass
        rounds differently, and SLSQP's path on this flat optimum follows rounding)."""
        key = y.tobytes()
        if key not in last_pass:
            last_pass.clear()
            last_pass[key] = flows.run_sensitive(kinds, y * tf0, counts)
        return last_pass[key]

    def eq(y):
        one = run(y)
        return eq_rows(one.starts, one.z, True)

    def eq_jac(y):
        one = run(y)
        return eq_rows(one.dstarts, one.dz, False) * tf0  # d/dy = tf0 d/dd

    rows = _PathRows(flows, kinds, counts)

    def ineq_rows(paths, value: bool):
        return rows(paths, value, S[w1])

    def ineq(y):
        out = ineq_rows(run(y).paths, True)
        return np.zeros(1) if out is None else out

    def ineq_jac(y):
        out = ineq_rows(run(y).dpaths, False)
        return np.zeros((1, len(kinds))) if out is None else out * tf0

    eq.jac, ineq.jac = eq_jac, ineq_jac
    if not problem.velocity_constraint and "creep" not in kinds:
        return eq, None  # no path constraint at all (the frictionless classic)
    return eq, ineq


class _PathRows:
    """The path rows of the switch-time programme, gathered from all segments at once.

    Segment by segment: on a creep arc ``(u - umin) / du`` then ``(umax - u) / du`` at every
    point (``du = umax - umin``); on a pulse or coast ``(omega1 - floor) / scale`` at the
    interior points and the end (not the start: rest at t = 0, or a creep's own floor; not the
    end before a creep either, which its entry condition pins at eps, nor the move's end, which
    rest at the target pins at 0), the floor eps (0 on the last segment). A row at a point an
    equality pins repeats that equality: two dependent active rows, on which SLSQP's subproblem
    wandered (the user's plant of ``benchmarks/bench_plants.py``, robust at 2 ms, with a row at
    the move's end: 869 iterations, its restarts included, and 4.1 s; without it 57 and 0.15 s).
    Each row is the same arithmetic on the same numbers as segment by segment (on this machine
    the same values to the bit, so SLSQP's path is the same), in one gather instead of a few
    array operations per segment.
    """

    def __init__(self, flows: _Flows, kinds, counts):
        problem = flows.problem
        self.n, self.K, self.fc, self.w1 = flows.n, flows.K, flows.fc, flows.w1
        self.umin, self.umax, self.du = problem.umin, problem.umax, problem.umax - problem.umin
        last = len(kinds) - 1
        creep, speed, floor = [], [], []  # point indices into the flattened paths; the floors
        pos = {"lo": [], "hi": [], "speed": []}  # where each gathered row goes
        point = row = 0
        for i, (kind, m) in enumerate(zip(kinds, counts, strict=True)):
            points = point + np.arange(m + 1)
            if kind == "creep":
                creep.append(points)
                pos["lo"].append(row + np.arange(m + 1))
                pos["hi"].append(row + m + 1 + np.arange(m + 1))
                row += 2 * (m + 1)
            elif problem.velocity_constraint:
                stop = m if i == last or kinds[i + 1] == "creep" else m + 1
                speed.append(points[1:stop])
                floor.append(np.full(stop - 1, 0.0 if i == last else problem.eps))
                pos["speed"].append(row + np.arange(stop - 1))
                row += stop - 1
            point += m + 1
        self.total = row

        def join(parts, dtype=int):
            return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)

        self.creep, self.speed, self.floor = join(creep), join(speed), join(floor, float)
        self.pos = {what: join(p) for what, p in pos.items()}

    def __call__(self, flat, value: bool, scale: float):
        """The rows at the path points ``flat`` (:attr:`_Pass.paths`, or :attr:`_Pass.dpaths` when
        ``value`` is False: then their derivatives, one column per duration); ``scale`` is
        omega1's (rad/s). None when there is no row."""
        if self.total == 0:
            return None
        out = np.empty((self.total, *flat.shape[2:]))
        if len(self.creep):
            u = np.moveaxis(flat[self.creep, : self.n], 1, -1) @ self.K  # torque (or its derivatives) - fc
            if value:
                u = u + self.fc
                out[self.pos["lo"]] = (u - self.umin) / self.du
                out[self.pos["hi"]] = (self.umax - u) / self.du
            else:
                out[self.pos["lo"]] = u / self.du
                out[self.pos["hi"]] = -u / self.du
        if len(self.speed):
            out[self.pos["speed"]] = (flat[self.speed, self.w1] - (self.floor if value else 0.0)) / scale
        return out


def _pieces(flows: _Flows, kinds, d) -> list[tuple[float, float]]:
    """The refined profile as held pieces ``(u, duration)``: creep arcs cut to CREEP_PIECE, same impulse."""
    z = np.zeros(flows.n + 1)
    z[-1] = 1.0
    out = []
    for kind, dur in zip(kinds, d, strict=True):
        if dur <= 0:
            continue
        if kind != "creep":
            out.append((float(flows.torque(kind, z[None])[0]), float(dur)))
            z = expm(flows.M[kind] * dur) @ z
            continue
        n = max(1, math.ceil(dur / CREEP_PIECE))
        h = dur / n
        sub = expm(flows.M[kind] * (h / 8))
        pts = _powers(sub[None], [8 * n])[0] @ z  # the states every h/8 along the arc, all at once
        u = flows.torque(kind, pts)
        # each piece's impulse by Simpson's rule over its 8 sub-steps (points 8i .. 8i + 8)
        impulse = u[8 * np.arange(n)[:, None] + np.arange(9)] @ (np.array([1, 4, 2, 4, 2, 4, 2, 4, 1]) / 24.0)
        out += [(float(v), h) for v in impulse]
        z = pts[-1]
    return out


def segment_minima(flows: _Flows, kinds, d, floor: float = 0.0) -> np.ndarray:
    """The least ``omega1`` (rad/s) over each segment of the durations ``d`` (s), found exactly: the
    design model's flow over a dense grid of :data:`MINIMUM_GRID` points, then the bounded scalar
    minimiser around the lowest (the flow is smooth inside a segment). A creep holds ``omega1`` at
    its floor by construction: its minimum is its start's. Until ``omega1`` first reaches
    ``floor`` (rad/s; the break-away from rest) nothing counts, as in the LP, whose floor starts at
    its second sample."""
    from scipy.optimize import minimize_scalar

    z = np.zeros(flows.n + 1)
    z[-1] = 1.0
    out = np.empty(len(kinds))
    for j, (kind, dur) in enumerate(zip(kinds, d, strict=True)):
        M = flows.M[kind]
        if dur <= 0 or kind == "creep":
            out[j] = z[flows.w1]
            z = expm(M * max(dur, 0.0)) @ z
            continue
        grid = np.linspace(0.0, dur, MINIMUM_GRID)
        step = expm(M * (dur / (MINIMUM_GRID - 1)))
        pts = _powers(step[None], [MINIMUM_GRID - 1])[0] @ z
        w = pts[:, flows.w1].copy()
        if j == 0:  # from rest: the floor holds once omega1 has first reached it
            reached = np.flatnonzero(w >= floor)
            w[: reached[0] if reached.size else w.size] = np.inf
            if not reached.size:
                out[j], z = np.inf, pts[-1]
                continue
        i = int(np.argmin(w))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, MINIMUM_GRID - 1)]
        best = float(w[i])
        if 0 < i < MINIMUM_GRID - 1 and np.isfinite(w[i - 1]):
            r = minimize_scalar(
                lambda t, M=M, z=z: (expm(M * t) @ z)[flows.w1],
                bounds=(lo, hi),
                method="bounded",
                options={"xatol": 1e-12 * max(dur, 1e-300)},
            )
            best = min(best, float(r.fun))
        out[j] = best
        z = pts[-1]
    return out


def _floored_minima(problem: _lp.DesignProblem, flows: _Flows, kinds, d) -> np.ndarray:
    """:func:`segment_minima` of every segment the floor applies to, rad/s: all but the last, where
    omega1 comes to rest at tf (``inf`` for each where it applies to none)."""
    out = np.full(len(kinds), np.inf)
    if problem.velocity_constraint and len(kinds) > 1:
        out[:-1] = segment_minima(flows, kinds, d, problem.eps)[:-1]
    return out


def floor_dip(problem: _lp.DesignProblem, flows: _Flows, kinds, d) -> float:
    """How far (rad/s) omega1 falls under its floor inside any segment but the last (where it
    comes to rest at tf): 0 when the floor holds over every segment, not only at the path points."""
    return float(max(0.0, problem.eps - _floored_minima(problem, flows, kinds, d).min()))


def _dipping(problem: _lp.DesignProblem, flows: _Flows, kinds, d) -> np.ndarray:
    """Which segments let omega1 fall more than ``FLOOR_SLACK`` of eps under its floor."""
    return _floored_minima(problem, flows, kinds, d) < problem.eps * (1 - FLOOR_SLACK)


def _verify(problem: _lp.DesignProblem, pieces, tf: float) -> tuple[float, int]:
    """Terminal error and stops before tf of the exact stick–slip simulation of the pieces."""
    from twomass.plant.simulate import simulate

    u = np.array([p[0] for p in pieces])
    dur = np.array([p[1] for p in pieces])
    tr = simulate(problem.params, u, float(dur.mean()), t_end=tf, durations=dur)
    err = np.abs(tr.at(np.array([tf]))[0] - problem.target())
    stops = tr.stops_before(tf * (1 - 1e-6))  # not the stop at tf
    return float(err.max()), stops


def _certify(problem: _lp.DesignProblem, tf: float, N: int) -> str:
    """The LP (reach) at ``tf (1 - CERTIFY_MARGIN)`` with ``N`` samples must fall short of theta_f.

    Asked first without the between-samples velocity rows: a relaxation (fewer constraints reach
    at least as far), so where it falls short the design LP does too, at about 70 % of the LP's
    time (Table I robust, 1 ms: 0.19 s against 0.27 s); only where it reaches is the design LP
    itself asked.
    """
    short = tf * (1 - CERTIFY_MARGIN)
    lps = [(problem, "")]
    if problem.velocity_constraint and problem.intersample_step > 0:
        lps.insert(0, (problem.replace(intersample_step=0), ", velocity kept at the samples"))
    for p, what in lps:
        r = _lp.reach(p, N, short / N)
        D = r.objective_value if r.feasible else None
        if D is None or abs(D) < abs(problem.theta_f):
            got = (
                "no rest-to-rest move"
                if D is None
                else f"reach {abs(D):.6g} rad < {abs(problem.theta_f):g} rad"
            )
            return f"LP infeasible at tf*(1 - {CERTIFY_MARGIN:g}) = {short:.6g} s, N = {N} ({got}{what})"
    return f"NOT certified: the LP reaches {abs(D):.6g} rad at {short:.6g} s"


def _initial(design, rtol: float = 1e-4, w1: int = 2, problem=None) -> tuple[tuple[str, ...], np.ndarray, float]:
    """Segment kinds and durations (s) of the sampled design, and its peak torque (N·m).

    Sample by sample: at the peak a pulse, at ``umin`` a coast; an
    intermediate sample with inertia 1 at its floor at both ends (within
    ``3 eps``) is a creep arc, any other is a switch inside the sample, split
    into pulse and coast of the same impulse (coast first after a coast, so
    that blips over two samples merge into one short pulse).
    """
    problem = design.problem if problem is None else problem
    u, x, T = design.u, design.x, design.T
    peak, low = float(u.max()), problem.umin
    span = peak - low
    floor = 3 * max(problem.eps, 1e-12)
    pieces: list[list] = []

    def add(kind, dur):
        if dur <= 0:
            return
        if pieces and pieces[-1][0] == kind:
            pieces[-1][1] += dur
        else:
            pieces.append([kind, dur])

    for j, uj in enumerate(u):
        a = (uj - low) / span
        if a >= 1 - rtol:
            add("pulse", T)
        elif a <= rtol:
            add("coast", T)
        elif problem.velocity_constraint and j > 0 and max(x[j, w1], x[j + 1, w1]) <= floor:
            add("creep", T)
        elif pieces and pieces[-1][0] == "coast":
            add("coast", (1 - a) * T)
            add("pulse", a * T)
        else:
            add("pulse", a * T)
            add("coast", (1 - a) * T)
    return tuple(k for k, _ in pieces), np.array([d for _, d in pieces]), peak


class _Budget:
    """Progress reports and an optional wall-clock limit for :func:`refine`'s SLSQP solves."""

    def __init__(self, time_limit: float | None, progress, stages: int):
        self.t0 = time.perf_counter()
        self.deadline = None if time_limit is None else self.t0 + float(time_limit)
        self.progress, self.stages, self.stage, self.iteration = progress, stages, 0, 0
        self.stopped = False

    def callback(self, intermediate_result) -> None:
        """SLSQP's per-iteration callback: report, and stop past the deadline."""
        self.iteration += 1
        if self.progress is not None:
            tf = float(np.sum(intermediate_result.x))
            self.progress(self.stage, self.stages, self.iteration, tf, time.perf_counter() - self.t0)
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.stopped = True
            raise StopIteration


class _Stall:
    """SLSQP's iterates watched for a stall: :data:`STALL_ITER` iterations in which the shortest
    iterate feasible to ``tol`` has not become shorter by more than ``tol``; the solve then ends
    at that iterate. SLSQP's own test also wants its step under ``tol``, and on the flat optimum
    its steps stay long while the line search keeps the iterates about the answer (Table I
    robust, theta_f 1, Umax 4e-3 at 1 ms: at its answer from iteration 83, to 1e-12, stopped by
    the iteration limit at 200; under other BLAS kernels Table I robust itself bounced between
    residuals of 1e-12 and 1e-4 for 50 iterations, its feasible final times within 2e-10).

    And for a crawl: :data:`STALL_ITER` iterations in a row, before any iterate is feasible to
    ``tol``, each infeasible and moving the final time by ``tol`` at most. SLSQP's line search
    then takes ever shorter steps from a point it cannot leave (Table I nominal at 1 ms: residual
    5e-6 for 190 iterations, the final time falling by 1e-12 an iteration); the solve ends at
    the latest iterate (``crawled``), and a fresh solve from there, with SLSQP's Hessian
    estimate started again, converges in a few iterations (2 there). Over the 16 cases of
    ``benchmarks/bench_kernels.py`` on an AVX-512 machine, :data:`COLLAPSED` then 1e-8: 650
    iterations in all, against 1835 without this rule and 2613 without it and before the path
    rows left out the move's end (:class:`_PathRows`); with both, the answers under four kinds of
    BLAS kernels are the same to 1e-13 on 15 of the cases (they differed by up to 1e-4)."""

    def __init__(self, eq, ineq, tol: float):
        self.eq, self.ineq, self.tol = eq, ineq, tol
        self.best: tuple | None = None  # (final time, durations) of the shortest feasible iterate
        self.since = 0  # iterations since it last became shorter by more than tol
        self.stalled = False
        self.last: np.ndarray | None = None  # the latest iterate
        self.crawl = 0  # iterations in a row that moved the final time by tol at most, infeasible
        self.crawled = False

    def callback(self, intermediate_result) -> None:
        y = intermediate_result.x
        self.since += 1
        resid = _residual(self.eq, self.ineq, y)
        slow = self.last is not None and abs(float(y.sum() - self.last.sum())) <= self.tol
        self.crawl = self.crawl + 1 if slow and resid > self.tol else 0
        self.last = np.array(y)
        if self.crawl >= STALL_ITER and self.best is None:
            self.crawled = True
            raise StopIteration
        if resid <= self.tol:
            tf = float(y.sum())
            if self.best is None or tf < self.best[0] - self.tol:
                self.since = 0
            if self.best is None or tf < self.best[0]:
                self.best = tf, np.array(y)
        if self.best is not None and self.since >= STALL_ITER:
            self.stalled = True
            raise StopIteration


def _slsqp(flows: _Flows, kinds, tf0: float, counts, y, tol: float, max_iter: int, budget: _Budget):
    """One SLSQP solve of the switch-time NLP from scaled durations ``y``; ``(status, y, residual)``
    (SLSQP's exit status: 0 success, also when its iterates stalled at a feasible point
    (:class:`_Stall`), 8 its line search's failure, also when its iterates crawled
    (:class:`_Stall`: the latest iterate, to be solved again from), 9 its iteration limit;
    ``budget.stopped`` when its time limit ended it)."""
    eq, ineq = _constraints(flows, kinds, tf0, counts)
    stall = _Stall(eq, ineq, tol)

    def callback(intermediate_result):
        budget.callback(intermediate_result)
        stall.callback(intermediate_result)

    res = minimize(
        lambda y: float(y.sum()),
        y,
        jac=lambda y: np.ones_like(y),
        method="SLSQP",
        bounds=[(0.0, None)] * len(kinds),
        constraints=[{"type": "eq", "fun": eq, "jac": eq.jac}]
        + ([{"type": "ineq", "fun": ineq, "jac": ineq.jac}] if ineq else []),
        options={"ftol": tol, "maxiter": max_iter},
        callback=callback,
    )
    if stall.crawled:
        status, y = 8, stall.last
    elif stall.stalled:
        status, y = 0, stall.best[1]
    else:
        status, y = int(res.status), res.x
    y = np.clip(y, 0.0, None)
    return status, y, _residual(eq, ineq, y)


def _residual(eq, ineq, y) -> float:
    """Worst scaled violation at ``y`` of the equalities and inequalities of :func:`_constraints`."""
    resid = float(np.abs(eq(y)).max())
    if ineq is not None:
        resid = max(resid, float(max(0.0, -ineq(y).min())))
    return resid


def _drop_collapsed(kinds, y, counts):
    """Segments shorter than :data:`COLLAPSED` of the move removed, equal neighbours merged."""
    keep = [j for j in range(len(kinds)) if y[j] > COLLAPSED * y.sum()]
    out_k, out_y, out_c = [], [], []
    for j in keep:
        if out_k and out_k[-1] == kinds[j]:
            out_y[-1] += y[j]
            out_c[-1] = out_c[-1] + counts[j]
        else:
            out_k.append(kinds[j])
            out_y.append(float(y[j]))
            out_c.append(counts[j])
    return tuple(out_k), np.array(out_y), out_c


def _levels(start: float, umax: float, stages: int = 3) -> list[float]:
    """Pulse torques of the continuation from the canonical profile's peak to umax, N·m."""
    if start >= umax * (1 - 1e-9):
        return [umax]
    return list(np.linspace(start, umax, stages + 1))


@single_threaded
def refine(
    design,
    tol: float = 1e-10,
    max_iter: int = 200,
    certify: bool = True,
    restarts: bool = True,
    time_limit: float | None = None,
    progress=None,
) -> ExactDesign:
    """Continuous minimum time from a sampled minimum-time design.

    Parameters
    ----------
    design : twomass.design.search.Design
        A feasible design (feasibility objective: its canonical profile gives
        the structure). On a grid coarser than :data:`START_SAMPLES` and
        :data:`PERIOD_SAMPLES` the structure is read from the design at a
        whole fraction of its step instead (``start_T`` of the answer).
    tol : float
        SLSQP tolerance on the scaled final time.
    max_iter : int
        SLSQP iterations.
    certify : bool
        Run the shorter-horizon LP and the exact simulation.
    restarts : bool
        When the answer is not certified (SLSQP found a local optimum of the
        structure read at this step, or did not converge in ``max_iter``:
        Table I robust, theta_f 0.9, under Nehalem's BLAS kernels, residual
        3e-4 after 200 iterations), solve again with every continuation
        stage to ``tol`` (the first solve takes the stages before umax to
        :data:`CONTINUATION_TOL` only), then from the minimum-time designs at
        twice and half the step, and keep the shortest converged answer (any
        converged one over an answer that is not); it is then certified
        against this design's ``N``.  (The stiff, light plant of
        ``benchmarks/bench_plants.py``, robust at 0.4 ms, before the path rows
        left out the move's end: 0.425028 s first, not certified; 0.424967 s
        certified after the tight solve. Now 0.424967 s at once, and none of the
        16 cases of ``benchmarks/bench_kernels.py`` restarts.)
    time_limit : float, optional
        Wall-clock limit of the refinement, s — an explicit mode whose answer
        depends on the machine's speed and load: past it SLSQP stops, no
        restart is tried, and the best durations so far are returned with
        ``converged`` False and ``stopped`` True (the certificate says so).
        Default None: bounded by ``max_iter`` per stage only (the same answer
        on any machine).
    progress : callable, optional
        ``progress(stage, stages, iteration, tf, seconds)`` after every SLSQP
        iteration (tf: the current final time in units of the LP's tf).

    Returns
    -------
    ExactDesign
    """
    if not design.feasible:
        raise ValueError("refine needs a feasible design")
    if design.problem.friction_range:
        raise ValueError(
            f"refine does not model a friction band: friction_range = {design.problem.friction_range!r}, must be 0"
        )
    if design.problem.spring_torque_max is not None:
        raise ValueError(
            "refine does not model a spring torque cap: spring_torque_max = "
            f"{design.problem.spring_torque_max!r} N·m, must be None"
        )
    t0 = time.perf_counter()
    problem = design.problem
    budget = _Budget(time_limit, progress, 0)
    start = _start_design(design)
    out = _solve(start, tol, max_iter, budget, CONTINUATION_TOL, CONTINUATION_ITER)
    if certify:
        out.certificate = _certify(problem, out.tf, start.N)
        if restarts and not out.certified and not budget.stopped:
            out = _restart(start, out, tol, max_iter, budget)
        out.final_error, out.stops = _verify(problem, out.pieces, out.tf)
    if out.stopped:
        out.certificate = (
            f"stopped at the time limit ({time_limit:g} s, stage {budget.stage} of {budget.stages}): "
            f"best so far{'' if out.converged else ', not converged'}; {out.certificate}"
        )
    out.seconds = time.perf_counter() - t0
    return out


def _start_design(design):
    """The design the structure is read from: ``design`` when it is fine enough
    (:data:`START_SAMPLES`, :data:`PERIOD_SAMPLES`), else the minimum-time design at its step
    divided by the least whole number that makes it so (the certificate's LP then has its
    samples, and says so); ``design`` itself when that grid is refused or infeasible."""
    period = 2 * math.pi / float(natural_frequencies(design.problem.params)[1])
    factor = min(math.ceil(START_SAMPLES / design.N), math.ceil(PERIOD_SAMPLES * design.T / period))
    if factor <= 1:
        return design
    from twomass.design.search import check_size, min_time

    T = design.T / factor
    try:
        check_size(design.problem, T)
    except ValueError:
        return design
    fine = min_time(design.problem, T=T)
    return fine if fine.feasible else design


def _solve(
    design, tol: float, max_iter: int, budget: _Budget, stage_tol: float, stage_iter: int, model=None
) -> ExactDesign:
    """The switch-time programme from the design's structure: the continuation in peak torque
    (its stages before umax solved to ``stage_tol`` in ``stage_iter`` iterations at most, the
    last to ``tol``), then collapsed segments dropped; not certified.

    ``model``: ``(problem, flows_of, initial)`` of another plant's design (a chain's,
    :mod:`twomass.design.chain_exact`): the problem the path rows read (``eps``, ``umin``,
    ``umax``, ``velocity_constraint``), its flows at a peak torque, and its structure's reading."""
    problem, flows_of, initial = (design.problem, lambda level: _Flows(design.problem, level), _initial) \
        if model is None else model
    kinds, d0, peak = initial(design)
    tf0 = float(d0.sum())
    # the canonical profile's pulses sit at s* umax: start there, where the LP's durations
    # nearly fit, then continue to umax (each stage one SLSQP solve from the last)
    y = d0 / tf0
    counts = _counts(d0)
    levels = _levels(peak, problem.umax)
    budget.stage, budget.stages = 0, len(levels)
    for level in levels:
        budget.stage += 1
        flows = flows_of(level)
        final = level == levels[-1]
        status, y, resid = _slsqp(
            flows,
            kinds,
            tf0,
            counts,
            y,
            tol if final else max(tol, stage_tol),
            max_iter if final else min(max_iter, stage_iter),
            budget,
        )
        if budget.stopped:
            break
    # SLSQP's subproblem fails on a segment pressed to zero length (status 4, "inequality
    # constraints incompatible"; 8 its line search): drop such segments and solve again, and so
    # when it converged with one (the answer reports no segment of zero length); a solve that ran
    # out of iterations is not polished (Table I robust, theta_f 0.9, under Nehalem's BLAS kernels:
    # 200 iterations to a residual of 3e-4, and the polish 199 more to the same) but restarted
    for _ in range(POLISH_ROUNDS):
        if budget.stopped:
            break
        fewer = _drop_collapsed(kinds, y, counts)
        if status == 9 or (status not in (4, 8) and len(fewer[0]) == len(kinds)):
            break
        tidy = status == 0 and resid < CONVERGED_RESIDUAL  # converged, with a collapsed segment
        before = kinds, y, counts, status, resid
        kinds, y, counts = fewer
        if tidy:  # the collapsed segments dropped as they are: when that is still feasible, no polish
            resid = _residual(*_constraints(flows, kinds, tf0, counts), y)
            if resid < CONVERGED_RESIDUAL:
                break
        status, y, resid = _slsqp(
            flows, kinds, tf0, counts, y, tol, POLISH_ITER if tidy else max_iter, budget
        )
        if tidy and not (status == 0 and resid < CONVERGED_RESIDUAL):
            kinds, y, counts, status, resid = before  # the tidy-up wandered: the converged answer stands
            break
    # the floor holds at the path points; between them omega1 can dip (Table I nominal: 8 % under
    # eps with 16 points a segment): more points until it holds over each segment's minimum
    solved = status == 0 and resid < CONVERGED_RESIDUAL
    kept = counts, status, y, resid  # the last converged answer (only a converged one is densified)
    for _ in range(FLOOR_ROUNDS if solved else 0):
        dips = _dipping(problem, flows, kinds, y * tf0)
        if budget.stopped or not dips.any():
            break
        counts = [FLOOR_DENSER * c if dip else c for c, dip in zip(counts, dips, strict=True)]
        status, y, resid = _slsqp(flows, kinds, tf0, counts, y, tol, max_iter, budget)
        if status == 0 and resid < CONVERGED_RESIDUAL:
            kept = counts, status, y, resid
    counts, status, y, resid = kept  # a denser solve that did not converge leaves the answer it had,
    # its dip reported (ExactDesign.floor_dip)
    success = status == 0 and not budget.stopped
    d = y * tf0
    out = ExactDesign(float(d.sum()), kinds, d, tf0, bool(success and resid < CONVERGED_RESIDUAL), resid)
    out.stopped = budget.stopped
    out.floor_dip = floor_dip(problem, flows, kinds, d)
    out.start_T, out.start_N = design.T, design.N
    out.pieces = tuple(_pieces(flows, kinds, d))
    return out


def _better(cand: ExactDesign, best: ExactDesign) -> bool:
    """``cand`` converged, and ``best`` did not or is longer (by more than 1e-9 relative)."""
    return cand.converged and (not best.converged or cand.tf < best.tf * (1 - 1e-9))


def _restart(design, first: ExactDesign, tol: float, max_iter: int, budget: _Budget) -> ExactDesign:
    """Refine again when ``first`` is not certified (or did not converge): with every continuation
    stage solved to ``tol`` from the same design, then from the designs at twice and half the step
    (their structure read as it is, under the same ``budget``); the shortest converged answer (any
    converged one over an unconverged ``first``, :func:`_better`), certified against this design's
    ``N``."""
    from twomass.design.search import check_size, min_time

    best, how = first, ""
    tight = _solve(design, tol, max_iter, budget, tol, max_iter)
    if tight.stopped:
        first.stopped = True
        return first
    if _better(tight, best):
        best, how = tight, " (restarted with every continuation stage solved to tol)"
        best.certificate = _certify(design.problem, best.tf, design.N)
        if best.certified:  # converged (_better) and the LP falls short
            best.certificate += how
            return best
    for T in (2 * design.T, design.T / 2):
        try:
            check_size(design.problem, T)
        except ValueError:
            continue
        other = min_time(design.problem, T=T)
        if not other.feasible:
            continue
        cand = _solve(other, tol, max_iter, budget, CONTINUATION_TOL, CONTINUATION_ITER)
        if cand.stopped:
            best.stopped = True  # the time limit ended the restarts: the best so far, said so
            break
        if _better(cand, best):
            best, how = cand, f" (restarted from T = {2 * design.T:g} / {design.T / 2:g} s)"
    if best is tight:  # its certificate is already this design's (not certified, or it returned above)
        best.certificate += how
    elif best is not first:
        best.certificate = _certify(design.problem, best.tf, design.N) + how
    return best
