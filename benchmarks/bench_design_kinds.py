"""Time per design of each kind, at T = 1 ms and 5 ms, beside the plain design (same run).

Kinds: the paper's sampled LP (velocity at the samples only), ours with the between-samples rows
(the default), a velocity floor of 0.03 rad/s, the friction band +-10 % (sliding for every constant
fc in the band; includes its exact check at the band's four corners), the sensitivity design robust
to k, and the minimax design over k +-30 % (shortest horizon for a worst residual of 5 mrad; 5
sampled plants), beside the minimax search as first built (feasibility LPs on HiGHS' interior
point, doubling then plain bisection on N): the baseline of ``twomass.design.minimax``'s Clarabel LPs that
minimise the residual and interpolate log(beta) between horizons.
Each is timed once, in this process, with its tf and LP solves.
"""

from __future__ import annotations

import time

from baseline_search import bisect_samples

from twomass import DesignProblem, min_time, preset
from twomass.design.minimax import min_time_minimax, minimax


def minimax_bisection_highs(problem, T, ranges, bound):
    """The first minimax search: feasibility LPs (HiGHS IPM), doubling from the nominal minimum, bisection."""
    solves = 0

    def feasible(n):
        nonlocal solves
        solves += 1
        return minimax(problem, n, T, ranges, bound=bound, engine="highs-ipm").feasible

    lo, step, hi = min_time(problem, T=T).N - 1, 1, None
    while hi is None:
        n = lo + step
        if feasible(n):
            hi = n
        else:
            lo, step = n, 2 * step
    return bisect_samples(feasible, lo, hi), solves


def main():
    p = preset()
    print(f"{'kind':<42}{'T (ms)':>7}{'tf (s)':>9}{'solves':>8}{'seconds':>9}")
    for T in (5e-3, 1e-3):
        rows = []
        for name, prob in (
            (
                "plain (the paper's: samples only)",
                DesignProblem(p, theta_f=1.0, umax=3.8e-3, intersample_step=0.0),
            ),
            ("between-samples rows (default)", DesignProblem(p, theta_f=1.0, umax=3.8e-3)),
            ("velocity floor 0.03 rad/s", DesignProblem(p, theta_f=1.0, umax=3.8e-3, eps=0.03)),
            ("friction band +-10 %", DesignProblem(p, theta_f=1.0, umax=3.8e-3, friction_range=0.1)),
            ("sensitivity, robust to k", DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=("k",))),
        ):
            t0 = time.perf_counter()
            d = min_time(prob, T=T)
            rows.append((name, d.tf, d.lp_solves, time.perf_counter() - t0))
        t0 = time.perf_counter()
        mm = min_time_minimax(DesignProblem(p, theta_f=1.0, umax=3.8e-3), T, {"k": 0.3}, bound=5e-3)
        fast = time.perf_counter() - t0
        rows.append(("minimax k +-30 %, residual <= 5 mrad", mm.tf, mm.lp_solves, fast))
        t0 = time.perf_counter()
        n_base, solves = minimax_bisection_highs(
            DesignProblem(p, theta_f=1.0, umax=3.8e-3), T, {"k": 0.3}, 5e-3
        )
        base = time.perf_counter() - t0
        rows.append(("  as first built (HiGHS, bisection)", n_base * T, solves, base))
        for name, tf, solves, sec in rows:
            print(f"{name:<42}{T * 1e3:>7g}{tf:>9.3f}{solves!s:>8}{sec:>9.2f}")
        same = "same N" if n_base == mm.N else f"DIFFERENT N ({mm.N} vs {n_base})"
        print(f"{'':<42}minimax {base / fast:.1f}x faster than as first built, {same}")


if __name__ == "__main__":
    main()
