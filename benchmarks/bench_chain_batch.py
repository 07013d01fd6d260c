"""The batched exact chain simulator against the one-chain path (issues 47 and 51).

The three-disk example (``docs/examples/three_disk.toml``, damped here as ``c = (2, 1) mN·m·s/rad``
so that the modes differ from an undamped one's) with its nominal and robust-to-every-spring LP
designs at 5 ms, played from rest to tf + 1 s. Printed, all measured in this run:

- **agreement** on ``--check`` chains drawn from wide spreads (friction ±30 % on disk 1 and on
  disk 3, springs ±20 %, inertias ±10 %): the largest state difference at any sample, relative to
  θf, and the chains whose events differ (kind, disk, order) — the one-chain simulator is the
  reference;
- the **baseline**: that one-chain path, chain after chain, in ms per chain and design;
- the **batch** on the same chains, in ms per chain and design, and the chain-samples it handed
  to the one-chain simulator (those with an event);
- **Monte Carlo**: :func:`twomass.scale.chain_monte_carlo.chain_monte_carlo` on ``--plants``
  chains × 2 designs (friction scatter 10 %, springs 3 %), its time and ms per chain and design.

Run: ``python benchmarks/bench_chain_batch.py [--check 1000] [--plants 10000]``
(about 2 minutes at the defaults on a quiet 2-core machine).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from twomass.core.threads import limit_process
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.plant.chain import Chain, read_chain
from twomass.plant.chain_batch import ChainBatch, simulate_chain_batch
from twomass.plant.chain_simulate import simulate_chain
from twomass.scale.chain_montecarlo import chain_monte_carlo
from twomass.scale.montecarlo import Profile

T, SETTLE = 5e-3, 1.0


def wide(chain: Chain, size: int, seed: int) -> ChainBatch:
    rng = np.random.default_rng(seed)
    n = chain.n
    fc0, fs0 = np.array(chain.fc), np.array(chain.fs)
    fc0[2], fs0[2] = 0.004, 0.006
    fc = fc0 * np.clip(1 + 0.3 * rng.standard_normal((size, n)), 0.2, None)
    fs = np.maximum(fc, fs0 * np.clip(1 + 0.3 * rng.standard_normal((size, n)), 0.2, None))
    k = np.array(chain.k) * np.clip(1 + 0.2 * rng.standard_normal((size, n - 1)), 0.3, None)
    J = np.array(chain.J) * np.clip(1 + 0.1 * rng.standard_normal((size, n)), 0.3, None)
    return ChainBatch.around(chain, J=J, k=k, fc=fc, fs=fs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", type=int, default=1000, help="chains checked against the one-chain path")
    ap.add_argument("--plants", type=int, default=10_000, help="chains of the Monte Carlo")
    args = ap.parse_args()
    limit_process()
    base, design, _ = read_chain("docs/examples/three_disk.toml")
    chain = Chain(J=base.J, k=base.k, fc=base.fc, fs=base.fs, c=(2e-3, 1e-3))
    theta_f, umax = design["theta_f"], design["umax"]
    profiles = []
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        d = min_time_chain(ChainProblem(chain, theta_f, umax, robust=robust), T)
        profiles.append(Profile(name, d.u, T, theta_f))

    batch = wide(chain, args.check, seed=51)
    t_one = t_batch = 0.0
    worst, differ, fallbacks, samples, gave_up = 0.0, 0, 0, 0, 0
    for p in profiles:
        t0 = time.perf_counter()
        out = simulate_chain_batch(batch, p.u, T, t_end=p.tf + SETTLE, states=True, after=p.tf)
        t_batch += time.perf_counter() - t0
        fallbacks, samples = fallbacks + out.fallbacks, samples + (len(out.t) - 1) * len(batch)
        for i in range(len(batch)):
            t0 = time.perf_counter()
            try:
                tr = simulate_chain(batch.chain(i), p.u, T, t_end=p.tf + SETTLE)
            except RuntimeError:  # a chattering disk (fs close to fc): the batch must give up on it too
                t_one += time.perf_counter() - t0
                gave_up += 1
                differ += i not in out.failed
                continue
            t_one += time.perf_counter() - t0
            if i in out.failed:  # the batch gave up where the reference did not
                differ += 1
                continue
            worst = max(worst, float(np.abs(tr.at(out.t) - out.x[i]).max()) / theta_f)
            differ += [(e.kind, e.disk) for e in tr.events] != [(k, d) for _, k, d in out.events_of(i)]
    per = 1e3 / (len(batch) * len(profiles))
    print(f"agreement on {len(batch)} wide chains x {len(profiles)} designs: largest state difference "
          f"{worst:.2e} of θf; chains whose events differ: {differ}; chattering chains both gave up on: {gave_up}")
    print(f"baseline, one chain at a time: {t_one:.1f} s, {t_one * per:.2f} ms a chain and design")
    print(f"batch: {t_batch:.1f} s, {t_batch * per:.2f} ms a chain and design ({t_one / t_batch:.1f}x); "
          f"{fallbacks} of {samples} chain-samples handed to the one-chain simulator")

    t0 = time.perf_counter()
    mc = chain_monte_carlo(profiles, chain, plants=args.plants, seed=0, spread={"k": 0.03})
    seconds = time.perf_counter() - t0
    from twomass.scale.chain_montecarlo import draw_chains

    drawn = draw_chains(chain, args.plants, seed=0, spread={"k": 0.03})
    some = min(100, args.plants)
    t0 = time.perf_counter()
    for i in range(some):
        for p in profiles:
            simulate_chain(drawn.chain(i), p.u, T, t_end=p.tf + SETTLE)
    one = (time.perf_counter() - t0) / (some * len(profiles))
    print(f"Monte Carlo: {args.plants} chains x {len(profiles)} designs in {seconds:.1f} s, "
          f"{1e3 * seconds / (args.plants * len(profiles)):.2f} ms a chain and design, against "
          f"{1e3 * one:.1f} ms one chain at a time on its first {some} chains ({one * args.plants * len(profiles) / seconds:.0f}x); "
          f"median |θ3 error| {np.median(np.abs(mc.table['error3_pct'])):.2f} % of θf")


if __name__ == "__main__":
    main()
