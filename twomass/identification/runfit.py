"""The plant learned from recorded runs: output-error fit of every complete run, per run and pooled.

:func:`learn` fits ``J1``, ``J2`` and ``k`` to the applied torque and both encoder
angles of every complete run of one or more run sets, residuals in encoder counts:

1. **segments** — each run is cut at its stops, break-aways and reversals, read
   from encoder 1's counts (:func:`segments`; ``MARGIN_ROWS`` rows left out
   around each, where the event's instant is unknown). On each stretch the
   plant is linear and exact: sliding with the friction bias ``±fc``, or
   inertia 1 held and inertia 2 swinging on the spring. Fitting the whole run's
   stick–slip simulation instead is ill-posed: with ``fs > fc`` the trajectory
   jumps where a stop grazes, and the minimum-time designs graze by design;
2. **per run** — ``J1, J2, k`` by least squares, every stretch's initial
   state and the run's ``fc`` solved exactly at each trial by linear least
   squares (variable projection). A run whose fit does not converge, fits far
   worse than the others, or lands far from the others' values is named and
   left out, never averaged in;
3. **pooled** — one ``J1, J2, k`` for all kept runs (each with its own ``fc``:
   friction scatters from run to run);
4. **static friction** — each run's first break-away from rest brackets its
   ``fs`` (a slow ramp, :func:`breakaway_profile`, to one ramp step). A
   maneuver that breaks away at its first sample brackets it by nothing:
   without tight brackets ``fs`` is reported as the bound the runs give
   (``fs_identified = false``), never as an estimate;
5. **replay** — every kept run simulated whole by the exact stick–slip
   simulation on the learned plant, with its own friction, against its record
   (:func:`replay`): the check by the model the designs use, which finds its
   own events. On virtual runs of a known plant: about 2 counts rms median; a
   plant 2 % stiffer, about 19.

The noise model: encoder readings quantised to one count (variance 1/12
count², the floor of the residual variance), the torque as the controller
applied it (the command rounded to its units). The 95 % intervals of ``J1, J2,
k`` are the pooled fit's standard errors clustered by run (a sandwich over the
runs' scores, :func:`_clustered_std`; a run's residuals are correlated, runs are
not), those of ``fc`` and ``fs`` the per-run values' standard error, each with
Student's t over the kept runs. Their coverage of a hidden plant's values is
measured over 50 seeds on three plants by ``benchmarks/bench_coverage.py``.

The result, :class:`LearnedPlant`, is written as a parameters TOML that
:meth:`twomass.plant.model.Parameters.from_toml` and the design commands read, with
an ``[identified]`` table (intervals, the spread, what was left out and why);
:func:`spread_ranges` sizes ``design --for-spread`` from it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from twomass.core.errors import TwomassError
from twomass.core.threads import single_threaded
from twomass.plant.model import Parameters, identified_table

__all__ = [
    "FitError",
    "RunData",
    "RunFit",
    "LearnedPlant",
    "run_data",
    "breakaway_for",
    "breakaway_profile",
    "fit_run",
    "learn",
    "segments",
    "spread_ranges",
]

#: Parameters fitted to every run (``fs`` comes from break-away ramps).
FITTED = ("J1", "J2", "k", "fc")
#: Parameters shared by all runs in the pooled fit (``fc`` is per run).
SHARED = ("J1", "J2", "k")
#: Rig settings that change what a recorded value means: sets that differ in one are not one plant.
PHYSICAL_CONFIG = (
    "counts_per_rev",
    "volts_per_newton_metre",
    "units_per_volt",
    "torque_command",
    "encoder1_command",
    "encoder2_command",
)
#: A run moving less than this many counts on encoder 1 breaks away nowhere: nothing to identify.
MIN_TRAVEL_COUNTS = 20
#: A per-run fit whose rms residual is above this many times the median of its set's runs is left out.
OUTLIER_RMS_FACTOR = 3.0
#: ... and above this many counts in any case (quantisation alone gives 0.29).
OUTLIER_RMS_FLOOR = 2.0
#: A run's break-aways identify its fs when they bracket it this tightly (relative width).
FS_BRACKET = 0.15
#: A run's J1, J2 or k this many robust deviations (1.4826 MAD) from the runs' median is left out ...
OUTLIER_MADS = 6.0
#: ... when it is also at least this far (relative).
OUTLIER_MIN_REL = 0.02
#: How far (factor) a fitted parameter may go from its starting value before the fit counts as diverged.
BOUND_FACTOR = 4.0
#: Runs whose reads lag their samples by more than this (s, :attr:`RunData.read_lag`) are fitted
#: with read delays: encoder 1's angle of row j is the state a time ``d1`` after u[j] went out,
#: encoder 2's a time ``d2`` (each 0 to one period, learned with J1, J2, k), not at its instant.
#: Two, because the encoders are read by two queries, one round trip apart. A synthetic run read
#: 1.5 ms late: J1 -3.5 % fitted at the instant, -0.16 % with the delay. Encoder 2 read 0.7 ms after
#: encoder 1: one shared delay leaves J2 -0.57 %, k -0.75 %, fc +1.4 % (tests/test_runfit.py).
READ_DELAY = 1e-6
#: The one-plant check (:func:`_refuse_other_plants`): sets of one plant are refused at most this
#: often (family-wise over every set and J1, J2, k: Mann–Whitney tests of the runs' own fits of
#: each set against the other sets', Holm-adjusted) ...
ONE_PLANT_ALPHA = 0.01
#: ... where every set has at least this many kept runs (fewer cannot reach it); sets of fewer
#: runs are checked by their replays instead:
ONE_PLANT_RUNS = 5
#: A run set whose runs replay on the pooled plant with a median rms above this many counts ...
REPLAY_SET_LIMIT = 25.0
#: ... and this many times the kept runs' own fits' median rms is not the plant the others are:
#: the sets cannot be one plant (on virtual runs of one plant the median replay is about 2 counts;
#: a plant 2 % stiffer about 19; two plants of J2 16 % apart several hundred).
REPLAY_SET_FACTOR = 5.0
#: The break-away's sample is found from the rows its slide crosses counts in (:func:`_fs_bracket`;
#: False: read at the first crossing instead, which puts fs +4 % high on the light plant) ...
BREAKAWAY_TIMED = True
#: ... the counts its slide is followed over ...
BREAKAWAY_COUNTS = 8
#: ... the local friction's range around the run's fc (relative) ...
BREAKAWAY_FC = 0.1
#: ... and how far (counts) a candidate sample's crossings may miss beside the best one's.
BREAKAWAY_SLACK = 0.1
#: Fewer kept runs than this: their intervals are said to rest on few runs.
FEW_RUNS = 5


class FitError(TwomassError, ValueError):
    """The runs cannot be fitted (bad data or a fit that diverges); the message names why."""


@dataclass(frozen=True)
class RunData:
    """One complete run, ready to fit.

    Attributes
    ----------
    label : str
        ``SET/run_NNN``, for messages.
    T : float
        Sample period, s.
    u : numpy.ndarray
        Torque the controller applied in each sample, N·m (the command rounded to its units).
    t_read : numpy.ndarray
        Read time of each row's angles, s.
    theta1, theta2 : numpy.ndarray
        Measured angles, rad.
    q : float
        One encoder count, rad.
    """

    label: str
    T: float
    u: np.ndarray
    t_read: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    q: float

    @cached_property
    def segments(self) -> list[Segment]:
        """The run's stretches under one linear model each (:func:`segments`), found once."""
        return segments(self)

    @property
    def read_lag(self) -> float:
        """Median time from each row's nominal instant ``j T`` to its read, s: 0 in lockstep,
        where every read is at its sample; on the wall clock the angles are read after the
        torque goes out (the fit then learns the delay, :data:`READ_DELAY`)."""
        return float(np.median(self.t_read - np.arange(len(self.t_read)) * self.T))

    @property
    def read_late(self) -> bool:
        """Its reads lag its samples by more than :data:`READ_DELAY` (the wall clock)."""
        return self.read_lag > READ_DELAY

    @property
    def breakaway_row(self) -> int | None:
        """First row whose encoder-1 reading has left the start by two counts (None: never)."""
        moved = np.flatnonzero(np.abs(self.theta1 - self.theta1[0]) >= 1.5 * self.q)
        return int(moved[0]) if moved.size else None


