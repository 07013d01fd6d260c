"""Robustness the LP can trade for time (issue 40): the second-order robust design's solve time
beside the first order's (the baseline, measured in the same run), and the trade-off table of every
design kind on Table I and the light plant.

1. ``--robust-order 2`` against ``--robust`` on Table I at 1 ms and 5 ms: the median wall time of
   the whole certified search (``min_time``) over 5 repeats, N, and the ratio (target: under 3).
2. ``twomass.analysis.tradeoff.tradeoff`` at each plant's hardware period (Table I 5 ms, light
   plant 4 ms): move time against worst residual vibration (theta2 peak to peak after the move, by
   the exact stick–slip simulation on 9 stiffnesses) over k ±10 % and ±20 %, and which designs are
   dominated; with its wall time.

Run: ``python benchmarks/bench_tradeoff.py`` (about 20 s).
"""

from __future__ import annotations

import statistics
import time

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.analysis.tradeoff import markdown, tradeoff

LIGHT = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)
REPEATS = 5


def timed(problem, T):
    """Median wall time (s) of the certified search over REPEATS, and its design."""
    times, d = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        d = min_time(problem, T=T)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), d


def main() -> None:
    print("## Solve time: robust order 2 against order 1 (Table I, median of 5)\n")
    print("| T | order 1: N, s | order 2: N, s | ratio | certificate (order 2) |")
    print("|---|---|---|---|---|")
    base = DesignProblem(preset("table1"), theta_f=1.0, umax=3.8e-3, robust=("k",))
    for T in (1e-3, 5e-3):
        s1, d1 = timed(base, T)
        s2, d2 = timed(base.replace(robust_order=2), T)
        print(f"| {1e3 * T:g} ms | {d1.N}, {s1:.3f} | {d2.N}, {s2:.3f} | {s2 / s1:.2f} | {d2.certificate} |")
    for name, (p, theta_f, umax, T) in {
        "Table I": (preset("table1"), 1.0, 3.8e-3, 5e-3),
        "light plant": (LIGHT, 2.5, 8e-3, 4e-3),
    }.items():
        t0 = time.perf_counter()
        t = tradeoff(DesignProblem(p, theta_f=theta_f, umax=umax), T, plant=name)
        print(f"\n## {name}: theta_f {theta_f:g} rad, Umax {1e3 * umax:g} mN·m, T {1e3 * T:g} ms "
              f"({time.perf_counter() - t0:.1f} s)\n")
        print(markdown(t))
        for note in t.notes:
            print(f"\nnote: {note}")


if __name__ == "__main__":
    main()
