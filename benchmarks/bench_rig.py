"""The virtual rig: service time per exchange, and 25 runs through the CLI in lockstep.

Prints, in one process, beside a baseline measured in the same run:

1. the time :meth:`VirtualRig.handle` takes per exchange (median, 99th
   percentile, worst) for the frames of 25 runs of the 5 ms Table I design
   (set-point, two encoder reads per sample; homing between runs) in lockstep;
   and the physics per set-point over the uneven spans a wall clock gives, with
   the one-step plant (:class:`twomass.plant.stepper.Stepper`) against the baseline
   the rig fell back to before: the full event simulation
   ``simulate(params, [u], dt, x0=x)`` per step;
2. the wall time of ``twomass rig-sim`` (lockstep) + ``twomass rig run
   --repeat 25`` of that design, two processes over a pseudo-terminal, against
   the real time the same experiment takes on the wall clock (25 x (pause +
   profile + settle)).

Targets (issue 9): every exchange well under a millisecond; the 25-run CLI
experiment under 10 s.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from twomass import DesignProblem, min_time, preset
from twomass.plant.simulate import Friction, simulate
from twomass.plant.stepper import Stepper
from twomass.rig.config import RigConfig
from twomass.rig.protocol import frame_command
from twomass.rig.virtual_rig import VirtualRig

RUNS, SETTLE, PAUSE = 25, 1.0, 2.0


def frames(u, cfg: RigConfig, runs: int):
    """The command frames a runner sends for ``runs`` runs of ``u`` (with the settle tail)."""
    n_settle = int(round(SETTLE / 5e-3))
    out = [frame_command(cfg.node, "VC", 5000)]
    for _ in range(runs):
        out += [frame_command(cfg.node, c) for c in ("DI", cfg.home_command, "AB", "EN")]
        for uk in np.concatenate([u, np.zeros(n_settle)]):
            out.append(frame_command(cfg.node, cfg.torque_command, cfg.torque_to_units(uk)))
            out.append(frame_command(cfg.node, cfg.encoder1_command))
            out.append(frame_command(cfg.node, cfg.encoder2_command))
    return out


def service_times(u, runs):
    """Wall time of each ``handle`` call, and the command of each frame."""
    cfg = RigConfig()
    vr = VirtualRig(preset(), cfg, seed=1)
    times, kinds = [], []
    try:
        for f in frames(u, cfg, runs):
            t0 = time.perf_counter()
            vr.handle(f)
            times.append(time.perf_counter() - t0)
            kinds.append(f.split()[1].split(b"#")[0].strip().decode())
    finally:
        vr.stop()
    return np.array(times), np.array(kinds)


def physics_steps(u, durations):
    """Per set-point physics on the wall clock's uneven spans: the one-step plant and the old path."""
    p = preset()
    st = Stepper(p)
    fr = Friction.of(p)
    new, old = [], []
    for fn, out in (
        (lambda x, uk, dt: st.advance(x, uk, dt, fr), new),
        (lambda x, uk, dt: simulate(p, [uk], dt, x0=x, friction=fr).x[-1], old),
    ):
        x = np.zeros(4)
        for uk, dt in zip(u, durations, strict=True):
            t0 = time.perf_counter()
            x = fn(x, uk, dt)
            out.append(time.perf_counter() - t0)
    return np.array(new), np.array(old)


def cli_lockstep(csv: Path, out: Path) -> float:
    env = dict(os.environ, MPLBACKEND="Agg")
    port_file = out.parent / "port"
    sim = subprocess.Popen(
        [sys.executable, "-m", "twomass.cli", "rig-sim", "--seed", "1", "--port-file", str(port_file)],
        stdout=subprocess.DEVNULL,
        env=env,
    )
    try:
        while not port_file.exists():
            time.sleep(0.02)
        port = port_file.read_text().strip()
        t0 = time.perf_counter()
        r = subprocess.run(
            [sys.executable, "-m", "twomass.cli", "rig", "run", "--port", port, "--profile", str(csv)]
            + ["--repeat", str(RUNS), "--out", str(out)],
            capture_output=True,
            text=True,
            env=env,
        )
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise SystemExit(f"rig run failed: {r.stderr[-500:]}")
        return wall
    finally:
        sim.terminate()
        sim.wait()


def _row(name, t):
    return f"{name:<44}{np.median(t) * 1e6:>12.1f}{np.percentile(t, 99) * 1e6:>10.1f}{t.max() * 1e6:>11.1f}{len(t):>8}"


def main():
    d = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=5e-3)
    print(f"profile: nominal Table I design at 5 ms, {d.N} samples + {SETTLE} s settle, {RUNS} runs")
    print(f"{'per exchange / per step':<44}{'median us':>12}{'p99 us':>10}{'worst us':>11}{'count':>8}")
    times, kinds = service_times(d.u, RUNS)
    print(_row("lockstep rig, every exchange", times))
    print(_row("lockstep rig, set-points (physics inside)", times[kinds == "TQ"]))
    print(_row("lockstep rig, encoder reads", times[np.char.startswith(kinds, "POS")]))
    # the wall clock advances by uneven spans (whole 10 us ticks): a new span each time
    rng = np.random.default_rng(0)
    u_all = np.concatenate([d.u, np.zeros(int(SETTLE / 5e-3))] * 3)
    spans = np.round((5e-3 + rng.uniform(-1e-3, 1e-3, len(u_all))) / 1e-5) * 1e-5
    new, old = physics_steps(u_all, spans)
    print(_row("wall spans: one-step plant (now)", new))
    print(_row("wall spans: simulate() per step (baseline)", old))
    print(f"worst exchange {times.max() * 1e6:.0f} us (target: well under 1000 us)")
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "nominal.csv"
        d.to_csv(csv)
        wall = cli_lockstep(csv, Path(tmp) / "runs")
    real = RUNS * (PAUSE + d.tf + SETTLE)
    print(
        f"twomass rig run --repeat {RUNS} (lockstep, two processes): {wall:.2f} s (target < 10 s); "
        f"the same on the wall clock in real time: {real:.1f} s ({real / wall:.0f}x)"
    )


if __name__ == "__main__":
    main()