# -- reading the sets -------------------------------------------------------------
def _physical(meta: dict) -> dict:
    """The settings that give the recorded numbers their meaning (see ``PHYSICAL_CONFIG``).

    A rig's set records its ``rig_config``; an offline virtual set
    (:func:`twomass.plant.experiments.virtual_experiments`) its ``variation``, whose
    torques are applied as commanded.
    """
    cfg = meta.get("rig_config")
    if isinstance(cfg, dict):
        return {"source": "rig", **{k: cfg.get(k) for k in PHYSICAL_CONFIG}}
    var = meta.get("variation")
    if meta.get("source") == "virtual" and isinstance(var, dict):
        return {
            "source": "virtual",
            **dict.fromkeys(PHYSICAL_CONFIG),
            "counts_per_rev": var.get("counts_per_rev"),
        }
    raise FitError(
        f"run set {meta.get('name')!r} records no rig_config: its counts and torque units are unknown"
    )


def _applied(u: np.ndarray, meta: dict) -> np.ndarray:
    """The command as the controller applied it, N·m: rounded to its units by the rig's own
    conversion (:meth:`~twomass.rig.config.RigConfig.torque_to_units`); an offline virtual set's as commanded."""
    from twomass.rig.config import RigConfig

    recorded = meta.get("rig_config")
    if not isinstance(recorded, dict):
        return np.asarray(u, dtype=float)
    known = {f.name for f in dataclasses.fields(RigConfig)}
    cfg = RigConfig(**{k: v for k, v in recorded.items() if k in known})
    return np.array([cfg.units_to_torque(cfg.torque_to_units(float(v))) for v in u])


def run_data(runsets, skip_incomplete: bool = False) -> list[RunData]:
    """Every complete run of ``runsets``, checked, as :class:`RunData`.

    Raises
    ------
    FitError
        An incomplete run (unless ``skip_incomplete``), sets recorded under
        different physical rig settings (``PHYSICAL_CONFIG``), runs read at their
        samples beside runs read late (lockstep beside the wall clock), a set with
        no complete run, or a run that never breaks away.
    """
    runsets = list(runsets)
    if not runsets:
        raise FitError("no run set given")
    first = _physical(runsets[0].meta)
    out = []
    for rs in runsets:
        cfg = _physical(rs.meta)
        diff = [k for k in ("source", *PHYSICAL_CONFIG) if cfg.get(k) != first.get(k)]
        if diff:
            raise FitError(
                f"run set {rs.path} was recorded with {diff[0]} = {cfg[diff[0]]!r}, {runsets[0].path} with "
                f"{first[diff[0]]!r}: not the same plant configuration"
            )
        if cfg["counts_per_rev"] is None or not cfg["counts_per_rev"] > 0:
            raise FitError(f"run set {rs.path}: counts_per_rev {cfg['counts_per_rev']!r} is not a resolution")
        bad = [r for r in rs.runs if not r.complete]
        if bad and not skip_incomplete:
            raise FitError(
                f"run set {rs.path}: run {bad[0].index} is incomplete ({bad[0].meta.get('reason', 'no reason recorded')}); "
                "leave such runs out with --skip-incomplete"
            )
        good = [r for r in rs.runs if r.complete]
        if not good:
            raise FitError(f"run set {rs.path} has no complete run")
        for r in good:
            out.append(_one_run(rs, r, cfg))
    _same_timing(out)
    return out


def _same_timing(runs: list[RunData]) -> None:
    """Refuse runs read at their samples (lockstep) beside runs whose reads lag (the wall clock):
    the pooled fit has one pair of read delays for all (:data:`READ_DELAY`)."""
    late = [r for r in runs if r.read_late]
    prompt = [r for r in runs if not r.read_late]
    if late and prompt:
        raise FitError(
            f"run {late[0].label} was read {late[0].read_lag * 1e3:.3g} ms after its samples (wall clock), "
            f"run {prompt[0].label} at its samples (lockstep): not one timing; learn them apart"
        )


def _one_run(rs, r, cfg: dict) -> RunData:
    label = f"{rs.path.name}/run_{r.index:03d}"
    q = 2 * math.pi / int(cfg["counts_per_rev"])
    t = r.t
    t_read = r.data["t_read"].to_numpy() if "t_read" in r.data else t
    if len(t) < 10:
        raise FitError(f"{label}: {len(t)} samples, too short to fit")
    # a feedback law's hold (its break-aways at a few counts, each set by the local friction and
    # warp a replay does not know) is left out: the run is fitted up to the profile's end
    rows = t <= rs.tf + 1e-9 if isinstance(rs.meta.get("feedback"), dict) else np.ones(len(t), dtype=bool)
    run = RunData(
        label,
        rs.T,
        _applied(r.u[rows], rs.meta),
        t_read[rows] - t[0],
        r.theta1[rows] - r.theta1[0],
        r.theta2[rows] - r.theta2[0],
        q,
    )
    if np.max(np.abs(run.theta1)) < MIN_TRAVEL_COUNTS * q:
        raise FitError(
            f"{label}: inertia 1 moved {np.max(np.abs(run.theta1)) / q:.0f} counts (< {MIN_TRAVEL_COUNTS}): "
            "the profile never breaks away, nothing to identify"
        )
    return run


# -- segments: where the linear models hold ---------------------------------------------
#: A stretch of encoder-1 readings this many rows long without a change counts as stuck.
STUCK_ROWS = 4
#: Rows left out on each side of a stop or a break-away (the event lies somewhere in them).
MARGIN_ROWS = 2
#: Shortest stretch fitted, rows (a sliding one has four unknown initial states).
MIN_SEGMENT_ROWS = 8


@dataclass(frozen=True)
class Segment:
    """Rows ``first..last`` (inclusive) of one run under one linear model.

    ``kind`` is ``"slide"`` (inertia 1 moving forward, friction the bias ``fc``) or
    ``"stuck"`` (inertia 1 held, inertia 2 swinging on the spring). A sliding
    segment that starts at row 0 of a run that broke away at once starts from
    rest (``anchored``: no unknown initial state).
    """

    kind: str
    first: int
    last: int
    anchored: bool = False
    direction: int = 1  # sliding forward (+1) or back (-1): the sign of the friction torque

    @property
    def rows(self) -> int:
        return self.last - self.first + 1


def segments(run: RunData) -> list[Segment]:
    """Split a run at its stops and break-aways, read from encoder 1's counts.

    A stuck stretch is ``STUCK_ROWS`` or more rows of one count; everything
    between stuck stretches slides. ``MARGIN_ROWS`` rows around each change of
    mode are left out, since the event's instant within them is unknown.
    """
    c1 = np.round(run.theta1 / run.q).astype(np.int64)
    n = len(c1)
    still = np.concatenate([[False], c1[1:] == c1[:-1]])  # row j reads what row j-1 read
    stuck = np.zeros(n, dtype=bool)
    j = 0
    while j < n:
        if still[j]:
            k = j
            while k < n and still[k]:
                k += 1
            if k - j + 1 >= STUCK_ROWS:  # rows j-1 .. k-1 read one count
                stuck[j - 1 : k] = True
            j = k
        else:
            j += 1
    out = []
    for kind, j, k in _stretches(stuck, c1):
        anchored = kind == "slide" and j == 0
        first = j if anchored else j + MARGIN_ROWS
        last = k if k == n - 1 else k - MARGIN_ROWS
        if last - first + 1 >= (2 if anchored else MIN_SEGMENT_ROWS):
            out.append(
                Segment(
                    kind, first, last, anchored, _direction(c1[first : last + 1]) if kind == "slide" else 0
                )
            )
    return out


def _stretches(stuck: np.ndarray, c1: np.ndarray):
    """``(kind, first, last)`` of each stuck stretch and of each one-way slide between them.

    A slide is cut where encoder 1 turns back (a reversal: the friction changes sign).
    """
    n = len(stuck)
    j = 0
    while j < n:
        k = j
        while k + 1 < n and stuck[k + 1] == stuck[j]:
            k += 1
        if stuck[j]:
            yield "stuck", j, k
        else:
            yield from _one_way(j, k, c1)
        j = k + 1


