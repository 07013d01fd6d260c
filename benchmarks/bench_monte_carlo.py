"""A million plants in a minute: the batched Monte Carlo against the per-plant path (issue 51).

Table I's nominal and robust designs (1 rad, 3.8 mN·m, 5 ms), each played on the same drawn
plants (friction scatter as the virtual rig's: fc and fs 10 %, a 5 % warped disk), from rest to
tf + 1 s. Printed, all measured in this run:

- the **baseline**: the per-plant path (the one-plant exact simulator, one plant after the other,
  as the Monte Carlo of the previous release did) on ``--baseline-plants`` plants, in µs per plant
  and design, and what it would take for ``--plants``;
- **one process**: :func:`twomass.scale.montecarlo.monte_carlo` on ``--plants`` plants (default
  10^6), its time, µs per plant and design, and the process's peak memory beside the memory before
  it started (the batch, ``--batch`` plants, bounds the work arrays; the table of results grows
  with the plants: 2 rows of 10 numbers each);
- the same with a 3 % stiffness spread (every plant its own flows) on a tenth of the plants;
- **Dask**: 2 local workers against one process on the same ``--dask-plants`` plants;
- agreement: the largest difference of the final error between the two paths on the baseline's
  plants (rad).

Run: ``python benchmarks/bench_monte_carlo.py [--plants 1000000] [--baseline-plants 2000]``
(about 2 minutes at the defaults on a quiet 2-core machine).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from twomass import DesignProblem, min_time, preset
from twomass.core.threads import limit_process
from twomass.plant.simulate import simulate
from twomass.scale.montecarlo import Profile, draw_plants, monte_carlo

T, THETA_F, UMAX, SETTLE = 5e-3, 1.0, 3.8e-3, 1.0


def designs(p):
    out = []
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        d = min_time(DesignProblem(p, theta_f=THETA_F, umax=UMAX, robust=robust), T=T)
        out.append(Profile(name, d.u, T, THETA_F))
    return out


def per_plant(p, profiles, n: int, seed: int):
    """The previous release's path: each plant simulated on its own. Returns (s, final errors)."""
    plants = draw_plants(p, n, seed)
    errors = np.empty((len(profiles), n))
    t0 = time.perf_counter()
    for i in range(n):
        plant, friction = plants.plant(i), plants.friction(i)
        for j, prof in enumerate(profiles):
            tr = simulate(plant, prof.u, T, t_end=prof.tf + SETTLE, friction=friction)
            tr.resample(T)  # the old path measured the residual at the samples
            errors[j, i] = tr.x[-1, 0] - THETA_F
    return time.perf_counter() - t0, errors


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=1_000_000)
    ap.add_argument("--baseline-plants", type=int, default=2000)
    ap.add_argument("--dask-plants", type=int, default=200_000)
    ap.add_argument("--batch", type=int, default=40_000)
    args = ap.parse_args()
    limit_process()
    p = preset("table1")
    profiles = designs(p)
    n_prof = len(profiles)

    t_base, e_base = per_plant(p, profiles, args.baseline_plants, seed=0)
    us_base = 1e6 * t_base / (args.baseline_plants * n_prof)
    print(f"baseline, per plant: {args.baseline_plants} plants x {n_prof} designs in {t_base:.1f} s: "
          f"{us_base:.0f} µs a plant and design; {args.plants} plants would take {us_base * args.plants * n_prof / 1e6:.0f} s")

    check = monte_carlo(profiles, p, plants=args.baseline_plants, seed=0, batch=args.batch)
    e_new = np.vstack([check.table[check.table.profile == q.name]["error1_rad"].to_numpy() for q in profiles])
    print(f"agreement on those plants: largest |final error difference| {np.abs(e_new - e_base).max():.2g} rad")

    before = rss_mb()
    t0 = time.perf_counter()
    mc = monte_carlo(profiles, p, plants=args.plants, seed=0, batch=args.batch)
    t_one = time.perf_counter() - t0
    us = 1e6 * t_one / (args.plants * n_prof)
    print(f"one process: {args.plants} plants x {n_prof} designs in {t_one:.1f} s: {us:.1f} µs a plant and design, "
          f"{us_base / us:.0f} times the baseline's speed; peak memory {rss_mb():.0f} MB (before: {before:.0f} MB; "
          f"batches of {args.batch} plants)")
    sticks = mc.sticks()
    print("  sticks before the move ends: " + ", ".join(f"{k} {v[0]} of {v[1]}" for k, v in sticks.items()))

    n_k = max(args.plants // 10, 1)
    t0 = time.perf_counter()
    monte_carlo(profiles, p, plants=n_k, seed=0, spread={"k": 0.03}, batch=args.batch)
    t_k = time.perf_counter() - t0
    print(f"with a 3 % stiffness spread (every plant its own flows): {n_k} plants in {t_k:.1f} s: "
          f"{1e6 * t_k / (n_k * n_prof):.1f} µs a plant and design")

    n_d = args.dask_plants
    from twomass.scale.sweep import dask_client

    serial, dask = [], []
    t0 = time.perf_counter()
    with dask_client(None, 2) as client:
        t_start = time.perf_counter() - t0
        monte_carlo(profiles, p, plants=2 * args.batch, seed=2, batch=args.batch, scheduler=client)  # warm
        for _ in range(3):  # in turn, so that both sides meet the same machine
            t0 = time.perf_counter()
            same = monte_carlo(profiles, p, plants=n_d, seed=1, batch=args.batch)
            serial.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            on = monte_carlo(profiles, p, plants=n_d, seed=1, batch=args.batch, scheduler=client)
            dask.append(time.perf_counter() - t0)
    ratios = sorted(s / d for s, d in zip(serial, dask, strict=True))
    print(f"Dask, 2 workers: {n_d} plants, 3 times each in turn: median {np.median(dask):.1f} s against "
          f"{np.median(serial):.1f} s in one process; speed-up {ratios[1]:.2f}x (range {ratios[0]:.2f} … "
          f"{ratios[-1]:.2f}; the cluster's start, {t_start:.1f} s, and a warm-up aside); the same table: "
          f"{on.table.equals(same.table)}")


if __name__ == "__main__":
    main()
