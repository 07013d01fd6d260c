"""Input shapers beside the LP designs: move time against residual vibration (issue 40's table).

For Table I (1 rad, 3.8 mN·m, 1 ms) and the light plant of docs/examples/light_plant.toml (2.5 rad,
8 mN·m, 4 ms): the LP's nominal and robust-to-k designs (the baseline, in the same run) and the ZV,
ZVD and EI shaped rigid-body moves (``twomass.design.shapers``). Every profile is played by the
exact stick–slip simulation on the plant and on the plant with k -10 % and +10 %. The columns give
the move time, the stops of inertia 1 before tf, the final error (% of theta_f), and the residual
vibration (theta2 peak to peak over 3 flexible periods after tf, rad) at k and at k -10 % / +10 %.

Run: ``python benchmarks/bench_shapers.py`` (about 10 s).
"""

from __future__ import annotations

from twomass import DesignProblem, Parameters, min_time, preset
from twomass.design.shapers import SHAPERS, played, shaped_move
from twomass.plant.simulate import simulate

PLANTS = {
    "Table I": (preset("table1"), 1.0, 3.8e-3, 1e-3),
    "light plant": (Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3), 2.5, 8e-3, 4e-3),
}


def played_on(p: Parameters, u, T: float, theta_f: float) -> tuple[float, float, int]:
    """(final error % of theta_f, residual rad p-p, stops before tf) of ``u`` on plant ``p``."""
    err, res = played(p, u, T, theta_f)
    stops = simulate(p, u, T, t_end=len(u) * T).stops_before(len(u) * T - T)
    return 100 * err / theta_f, res, stops


def main() -> None:
    print("| plant | profile | move time (s) | stops | final error (% of theta_f) | residual at k (rad) | at k -10 % / +10 % (rad) |")
    print("|---|---|---|---|---|---|---|")
    for name, (p, theta_f, umax, T) in PLANTS.items():
        prob = DesignProblem(p, theta_f=theta_f, umax=umax)
        profiles = [
            ("LP nominal", min_time(prob, T=T).u),
            ("LP robust to k", min_time(prob.replace(robust=("k",)), T=T).u),
            *[(f"{s.upper()} shaper", shaped_move(prob, T, s).u) for s in SHAPERS],
        ]
        for label, u in profiles:
            err, res, stops = played_on(p, u, T, theta_f)
            off = [played(p.replace(k=p.k * (1 + d)), u, T, theta_f)[1] for d in (-0.1, 0.1)]
            print(
                f"| {name} | {label} | {len(u) * T:.4g} | {stops} | {err:+.3g} | {res:.2g} | "
                f"{off[0]:.2g} / {off[1]:.2g} |"
            )


if __name__ == "__main__":
    main()
