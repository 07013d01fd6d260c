"""Monte Carlo over the plants a lab might really have: every profile on the same drawn plants,
by the batched exact simulator (:mod:`twomass.plant.batch`).

>>> mc = monte_carlo({"nominal": (u1, T, 1.0), "robust": (u2, T, 1.0)}, preset("table1"),
...                  plants=100_000, seed=0, spread={"k": 0.03})           # doctest: +SKIP
>>> mc.percentiles()                                                        # doctest: +SKIP

The plants are drawn once, for all profiles, from one generator of ``seed``: the friction scatters
as the virtual rig's (:class:`twomass.plant.experiments.Variation`: fc and fs 10 %, a 5 % warped
disk with a random phase), and k, J1, J2 scatter by the given relative spreads. The draws do not
depend on the batch size or the number of workers: the same seed gives the same plants and the
same numbers on any machine. Each batch of plants is simulated from rest to ``tf + settle`` and
measured without keeping its states (memory bounded by the batch: about 1 kB a plant).

Measured per plant and profile: the final error of every disk at ``t_end`` (rad, and % of the
profile's theta_f), the residual vibration of the last disk (theta2 peak to peak at the samples
after tf, rad), the residual and peak spring torque (N·m), and the times inertia 1 sticks before
the end of the move.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from twomass.plant.batch import PlantBatch, simulate_batch
from twomass.plant.model import Parameters

__all__ = ["Profile", "MonteCarloResult", "draw_plants", "monte_carlo", "PERCENTILES", "MEASURES", "SPREAD_FIELDS"]

#: The percentiles every summary gives.
PERCENTILES = (1, 5, 25, 50, 75, 95, 99)
#: Fields a plant spread may name (relative standard deviation).
SPREAD_FIELDS = ("k", "J1", "J2")
#: measure -> (label, unit) of the summary.
MEASURES = {
    "error1_pct": ("final error of disk 1", "% of theta_f"),
    "error2_pct": ("final error of disk 2", "% of theta_f"),
    "residual_rad": ("residual vibration of disk 2, θ₂ p-p after tf", "rad"),
    "spring_p2p": ("residual spring torque p-p after tf", "N·m"),
    "peak_spring": ("peak spring torque", "N·m"),
}
#: Plants per batch unless told: about 40 MB of work arrays; on Dask, large enough that a task's
#: overhead is small (2 workers: 1.90x one process at 40 000, 1.65x at 10 000, on 200 000 plants).
BATCH = 40_000


@dataclass(frozen=True)
class Profile:
    """One profile to play: torques ``u`` (N·m) at step ``T`` (s), designed for ``theta_f`` (rad)."""

    name: str
    u: np.ndarray
    T: float
    theta_f: float

    @property
    def tf(self) -> float:
        return len(self.u) * self.T


def draw_plants(params: Parameters, n: int, seed: int, spread: dict | None = None, variation=None) -> PlantBatch:
    """``n`` plants around ``params``: friction scattered as ``variation``'s (default the virtual
    rig's), k, J1, J2 offset as ``variation``'s (``k_offset``, ...) and scattered by ``spread``
    (relative standard deviations; default ``variation``'s ``k_spread``, ...), kept above 5 % of the
    model's.

    Drawn in a fixed order from ``default_rng(seed)`` (fc, fs, the warp's phase, then k, J1, J2),
    all plants at once: the draws do not depend on how the plants are batched later.
    """
    from twomass.plant.experiments import Variation

    spread = dict(spread or {})
    unknown = set(spread) - set(SPREAD_FIELDS)
    if unknown:
        raise ValueError(f"plant spread: unknown field(s) {sorted(unknown)}; choose from {', '.join(SPREAD_FIELDS)}")
    for name, v in spread.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and 0 <= v <= 0.3):
            raise ValueError(f"plant spread: {name} must be a relative deviation in [0, 0.3], got {v!r}")
    v = Variation() if variation is None else variation
    rng = np.random.default_rng(seed)
    fc = np.maximum(0.0, params.fc * (1 + v.fc_spread * rng.standard_normal(n)))
    fs = np.maximum(fc, params.fs * (1 + v.fs_spread * rng.standard_normal(n)))
    phase = rng.uniform(0.0, 2 * math.pi, n)
    scaled = {}
    for name in SPREAD_FIELDS:
        s = spread.get(name, getattr(v, f"{name}_spread"))
        offset = getattr(v, f"{name}_offset")
        if s or offset:  # as the virtual rig's true plant: (1 + offset)(1 + spread N), at least 5 %
            factor = (1.0 + offset) * (1 + s * rng.standard_normal(n)) if s else np.full(n, 1.0 + offset)
            scaled[name] = getattr(params, name) * np.maximum(factor, 0.05)
    return PlantBatch.around(params, n=n, fc=fc, fs=fs, warp=v.warp, phase=phase, **scaled)


def play_batch(profiles: list, plants: PlantBatch, settle: float) -> dict:
    """Every profile on every plant of one batch (on a Dask worker, or here): columns of the table."""
    cols: dict = {}
    n = len(plants)
    for index, p in enumerate(profiles):
        out = simulate_batch(plants, p.u, p.T, t_end=p.tf + settle, states=False, after=p.tf)
        e1, e2 = out.final[:, 0] - p.theta_f, out.final[:, 1] - p.theta_f
        part = {
            "profile": np.full(n, index, dtype=np.int16),  # the name is put in once the batches are in
            "error1_rad": e1,
            "error2_rad": e2,
            "error1_pct": 100.0 * e1 / p.theta_f,
            "error2_pct": 100.0 * e2 / p.theta_f,
            "residual_rad": out.extra["theta2_p2p"],
            "spring_p2p": out.extra["spring_p2p"],
            "peak_spring": out.extra["peak_spring"],
            "sticks": out.stops_before(p.tf - p.T),
        }
        for k, v in part.items():
            cols.setdefault(k, []).append(v)
    return {k: np.concatenate(v) for k, v in cols.items()}


@dataclass
class MonteCarloResult:
    """Every profile on the same drawn plants.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per plant and profile: ``profile``, ``plant`` (index), ``error1_rad``,
        ``error2_rad`` (final errors, rad), ``error1_pct``, ``error2_pct`` (% of theta_f),
        ``residual_rad`` (theta2 p-p after tf, rad), ``spring_p2p``, ``peak_spring`` (N·m),
        ``sticks`` (stops of inertia 1 before the end of the move).
    plants : pandas.DataFrame
        The drawn plants (one row each: J1, J2 kg·m², k N·m/rad, c, b1 N·m·s/rad, fc, fs N·m,
        warp, phase rad).
    meta : dict
        What it was computed for: the plant, the profiles, the seed, the spreads, the batches.
    complete : bool
        Every batch was simulated (False after an interruption: the table holds the batches done).
    """

    table: object
    plants: object
    meta: dict
    complete: bool = True
    seconds: float = math.nan
    batches_done: int = 0
    measures: dict = field(default_factory=lambda: dict(MEASURES))
    friction_disk: str = "inertia 1"

    def percentiles(self):
        """Per profile and measure: the percentiles of :data:`PERCENTILES` over the plants done,
        and the plants with a stick before the end of the move."""
        import pandas as pd

        rows = []
        for name, g in self.table.groupby("profile", sort=False):
            for key, (label, unit) in self.measures.items():
                values = g[key].to_numpy(dtype=float)
                values = values[np.isfinite(values)]  # a plant the simulator gave up on (``failed``) has none
                q = np.percentile(values, PERCENTILES) if values.size else np.full(len(PERCENTILES), np.nan)
                rows.append({"profile": name, "measure": label, "unit": unit,
                             **{f"p{p}": float(v) for p, v in zip(PERCENTILES, q, strict=True)}})
        return pd.DataFrame(rows)

    def sticks(self) -> dict:
        """Per profile: plants in which the design's friction disk (inertia 1) sticks before the move
        ends, and of how many."""
        return {str(name): (int((g["sticks"] > 0).sum()), len(g))
                for name, g in self.table.groupby("profile", sort=False)}

    def failed(self) -> dict:
        """Per profile: plants the simulator gave up on (a chain's disk that chatters), left out of
        the percentiles (0 where the table has no ``failed`` column)."""
        if "failed" not in self.table:
            return {str(name): 0 for name, _ in self.table.groupby("profile", sort=False)}
        return {str(name): int(g["failed"].sum()) for name, g in self.table.groupby("profile", sort=False)}

    def to_json(self) -> dict:
        per, sticks, failed = self.percentiles(), self.sticks(), self.failed()
        return {
            **self.meta,
            "complete": self.complete,
            "plants_done": int(self.table["plant"].nunique()) if len(self.table) else 0,
            "seconds": self.seconds,
            "percentiles": PERCENTILES,
            "profiles": [
                {
                    "profile": name,
                    "sticks_before_tf": sticks[name][0],
                    "failed_plants": failed[name],
                    "measures": [
                        {"measure": r["measure"], "unit": r["unit"], **{f"p{p}": r[f"p{p}"] for p in PERCENTILES}}
                        for _, r in per[per.profile == name].iterrows()
                    ],
                }
                for name in sticks
            ],
        }

    def to_text(self) -> str:
        """The percentiles per profile, each row in one display unit with three digits."""
        from twomass.core.quantity import display_unit, number

        per = self.percentiles()
        head = "| measure | unit | " + " | ".join(f"p{p}" for p in PERCENTILES) + " |"
        lines = []
        failed = self.failed()
        for name, (stuck, n) in self.sticks().items():
            gave_up = (f"; {failed[name]} the simulator gave up on (a disk that chatters), left out"
                       if failed[name] else "")
            lines += [f"{name}: {n} plants, {stuck} with a stick of {self.friction_disk} before the move ends{gave_up}",
                      "", head,
                      "|---|---|" + "---|" * len(PERCENTILES)]
            for _, r in per[per.profile == name].iterrows():
                shown, factor = display_unit(r["unit"])
                cells = " | ".join(number(r[f"p{p}"] * factor, 3) for p in PERCENTILES)
                lines.append(f"| {r['measure']} | {shown} | {cells} |")
            lines.append("")
        return "\n".join(lines)


def monte_carlo(
    profiles,
    params: Parameters,
    *,
    plants: int,
    seed: int = 0,
    spread: dict | None = None,
    variation=None,
    settle: float = 1.0,
    batch: int = BATCH,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress=None,
    on_batch=None,
) -> MonteCarloResult:
    """Play every profile on the same ``plants`` plants drawn around ``params`` (:func:`draw_plants`).

    Parameters
    ----------
    profiles : list of Profile, or dict name -> (u, T, theta_f)
    params : Parameters
        The plant the draws centre on.
    plants : int
        How many plants.
    seed : int
        Seed of the draws.
    spread : dict, optional
        Relative standard deviation of k, J1, J2.
    variation : Variation, optional
        The friction's scatter and warp (default the virtual rig's).
    settle : float
        Time simulated after each profile, s.
    batch : int
        Plants simulated together (memory about 1 kB a plant).
    scheduler : str or dask.distributed.Client, optional
        ``"local"``: a local Dask cluster of ``n_workers`` processes, one batch a task; a Dask
        scheduler's address; a client of yours; None: this process.
    progress : callable, optional
        ``progress(done, total)`` after each batch (plants).
    on_batch : callable, optional
        ``on_batch(index, columns)`` with each finished batch's columns (a writer that keeps
        them as they come).

    A KeyboardInterrupt stops between batches: the result then holds the batches done
    (``complete`` False).
    """
    import pandas as pd

    from twomass.core import limits

    profiles = _profiles(profiles)
    limits.check_count("plants", plants, limits.MAX_PLANTS)
    limits.check_count("batch", batch, limits.MAX_PLANTS)
    drawn = draw_plants(params, plants, seed, spread, variation)
    slices = [slice(i, min(i + batch, plants)) for i in range(0, plants, batch)]
    t0 = time.perf_counter()
    parts, complete = run_batches(play_batch, profiles, drawn, slices, settle, scheduler, n_workers, progress,
                                  on_batch)
    table = table_of(parts, slices, profiles, [*MEASURES, "error1_rad", "error2_rad", "sticks"])
    meta = {
        "plant": params.as_dict(),
        "plants": plants,
        "seed": seed,
        "spread": dict(spread or {}),
        "friction_scatter": _variation_record(variation),
        "settle_s": settle,
        "batch": batch,
        "profiles_played": [{"name": p.name, "T": p.T, "theta_f": p.theta_f, "tf": p.tf} for p in profiles],
    }
    frame = pd.DataFrame({f: getattr(drawn, f) for f in ("J1", "J2", "k", "c", "b1", "fc", "fs", "warp", "phase")})
    frame.insert(0, "plant", np.arange(plants))
    return MonteCarloResult(table, frame, meta, complete, time.perf_counter() - t0, len(parts))


def _profiles(profiles) -> list:
    if isinstance(profiles, dict):
        profiles = [Profile(name, np.asarray(u, dtype=float), float(T), float(th)) for name, (u, T, th) in profiles.items()]
    names = [p.name for p in profiles]
    if not profiles or len(set(names)) != len(names):
        raise ValueError(f"monte_carlo: give one or more profiles with different names, got {names}")
    return list(profiles)


def _variation_record(variation) -> dict:
    from twomass.plant.experiments import Variation

    v = Variation() if variation is None else variation
    return {"fc_spread": v.fc_spread, "fs_spread": v.fs_spread, "warp": v.warp,
            **{f"{p}_offset": getattr(v, f"{p}_offset") for p in SPREAD_FIELDS}}


def run_batches(play, profiles, drawn, slices, settle, scheduler, n_workers, progress, on_batch):
    """The batches' columns in order (``play(profiles, drawn.take(slice), settle)`` each), and
    whether every batch was done."""
    parts: list = []
    done = 0
    try:
        if scheduler is None:
            for i, sl in enumerate(slices):
                parts.append(play(profiles, drawn.take(sl), settle))
                done += sl.stop - sl.start
                _after(i, parts[-1], done, len(drawn), progress, on_batch)
        else:
            parts = _on_dask(play, profiles, drawn, slices, settle, scheduler, n_workers, progress, on_batch)
    except KeyboardInterrupt as stop:  # between batches: what is done is kept
        if isinstance(stop, _Partial):
            parts = stop.parts
        return parts, False
    return parts, True


def _after(i, part, done, total, progress, on_batch) -> None:
    if on_batch is not None:
        on_batch(i, part)
    if progress is not None:
        progress(done, total)


def _on_dask(play, profiles, drawn, slices, settle, scheduler, n_workers, progress, on_batch) -> list:
    """One batch per task; results kept in batch order, each handed on as it arrives."""
    import contextlib

    from dask.distributed import as_completed

    from twomass.scale.sweep import dask_client

    if hasattr(scheduler, "submit"):  # a Dask client of the caller's: used as it is
        context = contextlib.nullcontext(scheduler)
    else:
        context = dask_client(None if scheduler == "local" else scheduler, n_workers)
    with context as client:
        futures = {client.submit(play, profiles, drawn.take(sl), settle, pure=False): i
                   for i, sl in enumerate(slices)}
        parts: list = [None] * len(slices)
        done = 0
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                parts[i] = fut.result()
                done += slices[i].stop - slices[i].start
                _after(i, parts[i], done, len(drawn), progress, on_batch)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            raise _Partial(parts) from None
    return parts


class _Partial(KeyboardInterrupt):
    """An interruption that carries the batches done."""

    def __init__(self, parts):
        super().__init__()
        self.parts = parts


def table_of(parts, slices, profiles, columns: list):
    """One row per plant and profile, ordered by profile then plant (``columns`` when none is done)."""
    import pandas as pd

    frames = []
    for part, sl in zip(parts, slices, strict=False):
        if part is None:
            continue
        f = pd.DataFrame(part)  # profile by profile, each over the batch's plants
        f.insert(1, "plant", np.tile(np.arange(sl.start, sl.stop), len(profiles)))
        frames.append(f)
    if not frames:
        return pd.DataFrame(columns=["profile", "plant", *columns])
    table = pd.concat(frames, ignore_index=True).sort_values(["profile", "plant"], kind="stable")
    names = np.array([p.name for p in profiles], dtype=object)
    table["profile"] = names[table["profile"].to_numpy()]
    return table.reset_index(drop=True)
