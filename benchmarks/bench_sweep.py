"""Sweeps and Monte Carlo: serially against a Dask local cluster (2 worker processes), same run.

Prints cells per second of design sweeps (Table I, T = 5 ms, theta_f x umax x robust) at three
grid sizes, serial and on the local cluster (cluster start-up included, and also without it; the
serial process and the cluster's workers each warmed up by the same four cells first), and
the wall time of a Monte Carlo of the two Table I designs on 10 000 plants (10 % friction scatter)
on the cluster, beside 1 000 plants serially.  Target (issue 14): 10 000 plants well under a
minute on this 2-core machine; issue 25: a 2-worker cluster >= 1.6x one process on 64 cells.
"""

from __future__ import annotations

import time

import numpy as np

from twomass import DesignProblem, min_time, preset
from twomass.scale.sweep import dask_client, monte_carlo, sweep


def grid(n_theta: int) -> dict:
    return {
        "theta_f": list(np.round(np.linspace(0.5, 2.0, n_theta), 3)),
        "umax": [3.0e-3, 3.8e-3],
        "robust": ["", "k"],
    }


WARM = {"theta_f": [0.7, 1.3], "umax": [3.8e-3], "robust": ["", "k"]}


def warm_up():
    """Four cells in this process: the first cells pay for first calls (solver set-up, caches)."""
    sweep(WARM, params=preset(), base={"T": 5e-3}, serial=True)


def main():
    p = preset()
    warm_up()  # the serial process, as each worker below, before anything is timed
    print(
        f"{'cells':>6}{'serial cells/s':>16}{'cluster cells/s':>17}{'(without start-up)':>20}"
        f"{'(start-up)':>12}"
    )
    for n in (2, 8, 16):
        axes = grid(n)
        cells = 4 * n
        t0 = time.perf_counter()
        sweep(axes, params=p, base={"T": 5e-3}, serial=True)
        t_serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        with dask_client(n_workers=2) as client:
            client.run(warm_up)  # on every worker, the same four cells
            t1 = time.perf_counter()
            sweep(axes, params=p, base={"T": 5e-3}, scheduler=client.scheduler.address)
            t2 = time.perf_counter()
        t_cluster = time.perf_counter() - t0
        print(
            f"{cells:>6}{cells / t_serial:>16.2f}{cells / t_cluster:>17.2f}{cells / (t2 - t1):>20.2f}"
            f"{t1 - t0:>10.1f} s"
        )
    print(
        f"{cells}-cell sweep: the 2-worker cluster does {t_serial / (t2 - t1):.2f}x one process's cells/s "
        f"once started (target >= 1.6x; both warmed up by the same four cells), {t_serial / t_cluster:.2f}x "
        f"with its start-up ({t1 - t0:.1f} s: two worker processes importing Dask, NumPy, SciPy, and "
        "their four warm-up cells)"
    )
    dn = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3), T=5e-3)
    dr = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3)
    designs = {"nominal": (dn.u, dn.T), "robust": (dr.u, dr.T)}
    spread = {"fc": 0.10, "fs": 0.10}
    t0 = time.perf_counter()
    monte_carlo(designs, p, spread, theta_f=1.0, plants=1000, serial=True)
    t_ser = time.perf_counter() - t0
    t0 = time.perf_counter()
    with dask_client(n_workers=2) as client:
        t1 = time.perf_counter()
        mc = monte_carlo(designs, p, spread, theta_f=1.0, plants=10_000, scheduler=client.scheduler.address)
        t2 = time.perf_counter()
    print(
        f"Monte Carlo, 2 designs: 1 000 plants serial {t_ser:.1f} s; 10 000 plants on the local cluster "
        f"{time.perf_counter() - t0:.1f} s ({t2 - t1:.1f} s without start-up; target well under 60 s); "
        f"{len(mc.frame)} simulations"
    )


if __name__ == "__main__":
    main()
