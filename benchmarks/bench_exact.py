"""Continuous minimum time (``twomass.design.exact.refine``) beside the sampled design it starts from.

Prints, for the frictionless classic (m1 = m2 = k = 1, |u| <= 1, theta_f = 1; the
literature: tf* = 4.2179, switch times 1.0027, 2.1089, 3.2152; robust to k
5.8660) and for Table I (nominal and robust to k, 1 ms):

* tf* and its relative difference from the literature (target 1e-5);
* the wall time of the refinement (certificate included: one LP at a slightly
  shorter horizon and the exact simulation) against the plain minimum-time
  design at the same T, measured in the same run (target: at most twice);
* the certificate.

Each figure is the median of ``--repeat`` runs (default 3) in this process.
Run: ``python benchmarks/bench_exact.py``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from twomass import DesignProblem, min_time, preset
from twomass.design.exact import refine
from twomass.plant.model import Parameters

CLASSIC = Parameters(J1=1.0, J2=1.0, k=1.0, fc=0.0, fs=0.0)
LITERATURE = {"classic": (4.2179, [1.0027, 2.1089, 3.2152]), "classic robust k": (5.8660, None)}


def _classic(robust=()):
    return DesignProblem(CLASSIC, theta_f=1.0, umax=1.0, umin=-1.0, velocity_constraint=False, robust=robust)


def _median_time(fn, repeat):
    out, times = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}; medians of {args.repeat}")
    cases = [
        ("classic", _classic(), 0.01),
        ("classic robust k", _classic(("k",)), 0.01),
        ("Table I nominal", DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), 1e-3),
        ("Table I robust k", DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=("k",)), 1e-3),
    ]
    print(
        f"{'case':<18}{'T (s)':>7}{'tf grid':>10}{'tf*':>11}{'vs lit.':>10}{'design s':>10}{'refine s':>10}{'ratio':>7}"
    )
    for name, problem, T in cases:
        design, t_design = _median_time(lambda p=problem, T=T: min_time(p, T=T), args.repeat)
        exact, t_refine = _median_time(lambda d=design: refine(d), args.repeat)
        lit = LITERATURE.get(name)
        rel = f"{abs(exact.tf / lit[0] - 1):.1e}" if lit else "-"
        print(
            f"{name:<18}{T:>7g}{design.tf:>10.4f}{exact.tf:>11.6f}{rel:>10}{t_design:>10.3f}{t_refine:>10.3f}"
            f"{t_refine / t_design:>6.1f}x"
        )
        if lit and lit[1]:
            sw = np.asarray(exact.switch_times)
            err = np.max(np.abs(sw / np.asarray(lit[1]) - 1))
            print(f"{'':<18}switch times {np.round(sw, 4).tolist()} (literature {lit[1]}, worst {err:.1e})")
        print(f"{'':<18}{exact.certificate}")
    _neighbours()
    _paper_period()
    print("targets: tf* within 1e-5 of the literature; refinement at most 2x the design at the same T")


def _neighbours():
    """Table I robust at 1 ms and its eight neighbours (theta_f -10 % / +10 %, Umax -5 % / +5 %),
    once each: SLSQP's path follows rounding, so one case's ratio is one draw; the spread says
    what a user's problem near Table I costs."""
    ratios, certified, worst = [], 0, ("", 0.0)
    print("Table I robust k at 1 ms and its neighbours, once each:")
    print(f"{'theta_f':>9}{'Umax':>9}{'tf*':>12}{'design s':>10}{'refine s':>10}{'ratio':>7}  certified")
    for theta_f in (0.9, 1.0, 1.1):
        for umax in (3.6e-3, 3.8e-3, 4.0e-3):
            problem = DesignProblem(preset(), theta_f=theta_f, umax=umax, robust=("k",))
            design, t_design = _median_time(lambda p=problem: min_time(p, T=1e-3), 1)
            exact, t_refine = _median_time(lambda d=design: refine(d), 1)
            ok = exact.certified
            certified += ok
            ratios.append(t_refine / t_design)
            if ratios[-1] > worst[1]:
                worst = (f"theta_f {theta_f:g}, Umax {umax:g}", ratios[-1])
            print(
                f"{theta_f:>9g}{umax:>9g}{exact.tf:>12.6f}{t_design:>10.3f}{t_refine:>10.3f}{ratios[-1]:>6.1f}x  {ok}"
            )
    print(
        f"neighbours: ratio median {statistics.median(ratios):.1f}x, mean {statistics.mean(ratios):.1f}x, "
        f"worst {worst[1]:.1f}x ({worst[0]}); certified {certified} of {len(ratios)}"
    )


def _paper_period():
    """Table I at the paper's 5 ms (145 samples, 42 a flexible period): the refinement reads the
    structure from a design at a whole fraction of the step (``start_T``); before, its 30 segments
    took 8.4 s nominal, and robust 17 s to an answer 0.3 % long, not certified."""
    print("Table I at the paper's T = 5 ms (the refinement includes its finer start design):")
    for name, robust in (("nominal", ()), ("robust k", ("k",))):
        design = min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3, robust=robust), T=5e-3)
        exact, t_refine = _median_time(lambda d=design: refine(d), 1)
        ok = exact.certified
        print(
            f"  {name:<9} tf* {exact.tf:.6f} s in {t_refine:.2f} s, structure from T = {exact.start_T:g} s "
            f"(N = {exact.start_N}); certified {ok}"
        )


if __name__ == "__main__":
    main()
