"""Virtual experiments: a profile simulated exactly on plants with run-to-run scatter, stored like rig runs.

Each run draws its own friction (normal scatter of ``fc`` and ``fs`` and a
warped-disk phase), plays the profile (optionally saturated, with timing
jitter), and logs what an encoder pair would read (8192 counts/rev) at the
hardware period.  Runs are written in the same run-set format as hardware
runs (:mod:`twomass.storage.runs`).  Everything is seeded: run ``i`` of seed ``s``
uses ``numpy.random.default_rng([s, i])``, so a set is reproducible run by run.

Common random numbers: a run's draws (:func:`draw_run`) are a function of the seed and the
run's index in its set, never of its place in one stream.  Run ``i`` of every profile played
with one seed — here, or on the virtual rig (:class:`twomass.rig.virtual_rig.VirtualRig`) —
meets the same friction and plant, so two designs can be compared run by run
(:mod:`twomass.analysis.paired`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from twomass.plant.model import Parameters
from twomass.plant.simulate import Friction, Trajectory, simulate
from twomass.storage.runs import RunSet, RunWriter, create_runset, load, next_index, writer_lock

__all__ = [
    "Variation",
    "draw_friction",
    "draw_run",
    "true_plant",
    "virtual_run",
    "virtual_experiments",
    "virtual_set_meta",
    "new_run_indices",
    "quantize",
]

#: Plant parameters a virtual run may get wrong (``Variation.<name>_offset`` / ``_spread``).
PLANT_ERRORS = ("k", "J1", "J2")


@dataclass(frozen=True)
class Variation:
    """How one virtual run differs from the design model.

    Parameters
    ----------
    fc_spread, fs_spread : float
        Relative standard deviation of the per-run Coulomb and static friction.
    warp : float
        Relative amplitude of the once-per-revolution friction variation
        (``fc(theta) = fc*(1 + warp*sin(theta + phase))``, random phase per run).
    counts_per_rev : int
        Encoder resolution (0: no quantisation).
    saturation : float or None
        Amplifier limit, N·m: torques beyond it are clipped.
    jitter : float
        Relative standard deviation of each sample's actual duration.
    settle : float
        Time logged after the profile ends, s.
    k_offset, J1_offset, J2_offset : float
        Plant error: the true stiffness and inertias are the design model's
        times ``1 + offset`` in every run (e.g. ``k_offset = -0.1``: a spring
        10 % softer than designed for), > -0.9.
    k_spread, J1_spread, J2_spread : float
        Relative standard deviation of the true stiffness and inertias from
        run to run, around the offset plant (drawn after the friction, so a
        set without plant scatter draws exactly what it drew before).
    """

    fc_spread: float = 0.10
    fs_spread: float = 0.10
    warp: float = 0.05
    counts_per_rev: int = 8192
    saturation: float | None = None
    jitter: float = 0.0
    settle: float = 1.0
    k_offset: float = 0.0
    J1_offset: float = 0.0
    J2_offset: float = 0.0
    k_spread: float = 0.0
    J1_spread: float = 0.0
    J2_spread: float = 0.0

    def __post_init__(self):
        for name in PLANT_ERRORS:
            v = getattr(self, f"{name}_offset")
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and -0.9 < v <= 10)
            ):
                raise ValueError(f"{name}_offset must be a relative error in (-0.9, 10], got {v!r}")
            v = getattr(self, f"{name}_spread")
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and 0 <= v <= 0.3)
            ):
                raise ValueError(f"{name}_spread must be a relative deviation in [0, 0.3], got {v!r}")
        for name in ("fc_spread", "fs_spread", "warp", "jitter", "settle"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        if self.warp >= 1:
            raise ValueError(f"warp must be below 1, got {self.warp!r}")
        if self.counts_per_rev < 0:
            raise ValueError(f"counts_per_rev must be non-negative, got {self.counts_per_rev!r}")

    @classmethod
    def paper(cls) -> Variation:
        """The virtual rig that reproduces the paper's 25-run ranges: the true spring 10 % softer
        than the design model, friction scatter 5 % (fc and fs), the 5 % warped disk.

        Found by ``scripts/search_paper_rig.py``, a grid of stiffness errors (-15 … +5 %) and
        scatters (0 … 10 %), Table I at 5 ms, seed 1, 25 runs per design: nominal -7.3 … +21.3 %
        and robust -11.0 … +14.7 % of theta_f, against the paper's about -10 … +20 % and ±10 %
        (9.7 points in all from them; the default rig, 10 % scatter and the model's spring: 47).
        What the paper's picture needs to hold: a spring error the robust design is for, and less
        friction scatter than the default's.
        """
        return cls(fc_spread=0.05, fs_spread=0.05, k_offset=-0.1)

    @classmethod
    def none(cls) -> Variation:
        """No variation at all: the virtual run is the nominal simulation."""
        return cls(0.0, 0.0, 0.0, 0, None, 0.0)


def quantize(theta, counts_per_rev: int):
    """Angle as an encoder reads it (rad), rounded to whole counts."""
    if not counts_per_rev:
        return np.asarray(theta, dtype=float)
    q = 2 * math.pi / counts_per_rev
    return np.round(np.asarray(theta) / q) * q


def draw_friction(params: Parameters, variation: Variation, rng) -> Friction:
    """Per-run friction: scattered levels (kept ``fs >= fc >= 0``) and a random warp phase."""
    fc = max(0.0, params.fc * (1 + variation.fc_spread * rng.standard_normal()))
    fs = max(fc, params.fs * (1 + variation.fs_spread * rng.standard_normal()))
    phase = float(rng.uniform(0, 2 * math.pi))
    return Friction(fc, fs, variation.warp, phase)


def true_plant(params: Parameters, variation: Variation, rng=None) -> Parameters:
    """The plant a run really has: the design model with the variation's offsets and, given
    ``rng``, its per-run scatter of stiffness and inertias (kept above 5 % of the design's)."""
    changes = {}
    for name in PLANT_ERRORS:
        factor = 1.0 + getattr(variation, f"{name}_offset")
        spread = getattr(variation, f"{name}_spread")
        if spread and rng is not None:
            factor *= 1.0 + spread * rng.standard_normal()
        if factor != 1.0:
            changes[name] = getattr(params, name) * max(factor, 0.05)
    return params.replace(**changes) if changes else params


def draw_run(params: Parameters, variation: Variation, rng) -> tuple[Friction, Parameters, dict]:
    """One run's draws from ``rng``: its friction, its true plant, and both as a record.

    The order is fixed (friction levels, warp phase, then the plant's scatter), so the same
    generator state gives the same run wherever it is played.  The record holds ``fc``, ``fs``
    (N·m), ``warp``, ``phase`` (rad) and, when the plant differs from ``params``, its ``k``
    (N·m/rad), ``J1`` and ``J2`` (kg·m²).
    """
    fr = draw_friction(params, variation, rng)
    plant = true_plant(params, variation, rng)
    drawn = {"fc": fr.fc, "fs": fr.fs, "warp": fr.warp, "phase": fr.phase}
    if plant is not params:
        drawn.update({name: getattr(plant, name) for name in PLANT_ERRORS})
    return fr, plant, drawn


def run_rng(seed: int, index: int):
    """The generator of run ``index`` of a set played with ``seed``: ``default_rng([seed, index])``."""
    return np.random.default_rng([int(seed), int(index)])


def virtual_run(params: Parameters, u, T: float, variation: Variation, rng) -> tuple[Trajectory, dict]:
    """Simulate one run; returns the trajectory and what was drawn for it (:func:`draw_run`)."""
    fr, plant, drawn = draw_run(params, variation, rng)
    u = np.asarray(u, dtype=float)
    if variation.saturation is not None:
        u = np.clip(u, -variation.saturation, variation.saturation)
    durations = None
    if variation.jitter:
        durations = T * (1 + variation.jitter * rng.standard_normal(len(u)))
        durations = np.maximum(durations, 0.1 * T)
        durations = np.round(durations / (0.01 * T)) * (0.01 * T)  # a grid of T/100 keeps expm cached
    t_end = (durations.sum() if durations is not None else len(u) * T) + variation.settle
    traj = simulate(plant, u, T, t_end=t_end, friction=fr, durations=durations)
    return traj, drawn


def _check_set(theta_f, runs, intent: dict | None) -> None:
    """Refuse a run set's target angle (rad), run count or record of intent before any work."""
    if (
        isinstance(theta_f, bool)
        or not isinstance(theta_f, int | float)
        or not math.isfinite(theta_f)
        or theta_f == 0
    ):
        raise ValueError(f"theta_f must be a finite, non-zero target angle (rad), got {theta_f!r}")
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"runs must be a positive integer, got {runs!r}")
    if intent is not None and intent.get("theta_f") != theta_f:
        raise ValueError(
            f"theta_f = {theta_f!r} rad, but the profile was designed for {intent.get('theta_f')!r} rad"
        )


def virtual_set_meta(variation: Variation, seed: int, theta_f: float, tf: float, log_period: float, runs: int,
                     intent: dict | None) -> dict:
    """What a virtual run set records beside its profile: the variation, the seed, the move (rad),
    the designed end (s), the logging period (s), the runs planned and the record of intent."""
    return {
        "variation": asdict(variation),
        "seed": seed,
        "theta_f": theta_f,
        "tf_design": tf,
        "log_period": log_period,
        "runs_planned": runs,
        **({"intent": dict(intent)} if intent is not None else {}),
    }


def new_run_indices(out: Path, runs: int, progress: bool = False, name: str | None = None):
    """The indices of ``runs`` new runs after the last one in ``out`` (call it holding the set's
    writer lock), under a tqdm bar with ``progress``."""
    first = next_index(out)
    indices = range(first, first + runs)
    if progress:
        from tqdm.auto import tqdm

        indices = tqdm(indices, desc=name or out.name, unit="run")
    return indices


def virtual_experiments(
    params: Parameters,
    u,
    T: float,
    *,
    theta_f: float,
    runs: int = 25,
    seed: int = 0,
    variation: Variation | None = None,
    out: str | Path | None = None,
    log_period: float | None = None,
    name: str | None = None,
    existing: str = "refuse",
    progress: bool = False,
    intent: dict | None = None,
) -> RunSet:
    """Run the profile ``runs`` times on the virtual plant and store the run set.

    Parameters
    ----------
    params : Parameters
        The true plant (friction levels are the centre of the scatter).
    u : array_like
        Torque profile, N·m, step ``T`` (s).
    runs : int
        Number of runs (the paper: 25).
    seed : int
        Seed of the whole set.
    variation : Variation, optional
        Default :class:`Variation` ().
    theta_f : float
        Target angle the profile was designed for, rad (no default: it is the
        user's move; stored in the run set's metadata, read by the analysis).
    out : path-like, optional
        Run set directory; default a temporary directory.
    log_period : float, optional
        Logging period, s (default ``T``).
    existing : {"refuse", "append"}
        A set of this profile already in ``out``: refuse (default) or add the
        runs after its last one.  Nothing on disk is ever replaced or deleted.
    progress : bool
        Show a tqdm bar over the runs (a widget in a notebook).
    intent : dict, optional
        The profile's record of intent (:meth:`twomass.design.intent.Intent.to_dict`),
        stored with the set; its ``theta_f`` must be ``theta_f``.
    """
    import tempfile

    variation = variation or Variation()
    _check_set(theta_f, runs, intent)
    u = np.asarray(u, dtype=float)
    log_period = log_period or T
    out = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="twomass-virtual-"))
    tf = len(u) * T
    create_runset(
        out,
        name=name,
        source="virtual",
        profile_t=np.arange(len(u)) * T,
        profile_u=u,
        T=T,
        params=params.as_dict(),
        extra=virtual_set_meta(variation, seed, theta_f, tf, log_period, runs, intent),
        existing=existing,
    )
    with writer_lock(out):
        indices = new_run_indices(out, runs, progress, name)
        if runs >= BATCHED_RUNS and _batchable(variation, log_period, T, tf):
            _batched_runs(out, indices, params, u, T, variation, seed)
        else:
            for i in indices:
                traj, drawn = virtual_run(params, u, T, variation, run_rng(seed, i))
                smp = traj.resample(log_period)
                _write_run(out, i, seed, drawn, smp.t, smp.x, smp.u, len(traj.events), traj.reversed(), variation)
    rs = load(out)
    return rs


