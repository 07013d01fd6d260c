"""Do the identification's 95 % intervals cover the truth? Coverage over seeds on three plants (issue 41).

For each of three plants that are not Table I (a light load, a heavy load, a stiff and light one),
the believed plant designs a nominal profile and a break-away ramp; the lockstep virtual plant that
plays them is the believed one with k -12 %, J2 +7 %, fc +15 %, fs +8 % (friction scatter 10 %,
warped disk 5 %). Each seed plays 25 maneuvers and 25 ramps on fresh draws and
``twomass.identification.runfit.learn`` fits them from the believed plant. Printed per plant and
parameter:

- **coverage**: the share of seeds whose 95 % interval holds the hidden value (target 90-98 %),
  with its own 95 % Wilson interval over the seeds;
- the estimate's error against the hidden value over the seeds: mean and standard deviation (%),
  beside the interval's median half-width (%): a calibrated interval is about 2 standard deviations;
- the **baseline**, measured in the same run on the first ``--baseline-seeds`` seeds: the intervals
  of the previous release, ``J1, J2, k`` the larger of the Jacobian's (rows independent) and the
  per-run spread's standard error, at least 0.5 %, and ``fs`` read at the break-away's first
  count change (``runfit.BREAKAWAY_TIMED = False``); ``fc`` kept its rule;
- the learn time per seed (median, s).

Run: ``python benchmarks/bench_coverage.py [--seeds 50] [--jobs 2]`` (about 6 minutes on two
cores at the defaults). The seeds are the numbers 0.. of the maneuver sets (ramps: 10 000 +);
the same seeds give the same figures on any machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from twomass import DesignProblem, Parameters, min_time
from twomass.core.threads import limit_process
from twomass.identification import runfit
from twomass.plant.experiments import virtual_experiments

NAMES = ("J1", "J2", "k", "fc", "fs")
#: name: (believed plant, theta_f rad, umax N·m, T s)
PLANTS = {
    "light load (docs/examples/light_plant.toml)": (
        Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3),
        2.5,
        8e-3,
        4e-3,
    ),
    "heavy load (issue 22's plant, at 5 ms)": (
        Parameters(J1=2e-4, J2=5e-4, k=0.35, fc=1.2e-3, fs=1.6e-3),
        2.0,
        6e-3,
        5e-3,
    ),
    "stiff and light": (Parameters(J1=5e-6, J2=1e-5, k=0.05, fc=2e-4, fs=3e-4), 1.0, 2e-3, 2e-3),
}
RUNS = 25
PREVIOUS_FLOOR = 0.005  # the previous release's smallest J1, J2, k half-width (relative)


def hidden(p: Parameters) -> Parameters:
    """The plant the virtual rig plays: the believed one with k -12 %, J2 +7 %, fc +15 %, fs +8 %."""
    return dataclasses.replace(p, k=0.88 * p.k, J2=1.07 * p.J2, fc=1.15 * p.fc, fs=1.08 * p.fs)


def previous_ci(lp) -> dict:
    """The previous release's 95 % half-widths of J1, J2, k (same units) from this fit."""
    n = lp.spread["J1"]["n"]
    t95 = runfit._t95(n)
    return {
        k: max(lp.ci95_rows[k], t95 * lp.spread[k]["std"] / math.sqrt(n), PREVIOUS_FLOOR * getattr(lp.params, k))
        for k in ("J1", "J2", "k")
    }


def one_seed(task) -> dict:
    """Play and learn one seed of one plant; the estimate, the intervals and (if asked) the baseline's."""
    name, seed, baseline = task
    limit_process()
    p, theta_f, umax, T = PLANTS[name]
    truth = hidden(p)
    design = min_time(DesignProblem(p, theta_f=theta_f, umax=umax), T=T)
    ramp = runfit.breakaway_for(p, T, umax)
    with tempfile.TemporaryDirectory() as tmp:
        sets = [
            virtual_experiments(truth, design.u, T, theta_f=theta_f, runs=RUNS, seed=seed, out=Path(tmp) / "m"),
            virtual_experiments(truth, ramp, T, theta_f=theta_f, runs=RUNS, seed=10_000 + seed, out=Path(tmp) / "r"),
        ]
        t0 = time.perf_counter()
        lp = runfit.learn(sets, start=p)
        out = {"name": name, "seed": seed, "seconds": time.perf_counter() - t0}
        out["error"] = {k: getattr(lp.params, k) / getattr(truth, k) - 1 for k in NAMES}
        out["ci"] = {k: lp.ci95[k] / getattr(truth, k) for k in NAMES}
        if baseline:
            ci = {**previous_ci(lp), "fc": lp.ci95["fc"]}
            runfit.BREAKAWAY_TIMED = False
            try:
                old = runfit.learn(sets, start=p)
            finally:
                runfit.BREAKAWAY_TIMED = True
            ci["fs"] = old.ci95["fs"]
            out["base_error"] = {**out["error"], "fs": old.params.fs / truth.fs - 1}
            out["base_ci"] = {k: ci[k] / getattr(truth, k) for k in NAMES}
    return out


def wilson(hits: int, n: int) -> tuple[float, float]:
    """95 % Wilson interval of a proportion ``hits / n`` (scipy's)."""
    from scipy import stats

    ci = stats.binomtest(hits, n).proportion_ci(method="wilson")
    return float(ci.low), float(ci.high)


def covered(results, err_key: str, ci_key: str, k: str) -> tuple[int, int]:
    hits = sum(abs(r[err_key][k]) <= r[ci_key][k] for r in results if ci_key in r)
    return hits, sum(ci_key in r for r in results)


def report(name: str, results: list[dict]) -> None:
    p, theta_f, umax, T = PLANTS[name]
    print(f"\n{name}: believed {p}; theta_f {theta_f} rad, Umax {1e3 * umax:g} mN·m, T {1e3 * T:g} ms")
    print(f"  {len(results)} seeds, learn median {np.median([r['seconds'] for r in results]):.1f} s a seed")
    print("  | parameter | coverage (95 % over seeds) | error mean ± std (%) | median half-width (%) | baseline coverage |")
    print("  |---|---|---|---|---|")
    for k in NAMES:
        hits, n = covered(results, "error", "ci", k)
        lo, hi = wilson(hits, n)
        e = 100 * np.array([r["error"][k] for r in results])
        half = 100 * np.median([r["ci"][k] for r in results])
        bh, bn = covered(results, "base_error", "base_ci", k)
        base = f"{100 * bh / bn:.0f} % of {bn}" if bn else "-"
        print(
            f"  | {k} | {100 * hits / n:.0f} % ({100 * lo:.0f} … {100 * hi:.0f} %) | {e.mean():+.2f} ± {e.std(ddof=1):.2f} "
            f"| {half:.2f} | {base} |"
        )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50, help="seeds per plant (default 50)")
    ap.add_argument("--baseline-seeds", type=int, default=20, help="seeds per plant also fitted the previous way (default 20)")
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    args = ap.parse_args(argv)
    tasks = [(name, s, s < args.baseline_seeds) for name in PLANTS for s in range(args.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(one_seed, tasks))
    print(
        f"coverage of the 95 % intervals: {args.seeds} seeds x {len(PLANTS)} plants, {RUNS} maneuvers + {RUNS} ramps "
        f"a seed, in {time.perf_counter() - t0:.0f} s on {args.jobs} processes"
    )
    for name in PLANTS:
        report(name, [r for r in results if r["name"] == name])


if __name__ == "__main__":
    main()
