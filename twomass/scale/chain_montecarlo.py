"""Monte Carlo for a chain of n disks: every profile on the same drawn chains, by the batched exact
chain simulator (:mod:`twomass.plant.chain_batch`).

>>> mc = chain_monte_carlo([Profile("lp", u, 5e-3, 1.0)], chain, plants=10_000, seed=0,
...                        spread={"k": 0.03})                                # doctest: +SKIP
>>> mc.percentiles()                                                           # doctest: +SKIP

The chains are drawn once, for all profiles, from one generator of ``seed``: every friction disk's
Coulomb and static friction scatter apart as the chain's virtual runs do
(:class:`twomass.plant.chain_experiments.ChainVariation`, 10 % each), then the springs and the
inertias by the given relative spreads and offsets (``k`` every spring, each drawn apart; ``k2`` one
spring; ``J`` every disk; ``J3`` one disk), kept above 5 % of the model's. The draws do not depend
on the batch size or the number of workers.

Measured per chain and profile: every disk's final error at ``t_end`` (rad, and % of θf), the last
disk's residual vibration (its angle peak to peak at the samples from tf on, rad), every spring's
residual torque peak to peak (N·m), the largest spring torque (N·m), and the times disk 1 (the
design's friction disk) sticks before the end of the move.
"""

from __future__ import annotations

import math
import time

import numpy as np

from twomass.plant.chain import Chain
from twomass.plant.chain_batch import ChainBatch, simulate_chain_batch
from twomass.scale.montecarlo import MonteCarloResult, run_batches, table_of

__all__ = ["chain_monte_carlo", "draw_chains", "chain_measures", "check_scatter", "spread_names", "BATCH"]

#: Chains per batch unless told: about 2 kB a three-disk chain of work arrays.
BATCH = 10_000


def spread_names(n: int) -> tuple[str, ...]:
    """What a chain's spread or offset may name: ``k`` (every spring), ``k1 … k(n-1)``, ``J`` (every
    disk), ``J1 … Jn``."""
    return ("k", *(f"k{i}" for i in range(1, n)), "J", *(f"J{i}" for i in range(1, n + 1)))


def chain_measures(n: int) -> dict:
    """measure -> (label, unit) of a chain's summary."""
    out = {f"error{i}_pct": (f"final error of disk {i}", "% of theta_f") for i in range(1, n + 1)}
    out["residual_rad"] = (f"residual vibration of disk {n}, θ{_sub(n)} p-p after tf", "rad")
    out |= {f"spring{i}_p2p": (f"residual torque of spring {i} p-p after tf", "N·m") for i in range(1, n)}
    out["peak_spring"] = ("peak spring torque", "N·m")
    return out


def _sub(n: int) -> str:
    return str(n).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def draw_chains(chain: Chain, size: int, seed: int, spread: dict | None = None, offset: dict | None = None,
                variation=None) -> ChainBatch:
    """``size`` chains around ``chain``: friction scattered per disk as ``variation``'s (default the
    chain's virtual runs'), then springs and inertias offset by ``offset`` and scattered by
    ``spread`` (relative; names from :func:`spread_names`), at least 5 % of the model's.

    Drawn in a fixed order from ``default_rng(seed)``, all chains at once: every friction disk's fc
    then fs, then every spring's factor, then every disk's.
    """
    from twomass.plant.chain_experiments import ChainVariation

    n, v = chain.n, ChainVariation() if variation is None else variation
    spread, offset = _per_element(chain, spread or {}, "spread"), _per_element(chain, offset or {}, "offset")
    rng = np.random.default_rng(seed)
    fc, fs = np.tile(np.array(chain.fc), (size, 1)), np.tile(np.array(chain.fs), (size, 1))
    for i in range(n):
        if chain.fc[i] or chain.fs[i]:
            fc[:, i] = np.maximum(0.0, chain.fc[i] * (1 + v.fc_spread * rng.standard_normal(size)))
            fs[:, i] = np.maximum(fc[:, i], chain.fs[i] * (1 + v.fs_spread * rng.standard_normal(size)))
    arrays = {"fc": fc, "fs": fs}
    for name, count in (("k", n - 1), ("J", n)):
        values = np.tile(np.array(getattr(chain, name)), (size, 1))
        for i in range(count):
            key = f"{name}{i + 1}"
            s, o = spread.get(key, 0.0), offset.get(key, 0.0)
            if s or o:
                factor = (1.0 + o) * (1 + s * rng.standard_normal(size)) if s else np.full(size, 1.0 + o)
                values[:, i] *= np.maximum(factor, 0.05)
        arrays[name] = values
    return ChainBatch.around(chain, **arrays)


def check_scatter(chain: Chain, spread: dict, offset: dict) -> None:
    """Refuse a spread or offset that names no element of ``chain``, an element twice, or a value out
    of range (spreads 0 .. 0.3, offsets −0.5 .. 0.5), naming it: before any draw."""
    _per_element(chain, spread, "spread")
    _per_element(chain, offset, "offset")


