"""Design explorer: time per slider update (redesign + redraw), T = 5 ms.

Prints the time of each update for a sweep of slider moves (Agg backend, the
figure drawn to a canvas as the notebook would) and the design's share of that
same update (``DesignExplorer.design_seconds``), so the drawing share is visible.
Target (issue 11): median under 100 ms per update on this machine.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from twomass import preset  # noqa: E402
from twomass.lab.widgets import DesignExplorer  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main():
    ex = DesignExplorer(preset(), theta_f=1.0, umax=3.8e-3, T=5e-3)
    moves = (  # SI units (rad, N·m/rad, N·m)
        [("theta_f", v) for v in (0.8, 1.2, 1.5)]
        + [("k", v) for v in (0.8e-2, 1.5e-2)]
        + [("fc", v) for v in (3.0e-4, 6.0e-4)]
        + [("umax", v) for v in (3.0e-3, 5.0e-3)]
    )
    moves += [("robust", True)] + [("theta_f", v) for v in (0.9, 1.1)] + [("k", 1.2e-2)]
    total, design_only = [], []
    for name, v in moves:
        if name == "robust":
            ex.robust.value = v
        else:
            ex.set(name, v)
        total.append(ex.seconds)
        design_only.append(ex.design_seconds)
        print(
            f"{name:>8} = {v!s:<6} update {total[-1] * 1e3:6.0f} ms (design {design_only[-1] * 1e3:5.0f} ms, "
            f"drawing {(total[-1] - design_only[-1]) * 1e3:5.0f} ms)  "
            f"{'robust' if ex.robust.value else 'nominal'} tf = {ex.design.tf:.4g} s"
        )
    print(
        f"per update: median {np.median(total) * 1e3:.0f} ms (target < 100 ms), max {max(total) * 1e3:.0f} ms "
        f"(its design: median {np.median(design_only) * 1e3:.0f} ms)"
    )
    chain_explorer()


def chain_explorer():
    """The chain explorer on the three-disk example (not Table I) at 10 ms and 5 ms: every update is
    a proved least horizon (several LPs) and a fresh drawing."""
    from twomass.lab.widgets import ChainExplorer
    from twomass.plant.chain import read_chain

    chain, design, _ = read_chain(ROOT / "docs" / "examples" / "three_disk.toml")
    for T in (10e-3, 5e-3):
        ex = ChainExplorer(chain, theta_f=1.0, umax=design["umax"], T=T)
        total, design_only = [], []
        for name, v in [("theta_f", 0.8), ("theta_f", 1.2), ("k1", 2.4), ("k2", 3.0), ("umax", 0.4)]:
            ex.set(name, v)
            total.append(ex.seconds)
            design_only.append(ex.design_seconds)
        ex.robust.value = 1
        total.append(ex.seconds)
        design_only.append(ex.design_seconds)
        print(f"chain explorer, 3 disks, T = {T * 1e3:g} ms: median update {np.median(total) * 1e3:.0f} ms, "
              f"max {max(total) * 1e3:.0f} ms (its design: median {np.median(design_only) * 1e3:.0f} ms)")


if __name__ == "__main__":
    main()
