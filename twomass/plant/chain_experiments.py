"""Virtual runs of a chain: friction scatter per run, one encoder per disk, stored as a run set.

Each run draws its friction (every disk with friction scattered apart, seeded per run as the
two-mass virtual runs are: :func:`twomass.plant.experiments.run_rng`), is simulated exactly (by the
batched chain simulator, 25 runs at a time: :func:`twomass.plant.chain_batch.simulate_chain_batch`,
whose numbers are :func:`twomass.plant.chain_simulate.simulate_chain`'s to rounding) and logged at
the profile's period with every disk's angle as its encoder reads it. The run set is the two-mass one
(:mod:`twomass.storage.runs`) with one angle column per disk, ``theta1 … thetan``; its
``runset.json`` names the chain (``n_disks``, ``chain``: the arrays) and its ``params`` are the
chain's numbers by name (``J1 … Jn``, ``k1 … k(n-1)``, ``fc1``, ``fs1``, …).

Not modelled for chains (the two-mass virtual runs have them): the warped brake disk, timing
jitter, amplifier saturation and plant errors; :class:`ChainVariation` has no field for them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from twomass.plant.chain import ARRAYS, Chain
from twomass.plant.experiments import new_run_indices, quantize, run_rng
from twomass.storage.runs import RunSet, RunWriter, create_runset, load, writer_lock

__all__ = ["ChainVariation", "chain_experiments", "chain_params", "chain_of_set", "draw_chain_friction"]


@dataclass(frozen=True)
class ChainVariation:
    """How one virtual run of a chain differs from the design model.

    Parameters
    ----------
    fc_spread, fs_spread : float
        Relative standard deviation of each friction disk's Coulomb and static friction, drawn
        apart for every disk and run (as the two-mass virtual rig's, 0.10).
    counts_per_rev : int
        Encoder resolution of every disk (0: no quantisation; the two-mass virtual rig's 8192).
    settle : float
        Time logged after the profile ends, s.
    """

    fc_spread: float = 0.10
    fs_spread: float = 0.10
    counts_per_rev: int = 8192
    settle: float = 1.0

    def __post_init__(self):
        for name in ("fc_spread", "fs_spread", "settle"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {value!r}")
        if isinstance(self.counts_per_rev, bool) or not isinstance(self.counts_per_rev, int) or self.counts_per_rev < 0:
            raise ValueError(f"counts_per_rev must be a non-negative integer, got {self.counts_per_rev!r}")


def draw_chain_friction(chain: Chain, variation: ChainVariation, rng) -> tuple[tuple, tuple, dict]:
    """One run's friction per disk: ``(fc, fs, record)``, N·m; ``fs ≥ fc ≥ 0`` kept on every disk.

    Disks without friction draw nothing, so the draws of a chain with friction on disk 1 alone are
    the two-mass virtual rig's first two (its fc and fs)."""
    fc, fs = list(chain.fc), list(chain.fs)
    record = {}
    for i in range(chain.n):
        if not (chain.fc[i] or chain.fs[i]):
            continue
        fc[i] = max(0.0, chain.fc[i] * (1 + variation.fc_spread * rng.standard_normal()))
        fs[i] = max(fc[i], chain.fs[i] * (1 + variation.fs_spread * rng.standard_normal()))
        record.update({f"fc{i + 1}": fc[i], f"fs{i + 1}": fs[i]})
    return tuple(fc), tuple(fs), record


def chain_params(chain: Chain) -> dict:
    """The chain's numbers by name (``J1 … Jn`` N·m·s², ``k1 …`` N·m/rad, ``c1 …``, ``b1 …``, ``fc1 …``,
    ``fs1 …`` N·m): a run set's ``params``."""
    out = {f"J{i + 1}": v for i, v in enumerate(chain.J)}
    out |= {f"k{i + 1}": v for i, v in enumerate(chain.k)} | {f"c{i + 1}": v for i, v in enumerate(chain.c)}
    out |= {f"b{i + 1}": v for i, v in enumerate(chain.b)}
    out |= {f"fc{i + 1}": v for i, v in enumerate(chain.fc)} | {f"fs{i + 1}": v for i, v in enumerate(chain.fs)}
    return {key: float(v) for key, v in out.items()}


def chain_of_set(runset: RunSet) -> Chain | None:
    """The chain a run set was played on (its ``chain`` record), or None for a two-mass set."""
    record = runset.meta.get("chain")
    if not isinstance(record, dict):
        return None
    try:
        return Chain(**{key: record[key] for key in ARRAYS})
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"run set {runset.path}: its chain record is not a chain ({exc})") from None


def run_columns(n: int) -> tuple[str, ...]:
    """A chain run's CSV columns: ``t``, every encoder angle (rad), ``u`` (N·m), the true angles
    and velocities (rad, rad/s; what no encoder sees, kept for the analysis of the simulation)."""
    thetas = tuple(f"theta{i}" for i in range(1, n + 1))
    return ("t", *thetas, "u", *(f"{c}_true" for c in thetas), *(f"omega{i}" for i in range(1, n + 1)))


def chain_experiments(
    chain: Chain,
    u,
    T: float,
    *,
    theta_f: float,
    runs: int,
    seed: int,
    out,
    variation: ChainVariation | None = None,
    design: dict | None = None,
    progress: bool = False,
) -> RunSet:
    """Play the profile ``runs`` times on the virtual chain and store the run set in ``out``.

    Parameters
    ----------
    chain : Chain
        The plant (its friction levels the centre of the scatter).
    u : array_like
        Torque profile, N·m, step ``T`` (s).
    theta_f : float
        Target angle of every disk, rad (stored; the analysis reads it).
    runs, seed : int
        Number of runs and the set's seed (run i draws from ``run_rng(seed, i)``).
    out : path-like
        Run set directory: new or empty (a set of the same profile and chain gets the runs after
        its last one). Nothing on disk is replaced.
    variation : ChainVariation, optional
    design : dict, optional
        The profile's chain design record (``design --out``'s ``.chain.json``), stored as the
        set's ``design``.
    progress : bool
        A tqdm bar over the runs.
    """
    variation = variation or ChainVariation()
    if isinstance(theta_f, bool) or not isinstance(theta_f, int | float) or not math.isfinite(theta_f) or theta_f == 0:
        raise ValueError(f"theta_f must be a finite, non-zero target angle (rad), got {theta_f!r}")
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs must be a positive integer, got {runs!r}")
    u = np.asarray(u, dtype=float)
    out = Path(out)
    meta = {"n_disks": chain.n, "chain": chain.arrays(),
            "variation": asdict(variation), "seed": seed, "theta_f": theta_f, "tf_design": len(u) * T,
            "log_period": T, "runs_planned": runs, **({"design": _design_summary(design)} if design else {})}
    create_runset(out, source="virtual", profile_t=np.arange(len(u)) * T, profile_u=u, T=T,
                  params=chain_params(chain), extra=meta, existing="append")
    with writer_lock(out):
        played = _Played(chain, u, T, variation, seed)
        for i in new_run_indices(out, runs, progress, out.name):
            _write(out, i, seed, chain, u, T, variation, played.run(i, runs))
    return load(out)


def _design_summary(design: dict) -> dict:
    keys = ("theta_f", "umax", "T", "robust", "tf", "N", "certificate", "plant_name")
    return {key: design[key] for key in keys if key in design}


class _Played:
    """The runs simulated :data:`CHUNK` at a time by the batched chain simulator (each run's friction
    drawn from its own ``run_rng(seed, i)``, as one at a time): a run is written as soon as its chunk
    is done, so an interruption keeps the chunks before it."""

    def __init__(self, chain: Chain, u, T: float, variation: ChainVariation, seed: int):
        self.chain, self.u, self.T, self.variation, self.seed = chain, u, T, variation, seed
        self.first: int | None = None
        self.chunk: dict = {}

    def run(self, i: int, runs: int) -> dict:
        """Run ``i`` of ``runs`` planned: its drawn friction, its states at the samples, its events."""
        if self.first is None:
            self.first = i
        if i not in self.chunk:
            end = min(i + CHUNK, self.first + runs)
            self.chunk = self._simulate(range(i, end))
        return self.chunk.pop(i)

    def _simulate(self, indices: range) -> dict:
        from twomass.plant.chain_batch import ChainBatch, simulate_chain_batch

        draws = [draw_chain_friction(self.chain, self.variation, run_rng(self.seed, i)) for i in indices]
        batch = ChainBatch.around(self.chain, fc=[d[0] for d in draws], fs=[d[1] for d in draws])
        tf = len(self.u) * self.T
        out = simulate_chain_batch(batch, self.u, self.T, t_end=tf + self.variation.settle, states=True)
        t = _sample_instants(self.T, float(out.t[-1]))
        if np.abs(out.t[: t.size] - t).max() > 1e-9:
            raise RuntimeError("the batched runs' instants are off the sample grid")  # a bug, not an input
        runs = {}
        for j, i in enumerate(indices):
            disks = [d + 1 for d in np.nonzero(batch.friction()[j])[0]]
            runs[i] = {"drawn": draws[j][2], "t": t, "x": out.x[j, : t.size],
                       "events": len(out.events_of(j)), "reversed": bool(out.reversed[j, 0]),
                       "stops": {f"disk{d}": int(out.stops_before(tf - 1e-9, disk=d)[j]) for d in disks}}
        return runs


#: Runs simulated together.
CHUNK = 25


def _sample_instants(T: float, t_end: float) -> np.ndarray:
    """The logged instants: every multiple of ``T`` (s) up to ``t_end`` (as ``ChainTrajectory.resample``)."""
    times = np.arange(0.0, t_end + T * 1e-9, T)
    return times[times <= t_end + 1e-12]


def _write(out: Path, i: int, seed: int, chain: Chain, u, T: float, variation: ChainVariation, run: dict) -> None:
    """Run ``i``: every encoder at ``T`` (quantised), the held torque, the true states; written."""
    t, x = run["t"], run["x"]
    held = np.r_[u, 0.0][np.minimum(np.floor(t / T + 1e-9).astype(int), len(u))]
    n = chain.n
    angles = quantize(x[:, :n], variation.counts_per_rev)
    with RunWriter(out, i, run_columns(n), meta={"seed": [seed, i], "friction": run["drawn"]}) as w:
        w.extend(np.column_stack([t, angles, held, x]))
        w.finish({"events": run["events"], "stops_before_tf_true": run["stops"], "reversed_true": run["reversed"]})
