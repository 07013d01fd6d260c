"""Minimum-time design: the fast path against a naive transcription of the paper.

Prints, side by side in one run:

* wall time of a minimum-time design (nominal and robust to k; T = 1 ms and
  T = 0.1 ms), LP solves per design and peak memory (each case in a fresh
  child process, peak resident set size);
* the same for the naive baseline: the paper's condensed LP (dense eqs. 4 and
  7) written straight into cvxpy, with plain bisection on N.  At T = 0.1 ms
  its dense velocity matrix alone would be N² doubles; it is not run there,
  and the script prints that size instead;
* at T = 0.1 ms the fast path finds the minimum on a coarse grid first
  (``search.minimum.CASCADE_SAMPLES``); "1 probe" is the same search with that
  cascade off (one coarse locating probe only), and "serial" with the
  certifying pair solved one after the other (``parallel=False``);
* every solver module is imported before the clock starts (cvxpy alone takes
  0.7 s to import);
* average LP solves (and rounds: a pair side by side is one) per design over
  three spreads of cases, beside the same with the first probe at 1.08 times the
  rigid-body bound (the prior before ``search.probe.first_probe``; spread A is the one
  that prior was chosen on), and where the solves go: fixed-T against fixed-N
  designs, and designs whose first probe lay within 1 % of the answer against
  the rest.

Run: ``python benchmarks/bench_design.py`` (add ``--quick`` to skip the
0.1 ms cases).  Seconds are medians over ``--repeat`` fresh processes
(default 3), peak memory the largest of them.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import resource
import sys
import time

import numpy as np
from baseline_search import bisect_samples


def naive_min_time(problem, T):
    """Plain bisection on N with the condensed dense LP (the paper's transcription)."""
    from twomass.design.lp import solve_condensed
    from twomass.plant.model import rigid_body_time

    solves = 0

    def feasible(N):
        nonlocal solves
        solves += 1
        return solve_condensed(problem, N, T).feasible

    lo = math.ceil(rigid_body_time(problem.params, problem.theta_f, problem.umax) / T) - 1
    hi = 2 * (lo + 1)
    while not feasible(hi):
        lo, hi = hi, 2 * hi
    return bisect_samples(feasible, lo, hi), solves


def _case(args, queue):
    kind, robust, T = args
    import clarabel  # noqa: F401  (imports outside the timing, for both paths)
    import cvxpy  # noqa: F401

    from twomass import DesignProblem, min_time, preset
    from twomass.design import search

    prob = DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=robust)
    if kind == "1 probe":
        search.minimum.CASCADE_SAMPLES = math.inf
    t0 = time.perf_counter()
    if kind in ("fast", "1 probe", "serial"):
        d = min_time(prob, T=T, parallel=kind != "serial")
        N, solves = d.N, d.lp_solves
    else:
        N, solves = naive_min_time(prob, T)
    seconds = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    queue.put((N, solves, seconds, peak_mb))


def run_isolated(kind, robust, T, repeat=1):
    """The case in ``repeat`` fresh processes: N, solves, median seconds, largest peak MB."""
    ctx = mp.get_context("spawn")
    outs = []
    for _ in range(repeat):
        q = ctx.Queue()
        p = ctx.Process(target=_case, args=((kind, robust, T), q))
        p.start()
        outs.append(q.get())
        p.join()
    N, solves = outs[0][:2]
    return N, solves, float(np.median([o[2] for o in outs])), max(o[3] for o in outs)


def spreads():
    """The benchmark spread (A, the one the search's prior was chosen on) and two more (B, C)."""
    from twomass import DesignProblem, preset

    p = preset()
    free = p.replace(fc=0, fs=0)
    return {
        "A": [
            DesignProblem(p, theta_f=1.0, umax=3.8e-3),
            DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=("k",)),
            DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=("k", "J2")),
            DesignProblem(p, umax=3.8e-3, theta_f=0.5),
            DesignProblem(p, umax=3.8e-3, theta_f=2.0, robust=("k",)),
            DesignProblem(p.replace(k=2e-2), theta_f=1.0, umax=3.8e-3),
            DesignProblem(free, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, velocity_constraint=False),
        ],
        "B": [
            DesignProblem(p.replace(k=5e-3), theta_f=1.0, umax=3.8e-3),
            DesignProblem(p.replace(k=5e-3), theta_f=1.0, umax=3.8e-3, robust=("k",)),
            DesignProblem(p, umax=3.8e-3, theta_f=1.5),
            DesignProblem(p.replace(J2=1.4e-4), theta_f=1.0, umax=3.8e-3),
            DesignProblem(p.replace(J2=1.4e-4), theta_f=1.0, umax=3.8e-3, robust=("k",)),
            DesignProblem(p, theta_f=1.0, umax=3e-3),
            DesignProblem(p, umax=3.8e-3, theta_f=0.3, robust=("k",)),
            DesignProblem(p, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3),
            DesignProblem(
                free, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, velocity_constraint=False, robust=("k",)
            ),
            DesignProblem(p.replace(k=4e-2), theta_f=1.0, umax=3.8e-3, robust=("J2",)),
        ],
        "C": [
            DesignProblem(p.replace(J1=2.7e-5), theta_f=1.0, umax=3.8e-3),
            DesignProblem(p.replace(J1=2.7e-5), theta_f=1.0, umax=3.8e-3, robust=("k",)),
            DesignProblem(p.replace(fc=8e-4, fs=2e-3), theta_f=1.0, umax=3.8e-3),
            DesignProblem(p, umax=3.8e-3, theta_f=0.8, robust=("k",)),
            DesignProblem(p.replace(k=1.5e-2), theta_f=1.0, umax=3.8e-3),
            DesignProblem(p, theta_f=1.0, umax=5e-3, robust=("k",)),
            DesignProblem(p, umax=3.8e-3, theta_f=3.0),
            DesignProblem(p.replace(k=7e-3), umax=3.8e-3, theta_f=0.7, robust=("k",)),
        ],
    }