def _one_way(j: int, k: int, c1: np.ndarray):
    """Cut rows ``j..k`` of a slide at each turn of encoder 1."""
    start, heading = j, 0
    for i in range(j + 1, k + 1):
        step = int(np.sign(c1[i] - c1[i - 1]))
        if step == 0:
            continue
        if heading and step != heading:
            yield "slide", start, i - 1
            start = i - 1
        heading = step
    yield "slide", start, k


def _direction(c: np.ndarray) -> int:
    return 1 if c[-1] >= c[0] else -1


# -- the linear models, with their unknown initial states and fc projected out -----------------
@dataclass
class _Flows:
    """Powers of the sliding and stuck flows over one period, for ``n`` steps."""

    P: np.ndarray  # (n, 4, 4): Ad^j
    H: np.ndarray  # (n, 4): Ad^j Bd
    S: np.ndarray  # (n, 4, 4): Es^j
    G: np.ndarray | None = None  # (4,): the read delays' own input column, None without a delay

    @classmethod
    def of(cls, p: Parameters, T: float, n: int, delay=(0.0, 0.0)) -> _Flows:
        """The flows over ``n`` periods ``T`` (s), encoder 1 read ``delay[0]`` and encoder 2
        ``delay[1]`` (s) after each sample's torque goes out: the state at a read ``d`` late is
        ``E(d) x_j + G(d) (u_j - fc)`` (sliding) or ``Es(d) x_j`` (held), folded into the powers,
        each angle's row from its own encoder's delay (only the angles' rows are used)."""
        from scipy.linalg import expm

        from twomass.plant.model import state_space, zoh

        A, B = state_space(p)
        Ad, Bd = zoh(A, B, T)
        As = A.copy()
        As[0, :] = 0.0
        As[2, :] = 0.0
        Es = expm(As * T)
        P, H, S = np.empty((n, 4, 4)), np.empty((n, 4)), np.empty((n, 4, 4))
        Pi, hi, Si = np.eye(4), Bd[:, 0].copy(), np.eye(4)
        for j in range(n):
            P[j], H[j], S[j] = Pi, hi, Si
            Pi, hi, Si = Ad @ Pi, Ad @ hi, Es @ Si
        delays = _pair(delay)
        if max(delays) <= 0.0:
            return cls(P, H, S)
        Pd, Hd, Sd, G = np.empty_like(P), np.empty_like(H), np.empty_like(S), np.zeros(4)
        for angle, d in enumerate(delays):
            if d > 0.0:
                Ed, Gd = zoh(A, B, d)
                Esd, g = expm(As * d), Gd[:, 0]
            else:
                Ed, Esd, g = np.eye(4), np.eye(4), np.zeros(4)
            Pd[:, angle] = Ed[angle] @ P  # only this angle's row of E(d) P, H E(d)^T, Es(d) S
            Hd[:, angle] = H @ Ed[angle]
            Sd[:, angle] = Esd[angle] @ S
            G[angle] = g[angle]
        return cls(Pd, Hd, Sd, G)


def _pair(delay) -> tuple[float, float]:
    """Read delays of encoders 1 and 2, s, from one (both alike) or two."""
    d = np.broadcast_to(np.asarray(delay, dtype=float), (2,))
    return float(d[0]), float(d[1])


def _columns(run: RunData, seg: Segment, fl: _Flows):
    """The segment's modelled angles as ``known + M z`` (rad), with its unknowns' columns and fc's."""
    L = seg.rows
    rows = slice(seg.first, seg.last + 1)
    if seg.kind == "stuck":
        # theta1 = its held value; theta2 from (theta1, theta2, omega2) at the first row
        M = np.zeros((2 * L, 3))
        M[:L, 0] = 1.0
        M[L:, :] = fl.S[:L, 1][:, [0, 1, 3]]
        return np.zeros(2 * L), M, np.zeros(2 * L)
    u = run.u[rows]
    known, fc_col = np.zeros(2 * L), np.zeros(2 * L)
    for s in (0, 1):  # x(first + j) = Ad^j x0 + sum_{m<j} Ad^(j-1-m) Bd (u_m - fc)
        h = fl.H[:L, s]
        known[s * L + 1 : (s + 1) * L] = np.convolve(h, u)[: L - 1]
        fc_col[s * L + 1 : (s + 1) * L] = -seg.direction * np.cumsum(h)[: L - 1]
        if fl.G is not None:  # read after the delay: u_j has acted on row j already
            known[s * L : (s + 1) * L] += fl.G[s] * u
            fc_col[s * L : (s + 1) * L] -= seg.direction * fl.G[s]
    if seg.anchored:
        return known, np.zeros((2 * L, 0)), fc_col
    M = np.concatenate([fl.P[:L, 0, :], fl.P[:L, 1, :]])
    return known, M, fc_col


def _projected(run: RunData, segs: list[Segment], fl: _Flows):
    """Residuals (counts) of one run with every initial state and its fc at their least-squares values.

    Returns ``(residuals, fc)``.
    """
    blocks, ys, fcs, widths = [], [], [], []
    for seg in segs:
        known, M, fc_col = _columns(run, seg, fl)
        rows = slice(seg.first, seg.last + 1)
        ys.append(np.concatenate([run.theta1[rows], run.theta2[rows]]) - known)
        blocks.append(M)
        fcs.append(fc_col)
        widths.append(M.shape[1])
    y = np.concatenate(ys) / run.q
    Z = np.zeros((y.size, sum(widths) + 1))
    r, c = 0, 0
    for M, fc_col in zip(blocks, fcs, strict=True):
        Z[r : r + M.shape[0], c : c + M.shape[1]] = M
        Z[r : r + M.shape[0], -1] = fc_col
        r, c = r + M.shape[0], c + M.shape[1]
    Z /= run.q
    scale = np.linalg.norm(Z, axis=0)
    scale[scale == 0] = 1.0
    z, *_ = np.linalg.lstsq(Z / scale, y, rcond=None)
    z /= scale
    return y - Z @ z, float(z[-1])


# -- fits -----------------------------------------------------------------------------
@dataclass(frozen=True)
class RunFit:
    """The fit of one run: its parameters, residual, and whether it is kept (and why not).

    ``fs_bracket`` is the ``(low, high)`` (N·m) the run's first break-away puts its static
    friction in, set by :func:`learn` with the pooled stiffness.
    """

    label: str
    values: dict  # J1, J2, k, fc (SI)
    rms_counts: float
    rows: int
    converged: bool
    why_left_out: str | None = None
    fs_bracket: tuple | None = None
    #: s, encoders 1 and 2: the learned read delays (READ_DELAY), 0 at the samples
    read_delay: tuple = (0.0, 0.0)


def _shared_params(start: Parameters, x) -> Parameters:
    return Parameters(
        **{
            **start.as_dict(),
            **dict(zip(SHARED, map(float, np.exp(x)), strict=True)),
            "fs": start.fs,
            "fc": start.fc,
        }
    )