#: Sets of this many runs or more are simulated together (:func:`twomass.plant.batch.simulate_batch`):
#: below it one by one is as fast (Table I, 5 ms: 8 runs 175 ms one by one, 265 ms together; 25
#: runs 478 and 450 ms; the batch's cost is per sample, the one-by-one path's per run).
BATCHED_RUNS = 50

#: The columns of a virtual run's CSV.
RUN_COLUMNS = ("t", "theta1", "theta2", "u", "theta1_true", "theta2_true", "omega1", "omega2")


def _write_run(out, i, seed, drawn, t, x, u_held, events: int, reversed_true: bool, variation) -> None:
    th1 = quantize(x[:, 0], variation.counts_per_rev)
    th2 = quantize(x[:, 1], variation.counts_per_rev)
    with RunWriter(out, i, RUN_COLUMNS, meta={"seed": [seed, i], "friction": drawn}) as w:
        w.extend(np.column_stack([t, th1, th2, u_held, x]))
        w.finish({"events": int(events), "reversed_true": bool(reversed_true)})


def _batchable(variation: Variation, log_period: float, T: float, tf: float) -> bool:
    """Runs the batched simulator serves: no timing jitter (every run on one grid), logged at the
    sample period, ending on a sample (the logged instants are the batch's)."""
    steps = (tf + variation.settle) / T
    return (not variation.jitter and abs(log_period - T) <= 1e-12 * T
            and abs(steps - round(steps)) <= 1e-9 * max(steps, 1.0))


def _batched_runs(out, indices, params, u, T, variation, seed) -> None:
    """Every run's draws as virtual_run takes them, all runs simulated at once
    (:func:`twomass.plant.batch.simulate_batch`), then written one by one (the bar counts those)."""
    from twomass.plant.batch import PlantBatch, simulate_batch

    draws = [draw_run(params, variation, run_rng(seed, i)) for i in _plain(indices)]
    if not draws:
        return
    uu = np.clip(u, -variation.saturation, variation.saturation) if variation.saturation is not None else u
    plants = PlantBatch.of([plant for _, plant, _ in draws], [fr for fr, _, _ in draws])
    res = simulate_batch(plants, uu, T, t_end=len(u) * T + variation.settle)
    held = np.zeros(res.t.size)
    held[: min(len(uu), res.t.size)] = uu[: res.t.size]
    counts, back = res.events_count(), res.reversed()
    t = np.arange(res.t.size) * T  # the logged instants as resample(T) gives them
    for b, i in enumerate(indices):
        _write_run(out, i, seed, draws[b][2], t, res.x[b], held, counts[b], back[b], variation)


def _plain(indices):
    """The run indices without a progress bar's counting (the bar counts the writes)."""
    return list(getattr(indices, "iterable", indices))
