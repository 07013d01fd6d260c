"""Is the two-mass search's answer the least feasible horizon? Checked against the chain's proof.

The two-mass search (``twomass.design.search.min_time``) certifies "N feasible, N − 1 infeasible".
Feasibility need not be monotone in N (the floor ω1 ≥ ε forbids resting early; a damped robust
chain has N + 2 infeasible between feasible N + 1 and N + 3), so that pair alone does not prove N
least. The chain design (``twomass.design.chain.min_time_chain``) on the same plant as a two-disk
chain proves it where it can: every horizon below the monotone relaxation's least one is infeasible,
and every horizon from there to N − 1 is solved (without viscous ``b1`` on a robust design the
relaxation does not hold and it scans a stated window instead). This prints, per plant, robust
parameter and period, both answers, whether they agree and what the chain's certificate proves,
and the seconds of each search (the two-mass search is the baseline).

Run: ``python benchmarks/bench_two_mass_least.py``.
"""

from __future__ import annotations

import itertools
import time

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.core.threads import limit_process
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.plant.chain import Chain


def plants() -> dict:
    """Table I, the light plant (not Table I), each with spring damping; the light one with b1 too."""
    t1 = preset("table1")
    light = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3)
    return {
        "Table I": (t1, 1.0, 3.8e-3),
        "Table I, c": (Parameters(J1=t1.J1, J2=t1.J2, k=t1.k, fc=t1.fc, fs=t1.fs, c=2e-5), 1.0, 3.8e-3),
        "light": (light, 2.5, 8e-3),
        "light, c and b1": (Parameters(J1=light.J1, J2=light.J2, k=light.k, fc=light.fc, fs=light.fs, c=3e-5,
                                       b1=2e-5), 2.5, 8e-3),
    }


def main() -> None:
    limit_process()
    rows, agree, proved = [], 0, 0
    for (name, (p, theta_f, umax)), robust, T in itertools.product(plants().items(), [(), ("k",), ("J2",)],
                                                                  [5e-3, 2e-3]):
        t0 = time.perf_counter()
        two = min_time(DesignProblem(p, theta_f=theta_f, umax=umax, robust=robust), T=T)
        t1 = time.perf_counter()
        chain = min_time_chain(ChainProblem(Chain.from_parameters(p), theta_f, umax, robust=robust), T)
        t2 = time.perf_counter()
        agree += two.N == chain.N
        proved += chain.proved_least
        rows.append((name, ", ".join(robust) or "nominal", T, two.N, chain.N, chain.proved_least, t1 - t0, t2 - t1,
                     chain.certificate()))
    print("| plant | robust | T | two-mass N | chain N | proved least | two-mass s | chain s |")
    print("|---|---|---|---|---|---|---|---|")
    for name, robust, T, a, b, ok, sa, sb, _ in rows:
        print(f"| {name} | {robust} | {T * 1e3:g} ms | {a} | {b} | {'yes' if ok else 'no'} | {sa:.2f} | {sb:.2f} |")
    print(f"\nagree: {agree} of {len(rows)}; the chain's proof holds (every shorter horizon infeasible) in "
          f"{proved} of {len(rows)}")
    for name, robust, T, _, _, ok, _, _, why in rows:
        if not ok:
            print(f"- {name}, {robust}, {T * 1e3:g} ms: {why}")


if __name__ == "__main__":
    main()