class _Problem:
    """The runs, their segments and the residual of the shared ``J1, J2, k`` (log space)."""

    def __init__(self, runs: list[RunData], start: Parameters):
        self.runs, self.start = runs, start
        self.segs = [r.segments for r in runs]
        self.n = max(max(s.rows for s in segs) for segs in self.segs)
        self.T = runs[0].T
        #: the runs' reads lag their samples (wall clock): the read delays of encoders 1 and 2 are
        #: fitted too, as the last two entries of ``x`` in periods
        self.delayed = any(r.read_late for r in runs)
        #: residual rows of each run (both encoders over its segments), in the order of ``residuals``
        self.rows_per_run = [2 * sum(s.rows for s in segs) for segs in self.segs]

    def x0(self, shared: dict, delay=None) -> np.ndarray:
        """The starting point: log ``J1, J2, k`` and, when delayed, the two delays in periods
        (default both the runs' median read lag)."""
        x = np.log([shared[k] for k in SHARED])
        if not self.delayed:
            return x
        if delay is None:
            delay = float(np.median([r.read_lag for r in self.runs]))
        return np.append(x, [min(max(d / self.T, 0.0), 0.99) for d in _pair(delay)])

    def delay(self, x) -> tuple[float, float]:
        """The read delays of encoders 1 and 2 at ``x``, s (0 when not delayed)."""
        if not self.delayed:
            return 0.0, 0.0
        m = len(SHARED)
        return float(x[m] * self.T), float(x[m + 1] * self.T)

    def flows(self, x) -> _Flows:
        return _Flows.of(_shared_params(self.start, x[: len(SHARED)]), self.T, self.n, self.delay(x))

    def residuals(self, x) -> np.ndarray:
        fl = self.flows(x)
        return np.concatenate([_projected(r, s, fl)[0] for r, s in zip(self.runs, self.segs, strict=True)])

    def fcs(self, x) -> list[float]:
        fl = self.flows(x)
        return [_projected(r, s, fl)[1] for r, s in zip(self.runs, self.segs, strict=True)]

    def solve(self, x0):
        from scipy.optimize import least_squares

        lo, hi = self.bounds
        return least_squares(
            self.residuals,
            np.clip(x0, lo + 1e-9, hi - 1e-9),
            bounds=(lo, hi),
            diff_step=1e-6,
            xtol=1e-10,
            ftol=1e-12,
        )

    @property
    def bounds(self):
        s0 = np.log([getattr(self.start, k) for k in SHARED])
        lo, hi = s0 - math.log(BOUND_FACTOR), s0 + math.log(BOUND_FACTOR)
        if self.delayed:  # each read comes before the next sample's torque: within one period
            lo, hi = np.append(lo, [0.0, 0.0]), np.append(hi, [0.999, 0.999])
        return lo, hi

    def at_bound(self, x) -> bool:
        """``J1, J2`` or ``k`` at a bound (a delay may rest at 0: a read at the sample)."""
        lo, hi = self.bounds
        m = len(SHARED)
        return bool(np.any(np.isclose(x[:m], lo[:m], atol=1e-6) | np.isclose(x[:m], hi[:m], atol=1e-6)))


def _fs_bracket(
    run: RunData, segs: list[Segment], p: Parameters, fc: float | None = None
) -> tuple[float, float] | None:
    """Where the run's break-away from rest puts its static friction, N·m: ``(low, high)``, or None.

    Only the first break-away counts: later ones happen at other angles of the
    (possibly warped) disk and mid-sample. Held at rest from row 0, the motor
    torque stayed below ``fs`` up to the last still reading's sample and
    reached it in that sample or the one before it was read to move. A run
    that moves at once puts ``fs`` at most at its first torque.
    """
    if run.breakaway_row is not None and run.breakaway_row <= 1:
        return 0.0, float(run.u[0])
    first = next((s for s in segs if s.kind == "stuck"), None)
    if first is None or first.first != MARGIN_ROWS:
        return None
    last = first.last + MARGIN_ROWS  # the last row of the starting count
    if last + 1 >= len(run.u) or last < 1:
        return None
    usum = np.abs(run.u[: last + 1] - p.k * (run.theta1[: last + 1] - run.theta2[: last + 1]))
    if not BREAKAWAY_TIMED:  # read at the first crossing: the baseline of benchmarks/bench_coverage.py
        j_low = j_high = last
    else:
        j_low, j_high = _breakaway_samples(run, last, p, fc if fc is not None else p.fc)
    return float(np.max(usum[:j_low])) if j_low > 0 else 0.0, float(usum[j_high])


def _breakaway_samples(run: RunData, last: int, p: Parameters, fc: float) -> tuple[int, int]:
    """The samples in which inertia 1 can have broken away, ``(first, last)``: those whose slide
    from rest reproduces the rows in which it then crossed each count.

    Encoder 1 reads its starting count until row ``last``, but a slide from rest reaches the next
    count some samples after it started (half a count at an acceleration ``(fs - fc)/J1`` takes
    several periods): reading the break-away at ``last`` puts ``fs`` that many ramp steps high.
    Under a held torque the break-away is at a sample's start (the spring is still while inertia 1
    is held). For each candidate sample ``j`` (its torque above the friction) the slide from rest
    under ``u[j:] - fc'`` (the sliding linear model on ``p``) must cross each count in the row it
    was read to, from an unknown start within the first count (0 to 1 count before its edge), for
    some local friction ``fc'`` within ``BREAKAWAY_FC`` of the run's ``fc`` (the disk's warp makes
    the friction at the start differ from the run's mean). The candidates whose crossings fit as
    well as the best (within ``BREAKAWAY_SLACK`` counts) are kept.
    """
    from twomass.plant.model import state_space, zoh

    c = np.round(run.theta1 / run.q).astype(np.int64)
    step = int(np.sign(c[last + 1] - c[last]))
    moved = step * (c - c[0])
    end = last + 1
    while end + 1 < len(c) and moved[end] < BREAKAWAY_COUNTS and moved[end + 1] >= moved[end]:
        end += 1  # rows until BREAKAWAY_COUNTS counts are crossed, while it goes one way
    A, B = state_space(p)
    Ad, Bd = zoh(A, B, run.T)
    h, x = np.empty(end + 1), Bd[:, 0].copy()
    for i in range(end + 1):  # inertia 1's angle i periods after a unit torque sample, rad
        h[i] = x[0]
        x = Ad @ x
    gain = np.concatenate([[0.0], np.cumsum(h)])  # the angle after i periods of a unit held torque
    worst = np.full(last + 1, np.inf)
    for j in range(last + 1):
        m = moved[j : end + 1]
        drive = np.concatenate([[0.0], np.convolve(h, run.u[j:end])[: end - j]])
        for f in fc * (1.0 + BREAKAWAY_FC * np.linspace(-1.0, 1.0, 9)):
            if step * run.u[j] <= f:
                continue  # the torque at j cannot move inertia 1 past its friction
            slide = step * (drive - step * f * gain[: end - j + 1]) / run.q  # counts, rows j..end
            low = np.max(np.where(m >= 1, slide - m, slide))  # the first count's edge lies above these
            high = np.min(np.where(m >= 1, slide - m + 1, np.inf))  # ... and at or below these
            worst[j] = min(worst[j], max(low - min(high, 1.0), 0.0))
    if not np.isfinite(worst.min()):
        return last, last
    fit = np.flatnonzero(worst <= worst.min() + BREAKAWAY_SLACK)
    return int(fit[0]), int(fit[-1])


def fit_run(run: RunData, start: Parameters) -> RunFit:
    """Fit ``J1, J2, k`` (and, projected, ``fc`` and every segment's initial state) to one run."""
    prob = _Problem([run], start)
    rows = sum(s.rows for s in prob.segs[0])
    if rows < 2 * MIN_SEGMENT_ROWS:
        return RunFit(
            run.label, {}, math.nan, rows, False, f"{rows} rows under linear models, too few to fit"
        )
    sol = prob.solve(prob.x0(start.as_dict()))
    at_bound = prob.at_bound(sol.x)
    values = dict(zip(SHARED, map(float, np.exp(sol.x[: len(SHARED)])), strict=True))
    values["fc"] = prob.fcs(sol.x)[0]
    converged = bool(sol.status > 0 and not at_bound and np.all(np.isfinite(sol.fun)) and values["fc"] > 0)
    why = None if converged else ("reached a bound" if at_bound else f"did not converge ({sol.message})")
    # its fs bracket is read with the pooled stiffness, once the runs are pooled (learn)
    rms = float(np.sqrt(np.mean(sol.fun**2)))
    return RunFit(run.label, values, rms, rows, converged, why, read_delay=prob.delay(sol.x))


def _params(base: Parameters, values: dict) -> Parameters:
    v = {**base.as_dict(), **values}
    v["fs"] = max(v["fs"], v["fc"])
    return Parameters(**v)


def _rms_limits(fits: list[RunFit]) -> dict:
    """Each run set's rms limit, counts: ``OUTLIER_RMS_FACTOR`` times the median of its converged
    runs, at least ``OUTLIER_RMS_FLOOR``. Per set, since a profile sets its own residual: a heavy
    plant's maneuvers fit to about 4 counts (the disk's warp over a long slide) where its ramps fit
    to 0.4, and one limit for both left out every maneuver."""
    limits = {}
    for name, fs in _by_set(fits).items():
        rms = [f.rms_counts for f in fs if f.converged]
        limits[name] = max(OUTLIER_RMS_FLOOR, OUTLIER_RMS_FACTOR * float(np.median(rms))) if rms else math.inf
    return limits