def solve_count_spread(problems, first_probe=None):
    """LP solves and rounds per design: each problem at T = 1, 2, 5, 10 ms and at N = 150.

    Also returns, per design, whether it is the fixed-N one and how far its first probe lay from the
    answer (``|tf_probe / tf - 1|``).
    """
    from twomass import min_time
    from twomass.design.search import minimum, pair, probe

    users = (minimum, pair)  # the modules that look first_probe up
    if first_probe is not None:
        for m in users:
            m.first_probe = first_probe
    try:
        counts, rounds, fixed_n, miss = [], [], [], []
        for prob in problems:
            for kw in ({"T": 1e-3}, {"T": 2e-3}, {"T": 5e-3}, {"T": 10e-3}, {"N": 150}):
                d = min_time(prob, **kw)
                counts.append(d.lp_solves)
                rounds.append(d.lp_rounds)
                fixed_n.append("N" in kw)
                miss.append(abs(d.history[0].tf / d.tf - 1))
    finally:
        for m in users:
            m.first_probe = probe.first_probe
    return counts, rounds, fixed_n, miss


def where_solves_go(counts, fixed_n, miss, near=0.01) -> str:
    """Mean solves in fixed-T and fixed-N designs, and with the first probe within ``near`` of the answer or not."""
    c, n, m = np.asarray(counts, float), np.asarray(fixed_n), np.asarray(miss)

    def part(mask):
        return f"{c[mask].mean():.2f} ({int(mask.sum())})" if mask.any() else "- (0)"

    return (
        f"fixed T {part(~n)}, fixed N {part(n)}; first probe within {near * 100:g} % of the answer "
        f"{part(m <= near)}, farther {part(m > near)}"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the T = 0.1 ms cases")
    ap.add_argument("--repeat", type=int, default=3, help="fresh processes per case (median seconds)")
    args = ap.parse_args(argv)
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    print(f"{'case':<22}{'path':<9}{'N':>6}{'solves':>8}{'seconds':>10}{'peak MB':>9}")
    results = {}
    steps = (1e-3,) if args.quick else (1e-3, 1e-4)
    for T in steps:
        for robust in ((), ("k",)):
            name = f"{'robust' if robust else 'nominal'} T={T * 1e3:g} ms"
            for kind in ("fast", "1 probe", "serial", "naive") if T < 1e-3 else ("fast", "serial", "naive"):
                if kind == "naive" and T < 1e-3:
                    N = results[(name, "fast")][0]
                    gb = N * N * 8 / 1e9
                    print(
                        f"{name:<22}{kind:<9}{'':>6}{'':>8}{'not run':>10}   (dense eq. 7 alone: {gb:.2f} GB)"
                    )
                    continue
                r = run_isolated(kind, robust, T, args.repeat)
                results[(name, kind)] = r
                print(f"{name:<22}{kind:<9}{r[0]:>6}{r[1]:>8}{r[2]:>10.3f}{r[3]:>9.0f}")
            if (name, "naive") in results:
                f, n = results[(name, "fast")], results[(name, "naive")]
                agree = "same N" if f[0] == n[0] else f"DIFFERENT N ({f[0]} vs {n[0]})"
                target = "  (target >= 100x)" if robust else ""
                print(f"{'':<22}speed-up {n[2] / f[2]:.1f}x, {agree}{target}")
            if T < 1e-3 and robust:
                print(f"{'':<22}fast {results[(name, 'fast')][2]:.2f} s (target < 3 s)")
    old_prior = lambda problem, tf_lb: 1.08 * tf_lb  # noqa: E731  (the prior before the period one)
    for name, problems in spreads().items():
        counts, rounds, fixed_n, miss = solve_count_spread(problems)
        old = solve_count_spread(problems, old_prior)[0]
        chosen = " (the prior was chosen on this one)" if name == "A" else ""
        print(
            f"spread {name}, {len(counts)} designs{chosen}: LP solves per design mean {np.mean(counts):.2f}, "
            f"max {max(counts)}, min {min(counts)} (target mean <= 3; floor 2); rounds {np.mean(rounds):.2f}; "
            f"first probe at 1.08 x the bound: {np.mean(old):.2f}"
        )
        print(f"{'':<10}mean solves (designs): {where_solves_go(counts, fixed_n, miss)}")


if __name__ == "__main__":
    main()
