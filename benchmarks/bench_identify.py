"""Learning the plant from the runs (issue 23): time, accuracy, interval coverage, and the loop's round.

Prints, beside a baseline measured in the same run:

1. ``twomass.identification.runfit.learn`` on 25 maneuver runs of the Table I nominal design and 25
   break-away ramps, recorded on the lockstep virtual rig whose hidden plant is
   k -15 %, J2 +10 %, fc and fs +20 % (friction scatter 10 %, warped disk 5 %):
   seconds and the error of each parameter against the hidden truth (targets: under
   30 s; J1, J2, k within 2 %, fc, fs within 5 %). Baseline: the exact-simulation
   output-error fit (``twomass.identification.identify.fit``, all five parameters, finite
   differences) on one of those maneuver runs, from the same start. Beside fc and fs, the
   mean of what the rig actually drew for the runs they are learned from (``VirtualRig.drawn``):
   with 10 % scatter, 25 draws' own mean is off the hidden plant's by about 2 % (one standard
   error) before any estimate is made, so the line tells the estimator's error from the sample's;
2. the 95 % intervals' coverage of the truth over 20 seeds (offline virtual runs,
   25 + 25 per seed; target at least 90 %), the largest error against the truth and against
   each seed's own draws;
3. one loop (``twomass.identification.loop.run_loop``, 2 rounds of 25 runs) on the lockstep rig:
   seconds per round (target: under 2 minutes) and the round-2 / round-1 ratios;
4. with ``--wall-clock`` (about 95 s more: the runs take their real time), the same 25 + 25
   runs recorded on the wall-clock virtual rig, whose reads lag their samples: the learned read
   delays (encoders 1 and 2, read by two queries) and each parameter's error, beside the fit
   that takes every read at its sample (the baseline, as before the read delays were learned).

Run: ``python benchmarks/bench_identify.py [--wall-clock]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from twomass import DesignProblem, min_time, preset
from twomass.core.threads import limit_process
from twomass.identification.runfit import breakaway_profile, learn, run_data
from twomass.plant.experiments import Variation, virtual_experiments
from twomass.rig import open_rig
from twomass.rig.runner import run_experiment

T1 = preset("table1")
HIDDEN = dataclasses.replace(T1, k=0.85 * T1.k, J2=1.10 * T1.J2, fc=1.2 * T1.fc, fs=1.2 * T1.fs)
NAMES = ("J1", "J2", "k", "fc", "fs")
T = 5e-3


def record(tmp: Path, design, clock: str = "lockstep"):
    session = open_rig(None, HIDDEN, seed=11, variation=Variation(), clock=clock)
    try:
        common = dict(config=session.config, repeat=25, pause=0.0, settle=1.0, params=T1.as_dict())
        t0 = time.perf_counter()
        man = run_experiment(
            session.rig,
            design.u,
            T,
            tmp / "maneuver",
            name="nominal",
            **common,
            extra_meta={"intent": design.intent("preset table1").to_dict()},
        )
        ramp = run_experiment(
            session.rig,
            breakaway_profile(T1.fs, T, 3.8e-3),
            T,
            tmp / "ramp",
            name="ramp",
            **common,
            extra_meta={"profile_kind": "breakaway_ramp"},
        )
        return man, ramp, time.perf_counter() - t0, list(session.virtual.drawn)
    finally:
        session.close()


def errors(params) -> str:
    return ", ".join(f"{k} {100 * (getattr(params, k) / getattr(HIDDEN, k) - 1):+.2f} %" for k in NAMES)


def drawn_mean(draws, name: str) -> float:
    """The mean of what the virtual rig (or the offline runs) drew for ``name`` over these runs."""
    return float(np.mean([d["friction"][name] if "friction" in d else d[name] for d in draws]))


def against_draws(params, draws: dict) -> str:
    """fc, fs of the estimate against the mean their runs actually drew (``draws[name]``: the
    runs each is learned from), and that mean against the hidden plant (the scatter's own sample)."""
    return "; ".join(
        f"{k}: the runs drew {100 * (drawn_mean(draws[k], k) / getattr(HIDDEN, k) - 1):+.2f} % on average, "
        f"the estimate is {100 * (getattr(params, k) / drawn_mean(draws[k], k) - 1):+.2f} % from that"
        for k in ("fc", "fs")
    )


def baseline(man):
    """The exact-simulation output-error fit of one maneuver run (the fit twomass.identification.identify had)."""
    from twomass.identification.identify import fit
    from twomass.rig.procedures import Record

    rd = run_data([man])[0]
    rec = Record(rd.label, rd.t_read, rd.t_read, rd.u, rd.theta1, rd.theta2)
    t0 = time.perf_counter()
    res = fit([rec], T1.as_dict(), 8192)
    return time.perf_counter() - t0, res


def coverage(design, seeds=20):
    hits, worst = dict.fromkeys(NAMES, 0), dict.fromkeys(NAMES, 0.0)
    worst_drawn = dict.fromkeys(("fc", "fs"), 0.0)  # against the mean the seed's runs drew
    ramp_u = breakaway_profile(T1.fs, T, 3.8e-3)
    times = []
    for seed in range(seeds):
        with tempfile.TemporaryDirectory() as tmp:
            a = virtual_experiments(HIDDEN, design.u, T, theta_f=1.0, runs=25, seed=seed, out=Path(tmp) / "m")
            b = virtual_experiments(
                HIDDEN, ramp_u, T, theta_f=1.0, runs=25, seed=1000 + seed, out=Path(tmp) / "r"
            )
            t0 = time.perf_counter()
            lp = learn([a, b], start=T1)
            times.append(time.perf_counter() - t0)
        for k in NAMES:
            v, t = getattr(lp.params, k), getattr(HIDDEN, k)
            hits[k] += abs(v - t) <= lp.ci95[k]
            worst[k] = max(worst[k], abs(v / t - 1))
        draws = {"fc": [r.meta["friction"] for r in (*a.runs, *b.runs)]}
        draws["fs"] = draws["fc"][len(a.runs) :]  # fs from the ramps only
        for k in worst_drawn:
            worst_drawn[k] = max(worst_drawn[k], abs(getattr(lp.params, k) / drawn_mean(draws[k], k) - 1))
    return hits, worst, worst_drawn, times


def loop_round(tmp: Path):
    from twomass.identification.loop import run_loop

    session = open_rig(None, HIDDEN, seed=7, variation=Variation())
    stamps = []
    try:
        t0 = time.perf_counter()
        res = run_loop(
            session,
            T1,
            theta_f=1.0,
            umax=3.8e-3,
            T=T,
            out=tmp / "loop",
            rounds=2,
            repeat=25,
            pause=0.0,
            plant_source="preset table1",
            progress=lambda msg: stamps.append((time.perf_counter() - t0, msg)),
        )
        total = time.perf_counter() - t0
    finally:
        session.close()
    return res, total, stamps


def wall_clock(design) -> None:
    """Section 4: the recording on the wall-clock rig, learned with and without the read delays."""
    import twomass.identification.runfit as runfit

    with tempfile.TemporaryDirectory() as tmp:
        man, ramp, rec_s, draws = record(Path(tmp), design, clock="wall")
        lag = np.median([r.data["t_read"].to_numpy() - r.data["t"].to_numpy() for r in man.runs])
        print(
            f"recorded the same 25 + 25 runs on the wall-clock rig in {rec_s:.0f} s (reads {lag * 1e3:.2f} ms after the torque)"
        )
        lp = learn([man, ramp], start=T1)
        summary = lp.replay_summary()
        print(
            f"  learned read delays {lp.read_delay[0] * 1e3:.3f} ms (encoder 1), {lp.read_delay[1] * 1e3:.3f} ms "
            f"(encoder 2); {errors(lp.params)}; "
            f"replay median {summary['median_rms_counts']:.3g} counts"
        )
        real = runfit.READ_DELAY
        runfit.READ_DELAY = float("inf")  # every read taken at its sample: the fit before the delay
        try:
            base = learn([man, ramp], start=T1)
        finally:
            runfit.READ_DELAY = real
        print(
            f"  baseline, every read at its sample: {errors(base.params)}; "
            f"replay median {base.replay_summary()['median_rms_counts']:.3g} counts"
        )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wall-clock", action="store_true", help="also record and learn on the wall-clock rig")
    args = ap.parse_args(argv)
    limit_process()
    design = min_time(DesignProblem(T1, theta_f=1.0, umax=3.8e-3), T=T)
    if args.wall_clock:
        wall_clock(design)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        man, ramp, rec_s, draws = record(tmp, design)
        print(f"recorded 25 maneuver + 25 ramp runs on the lockstep rig in {rec_s:.1f} s")
        t0 = time.perf_counter()
        lp = learn([man, ramp], start=T1)
        fast = time.perf_counter() - t0
        print(
            f"learn (segments, projected initial states), 50 runs: {fast:.1f} s (target < 30 s); {errors(lp.params)}"
        )
        print(
            f"  fs identified: {lp.fs_identified}; runs left out: {len(lp.left_out)}; rms {lp.rms_counts:.2f} counts"
        )
        # the rig's friction scatters 10 % from run to run: the 25 ramps' own mean fs is off the
        # hidden plant's by about 2 % (one standard error) before any estimate is made
        print(
            f"  against the rig's own draws (fc: all 50 runs, fs: the 25 ramps): "
            f"{against_draws(lp.params, {'fc': draws, 'fs': draws[25:]})}"
        )
        lp25 = learn([man], start=T1)
        print(f"learn, the 25 maneuver runs alone: {lp25.seconds:.1f} s; {errors(lp25.params)} (fs: bound)")
        base_s, base = baseline(man)
        print(
            f"baseline identify.fit (exact simulation, finite differences), ONE maneuver run: {base_s:.1f} s; "
            f"{errors(base.params)}; rms {base.rms_counts:.1f} counts"
        )
        hits, worst, worst_drawn, times = coverage(design)
        print(
            "coverage of the 95 % intervals over 20 seeds (target >= 90 %): "
            + ", ".join(f"{k} {100 * hits[k] / 20:.0f} %" for k in NAMES)
        )
        print(
            "largest error over the 20 seeds: "
            + ", ".join(f"{k} {100 * worst[k]:.2f} %" for k in NAMES)
            + f"; learn median {np.median(times):.1f} s"
        )
        print(
            "largest error against the mean each seed's runs drew: "
            + ", ".join(f"{k} {100 * v:.2f} %" for k, v in worst_drawn.items())
        )
        res, total, stamps = loop_round(tmp)
        print(
            f"loop, 2 rounds of 25 + 25 runs on the lockstep rig: {total:.0f} s in all ({total / 2:.0f} s a round; "
            "target < 2 min a round)"
        )
        m1, m2 = res.rounds[0].metrics, res.rounds[1].metrics
        print(
            f"  round 2 / round 1: median |final error| {m2['median_abs_error_pct'] / m1['median_abs_error_pct']:.2f}, "
            f"median residual {m2['median_residual_rad'] / m1['median_residual_rad']:.2f}, peak spring torque "
            f"{m2['peak_spring_torque'] / m1['peak_spring_torque']:.2f}, runs stopped {m1['runs_stopped']} -> {m2['runs_stopped']}"
        )
        print(res.table())


if __name__ == "__main__":
    main()
