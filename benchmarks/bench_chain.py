"""Chain designs: one LP and the certified minimum time, against the two-mass design in the same run.

Prints, side by side:

* one LP of a fixed horizon near N = 500: the two-mass tool (Table I, banded LP of
  ``twomass.design.lp``), the chain LP on the same two-mass plant, and the chain LP on three disks
  (``docs/examples/three_disk.toml``); the target is the chain LP within 2× of the two-mass one;
* the certified minimum time (proved least: every shorter horizon infeasible, by the monotone
  relaxation or by solving down to the rigid-body bound) for chains of 2, 3, 4 and 6 disks,
  nominal and robust to every spring, with its LP solves; the target is six disks in under 10 s
  on a 2-core machine; for six disks, the search without the relaxation beside it (the same N);
* the cost of one LP against N (250, 500, 1000) and against n (2, 3, 4, 6) at N = 500.

Run: ``python benchmarks/bench_chain.py`` (``--quick``: 3 and 6 disks only).  Seconds are the
median of ``--repeat`` solves (default 3).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from twomass import DesignProblem, preset
from twomass.core.threads import limit_process
from twomass.design.chain import ChainProblem, min_time_chain, solve_chain
from twomass.plant.chain import Chain, read_chain

ROOT = Path(__file__).resolve().parent.parent


def chain_of(n: int) -> Chain:
    """n disks in the ECP 205 size class: the example's three, extended with lighter disks."""
    J = [2.4e-3, 1.9e-3, 1.9e-3, 1.6e-3, 1.4e-3, 1.2e-3][:n]
    k = [2.7, 2.6, 2.4, 2.2, 2.0][: n - 1]
    return Chain(J=tuple(J), k=tuple(k), fc=0.02, fs=0.03)


def seconds(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def one_lp(repeat: int) -> None:
    from twomass.design.lp import solve

    p = preset("table1")
    T2 = 0.721 / 500  # Table I's move in about 500 samples
    two = DesignProblem(p, theta_f=1.0, umax=3.8e-3)
    N2 = 505
    chain2 = ChainProblem(Chain.from_parameters(p), 1.0, 3.8e-3)
    three, d3, _ = read_chain(ROOT / "docs" / "examples" / "three_disk.toml")
    T3 = 0.86 / 500
    chain3 = ChainProblem(three, d3["theta_f"], d3["umax"])
    base = seconds(lambda: solve(two, N2, T2), repeat)
    c2 = seconds(lambda: solve_chain(chain2, T2, N2), repeat)
    c3 = seconds(lambda: solve_chain(chain3, T3, 505), repeat)
    print(f"one LP at N = 505: two-mass tool {base * 1e3:.0f} ms | chain LP, same plant {c2 * 1e3:.0f} ms "
          f"({c2 / base:.1f}x) | chain LP, three disks {c3 * 1e3:.0f} ms ({c3 / base:.1f}x the two-mass tool; target 2x)")


def certified(ns, repeat: int) -> None:
    for n in ns:
        chain = chain_of(n)
        for robust in ((), ("k",)):
            problem = ChainProblem(chain, 1.0, 0.5, robust=robust)
            t0 = time.perf_counter()
            d = min_time_chain(problem, 5e-3)
            s = time.perf_counter() - t0
            print(f"{n} disks, {'robust to every spring' if robust else 'nominal'}, T = 5 ms: tf = {d.tf:.3f} s "
                  f"(N = {d.N}, bound {d.rigid_body_N}), {'proved least' if d.proved_least else 'NOT proved'}, "
                  f"{len(d.trials)} LPs in {s:.2f} s" + ("; target < 10 s" if n == 6 else ""))
            if n == 6:
                t0 = time.perf_counter()
                b = min_time_chain(problem, 5e-3, relax=False)
                sb = time.perf_counter() - t0
                print(f"    baseline, the same search without the relaxation: N = {b.N}, "
                      f"{'proved least' if b.proved_least else 'NOT proved'}, {len(b.trials)} LPs in {sb:.2f} s "
                      f"({sb / s:.1f}x the time)")


def scaling(repeat: int) -> None:
    chain3 = ChainProblem(chain_of(3), 1.0, 0.5)
    for N in (250, 500, 1000):
        T = 0.86 / N
        s = seconds(lambda T=T, N=N: solve_chain(chain3, T, N), repeat)
        print(f"three disks, one LP at N = {N}: {s * 1e3:.0f} ms ({s / N * 1e6:.0f} µs per sample)")
    for n in (2, 3, 4, 6):
        pr = ChainProblem(chain_of(n), 1.0, 0.5)
        T = pr.chain.rigid_body_time(1.0, 0.5) * 1.1 / 500
        s = seconds(lambda pr=pr, T=T: solve_chain(pr, T, 500), repeat)
        print(f"{n} disks, one LP at N = 500: {s * 1e3:.0f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    limit_process()
    one_lp(args.repeat)
    certified((3, 6) if args.quick else (2, 3, 4, 6), args.repeat)
    if not args.quick:
        scaling(args.repeat)


if __name__ == "__main__":
    main()