def _leave_out_outliers(fits: list[RunFit]) -> list[RunFit]:
    """Mark as left out: the unconverged; runs fitting far worse than the others of their set
    (``OUTLIER_RMS_*``); runs whose ``J1``, ``J2`` or ``k`` lies far from the others' (``OUTLIER_MADS``
    robust deviations, at least ``OUTLIER_MIN_REL``): a fit in another minimum is not averaged in."""
    limits = _rms_limits(fits)
    out = []
    for f in fits:
        limit = limits[f.label.rsplit("/", 1)[0]]
        if f.why_left_out is None and not f.converged:
            f = replace(f, why_left_out="did not converge")
        elif f.why_left_out is None and f.rms_counts > limit:
            f = replace(f, why_left_out=f"rms residual {f.rms_counts:.2g} counts > {limit:.2g}")
        out.append(f)
    good = [f for f in out if f.why_left_out is None]
    if len(good) < 3:
        return out
    for k in SHARED:
        logs = np.log([f.values[k] for f in good])
        med = float(np.median(logs))
        width = max(OUTLIER_MADS * 1.4826 * float(np.median(np.abs(logs - med))), OUTLIER_MIN_REL)
        out = [
            replace(
                f,
                why_left_out=f"{k} = {f.values[k]:.4g}, {100 * (f.values[k] / math.exp(med) - 1):+.3g} % "
                f"from the runs' median (more than {100 * width:.2g} %)",
            )
            if f.why_left_out is None and abs(math.log(f.values[k]) - med) > width
            else f
            for f in out
        ]
    return out


@single_threaded
def _fit_all(runs: list[RunData], start: Parameters, progress=None) -> list[RunFit]:
    fits = []
    for i, r in enumerate(runs):
        fits.append(fit_run(r, start))
        if progress is not None:
            progress(i + 1, len(runs))
    return _leave_out_outliers(fits)


@single_threaded
def _pooled(runs: list[RunData], fits: list[RunFit], start: Parameters):
    """One ``J1, J2, k`` (and read delays) for the kept runs (each with its own fc); returns
    (shared, fcs, rel. std errors of J1, J2, k, rms, read delays of encoders 1 and 2 in s)."""
    prob = _Problem(runs, start)
    medians = {k: float(np.median([f.values[k] for f in fits])) for k in SHARED}
    sol = prob.solve(prob.x0(medians, np.median([f.read_delay for f in fits], axis=0)))
    rel = _clustered_std(sol.jac, sol.fun, prob.rows_per_run)
    rel_rows = _rows_std(sol.jac, sol.fun)
    ok = sol.status > 0 and np.all(np.isfinite(sol.x)) and not prob.at_bound(sol.x)
    if not ok:
        raise FitError(f"the pooled fit diverged ({sol.message})")
    shared = dict(zip(SHARED, map(float, np.exp(sol.x[: len(SHARED)])), strict=True))
    rms = float(np.sqrt(np.mean(sol.fun**2)))
    m = len(SHARED)
    return shared, np.array(prob.fcs(sol.x)), (rel[:m], rel_rows[:m]), rms, prob.delay(sol.x)


def _rows_std(jac: np.ndarray, res: np.ndarray) -> np.ndarray:
    """The Jacobian's standard errors as if every row were independent, ``s² (JᵀJ)⁻¹``, ``s²`` at
    least the quantisation's 1/12 count²: far too narrow (kept for comparison, :attr:`LearnedPlant.ci95_rows`)."""
    m, p = jac.shape
    s2 = max(float(res @ res) / max(m - p, 1), 1.0 / 12.0)
    try:
        return np.sqrt(np.clip(np.diag(np.linalg.inv(jac.T @ jac)) * s2, 0, None))
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)


