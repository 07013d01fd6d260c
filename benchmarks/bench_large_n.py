"""Right at every size: the minimum-time search at thousands of samples, its time, solves and memory (issue 38).

Cases, each in its own process (peak memory is the child's maximum resident set):

- **baseline**: Table I, theta_f 1 rad, 1 ms: N = 721 in 3 solves;
- Table I, theta_f = 1e4 rad, 10 ms: the answer an independent LP finds is N = 6657 (6656
  infeasible); target under 20 s and 200 MB on this 2-core machine;
- the classic frictionless benchmark robust to k at 1 ms (m1 = m2 = k = 1, |u| <= 1): N = 5866,
  the first step above tf* = 5.86596 s.

For each: N, tf, LP solves, how many design LPs were infeasible or refused by the acceptance
(``twomass.design.lp.refinement``), whether the minimum is certified (N - 1 shown infeasible), the
worst violation as a fraction of its tolerance, seconds and peak MB. Run: ``python benchmarks/bench_large_n.py`` (about a minute).
"""

from __future__ import annotations

import json
import subprocess
import sys

CASE = r"""
import json, resource, sys, time
from twomass import DesignProblem, Parameters, min_time, preset
from twomass.core.threads import limit_process
limit_process()
name = sys.argv[1]
if name == "baseline":
    prob, T = DesignProblem(preset("table1"), theta_f=1.0, umax=3.8e-3), 1e-3
elif name == "theta_f 1e4":
    prob, T = DesignProblem(preset("table1"), theta_f=1e4, umax=3.8e-3), 1e-2
else:
    p = Parameters(J1=1.0, J2=1.0, k=1.0, fc=0.0, fs=0.0)
    prob = DesignProblem(p, theta_f=1.0, umax=1.0, umin=-1.0, velocity_constraint=False, robust=("k",))
    T = 1e-3
t0 = time.perf_counter()
d = min_time(prob, T=T)
s = time.perf_counter() - t0
refused = sum(1 for t in d.history if t.kind == "design" and not t.feasible)
print(json.dumps({"N": d.N, "tf": d.tf, "solves": d.lp_solves, "seconds": s, "worst": d.max_violation,
                  "designs_not_taken": refused, "certificate": d.certificate,
                  "MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

EXPECTED = {"baseline": 721, "theta_f 1e4": 6657, "classic robust, 1 ms": 5866}


def main() -> None:
    print("| case | N (expected) | tf (s) | LP solves | designs not taken | certified | worst / tolerance | seconds | peak MB |")
    print("|---|---|---|---|---|---|---|---|---|")
    out = {}
    for name, expected in EXPECTED.items():
        r = subprocess.run([sys.executable, "-c", CASE, name], capture_output=True, text=True, check=True)
        o = out[name] = json.loads(r.stdout)
        print(
            f"| {name} | {o['N']} ({expected}) | {o['tf']:.6g} | {o['solves']} | {o['designs_not_taken']} | "
            f"{'no' if 'not certified' in o['certificate'] else 'yes'} | "
            f"{o['worst']:.2g} | {o['seconds']:.1f} | {o['MB']:.0f} |"
        )
    big = out["theta_f 1e4"]
    met = big["seconds"] < 20 and big["MB"] < 200 and big["N"] == EXPECTED["theta_f 1e4"]
    print(
        f"theta_f 1e4: {big['seconds']:.1f} s and {big['MB']:.0f} MB against the targets of 20 s and "
        f"200 MB (issue 38): {'met' if met else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
