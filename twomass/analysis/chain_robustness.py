"""How a chain's profile holds when its springs are not what it was designed for: the last disk's
residual vibration over the stiffness errors of two springs (the residual map), by the exact
stick–slip simulation.

The residual is the last disk's angle peak to peak after the move (rad, on the sample grid), over
SETTLE_PERIODS periods of the chain's slowest mode (:func:`settle_time`). A chain's springs can be
wrong apart (a shaft and a coupling), so the map puts two springs' relative errors on its axes; a
design robust to every spring keeps the whole map low, one robust to a single spring only its axis.

>>> from twomass.plant.chain import read_chain                                 # doctest: +SKIP
>>> m = residual_map(chain, {"nominal": (u, 5e-3)}, theta_f=1.0)               # doctest: +SKIP
>>> m.worst("nominal"), m.plot()                                               # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twomass.plant.chain import Chain

__all__ = ["ChainResidualMap", "residual_map", "scaled_springs", "settle_time", "last_disk_residual", "ERRORS"]

#: Relative stiffness errors on each axis of the map (−20 … +20 %, the nominal in the middle).
ERRORS = np.linspace(-0.2, 0.2, 9)


def scaled_springs(chain: Chain, error: float, spring: int | None = None) -> Chain:
    """``chain`` with spring ``spring`` (1-based; None: every spring) times ``1 + error``."""
    k = tuple(v * (1.0 + error) if spring in (None, i) else v for i, v in enumerate(chain.k, start=1))
    return Chain(J=chain.J, k=k, fc=chain.fc, fs=chain.fs, c=chain.c, b=chain.b)


def settle_time(chain: Chain) -> float:
    """Time simulated after a move, s: SETTLE_PERIODS periods of the chain's slowest mode."""
    from twomass.design.shapers import SETTLE_PERIODS

    return SETTLE_PERIODS * 2 * math.pi / float(chain.modes()[0][0])


def last_disk_residual(chain: Chain, u, T: float, theta_f: float, settle: float) -> float:
    """The last disk's peak-to-peak angle after the move ``u`` (N·m per sample of ``T`` s), rad,
    over ``settle`` s (exact simulation)."""
    from twomass.plant.chain_simulate import simulate_chain

    tr = simulate_chain(chain, u, T, t_end=len(u) * T + settle)
    return tr.measures(theta_f, len(u) * T)["residual_vibration"][f"theta{chain.n}_p2p"]


@dataclass
class ChainResidualMap:
    """The last disk's residual over two springs' stiffness errors, per profile.

    Attributes
    ----------
    chain : Chain
        The design chain (the map's centre).
    theta_f : float
        The move, rad.
    springs : tuple of int
        The two springs on the axes (1-based): rows the first's error, columns the second's.
    errors : ndarray
        Relative errors on both axes.
    residual : dict
        Profile name → ``(len(errors), len(errors))`` residuals, rad p-p.
    settle : float
        Time simulated after each move, s.
    """

    chain: Chain
    theta_f: float
    springs: tuple
    errors: np.ndarray
    residual: dict = field(default_factory=dict)
    settle: float = math.nan

    def worst(self, name: str) -> float:
        """The largest residual of profile ``name`` over the map, rad p-p."""
        return float(np.max(self.residual[name]))

    def to_frame(self):
        """One row per profile and grid point: ``profile``, ``k{a}_error``, ``k{b}_error`` (relative),
        ``residual_rad``."""
        import pandas as pd

        a, b = self.springs
        rows = [
            {"profile": name, f"k{a}_error": ea, f"k{b}_error": eb, "residual_rad": float(r[i, j])}
            for name, r in self.residual.items()
            for i, ea in enumerate(self.errors)
            for j, eb in enumerate(self.errors)
        ]
        return pd.DataFrame(rows)

    def plot(self, ax=None, path=None, title: str | None = None):
        """One heat map per profile (:func:`twomass.analysis.plots.plot_chain_residual_map`)."""
        from twomass.analysis.plots import plot_chain_residual_map

        return plot_chain_residual_map(self, ax=ax, path=path, title=title)


def residual_map(
    chain: Chain, profiles: dict, theta_f: float, springs: tuple = (1, 2), errors=ERRORS,
) -> ChainResidualMap:
    """Every profile ``{name: (u, T)}`` (N·m per sample, s) on the chains whose springs ``springs``
    (two of them, 1-based) are off by every pair of ``errors`` (relative): the last disk's residual
    after each move (:func:`last_disk_residual`), ``len(errors)²`` exact simulations a profile."""
    errors = np.asarray(errors, dtype=float)
    a, b = (int(s) for s in springs)
    if chain.n < 3:
        raise ValueError(f"a residual map takes two springs; a chain of {chain.n} disks has one")
    if a == b or not (1 <= a <= chain.n - 1 and 1 <= b <= chain.n - 1):
        raise ValueError(f"springs {springs!r}: give two different springs of 1 … {chain.n - 1}")
    if errors.ndim != 1 or not errors.size or not np.all(np.isfinite(errors)) or np.any(errors <= -0.95):
        raise ValueError(f"errors must be finite relative stiffness errors above −95 %, got {errors!r}")
    settle = settle_time(chain)
    out = ChainResidualMap(chain, theta_f, (a, b), errors, {}, settle)
    for name, (u, T) in profiles.items():
        grid = np.empty((errors.size, errors.size))
        for i, ea in enumerate(errors):
            for j, eb in enumerate(errors):
                plant = scaled_springs(scaled_springs(chain, ea, a), eb, b)
                grid[i, j] = last_disk_residual(plant, u, T, theta_f, settle)
        out.residual[name] = grid
    return out
