"""Exact stick–slip simulation against solve_ivp with events, and 25 virtual runs.

Prints, in one process: the time to simulate a 1.5 s maneuver of 1 ms input
samples with :func:`twomass.plant.simulate.simulate` and with the
:func:`twomass.plant.simulate.simulate_ivp` reference (DOP853, rtol 1e-11), their
ratio and largest disagreement, for the design plant (no stops before tf) and
an off-design plant (friction +20 %: sticks, slips and reverses); then the time
of 25 virtual runs with the default friction scatter, warped disk and
encoder quantisation (including writing the run set).  Best of 5 for the fast
simulation, single runs for solve_ivp.
"""

from __future__ import annotations

import tempfile
import time

import numpy as np

from twomass import DesignProblem, min_time, preset
from twomass.plant.experiments import virtual_experiments
from twomass.plant.simulate import simulate, simulate_ivp


def best_of(fn, n=5):
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    p = preset()
    d = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3), T=1e-3)
    t_end = 1.5
    print(f"profile: nominal Table I design, {d.N} samples of 1 ms, simulated to {t_end} s")
    print(f"{'plant':<22}{'exact (ms)':>12}{'solve_ivp (ms)':>16}{'ratio':>8}{'events':>8}{'max |dx|':>11}")
    for name, q in (("design plant", p), ("fc +20 %", p.replace(fc=p.fc * 1.2))):
        t_fast, tr = best_of(lambda q=q: simulate(q, d.u, 1e-3, t_end=t_end))
        t0 = time.perf_counter()
        t_ref, x_ref, ev = simulate_ivp(q, d.u, 1e-3, t_end=t_end)
        t_ivp = time.perf_counter() - t0
        dx = np.abs(tr.at(t_ref) - x_ref).max()
        print(
            f"{name:<22}{t_fast * 1e3:>12.2f}{t_ivp * 1e3:>16.1f}{t_ivp / t_fast:>8.0f}{len(tr.events):>8}{dx:>11.1e}"
        )
    # growth with the profile's length: the design and 0.3 s of rest, repeated (issue 13: linear)
    base = np.concatenate([d.u, np.zeros(300)])
    print(f"{'samples':>9}{'simulate (s)':>14}{'resample (s)':>14}{'us per sample':>15}")
    for reps in (10, 100, 400):
        u = np.tile(base, reps)
        t0 = time.perf_counter()
        tr = simulate(p, u, 1e-3)
        t1 = time.perf_counter()
        tr.resample(1e-3)
        t2 = time.perf_counter()
        print(f"{len(u):>9}{t1 - t0:>14.2f}{t2 - t1:>14.2f}{(t2 - t0) / len(u) * 1e6:>15.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rs = virtual_experiments(p, d.u, 1e-3, theta_f=1.0, runs=25, seed=0, out=tmp)
        t_runs = time.perf_counter() - t0
    print(
        f"25 virtual runs (scatter, warp, quantisation, files written): {t_runs:.2f} s "
        f"({len(rs.runs)} runs, {len(rs.runs[0].data)} samples each)"
    )


if __name__ == "__main__":
    main()
