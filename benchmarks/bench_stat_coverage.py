"""Do the comparisons' 95 % intervals hold the value they estimate? Coverage on the virtual rig (issue 49).

Two designs for one plant and move (nominal and robust to k), played on the same plant: a virtual
rig with the paper's spring error (k -10 %) and friction scatter, ``--pool`` runs each, run i of
both on the same draws (one seed). The pool is the population: every measure's population value
(the estimand of :mod:`twomass.analysis.inference`) is computed on all of it:

- a location measure, paired: the median of the ``pool`` paired differences;
- a location measure, unpaired: the Hodges–Lehmann shift, the median of all ``pool²`` differences;
- the final error's spread: ``std(B) - std(A)`` over the pool.

Each replication then draws ``n`` pairs (paired), or ``n`` runs of A and ``n`` other runs of B
(unpaired: disjoint halves of the pool, so no run meets its own draw), without replacement, and
asks :func:`twomass.analysis.paired.changes`' procedures for the interval. Printed, for paired and
unpaired sets of 5, 10, 25 and 50 runs and every measure: how often the interval held the population
value, with its own 95 % Wilson interval over the replications, and the interval's stated
confidence. Target: at least 93 %, and not far above 97 % (an interval much too wide also fails
the reader). Five pairs cannot give a 95 % sign-test interval: the widest, a 93.75 % one, is
measured (the comparison's verdict there is "too few runs").

The baseline, measured in the same run on the same replications: the previous release's
procedure, the percentile bootstrap (4000 resamples) of the median of paired differences, of the
difference of the medians when unpaired, and of the difference of the stds.

Run: ``python benchmarks/bench_stat_coverage.py [--pool 2000] [--reps 1000] [--plant table1|light]``
(about 2 minutes at the defaults). The same arguments give the same figures on any machine.

A spread's interval is given from :data:`twomass.analysis.inference.SPREAD_MIN_RUNS` runs a side
only; below, the row says so (and the baseline's coverage shows why). A column gives the share of
the population's differences that equal its value exactly: encoder counts tie, and where many do,
any interval that holds 95 % for continuous data holds more here.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.analysis import inference
from twomass.analysis.paired import MEASURES, run_measures
from twomass.core.threads import limit_process
from twomass.plant.experiments import Variation, virtual_experiments

#: name: (plant, theta_f rad, umax N·m, T s)
PLANTS = {
    "table1": (preset("table1"), 1.0, 3.8e-3, 5e-3),
    "light": (Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3), 2.5, 8e-3, 4e-3),
}
SIZES = (5, 10, 25, 50)
SEED = 49


def pools(plant_key: str, pool: int, workdir: Path) -> tuple[dict, dict, str]:
    """The nominal and robust designs' measures over ``pool`` paired runs each: key -> array."""
    p, theta_f, umax, T = PLANTS[plant_key]
    out = {}
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        d = min_time(DesignProblem(p, theta_f=theta_f, umax=umax, robust=robust), T=T)
        rs = virtual_experiments(p, d.u, T, theta_f=theta_f, runs=pool, seed=SEED,
                                 variation=Variation.paper(), out=workdir / name)
        m = run_measures(rs)
        out[name] = {key: np.array([m[i][key] for i in sorted(m)]) for key, *_ in MEASURES}
    what = f"{plant_key}: theta_f {theta_f:g} rad, Umax {1e3 * umax:g} mN·m, T {1e3 * T:g} ms"
    return out["nominal"], out["robust"], what


def population(a: np.ndarray, b: np.ndarray, stat: str, paired: bool) -> float:
    """The estimand on the whole pool."""
    if stat == "std":
        return float(np.std(b, ddof=1) - np.std(a, ddof=1))
    if paired:
        return float(np.median(b - a))
    half = a.size // 2
    return float(np.median((b[half:][None, :] - a[:half][:, None]).ravel()))


def interval(xa, xb, stat: str, paired: bool) -> tuple[float, float, float]:
    """Today's interval and its stated confidence."""
    if stat == "std":
        e = inference.spread_difference(xa, xb, paired, with_p=False)
    else:
        e = inference.compare_location(xa, xb, paired)
    return e.low, e.high, e.confidence


def baseline(xa, xb, stat: str, paired: bool, rng) -> tuple[float, float]:
    """The previous release's percentile bootstrap (4000 resamples)."""
    ia = rng.integers(0, xa.size, (4000, xa.size))
    ib = ia if paired else rng.integers(0, xb.size, (4000, xb.size))
    if stat == "std":
        d = np.std(xb[ib], axis=1, ddof=1) - np.std(xa[ia], axis=1, ddof=1)
    elif paired:
        d = np.median(xb[ib] - xa[ia], axis=1)
    else:
        d = np.median(xb[ib], axis=1) - np.median(xa[ia], axis=1)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return float(lo), float(hi)