def _per_element(chain: Chain, given: dict, what: str) -> dict:
    """``{"k": s}`` as every spring's ``k1 … ``, ``{"J": s}`` as every disk's; checked."""
    names, out = spread_names(chain.n), {}
    for name, value in given.items():
        if name not in names:
            raise ValueError(f"plant {what}: {name!r} is not one of {', '.join(names)} (a chain of {chain.n} disks)")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"plant {what}: {name} must be a number, got {value!r}")
        low, high = (0.0, 0.3) if what == "spread" else (-0.5, 0.5)
        if not low <= value <= high:
            raise ValueError(f"plant {what}: {name}={value!r} is outside {low:g} .. {high:g} (relative)")
        count = chain.n - 1 if name == "k" else chain.n
        keys = [f"{name}{i}" for i in range(1, count + 1)] if name in ("k", "J") else [name]
        for key in keys:
            if key in out:
                raise ValueError(f"plant {what}: {key} is given twice ({key[0]} and {key} both name it)")
            out[key] = float(value)
    return out


def play_chain_batch(profiles: list, chains: ChainBatch, settle: float) -> dict:
    """Every profile on every chain of one batch (on a Dask worker, or here): columns of the table."""
    cols: dict = {}
    size, n = len(chains), chains.n
    for index, p in enumerate(profiles):
        out = simulate_chain_batch(chains, p.u, p.T, t_end=p.tf + settle, after=p.tf)
        part = {"profile": np.full(size, index, dtype=np.int16)}
        for i in range(n):
            error = out.final[:, i] - p.theta_f
            part |= {f"error{i + 1}_rad": error, f"error{i + 1}_pct": 100.0 * error / p.theta_f}
        part["residual_rad"] = out.extra["theta_last_p2p"]
        part |= {f"spring{i + 1}_p2p": out.extra["spring_p2p"][:, i] for i in range(n - 1)}
        part["peak_spring"] = out.extra["peak_spring"].max(axis=1)
        part["sticks"] = out.stops_before(p.tf - p.T, disk=1)
        part["failed"] = np.isin(np.arange(size), list(out.failed))
        for k, v in part.items():
            cols.setdefault(k, []).append(v)
    return {k: np.concatenate(v) for k, v in cols.items()}


def chain_monte_carlo(
    profiles: list,
    chain: Chain,
    *,
    plants: int,
    seed: int = 0,
    spread: dict | None = None,
    offset: dict | None = None,
    variation=None,
    settle: float = 1.0,
    batch: int = BATCH,
    scheduler=None,
    n_workers: int | None = None,
    progress=None,
    on_batch=None,
) -> MonteCarloResult:
    """Play every profile on the same ``plants`` chains drawn around ``chain`` (:func:`draw_chains`).

    Parameters
    ----------
    profiles : list of Profile
        Torques on disk 1 (N·m) at their steps (s), each with its θf (rad).
    chain : Chain
        The chain the draws centre on.
    plants : int
        How many chains.
    seed : int
        Seed of the draws.
    spread, offset : dict, optional
        Relative standard deviations and offsets of springs and inertias (:func:`spread_names`).
    variation : ChainVariation, optional
        The friction's scatter (default the chain's virtual runs').
    settle : float
        Time simulated after each profile, s.
    batch : int
        Chains simulated together.
    scheduler, n_workers, progress, on_batch
        As :func:`twomass.scale.montecarlo.monte_carlo`'s.

    A KeyboardInterrupt stops between batches: the result then holds the batches done
    (``complete`` False).
    """
    from twomass.core import limits
    from twomass.plant.chain_experiments import ChainVariation, chain_params

    limits.check_count("plants", plants, limits.MAX_PLANTS)
    limits.check_count("batch", batch, limits.MAX_PLANTS)
    names = [p.name for p in profiles]
    if not profiles or len(set(names)) != len(names):
        raise ValueError(f"chain_monte_carlo: give one or more profiles with different names, got {names}")
    v = ChainVariation() if variation is None else variation
    drawn = draw_chains(chain, plants, seed, spread, offset, v)
    slices = [slice(i, min(i + batch, plants)) for i in range(0, plants, batch)]
    t0 = time.perf_counter()
    parts, complete = run_batches(play_chain_batch, profiles, drawn, slices, settle, scheduler, n_workers,
                                  progress, on_batch)
    measures = chain_measures(chain.n)
    n = chain.n
    table = table_of(parts, slices, profiles,
                     [*(f"error{i}_rad" for i in range(1, n + 1)), *measures, "sticks", "failed"])
    meta = {
        "n_disks": n,
        "chain": chain.arrays(),
        "plant": chain_params(chain),
        "plants": plants,
        "seed": seed,
        "spread": dict(spread or {}),
        "offset": dict(offset or {}),
        "friction_scatter": {"fc_spread": v.fc_spread, "fs_spread": v.fs_spread},
        "settle_s": settle,
        "batch": batch,
        "profiles_played": [{"name": p.name, "T": p.T, "theta_f": p.theta_f, "tf": p.tf} for p in profiles],
    }
    return MonteCarloResult(table, _plants_frame(drawn), meta, complete, time.perf_counter() - t0, len(parts),
                            measures=measures, friction_disk="disk 1")


def _plants_frame(drawn: ChainBatch):
    """The drawn chains, one row each: ``J1 … Jn``, ``k1 …``, ``c1 …``, ``b1 …``, ``fc1 …``, ``fs1 …``."""
    import pandas as pd

    frame = pd.DataFrame({"plant": np.arange(len(drawn))})
    for name in ("J", "k", "c", "b", "fc", "fs"):
        values = getattr(drawn, name)
        for i in range(values.shape[1]):
            frame[f"{name}{i + 1}"] = values[:, i]
    return frame

