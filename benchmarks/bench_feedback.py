"""Feedback beside the feedforward (issue 39): the law's figures against the open loop (the
baseline, measured in the same run on the same draws).

For Table I (1 rad, 3.8 mN·m, 5 ms) and the light plant (2.5 rad, 8 mN·m, 4 ms): the default law
(``twomass feedback``), its closed-loop poles and margins, then 25 runs of every row of
:func:`twomass.analysis.feedback.study` on the lockstep-equivalent simulation (default scatter:
10 % friction, 5 % warp, 8192-count encoders) at k and at k -10 % / +10 %. The targets:

- LP profile + feedback: |final error| of inertia 1 and of inertia 2's mean within 2 % of theta_f in
  every run at k, within 3 % at k ±10 %;
- median residual vibration no higher than the open-loop robust design's on the same draws (the
  change with its 95 % interval);
- torque within its range in every sample; the move no longer than the profile and the law's hold.

A row ``robust + PID`` plays the robust profile with a PID on inertia 1 that keeps the same margins
(:func:`twomass.design.feedback.tune_pid`: the fastest on its grid); its final error is compared,
run by run, with the open loop's and the LQR law's.

Run: ``python benchmarks/bench_feedback.py`` (about 30 s).
"""

from __future__ import annotations

import time
import warnings

from twomass import Parameters, preset
from twomass.analysis.feedback import study
from twomass.design.feedback import check, design_law, tune_pid

PLANTS = {
    "Table I": (preset("table1"), 1.0, 3.8e-3, 5e-3),
    "light plant": (Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3), 2.5, 8e-3, 4e-3),
}


def main() -> None:
    warnings.simplefilter("ignore")
    for name, (p, theta_f, umax, T) in PLANTS.items():
        t0 = time.perf_counter()
        law = design_law(p, T, umax)
        a = check(law)
        print(f"## {name}: theta_f {theta_f:g} rad, Umax {1e3 * umax:g} mN·m, T {1e3 * T:g} ms\n")
        print(f"law: poles |z| {', '.join(f'{k} {v:.4f}' for k, v in a['spectral_radius'].items())}; gain margin "
              f"x{a['gain_margin']:.3g}, phase {a['phase_margin']:.3g} deg, {a['delay_samples']} extra samples of delay\n")
        pid = tune_pid(p, T, umax)
        b = check(pid)
        gains = ", ".join(f"{g:.3g}" for g in pid.pid)
        print(f"PID (tune_pid) kp, ki, kd {gains}: poles |z| nominal {b['spectral_radius']['nominal']:.4f}; gain margin "
              f"x{b['gain_margin']:.3g}, phase {b['phase_margin']:.3g} deg\n")
        s = study(p, theta_f, umax, T, law, runs=25, plant=name, others={"PID": pid})
        for e in s.k_errors:
            print(f"### {'at k' if not e else f'k {100 * e:+g} %'}\n")
            print(s.table(e) + "\n")
            limit = 0.02 if not e else 0.03
            for row in ("nominal + feedback", "robust + feedback"):
                worst = max(s.worst(e, row, "error1"), s.worst(e, row, "error2")) / abs(theta_f)
                print(f"- {row}: worst |final error| {100 * worst:.3g} % of theta_f "
                      f"({'within' if worst <= limit else 'NOT within'} {100 * limit:g} %)")
            for a_, b_ in (("open-loop robust", "robust + PID"), ("robust + PID", "robust + feedback")):
                c = s.change(e, a_, b_, "error1")
                print(f"- median |final error 1|, {b_} against {a_}: {1e3 * c.change:+.3g} "
                      f"({1e3 * c.low:+.3g} … {1e3 * c.high:+.3g}) mrad, {c.verdict}")
            c = s.change(e, "open-loop robust", "robust + feedback", "residual", absolute=False)
            print(f"- median residual, robust + feedback against open-loop robust: {1e3 * c.change:+.3g} "
                  f"({1e3 * c.low:+.3g} … {1e3 * c.high:+.3g}) mrad, {c.verdict}")
            peak = max(s.worst(e, r, "peak_torque") for r in s.measures[e])
            print(f"- peak |u| over every row and run: {1e3 * peak:.4g} mN·m (range {1e3 * umax:g})\n")
        print(f"({time.perf_counter() - t0:.1f} s)\n")


if __name__ == "__main__":
    main()