def wilson(hits: int, n: int) -> tuple[float, float]:
    """95 % Wilson interval of a proportion ``hits / n`` (scipy's)."""
    from scipy import stats

    ci = stats.binomtest(hits, n).proportion_ci(method="wilson")
    return float(ci.low), float(ci.high)


def coverage(a: dict, b: dict, reps: int) -> list[dict]:
    rows = []
    for paired in (True, False):
        for n in SIZES:
            rng = np.random.default_rng([SEED, n, paired])
            pool = a[MEASURES[0][0]].size
            draws = []
            for _ in range(reps):
                if paired:
                    i = rng.choice(pool, n, replace=False)
                    draws.append((i, i))
                else:
                    half = pool // 2
                    draws.append((rng.choice(half, n, replace=False), half + rng.choice(pool - half, n, replace=False)))
            for key, label, _unit, stat in MEASURES:
                truth = population(a[key], b[key], stat, paired)
                held = held_base = given = 0
                conf = []
                brng = np.random.default_rng([SEED, n, paired, 7])
                for ia, ib in draws:
                    lo, hi, c = interval(a[key][ia], b[key][ib], stat, paired)
                    if math.isfinite(lo) and math.isfinite(hi):
                        given += 1
                        held += lo <= truth <= hi
                        conf.append(c)
                    blo, bhi = baseline(a[key][ia], b[key][ib], stat, paired, brng)
                    held_base += blo <= truth <= bhi
                rows.append({"paired": paired, "n": n, "measure": label, "truth": truth, "held": held,
                             "given": given, "reps": reps, "baseline": held_base,
                             "confidence": float(np.median(conf)) if conf else math.nan,
                             "ties": ties(a[key], b[key], stat, paired, truth)})
    return rows


def ties(a, b, stat: str, paired: bool, truth: float) -> float:
    """The share of the population's differences equal to its value (an atom: encoder counts)."""
    if stat == "std":
        return 0.0
    if paired:
        return float(np.mean((b - a) == truth))
    half = a.size // 2
    return float(np.mean((b[half:][None, :] - a[:half][:, None]) == truth))


def verdict(row) -> str:
    if not row["given"]:
        return "no interval"
    share = row["held"] / row["given"]
    if share < 0.93:
        return "UNDER"
    if share > 0.99:
        return "too wide" + (" (ties)" if row["ties"] > 0.05 else "")
    return "ok"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pool", type=int, default=2000, help="paired runs per design (the population)")
    ap.add_argument("--reps", type=int, default=1000, help="replications per size")
    ap.add_argument("--plant", choices=sorted(PLANTS), default="table1")
    args = ap.parse_args()
    limit_process()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        a, b, what = pools(args.plant, args.pool, Path(tmp))
    t_pool = time.perf_counter() - t0
    rows = coverage(a, b, args.reps)
    print(f"# coverage of the 95 % intervals, robust against nominal, {what}; virtual rig k -10 %, "
          f"friction scatter 5 %; population: {args.pool} paired runs; {args.reps} replications a row")
    print(f"# pool {t_pool:.0f} s, replications {time.perf_counter() - t0 - t_pool:.0f} s\n")
    print("| runs | n | measure | stated confidence | held (95 % Wilson) | | ties at the value | "
          "baseline: percentile bootstrap |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        side = "paired" if r["paired"] else "unpaired"
        base = f"{100 * r['baseline'] / r['reps']:.1f} %"
        if not r["given"]:
            why = (f"fewer than {inference.SPREAD_MIN_RUNS} pairs" if r["paired"]
                   else "none for unpaired sets: measured under, 91.5–91.8 %")
            print(f"| {side} | {r['n']} | {r['measure'].replace('|', '∣')} | – | no interval ({why}) | – | – | {base} |")
            continue
        lo, hi = wilson(r["held"], r["given"])
        share = r["held"] / r["given"]
        print(f"| {side} | {r['n']} | {r['measure'].replace('|', '∣')} | {100 * r['confidence']:.1f} % | "
              f"{100 * share:.1f} % ({100 * lo:.1f} … {100 * hi:.1f}) | {verdict(r)} | {100 * r['ties']:.0f} % | "
              f"{base} |")
    given = [r for r in rows if r["given"]]
    bad = [r for r in given if verdict(r) != "ok"]
    print(f"\n{len(given) - len(bad)} of {len(given)} rows with an interval within 93–99 %"
          f" ({len(rows) - len(given)} rows give none)" + (
              "; outside: " + "; ".join(f"{'paired' if r['paired'] else 'unpaired'} n={r['n']} {r['measure']} "
                                        f"{100 * r['held'] / r['given']:.1f} %" for r in bad) if bad else ""))


if __name__ == "__main__":
    main()
