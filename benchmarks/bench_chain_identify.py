"""A chain's identification from its runs: accuracy, interval coverage and time, on virtual chains.

For each seed, 25 virtual runs of the three-disk example's nominal design (5 ms, ±10 % friction
scatter per run) are fitted by :func:`twomass.identification.chain_fit.identify_chain`. Printed,
for every J and k: the largest error over the seeds (% of the truth), the intervals' coverage of
the truth and their median half-width; beside it, in the same run, the baseline: the same least
squares without the correction of the counts' bias (the percentile bootstrap alone).

Run: ``python benchmarks/bench_chain_identify.py [--seeds 8] [--counts 16000]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from twomass.core.threads import limit_process
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.identification import chain_fit
from twomass.plant.chain import read_chain
from twomass.plant.chain_experiments import ChainVariation, chain_experiments

ROOT = Path(__file__).resolve().parent.parent


def raw_fit(rs, n: int):
    """The baseline: least squares and the run bootstrap, no bias correction."""
    cpr = rs.counts_per_rev or 0
    step = 2 * np.pi / cpr if cpr else 0.0
    equations = [chain_fit._run_equations(np.column_stack([r.data[f"theta{i}"].to_numpy() for i in range(1, n + 1)]),
                                          r.u, rs.T, step) for r in rs.complete_runs]
    x = chain_fit._solve(equations, n, len(equations))[: 2 * n - 1]
    boot = chain_fit._bootstrap(equations, n)
    return x, np.percentile(boot, 2.5, axis=0), np.percentile(boot, 97.5, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--counts", type=int, default=16000)
    args = parser.parse_args()
    limit_process()
    chain, design, _ = read_chain(ROOT / "docs" / "examples" / "three_disk.toml")
    u = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"]), 5e-3).u
    truth, n = np.r_[chain.J, chain.k], chain.n
    names = [f"J{i}" for i in range(1, n + 1)] + [f"k{i}" for i in range(1, n)]
    rows = {"fit": [], "baseline": []}
    seconds = []
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(args.seeds):
            rs = chain_experiments(chain, u, 5e-3, theta_f=1.0, runs=25, seed=1000 + seed,
                                   out=Path(folder) / f"s{seed}", variation=ChainVariation(counts_per_rev=args.counts))
            t0 = time.perf_counter()
            f = chain_fit.identify_chain([rs])
            seconds.append(time.perf_counter() - t0)
            lo, hi = np.array([*f.J_interval, *f.k_interval]).T
            rows["fit"].append((np.r_[f.J, f.k], lo, hi))
            rows["baseline"].append(raw_fit(rs, n))
    print(f"{args.seeds} seeds x 25 runs, {args.counts} counts/rev; identify_chain median {np.median(seconds):.1f} s")
    for label, got in rows.items():
        est = np.array([g[0] for g in got])
        lo, hi = np.array([g[1] for g in got]), np.array([g[2] for g in got])
        err = np.abs(est / truth - 1).max(axis=0) * 100
        cover = ((lo <= truth) & (truth <= hi)).mean(axis=0) * 100
        width = np.median((hi - lo) / 2 / truth, axis=0) * 100
        cells = ", ".join(f"{nm} err {e:.3f} % cover {c:.0f} % ±{w:.3f} %" for nm, e, c, w in zip(names, err, cover, width, strict=True))
        print(f"{label:9s}: {cells}; all intervals {((lo <= truth) & (truth <= hi)).mean() * 100:.0f} %")


if __name__ == "__main__":
    main()
