"""Move time against robustness for a chain of n disks (``twomass compare --params CHAIN.toml``).

The chain's design kinds — the LP's nominal design, robust to every spring to first and to second
order (:mod:`twomass.design.chain`), the design over every spring ±10 % (:mod:`twomass.design.chain_minimax`),
and the input shapers with one shaper per mode
(:mod:`twomass.design.chain_shapers`) — each played by the exact stick–slip simulation of the chain
(:func:`twomass.plant.chain_simulate.simulate_chain`) on :data:`~twomass.analysis.tradeoff.POINTS`
chains whose every spring is off by the same fraction, over ±10 % and ±20 %. The residual is the last
disk's angle peak to peak after the move (rad) over SETTLE_PERIODS periods of the plant's slowest
mode. Validity and dominance are the two-mass trade-off's (:class:`~twomass.analysis.tradeoff.Tradeoff`):
on the nominal chain disk 1 neither stops nor turns back before tf, and every disk ends within
:data:`~twomass.analysis.tradeoff.VALID_FINAL_ERROR` of θf.

The two-mass trade-off's residual-bounded LP is not built for chains; the result's notes say so.
"""

from __future__ import annotations

import math
import time

import numpy as np

from twomass.analysis.chain_robustness import last_disk_residual, scaled_springs, settle_time
from twomass.analysis.tradeoff import POINTS, RANGES, VALID_FINAL_ERROR, Tradeoff, TradeoffPoint
from twomass.plant.chain import Chain

__all__ = ["chain_tradeoff", "CHAIN_KINDS"]

#: The chain's design kinds, in the order they are built and drawn.
CHAIN_KINDS = ("nominal", "robust k", "robust k, order 2", "minimax k ±10 %", "ZV", "ZVD", "EI")

#: Designs :func:`chain_tradeoff` makes.
STEPS = len(CHAIN_KINDS)


def _point(chain: Chain, name: str, family: str, u, T: float, theta_f: float, ranges, seconds: float) -> TradeoffPoint:
    """Play ``u`` on the nominal chain (validity) and over every range of the springs (worst residual)."""
    from twomass.plant.chain_simulate import simulate_chain

    settle, tf, n = settle_time(chain), len(u) * T, chain.n
    tr = simulate_chain(chain, u, T, t_end=tf + settle)
    measures = tr.measures(theta_f, tf)
    final = max(measures["final_error"].values(), key=abs)
    stops = measures["sticks_before_tf"].get("disk1", 0)
    inside = tr.t < tf - 1e-12
    omega1_min = float(tr.x[inside, n].min()) if inside.any() else math.nan
    valid = (stops == 0 and not measures["reversed"].get("disk1", False)
             and abs(final) <= VALID_FINAL_ERROR * abs(theta_f))
    # each error played once: the nominal chain's residual is the one simulated above, and an error
    # that two ranges' grids share exactly (0 and −10 % for ±10 % and ±20 %) is not played again
    played = {0.0: measures["residual_vibration"][f"theta{n}_p2p"]}
    worst = {}
    for r in ranges:
        for e in np.linspace(-r, r, POINTS):
            if float(e) not in played:
                played[float(e)] = last_disk_residual(scaled_springs(chain, e), u, T, theta_f, settle)
        worst[r] = max(played[float(e)] for e in np.linspace(-r, r, POINTS))
    return TradeoffPoint(name, family, tf, worst, float(final), int(stops), omega1_min, bool(valid), seconds)


def _lp_points(chain: Chain, theta_f: float, umax: float, T: float, ranges, notes: list, step) -> list:
    from twomass.design.chain import ChainProblem, min_time_chain

    points = []
    for name, change in (("nominal", {}), ("robust k", {"robust": ("k",)}),
                         ("robust k, order 2", {"robust": ("k",), "robust_order": 2})):
        t0 = time.perf_counter()
        design = min_time_chain(ChainProblem(chain, theta_f, umax, **change), T)
        seconds = time.perf_counter() - t0
        if design.feasible:
            points.append(_point(chain, name, "LP", design.u, T, theta_f, ranges, seconds))
        else:
            notes.append(f"{name} LP design left out: {design.certificate()}")
        step()
    from twomass.design.chain_minimax import min_time_chain_minimax

    t0 = time.perf_counter()
    minimax = min_time_chain_minimax(ChainProblem(chain, theta_f, umax), T, {"k": 0.1})
    if minimax.feasible:
        points.append(_point(chain, "minimax k ±10 %", "LP", minimax.u, T, theta_f, ranges, time.perf_counter() - t0))
    else:
        notes.append(f"minimax k ±10 % LP design left out: {minimax.certificate()}")
    step()
    return points


def _shaper_points(chain: Chain, theta_f: float, umax: float, T: float, ranges, notes: list, step) -> list:
    from twomass.design.chain_shapers import chain_grid_refusal, chain_shaped_move
    from twomass.design.shapers import SHAPERS

    points = []
    for name in SHAPERS:
        t0 = time.perf_counter()
        try:
            why = chain_grid_refusal(chain, T, name)
            if why is not None:
                raise ValueError(why)
            move = chain_shaped_move(chain, theta_f, umax, T, name)
        except ValueError as exc:
            notes.append(f"{name.upper()} shaper left out: {exc}")
        else:
            points.append(_point(chain, name.upper(), "shaper", move.u, T, theta_f, ranges, time.perf_counter() - t0))
        step()
    return points


def chain_tradeoff(
    chain: Chain, theta_f: float, umax: float, T: float, *, plant: str = "given in Python",
    ranges: tuple = RANGES, progress=None,
) -> Tradeoff:
    """Every chain design kind (:data:`CHAIN_KINDS`) for the move ``theta_f`` (rad) at torque limit
    ``umax`` (N·m) and period ``T`` (s) on the trade-off: move time against the worst residual over
    every spring off by up to each range. ``progress(done, STEPS)`` after each design."""
    from twomass.design.chain import ChainProblem

    ChainProblem(chain, theta_f, umax)  # the move's checks, before any work
    notes, done = [], []

    def step():
        done.append(1)
        if progress is not None:
            progress(len(done), STEPS)

    points = _lp_points(chain, theta_f, umax, T, ranges, notes, step)
    points += _shaper_points(chain, theta_f, umax, T, ranges, notes, step)
    notes.append("the residual-bounded LP design is not built for a chain")
    return Tradeoff(points, theta_f, umax, T, plant, tuple(ranges), None, notes)
