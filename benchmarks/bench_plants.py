"""Every design kind on three plants, each beside Table I in the same run (issue 25's cross-plant table).

Plants: Table I (the baseline), the user's plant of issue 22 (heavier, stiffer: J1 2e-4, J2 5e-4,
k 0.35, fc 1.2e-3, fs 1.6e-3, Umax 6e-3 N·m, a 2 rad move) and a stiff, light one (J1 5e-6,
J2 1e-5, k 0.05, fc 2e-4, fs 3e-4, Umax 2e-3 N·m, 1 rad). Each at its hardware period (5, 10,
2 ms: about 1/40 of its flexible period or finer) for: nominal, robust to k, friction band
+-10 %, minimax over k +-30 % and over k +-30 %, J2 +-20 % (residual <= 5 mrad), exact
(continuous tf* of the nominal and of the robust design at T/5; tf printed as nan when the
refinement did not converge or was not certified), reversal allowed (the MILP on a grid 10x
coarser, a 20 000-node work limit). Each is timed once in this process with one BLAS thread
(twomass.core.threads); the ratio column is the time against the same kind on Table I. The
robust refinement is the case that ran 29 minutes on the second plant at 10 ms (see README).
"""

from __future__ import annotations

import math
import time

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.design.exact import refine
from twomass.design.minimax import min_time_minimax
from twomass.design.reversal import min_time_reversal

PLANTS = {
    "Table I": (preset(), 1.0, 3.8e-3, 5e-3),
    "user plant (issue 22)": (Parameters(J1=2e-4, J2=5e-4, k=0.35, fc=1.2e-3, fs=1.6e-3), 2.0, 6e-3, 1e-2),
    "stiff and light": (Parameters(J1=5e-6, J2=1e-5, k=0.05, fc=2e-4, fs=3e-4), 1.0, 2e-3, 2e-3),
}


def kinds(p, theta, umax, T):
    """(kind, function returning (tf, solves)) for one plant."""

    def lp(**kw):
        d = min_time(DesignProblem(p, theta_f=theta, umax=umax, **kw), T=T)
        return d.tf, d.lp_solves

    def minimax_(ranges):
        m = min_time_minimax(DesignProblem(p, theta_f=theta, umax=umax), T, ranges, bound=5e-3)
        return m.tf, m.lp_solves

    def exact_(robust=()):  # from the design at T/5 (Table I: 1 ms; at 5 ms it has 30 segments)
        e = refine(min_time(DesignProblem(p, theta_f=theta, umax=umax, robust=robust), T=T / 5))
        return e.tf if e.certified else math.nan, 0

    def reversal_():
        prob = DesignProblem(p, theta_f=theta, umax=umax, intersample_step=T)
        r = min_time_reversal(prob, 10 * T, time_limit=math.inf, node_limit=20_000)
        return r.tf, r.solves

    return [
        ("nominal", lambda: lp()),
        ("robust to k", lambda: lp(robust=("k",))),
        ("friction band +-10 %", lambda: lp(friction_range=0.1)),
        ("minimax k +-30 %", lambda: minimax_({"k": 0.3})),
        ("minimax k 30, J2 20 %", lambda: minimax_({"k": 0.3, "J2": 0.2})),
        ("exact (nominal, T/5)", exact_),
        ("exact (robust k, T/5)", lambda: exact_(("k",))),
        ("reversal (MILP, 10 T)", reversal_),
    ]


def main():
    base = {}
    print(f"{'plant':<24}{'kind':<24}{'T (ms)':>7}{'tf (s)':>10}{'solves':>7}{'seconds':>9}{'x Table I':>10}")
    for plant, (p, theta, umax, T) in PLANTS.items():
        for kind, run in kinds(p, theta, umax, T):
            t0 = time.perf_counter()
            try:
                tf, solves = run()
            except Exception as exc:  # noqa: BLE001 - a benchmark prints what failed and goes on
                print(f"{plant:<24}{kind:<24}{T * 1e3:>7.3g}  failed: {type(exc).__name__}: {exc}")
                continue
            s = time.perf_counter() - t0
            base.setdefault(kind, s)
            print(
                f"{plant:<24}{kind:<24}{T * 1e3:>7.3g}{tf:>10.5g}{solves:>7}{s:>9.3f}{s / base[kind]:>10.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
