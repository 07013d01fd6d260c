"""The virtual-rig deviation that best reproduces the paper's 25-run final-error ranges.

    .venv/bin/python scripts/search_paper_rig.py

The paper (§III) reports inertia 1's final error over 25 runs as about -10 … +20 % of theta_f for
the nominal design and about ±10 % for the robust one. On a grid of stiffness errors (the true
spring against the design model's) and friction scatters (fc and fs, with the 5 % warped disk),
both 5 ms Table I designs are played 25 times each with one seed (common draws:
``twomass.plant.experiments.virtual_experiments``), and each cell is scored by the sum of the
distances of the four range ends from the paper's (percentage points). The best cell is
:meth:`twomass.plant.experiments.Variation.paper`. Seeded: the same table on any machine.
"""

from __future__ import annotations

import itertools
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from twomass import DesignProblem, min_time, preset  # noqa: E402
from twomass.plant.experiments import Variation, virtual_experiments  # noqa: E402

#: The paper's ranges (% of theta_f): nominal, robust.
PAPER = {"nominal": (-10.0, 20.0), "robust": (-10.0, 10.0)}
K_ERRORS = (-0.15, -0.1, -0.05, 0.0, 0.05)
SCATTERS = (0.0, 0.01, 0.02, 0.05, 0.1)
SEED, RUNS = 1, 25


def ranges(designs, variation, folder: Path) -> dict:
    out = {}
    for name, d in designs.items():
        rs = virtual_experiments(
            preset("table1"), d.u, d.T, theta_f=1.0, runs=RUNS, seed=SEED, variation=variation,
            out=folder / name,
        )
        e = np.array([100.0 * (r.theta1[-1] - 1.0) for r in rs.runs])
        out[name] = (float(e.min()), float(e.max()))
    return out


def score(r: dict) -> float:
    return sum(abs(r[n][i] - PAPER[n][i]) for n in PAPER for i in (0, 1))


def main() -> int:
    table1 = preset("table1")
    designs = {
        "nominal": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3),
        "robust": min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3),
    }
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (k, s) in enumerate(itertools.product(K_ERRORS, SCATTERS)):
            v = Variation(fc_spread=s, fs_spread=s, k_offset=k)
            r = ranges(designs, v, Path(tmp) / f"cell_{i}")
            rows.append((score(r), k, s, r))
            print(
                f"k {100 * k:+4.0f} %, friction scatter {100 * s:4.1f} %: nominal {r['nominal'][0]:+6.1f} … "
                f"{r['nominal'][1]:+6.1f} %, robust {r['robust'][0]:+6.1f} … {r['robust'][1]:+6.1f} %, "
                f"distance {score(r):5.1f}",
                flush=True,
            )
    best = min(rows, key=lambda row: row[0])
    print(f"best: k {100 * best[1]:+.0f} %, friction scatter {100 * best[2]:g} % (distance {best[0]:.1f} points)")
    print(f"paper: nominal {PAPER['nominal']}, robust {PAPER['robust']} % of theta_f")
    return 0


if __name__ == "__main__":
    sys.exit(main())
