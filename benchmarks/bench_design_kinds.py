"""Time per design of each kind, at T = 1 ms and 5 ms, beside the plain design (same run).

Kinds: the paper's sampled LP (velocity at the samples only), ours with the between-samples rows
(the default), a velocity floor of 0.03 rad/s, the friction band +-10 % (sliding for every constant
fc in the band; includes its exact check at the band's four corners), the sensitivity design robust
to k, and the minimax design over k +-30 % (shortest horizon for a worst residual of 5 mrad; 5
sampled plants).
Each is timed once, in this process, with its tf and LP solves.
"""

from __future__ import annotations

import time

from twomass import DesignProblem, min_time, preset
from twomass.minimax import min_time_minimax


def main():
    p = preset()
    print(f"{'kind':<42}{'T (ms)':>7}{'tf (s)':>9}{'solves':>8}{'seconds':>9}")
    for T in (5e-3, 1e-3):
        rows = []
        for name, prob in (
            ("plain (the paper's: samples only)", DesignProblem(p, intersample_step=0.0)),
            ("between-samples rows (default)", DesignProblem(p)),
            ("velocity floor 0.03 rad/s", DesignProblem(p, eps=0.03)),
            ("friction band +-10 %", DesignProblem(p, friction_range=0.1)),
            ("sensitivity, robust to k", DesignProblem(p, robust=("k",))),
        ):
            t0 = time.perf_counter()
            d = min_time(prob, T=T)
            rows.append((name, d.tf, d.lp_solves, time.perf_counter() - t0))
        t0 = time.perf_counter()
        mm = min_time_minimax(DesignProblem(p), T, {"k": 0.3}, bound=5e-3)
        rows.append(("minimax k +-30 %, residual <= 5 mrad", mm.tf, "-", time.perf_counter() - t0))
        for name, tf, solves, sec in rows:
            print(f"{name:<42}{T * 1e3:>7g}{tf:>9.3f}{solves!s:>8}{sec:>9.2f}")


if __name__ == "__main__":
    main()
