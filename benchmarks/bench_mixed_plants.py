"""Is the one-plant check of ``identify --from-runs`` calibrated? Genuine and mixed sets (issue 49).

For every shipped plant (Table I, ``docs/examples/light_plant.toml``, ``docs/examples/plant.toml``)
and two friction scatters (the virtual rig's 10 %, the paper rig's 5 %), each replication records
three sets of 25 runs on fresh draws: the nominal design, break-away ramps and the design robust to
k. **Genuine**: all three on the plant itself. **Mixed**: the robust design's set on a plant whose
stiffness is 5 % off (+5 % and -5 % in turn). ``twomass.identification.runfit.learn`` fits them
together; printed is how often it refuses them as "cannot be one plant", with a 95 % Wilson
interval, beside the previous release's rule (a median replay above 25 counts, or 5 times the
fits' noise), measured on the same fits.

Targets: genuine sets refused at most 1 % of the time, mixed sets at least 95 %.

Run: ``python benchmarks/bench_mixed_plants.py [--genuine 40] [--mixed 20] [--jobs 2]`` (about
15 minutes at the defaults on two cores). Seeds are the replication numbers: the same arguments
give the same figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PLANTS = {"table1": None, "light": ROOT / "docs/examples/light_plant.toml", "lab rig B": ROOT / "docs/examples/plant.toml"}
SCATTERS = {"10 %": 0.10, "5 %": 0.05}


def _plant(name):
    from twomass.plant.model import Parameters, design_table, preset, preset_design

    if PLANTS[name] is None:
        return preset("table1"), preset_design("table1")
    return Parameters.from_toml(PLANTS[name]), design_table(PLANTS[name])


def one(job):
    """One replication: ``(plant, scatter, kind, seed)`` -> (refused now, refused by the old rule)."""
    from twomass import DesignProblem, min_time
    from twomass.core.threads import limit_process
    from twomass.identification import runfit
    from twomass.plant.experiments import Variation, virtual_experiments

    limit_process()
    name, scatter, kind, seed = job
    p, design = _plant(name)
    theta_f, umax = design.get("theta_f", 1.0), design.get("umax", 3.8e-3)
    T = design.get("hardware_period", design.get("T", 5e-3))
    nominal = min_time(DesignProblem(p, theta_f=theta_f, umax=umax), T=T)
    robust = min_time(DesignProblem(p, theta_f=theta_f, umax=umax, robust=("k",)), T=T)
    v = Variation(fc_spread=SCATTERS[scatter], fs_spread=SCATTERS[scatter])
    other = p if kind == "genuine" else dataclasses.replace(p, k=p.k * (1.05 if seed % 2 else 0.95))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        common = dict(theta_f=theta_f, runs=25, variation=v)
        sets = [
            virtual_experiments(p, nominal.u, T, seed=seed, out=tmp / "nominal", **common),
            virtual_experiments(p, runfit.breakaway_for(p, T, umax), T, seed=100_000 + seed, out=tmp / "ramp", **common),
            virtual_experiments(other, robust.u, T, seed=200_000 + seed, out=tmp / "robust", **common),
        ]
        verdicts = {}
        saved = runfit._refuse_other_plants

        def both_rules(kept, replays, fit_rms):  # the old rule noted on the same fits, the new one applied
            by_set = {n: [r.rms_counts for r in rs] for n, rs in runfit._by_set(replays).items()}
            limit = max(25.0, 5.0 * float(np.median(fit_rms)))
            verdicts["old"] = any(float(np.median(v)) > limit for v in by_set.values())
            saved(kept, replays, fit_rms)

        runfit._refuse_other_plants = both_rules
        try:
            runfit.learn(sets, start=p)
            refused = False
        except runfit.FitError as exc:
            refused = "cannot be one plant" in str(exc)
        finally:
            runfit._refuse_other_plants = saved
        return refused, verdicts.get("old", refused)  # refused before the replays: by both rules


def wilson(hits: int, n: int) -> tuple[float, float]:
    """95 % Wilson interval of a proportion ``hits / n`` (scipy's)."""
    from scipy import stats

    ci = stats.binomtest(hits, n).proportion_ci(method="wilson")
    return float(ci.low), float(ci.high)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--genuine", type=int, default=40, help="genuine replications per plant and scatter")
    ap.add_argument("--mixed", type=int, default=20, help="mixed replications per plant and scatter")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    jobs = [(name, sc, kind, seed) for name in PLANTS for sc in SCATTERS
            for kind, n in (("genuine", args.genuine), ("mixed", args.mixed)) for seed in range(n)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(one, jobs, chunksize=4))
    print("| plant | friction scatter | sets | replications | refused now (95 % Wilson) | refused by the old rule |")
    print("|---|---|---|---|---|---|")
    totals = {"genuine": [0, 0, 0], "mixed": [0, 0, 0]}
    for name in PLANTS:
        for sc in SCATTERS:
            for kind in ("genuine", "mixed"):
                got = [r for j, r in zip(jobs, results, strict=True) if j[:3] == (name, sc, kind)]
                now, old = sum(r[0] for r in got), sum(r[1] for r in got)
                lo, hi = wilson(now, len(got))
                t = totals[kind]
                t[0] += now
                t[1] += old
                t[2] += len(got)
                print(f"| {name} | {sc} | {kind} | {len(got)} | {now} ({100 * lo:.0f} … {100 * hi:.0f} %) | {old} |")
    for kind, (now, old, n) in totals.items():
        lo, hi = wilson(now, n)
        print(f"all {kind}: refused {now} of {n} ({100 * now / n:.1f} %, 95 % Wilson {100 * lo:.1f} … {100 * hi:.1f} %); "
              f"the old rule {old} of {n}")


if __name__ == "__main__":
    main()
