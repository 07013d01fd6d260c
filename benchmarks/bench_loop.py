"""Does the loop's interval hold on fresh draws? The loop on three plants, replayed independently (issue 41).

For each plant of ``bench_coverage.py`` (light load, heavy load at 5 ms, stiff and light; the
virtual rig plays the believed plant with k -12 %, J2 +7 %, fc +15 %, fs +8 %, 10 % friction
scatter, 5 % warp) ``twomass.identification.loop.run_loop`` runs 2 rounds of 25 runs from the
believed plant on the lockstep rig (seed 7). Its kept round 2 (ablation step (c)) against round 1
gives, paired on the rig's equal draws, the change of the median |final error| and of the median
residual vibration with a 95 % interval. Then both rounds' profiles are replayed offline on the
same hidden plant with **other** equal draws (``virtual_experiments``, seed 2027, 25 runs each),
and the replay's change (with its own interval) is printed beside the loop's: the loop's claim
holds when the replay's change falls inside the loop's interval.

Timing: each round's seconds are printed. The lockstep rig skips the pause before each run (its
time is the plant's own), so the first plant's loop, run with the default 0.5 s pause, takes what
the others take without one. Last, one round of the first plant's loop on the **wall-clock**
virtual rig with the default pause, where every run takes its real time: what a round costs on a
real rig. Its baseline is the same round on the lockstep rig, timed above.

Run: ``python benchmarks/bench_loop.py`` (about 6 minutes).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_coverage import PLANTS, hidden  # noqa: E402

from twomass.analysis.paired import changes  # noqa: E402
from twomass.core.threads import limit_process  # noqa: E402
from twomass.identification.loop import run_loop  # noqa: E402
from twomass.plant.experiments import Variation, virtual_experiments  # noqa: E402
from twomass.rig import open_rig  # noqa: E402

MEASURES = ("|final error| of inertia 1 (median)", "residual vibration, theta2 p-p (median)")
RUNS = 25
REPLAY_SEED = 2027


def loop(name: str, tmp: Path, pause: float, clock: str = "lockstep", rounds: int = 2):
    p, theta_f, umax, T = PLANTS[name]
    session = open_rig(None, hidden(p), seed=7, variation=Variation(), umax=umax, clock=clock)
    stamps = []
    try:
        t0 = time.perf_counter()
        res = run_loop(
            session, p, theta_f=theta_f, umax=umax, T=T, out=tmp / "loop", rounds=rounds, repeat=RUNS, pause=pause,
            plant_source=name, progress=lambda msg: stamps.append((time.perf_counter() - t0, msg)),
        )
        total = time.perf_counter() - t0
    finally:
        session.close()
    return res, total, stamps


def round_seconds(stamps, total: float) -> list[float]:
    """Seconds of each round (round 2 with its ablation), from the loop's progress messages."""
    starts = [t for t, msg in stamps if msg.split(":")[0].split()[-1].isdigit() and " design, tf" in msg]
    return [b - a for a, b in zip(starts, [*starts[1:], total], strict=True)]


def replay(name: str, res, tmp: Path):
    """Both rounds' profiles on the hidden plant with seed REPLAY_SEED (equal draws), round 2 against 1."""
    p, theta_f, umax, T = PLANTS[name]
    sets = [
        virtual_experiments(hidden(p), r.u, T, theta_f=theta_f, runs=RUNS, seed=REPLAY_SEED, out=tmp / f"replay{r.index}")
        for r in res.rounds[:2]
    ]
    k = float(res.rounds[1].learned.params.k)  # the loop's own stiffness for both (the learned one)
    return changes(sets[0], sets[1], theta_f, k=k)


def main() -> None:
    limit_process()
    held = 0
    for i, name in enumerate(PLANTS):
        pause = 0.5 if i == 0 else 0.0
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            res, total, stamps = loop(name, tmp, pause)
            kept = next(a for a in res.rounds[1].ablation if a["step"] == "(c)")
            claimed = {m["measure"]: m for m in kept["changes"]["measures"]}
            again = {r.measure: r for r in replay(name, res, tmp).rows}
        rounds = ", ".join(f"round {j + 1} {s:.0f} s" for j, s in enumerate(round_seconds(stamps, total)))
        print(
            f"\n{name}: loop of 2 rounds x {RUNS} runs (+ ramps, + ablation) in {total:.0f} s with a "
            f"{pause:g} s pause before each run ({rounds}); round 2: {res.rounds[1].design_kind}"
        )
        print("  | measure | the loop: round 2 - round 1 (95 %) | replay, other equal draws | inside |")
        print("  |---|---|---|---|")
        for m in MEASURES:
            c, r = claimed[m], again[m]
            lo, hi = c["ci95"]
            inside = lo <= r.change <= hi
            held += inside
            print(
                f"  | {m} | {c['change']:+.4g} ({lo:+.4g} … {hi:+.4g}) {c['unit']} | {r.change:+.4g} "
                f"({r.low:+.4g} … {r.high:+.4g}) | {'yes' if inside else 'NO'} |"
            )
    print(f"\nthe replay's change inside the loop's interval: {held} of {2 * len(PLANTS)}")
    name = next(iter(PLANTS))
    with tempfile.TemporaryDirectory() as tmp:
        _, total, _ = loop(name, Path(tmp), 0.5, clock="wall", rounds=1)
    print(
        f"\n{name}, round 1 ({RUNS} maneuvers, {RUNS} ramps, identify) on the wall-clock rig with the "
        f"default 0.5 s pause: {total:.0f} s (lockstep, above: the same round's seconds)"
    )


if __name__ == "__main__":
    main()