def _clustered_std(jac: np.ndarray, res: np.ndarray, rows: list[int]) -> np.ndarray:
    """Standard errors of the pooled fit's unknowns (log ``J1, J2, k``: relative), clustered by run.

    The sandwich ``A⁻¹ B A⁻¹ n/(n-1)`` with ``A = JᵀJ`` and ``B`` the sum over runs of each run's
    score outer product ``(J_iᵀ r_i)(J_iᵀ r_i)ᵀ``: a run's residuals are correlated in time (a
    count's quantisation error lasts many rows) and each run has its own friction warp, so rows are
    not independent but runs are. The Jacobian's own ``s² A⁻¹`` treats every row as independent and
    is far too narrow; the spread of per-run fits over √n is far too wide (each run alone
    identifies ``J2`` and ``k`` poorly, the pooled fit weighs the runs that do).
    """
    n, p = len(rows), jac.shape[1]
    try:
        A_inv = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)
    bounds = np.cumsum([0, *rows])
    scores = np.array([jac[a:b].T @ res[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
    cov = A_inv @ (scores.T @ scores) @ A_inv * (n / max(n - 1, 1))
    return np.sqrt(np.clip(np.diag(cov), 0, None))


# -- the replay: the learned plant's exact stick–slip simulation of every kept run ----------
@dataclass(frozen=True)
class Replay:
    """One run replayed by the exact stick–slip simulation on the learned plant.

    Attributes
    ----------
    label : str
        ``SET/run_NNN``.
    rms_counts : float
        Rms of simulated minus recorded angle over every row of both encoders, counts.
    final_error_counts : float
        Inertia 1's simulated minus recorded angle at the last row, counts.
    """

    label: str
    rms_counts: float
    final_error_counts: float


def replay(run: RunData, params: Parameters, fc: float, fs: float, delay=(0.0, 0.0)) -> Replay:
    """The whole run simulated exactly (:func:`twomass.plant.simulate.simulate`) from rest under
    its applied torque with ``params`` and the run's own friction ``fc``, ``fs`` (N·m), against
    its record: the check of the learned plant by the model the designs rely on, independent of
    the fit's stretches (no events given: the simulation finds its own stops and break-aways).
    Row j's angles are the states ``delay`` (s: the learned read delays of encoders 1 and 2, or
    one for both) after u[j] went out."""
    from twomass.plant.simulate import Friction, simulate

    d1, d2 = _pair(delay)
    at = np.arange(len(run.u)) * run.T  # row j: the states when its angles were read (the fit's convention)
    tr = simulate(params, run.u, run.T, t_end=at[-1] + max(d1, d2), friction=Friction(fc, max(fs, fc)))
    th1, th2 = tr.at(at + d1)[:, 0], tr.at(at + d2)[:, 1]
    r = np.concatenate([th1 - run.theta1, th2 - run.theta2]) / run.q
    return Replay(run.label, float(np.sqrt(np.mean(r**2))), float((th1[-1] - run.theta1[-1]) / run.q))


def _tight(bracket: tuple) -> bool:
    """A break-away bracket ``(low, high)`` (N·m) that identifies ``fs``: within ``FS_BRACKET`` of its middle."""
    low, high = bracket
    return high > low and (high - low) <= FS_BRACKET * 0.5 * (low + high)


def _replays(runs: list[RunData], fits: list, params: Parameters, fcs, delay=(0.0, 0.0)) -> list[Replay]:
    """Every kept run replayed with its own fc and, where its break-away brackets it tightly, its
    own fs (else the pooled one)."""
    out = []
    for run, f, fc in zip(runs, fits, fcs, strict=True):
        b = f.fs_bracket
        tight = b is not None and _tight(b)
        out.append(replay(run, params, float(fc), 0.5 * (b[0] + b[1]) if tight else params.fs, delay))
    return out


# -- the result -------------------------------------------------------------------
@dataclass
class LearnedPlant:
    """The plant learned from runs: pooled estimate, 95 % intervals, run-to-run spread.

    Attributes
    ----------
    params : Parameters
        Pooled estimate (``fs``: the ramps' mean, or the runs' bound when not identified).
    ci95 : dict
        Half-width of the 95 % interval of each of ``J1, J2, k, fc, fs`` (same units).
    spread : dict
        Per-run estimates of each parameter: ``{"mean", "std", "min", "max", "n"}`` (SI units).
    fs_identified : bool
        False when no break-away ramp was among the runs: ``fs`` is then the
        prior value (``start``'s), kept inside the bound the runs give, and marked not
        identified; ``fs_bound`` gives the bound.
    fs_bound : tuple
        ``(low, high)`` the runs bracket ``fs`` in, N·m.
    runs : list of RunFit
        Every run's fit; those with ``why_left_out`` were not used.
    sources : list of str
        The run sets, as given.
    rms_counts : float
        Rms residual of the pooled fit, counts.
    seconds : float
        Wall time of the whole identification, s.
    replays : list of Replay
        Every kept run simulated exactly on the learned plant (:func:`replay`).
    read_delay : tuple of float
        Time from a sample's torque to the reads of encoders 1 and 2, s, learned with ``J1, J2,
        k`` when the runs' reads lag their samples (the wall clock, :data:`READ_DELAY`); 0 when
        they do not.
    """

    params: Parameters
    ci95: dict
    spread: dict
    fs_identified: bool
    fs_bound: tuple
    runs: list = field(default_factory=list)
    sources: list = field(default_factory=list)
    rms_counts: float = math.nan
    seconds: float = math.nan
    start: dict = field(default_factory=dict)
    replays: list = field(default_factory=list)
    read_delay: tuple = (0.0, 0.0)
    notes: list = field(default_factory=list)  # what a reader must know: sets counted once, few runs
    #: J1, J2, k: the 95 % half-widths as if every residual row were independent (the Jacobian's
    #: ``s² (JᵀJ)⁻¹``), same units; for comparison with ``ci95`` only: they cover far too rarely
    ci95_rows: dict = field(default_factory=dict)

    def replay_summary(self) -> dict:
        """The replays in brief: median and largest rms (counts), the worst run, median absolute final error (counts)."""
        if not self.replays:
            return {}
        rms = np.array([r.rms_counts for r in self.replays])
        worst = self.replays[int(np.argmax(rms))]
        return {
            "runs": len(self.replays),
            "median_rms_counts": float(np.median(rms)),
            "max_rms_counts": float(rms.max()),
            "worst_run": worst.label,
            "median_abs_final_error_counts": float(
                np.median([abs(r.final_error_counts) for r in self.replays])
            ),
        }

    @property
    def kept(self) -> list[RunFit]:
        return [f for f in self.runs if f.why_left_out is None]

    @property
    def left_out(self) -> list[RunFit]:
        return [f for f in self.runs if f.why_left_out is not None]

    def relative_spread(self, name: str) -> float:
        """Run-to-run standard deviation of ``name`` over its mean (0 when one run)."""
        s = self.spread[name]
        return float(s["std"] / s["mean"]) if s["n"] > 1 else 0.0

    def table(self) -> str:
        """Markdown: value, 95 % interval and run-to-run spread of each parameter."""
        rows = ["| parameter | value | ± 95 % | per-run std | per-run range |", "|---|---|---|---|---|"]
        for k in (*FITTED, "fs"):
            v, s = getattr(self.params, k), self.spread.get(k)
            note = "" if (k != "fs" or self.fs_identified) else " (bound: not excited)"
            rng = f"{s['min']:.4g} … {s['max']:.4g}" if s else "—"
            std = f"{100 * s['std'] / s['mean']:.2g} %" if s else "—"
            rows.append(
                f"| {k} | {v:.4g}{note} | {self.ci95[k]:.2g} ({100 * self.ci95[k] / v:.2g} %) | {std} | {rng} |"
            )
        return "\n".join(rows)

    def to_dict(self) -> dict:
        return {
            "params": self.params.as_dict(),
            "ci95": dict(self.ci95),
            "spread": {k: dict(v) for k, v in self.spread.items()},
            "fs_identified": self.fs_identified,
            "fs_bound": list(self.fs_bound),
            "runs_used": len(self.kept),
            "left_out": {f.label: f.why_left_out for f in self.left_out},
            "sources": list(self.sources),
            "rms_residual_counts": self.rms_counts,
            "seconds": self.seconds,
            "start": dict(self.start),
            "replay": self.replay_summary(),
            "read_delay_s": list(self.read_delay),
        }

    def to_toml(self, path=None) -> str:
        """Parameters TOML with an ``[identified]`` table; :func:`twomass.plant.model.identified_table` reads it back."""
        text = self.params.to_toml(
            None, source="twomass identify --from-runs", rms_residual_counts=f"{self.rms_counts:.3g}"
        )
        lines = [text.rstrip("\n"), "", "[identified]"]
        lines.append(f"runs_used = {len(self.kept)}")
        lines.append(f"fs_identified = {'true' if self.fs_identified else 'false'}")
        lines.append(f"fs_bound = [{_toml_number(self.fs_bound[0])}, {_toml_number(self.fs_bound[1])}]  # N·m")
        d1, d2 = (_toml_number(d) for d in self.read_delay)
        lines.append(
            f"read_delay = [{d1}, {d2}]  # s, from a sample's torque to the reads of encoders 1, 2 (0: at the sample)"
        )
        lines.append("sources = [" + ", ".join(_q(s) for s in self.sources) + "]")
        lines.append("[identified.ci95]  # half-width of the 95 % interval, same units")
        lines += [f"{k} = {_toml_number(v)}" for k, v in self.ci95.items()]
        for k, s in self.spread.items():
            lines.append(f"[identified.spread.{k}]  # per-run estimates")
            lines += [f"{key} = {_toml_number(val)}" for key, val in s.items()]
        lines.append("[identified.left_out]")
        lines += [f"{_q(f.label)} = {_q(f.why_left_out)}" for f in self.left_out]
        summary = self.replay_summary()
        if summary:
            lines.append("[identified.replay]  # every kept run simulated exactly on this plant, counts")
            lines += [f"{k} = {_q(v) if isinstance(v, str) else _toml_number(v)}" for k, v in summary.items()]
        text = "\n".join(lines) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text

    def plot(self, truth: Parameters | None = None, ax=None):
        """Per-run estimates and the pooled interval of each parameter, relative to the pooled
        value (and the ``truth`` when known); see :func:`twomass.analysis.plots.plot_learned`."""
        from twomass.analysis.plots import plot_learned

        return plot_learned(self, truth=truth, ax=ax)


def _q(s: str) -> str:
    return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'


# -- the whole identification -------------------------------------------------------
def _t95(n: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, max(n - 1, 1)))


def _summary(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
        "n": int(v.size),
    }


def _fs_estimate(runs: list[RunData], bracketed: list[RunFit], kept: list[RunFit]):
    """``(value, ci95, spread, identified, bound)`` of the static friction, N·m.

    Identified from the runs whose break-aways bracket it to within
    ``FS_BRACKET`` of its value (a slow ramp does; a pulse from rest does not):
    their midpoints' mean and Student's interval. Otherwise the bound all runs
    give, reported as such: at most the smallest ``high``, at least the largest
    ``fc`` or ``low``.
    """
    brackets = [b for b in (f.fs_bracket for f in bracketed) if b is not None]
    tight = [b for b in brackets if _tight(b)]
    if len(tight) >= 2:
        s = _summary([0.5 * (a + b) for a, b in tight])
        half = max(0.5 * (b - a) for a, b in tight)
        se = math.hypot(s["std"] / math.sqrt(s["n"]), half / math.sqrt(3 * s["n"]))
        return s["mean"], _t95(s["n"]) * se, s, True, (s["min"], s["max"])
    fc_max = max(f.values["fc"] for f in kept)
    high = min([b[1] for b in brackets] or [math.inf])
    low = max([fc_max] + [b[0] for b in brackets])
    if not math.isfinite(high):
        high = max(float(np.max(r.u)) for r in runs)
    return high, max(high - low, 0.0), None, False, (low, high)


def learn(
    runsets, start: Parameters | None = None, skip_incomplete: bool = False, progress=None
) -> LearnedPlant:
    """Learn the plant from every complete run of ``runsets`` (see the module's docstring).

    Parameters
    ----------
    runsets : iterable of RunSet
        Maneuver sets and, for ``fs``, break-away ramp sets (:func:`breakaway_profile`),
        all recorded on one rig configuration.
    start : Parameters, optional
        Starting point of the fits, and where ``c`` and ``b1`` (not fitted) come
        from; default the plant the first set was designed for (its recorded ``params``).
    skip_incomplete : bool
        Leave incomplete runs out (named) instead of refusing the sets.
    progress : callable, optional
        ``progress(done, total)`` after each per-run fit.

    Raises
    ------
    FitError
        On bad data (see :func:`run_data`), when fewer than two runs fit, or when the pooled fit diverges.
    """
    t0 = time.perf_counter()
    runsets, repeated = _once(runsets)
    runs = run_data(runsets, skip_incomplete)
    if start is None:
        start = Parameters.from_dict(runsets[0].meta["params"])
    if len(runs) < 2:
        raise FitError(
            f"{len(runs)} run to learn from: a fit needs two runs or more (its intervals come from "
            f"their spread); record more runs ({FEW_RUNS} or more are advised)"
        )
    fits = _fit_all(runs, start, progress)
    kept_i = [i for i, f in enumerate(fits) if f.why_left_out is None]
    if len(kept_i) < 2:
        why = "; ".join(f"{f.label}: {f.why_left_out}" for f in fits if f.why_left_out)[:300]
        raise FitError(f"the fit diverged: {len(kept_i)} of {len(fits)} runs fitted ({why})")
    _refuse_sets_left_out(fits)
    kept = [fits[i] for i in kept_i]
    shared, fcs, (rel, rel_rows), rms, delay = _pooled([runs[i] for i in kept_i], kept, start)
    n, t95 = len(kept), _t95(len(kept))
    spread = {k: _summary([f.values[k] for f in kept]) for k in FITTED}
    ci = {}
    for i, k in enumerate(SHARED):  # clustered by run (_clustered_std)
        ci[k] = t95 * shared[k] * rel[i]
    ci_rows = {k: t95 * shared[k] * rel_rows[i] for i, k in enumerate(SHARED)}
    spread["fc"] = _summary(fcs)
    ci["fc"] = t95 * spread["fc"]["std"] / math.sqrt(n)
    fc = float(fcs.mean())
    # fs from every run's first break-away, whatever its J1/J2/k fit: leaving out the runs whose
    # stretches fit badly (a ramp that broke away late slides briefly) would bias fs low
    pooled = _params(start, {**shared, "fc": float(fcs.mean())})
    with_brackets = [
        replace(f, fs_bracket=_fs_bracket(r, r.segments, pooled, run_fc))
        for r, f, run_fc in zip(runs, fits, _each_fc(runs, pooled, delay), strict=True)
    ]
    fs, ci["fs"], spread_fs, identified, fs_bound = _fs_estimate(runs, with_brackets, kept)
    if spread_fs is not None:
        spread["fs"] = spread_fs
    if not identified:  # the runs bound fs but do not measure it: the prior value stays, inside the bound
        fs = min(max(start.fs, fs_bound[0]), fs_bound[1])
    params = Parameters(**{**start.as_dict(), **shared, "fc": fc, "fs": max(fs, fc)})
    replays = _replays([runs[i] for i in kept_i], [with_brackets[i] for i in kept_i], params, fcs, delay)
    _refuse_other_plants(kept, replays, [f.rms_counts for f in kept])
    result = LearnedPlant(
        params,
        ci,
        spread,
        identified,
        fs_bound,
        with_brackets,
        [str(rs.path) for rs in runsets],
        rms,
        time.perf_counter() - t0,
        start.as_dict(),
        replays,
        delay,
    )
    result.ci95_rows = ci_rows
    result.notes = [f"{p} was given more than once: counted once" for p in repeated]
    if n < FEW_RUNS:
        result.notes.append(
            f"only {n} runs fitted: the 95 % intervals rest on {n} runs (Student's t with {n - 1} "
            f"degrees of freedom) and are wide; {FEW_RUNS} or more are advised"
        )
    return result


def _each_fc(runs: list[RunData], p: Parameters, delay) -> list[float]:
    """Each run's own Coulomb friction on the pooled ``J1, J2, k`` (N·m), kept or left out: a run's
    own fit, where it identifies ``J2`` poorly (a ramp), drags its ``fc`` with it."""
    n = max((s.rows for r in runs for s in r.segments), default=1)
    fl = _Flows.of(p, runs[0].T, n, delay)
    return [_projected(r, r.segments, fl)[1] if r.segments else p.fc for r in runs]


def _toml_number(v) -> str:
    """A number as TOML writes it: an int as an int, every float (numpy's too) as its shortest repr,
    ``nan``/``inf`` as TOML spells them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    v = float(v)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def _once(runsets) -> tuple[list, list]:
    """The sets with each folder once (a set given twice would count every run twice and make the
    intervals sqrt(2) too narrow), and the folders given more than once."""
    seen, out, repeated = set(), [], []
    for rs in runsets:
        key = Path(rs.path).resolve()
        if key in seen:
            repeated.append(str(rs.path))
            continue
        seen.add(key)
        out.append(rs)
    return out, repeated


def _by_set(items) -> dict:
    """Fits or replays grouped by their run set's name (the ``SET`` of their ``SET/run_NNN`` label)."""
    out: dict = {}
    for item in items:
        out.setdefault(item.label.rsplit("/", 1)[0], []).append(item)
    return out


def _refuse_sets_left_out(fits: list) -> None:
    """FitError when every run of a set is left out for parameters far from the other runs': that
    set is another plant, not an outlier run (:func:`_leave_out_outliers`)."""
    by_set = _by_set(fits)
    far = {
        name: fs
        for name, fs in by_set.items()
        if len(by_set) > 1 and all(f.why_left_out and "from the runs' median" in f.why_left_out for f in fs)
    }
    if far:
        named = "; ".join(f"{name} ({fs[0].why_left_out})" for name, fs in sorted(far.items()))
        raise FitError(
            f"these run sets cannot be one plant: every run of {named} is far from the other sets' "
            "runs; identify each plant's sets apart"
        )


def _refuse_other_plants(kept: list, replays: list, fit_rms: list) -> None:
    """FitError naming the sets that are not the plant the other sets are.

    With :data:`ONE_PLANT_RUNS` kept runs or more in every set, the test is on the runs' own
    fits of J1, J2 and k: each set's against the other sets' (Mann–Whitney, two-sided), Holm's
    adjustment over every set and parameter, refused at :data:`ONE_PLANT_ALPHA`. Its yardstick is
    the runs' own scatter (encoder resolution, friction scatter and the run's length all act
    through it), so a set of one plant is refused at most that often, whatever the plant and the
    move; a stiffness 5 % apart is refused from five runs a set (``bench_mixed_plants.py``).
    Smaller sets are checked by their replays on the pooled plant instead: a median rms above
    :data:`REPLAY_SET_LIMIT` counts and :data:`REPLAY_SET_FACTOR` times the fits' noise."""
    by_fit = _by_set(kept)
    if len(by_fit) > 1 and min(len(v) for v in by_fit.values()) >= ONE_PLANT_RUNS:
        _refuse_by_ranks(by_fit)
        return
    by_set = {name: [r.rms_counts for r in rs] for name, rs in _by_set(replays).items()}
    noise = float(np.median(fit_rms)) if fit_rms else 0.0
    limit = max(REPLAY_SET_LIMIT, REPLAY_SET_FACTOR * noise)
    medians = {name: float(np.median(v)) for name, v in by_set.items()}
    bad = {name: m for name, m in medians.items() if m > limit}
    if bad:
        named = ", ".join(f"{name} ({m:.3g} counts)" for name, m in sorted(bad.items()))
        good = ", ".join(f"{name} ({m:.3g})" for name, m in sorted(medians.items()) if name not in bad) or "none"
        raise FitError(
            f"these run sets cannot be one plant: replayed on the pooled plant, the runs of {named} "
            f"miss their records by a median rms above {limit:.3g} counts (the fits' noise is "
            f"{noise:.3g} counts; the others: {good}); identify each plant's sets apart"
        )


def _refuse_by_ranks(by_fit: dict) -> None:
    """The ranks half of :func:`_refuse_other_plants`: FitError naming every set whose runs' own
    J1, J2 or k differ from the other sets' runs beyond the family-wise :data:`ONE_PLANT_ALPHA`."""
    from scipy import stats

    from twomass.analysis.inference import holm

    tests = []
    for name, fits in sorted(by_fit.items()):
        others = [f for other, fs in by_fit.items() if other != name for f in fs]
        for key in SHARED:
            mine = np.array([f.values[key] for f in fits])
            rest = np.array([f.values[key] for f in others])
            p = float(stats.mannwhitneyu(mine, rest, alternative="two-sided").pvalue)
            tests.append((name, key, p, float(np.median(mine) / np.median(rest) - 1.0)))
    adjusted = holm([t[2] for t in tests])
    far = sorted(((t, q) for t, q in zip(tests, adjusted, strict=True) if q <= ONE_PLANT_ALPHA),
                 key=lambda tq: (tq[1], tq[0][2]))  # the clearest first
    if far:
        named = "; ".join(f"{name}: {key} {100 * off:+.2g} % (p {q:.2g})" for (name, key, _, off), q in far)
        raise FitError(
            f"these run sets cannot be one plant: the runs' own fits differ from the other sets' ({named}; "
            f"Mann–Whitney of each set against the others, Holm-adjusted over {len(tests)} tests: sets of "
            f"one plant are refused {100 * ONE_PLANT_ALPHA:g} % of the time); identify each plant's sets apart"
        )


# -- break-away ramps ----------------------------------------------------------------
#: Fewest samples of a default break-away ramp (:func:`breakaway_profile`).
RAMP_SAMPLES = 100
#: How far a run of :func:`breakaway_for` that breaks away at the ramp's top slides at least, rad.
RAMP_TRAVEL = 0.1

def breakaway_profile(
    fs_guess: float,
    T: float,
    umax: float,
    duration: float | None = None,
    top: float = 1.6,
    hold: float = 0.0,
) -> np.ndarray:
    """A torque ramp from 0 to ``min(top * fs_guess, umax)`` over ``duration`` s, then that top
    held ``hold`` s, sampled every ``T`` s, N·m.

    ``duration`` defaults to 0.5 s or ``RAMP_SAMPLES`` periods, the longer, so the ramp's steps
    stay 1.6 % of ``fs_guess`` or finer at any period. :func:`breakaway_for` sizes ``hold`` from
    the plant.

    Played as a run set, each run brackets its static friction to one ramp step
    (1.6 % of ``fs_guess`` at the defaults), and its slide and stop
    (one break-away, one stop under zero torque, then the free swing of
    inertia 2) fit ``J1, J2, k, fc`` without the grazing stops of a
    minimum-time maneuver. A static friction above ``top * fs_guess`` never
    breaks away: the run says so.
    """
    if duration is None and isinstance(T, int | float) and not isinstance(T, bool):
        duration = max(0.5, RAMP_SAMPLES * T)
    for name, v in (("fs_guess", fs_guess), ("T", T), ("umax", umax), ("duration", duration), ("top", top)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
            raise ValueError(f"breakaway_profile: {name} must be a positive number, got {v!r}")
    if isinstance(hold, bool) or not isinstance(hold, int | float) or not (math.isfinite(hold) and hold >= 0):
        raise ValueError(f"breakaway_profile: hold must be a number of seconds >= 0, got {hold!r}")
    if duration < 20 * T:
        raise ValueError(f"breakaway_profile: duration {duration} s is under 20 samples of {T} s")
    n, held = int(round(duration / T)), int(round(hold / T))
    peak = min(top * fs_guess, umax)
    return np.concatenate([np.linspace(0.0, peak, n + 1)[1:], np.full(held, peak)])


def breakaway_for(params: Parameters, T: float, umax: float, travel: float = RAMP_TRAVEL) -> np.ndarray:
    """:func:`breakaway_profile` for ``params``' static friction, its top held long enough that a
    run breaking away at the top still slides ``travel`` rad (the two inertias as one under the
    top torque less ``fc``), N·m per sample of ``T`` s.

    Without the hold a heavy plant's runs that break away late slide too little to fit (J1 2e-4,
    J2 5e-4 kg·m²: some moved under 20 counts); held for a fixed time instead, a light one's slide
    so far that the disk's warp, which the model lacks, spoils their replay.
    """
    top = min(1.6 * params.fs, umax)
    excess = top - params.fc
    hold = math.sqrt(2 * travel * (params.J1 + params.J2) / excess) if excess > 0 else 0.0
    return breakaway_profile(params.fs, T, umax, hold=hold)


# -- designing for what was learned ---------------------------------------------------
#: A parameter's range is used in a minimax design when it is at least this wide (relative half-width).
MINIMAX_MIN_RANGE = 0.02
#: Widest range or band sized from a spread (relative half-width).
MAX_SPREAD_RANGE = 0.3


def spread_ranges(path) -> dict:
    """The ranges ``design --for-spread`` uses for a learned plant file, and why.

    Each of ``k, J1, J2``: half-width two run-to-run standard deviations (where
    95 % of the runs' plants lie), at least the pooled 95 % interval, at most
    ``MAX_SPREAD_RANGE``. The friction band: two standard deviations of the
    per-run ``fc`` (and of ``fs`` when identified), the larger. A minimax
    design over the plant ranges is used when one of them reaches
    ``MINIMAX_MIN_RANGE``, with the friction band on every sampled plant when
    the band is not 0 (:mod:`twomass.design.minimax`); the JSON says which was
    applied and why.

    Returns
    -------
    dict
        ``robust_range`` ({name: relative half-width}), ``friction_range``
        (relative), ``applied`` (``"robust_range"``, ``"friction_range"``, both
        as ``"robust_range+friction_range"``, or ``"nominal"``),
        ``why`` (one sentence per range) and ``source`` (the file).

    Raises
    ------
    ValueError
        When the file has no ``[identified]`` spread (it did not come from ``identify --from-runs``).
    """
    from twomass.plant.model import Parameters

    learned = identified_table(path)
    spread, ci = learned.get("spread", {}), learned.get("ci95", {})
    if not spread:
        raise ValueError(
            f"params file {path} has no [identified] spread: --for-spread needs a plant learned by "
            "twomass identify --from-runs"
        )
    params = Parameters.from_toml(path)
    why, ranges = {}, {}
    for k in SHARED:
        s = spread.get(k)
        if s is None:
            continue
        rel_std = float(s["std"]) / float(s["mean"])
        rel_ci = float(ci.get(k, 0.0)) / getattr(params, k)
        wanted = max(2 * rel_std, rel_ci)
        r = min(MAX_SPREAD_RANGE, wanted)
        ranges[k] = round(r, 4)
        why[k] = (
            f"2 x run-to-run std {100 * rel_std:.2g} % (95 % interval {100 * rel_ci:.2g} %) over {s['n']} runs"
        ) + (
            f"; capped at {100 * MAX_SPREAD_RANGE:g} % (the runs ask ±{100 * wanted:.3g} %: a spread this wide "
            "is more than one plant, or a fit that failed)"
            if wanted > MAX_SPREAD_RANGE
            else ""
        )
    band_terms = {}
    for k in ("fc", "fs"):
        s = spread.get(k)
        if s is not None and (k == "fc" or learned.get("fs_identified")):
            band_terms[k] = 2 * float(s["std"]) / float(s["mean"])
    friction = round(min(MAX_SPREAD_RANGE, max(band_terms.values(), default=0.0)), 4)
    why["friction"] = (
        ", ".join(f"2 x {k} std {100 * v / 2:.2g} %" for k, v in band_terms.items()) or "no spread"
    )
    robust = {k: r for k, r in ranges.items() if r >= MINIMAX_MIN_RANGE}
    applied = (
        "+".join(name for name, used in (("robust_range", robust), ("friction_range", friction > 0)) if used)
        or "nominal"
    )
    parts = []
    if robust:
        parts.append(
            f"the plant varies by {', '.join(f'{k} ±{100 * r:g} %' for k, r in robust.items())} "
            f"(>= {100 * MINIMAX_MIN_RANGE:g} %): minimax over it"
        )
    else:
        parts.append(f"no plant parameter varies by {100 * MINIMAX_MIN_RANGE:g} % or more: no minimax range")
    if friction > 0:
        parts.append(
            f"the friction band ±{100 * friction:g} %" + (" on every plant of the range" if robust else "")
        )
    else:
        parts.append("no friction spread: no band")
    why["applied"] = "; ".join(parts)
    return {
        "source": str(path),
        "robust_range": robust,
        "plant_ranges": ranges,
        "friction_range": friction,
        "applied": applied,
        "why": why,
    }
