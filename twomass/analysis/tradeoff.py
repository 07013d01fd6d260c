"""Move time against robustness: every design kind on one plant, played by the exact stick–slip
simulation over a range of stiffness errors, and which designs are dominated (``twomass compare``).

The designs are the LP's (nominal; robust to k to first and to second order; minimax over k ±10 %;
the shortest whose residual stays under a bound over k ±10 %) and the input shapers on the
rigid-body move (ZV, ZVD, EI). Each is played on :data:`POINTS` plants over k ±10 % and ±20 %; its
worst residual vibration (theta2 peak to peak after the move, rad) on each range is one axis, its
move time (s) the other. A design is *valid* when the exact simulation of the nominal plant has
inertia 1 neither stopping nor turning back before the end, and ends within
:data:`VALID_FINAL_ERROR` of theta_f; an invalid design (Table I's shapers) is shown, marked, and
never dominates. A valid design is *dominated* on a range when another valid design is no longer
and no less robust on it, and strictly better on one of the two.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from twomass.design.lp import DesignProblem

__all__ = ["TradeoffPoint", "Tradeoff", "tradeoff", "markdown", "RANGES", "POINTS", "VALID_FINAL_ERROR", "KINDS"]

#: Relative half-widths of k the worst residual is taken over.
RANGES = (0.1, 0.2)
#: Plants per range (odd: the nominal is one).
POINTS = 9
#: A valid design ends within this fraction of theta_f on the nominal plant.
VALID_FINAL_ERROR = 0.01
#: The design kinds, in the order they are built and drawn.
KINDS = ("nominal", "robust k", "robust k, order 2", "minimax k ±10 %", "residual-bounded", "ZV", "ZVD", "EI")


@dataclass(frozen=True)
class TradeoffPoint:
    """One design on the trade-off.

    Attributes
    ----------
    name : str
        Its kind (:data:`KINDS`).
    family : str
        ``LP`` or ``shaper``.
    tf : float
        Move time, s.
    worst : dict
        Worst residual vibration (theta2 peak to peak after the move, rad) per range (``0.1``: k ±10 %).
    final_error : float
        theta1 at rest less theta_f on the nominal plant, rad (exact simulation).
    stops : int
        Stops of inertia 1 before the end on the nominal plant.
    omega1_min : float
        Smallest omega1 during the move on the nominal plant, rad/s.
    valid : bool
        Neither stop nor reversal, and within :data:`VALID_FINAL_ERROR` of theta_f.
    seconds : float
        Wall time of the design, s.
    """

    name: str
    family: str
    tf: float
    worst: dict
    final_error: float
    stops: int
    omega1_min: float
    valid: bool
    seconds: float


@dataclass
class Tradeoff:
    """Every design of one plant and move on the time–robustness trade-off (:func:`tradeoff`).

    Attributes
    ----------
    points : list of TradeoffPoint
    theta_f, umax, T : float
        The move (rad), torque limit (N·m) and sample period (s) the designs were made for.
    plant : str
        Where the plant came from (preset, file or "given in Python").
    ranges : tuple of float
        The relative ranges of k (:data:`RANGES`).
    residual_max : float or None
        The bound of the residual-bounded design, rad (None: not built).
    notes : list of str
        What was left out and why.
    """

    points: list
    theta_f: float
    umax: float
    T: float
    plant: str
    ranges: tuple = RANGES
    residual_max: float | None = None
    notes: list = field(default_factory=list)

    def dominated(self, r: float = 0.1) -> dict:
        """For each valid design dominated on the range ``r``, the names of the designs that dominate it."""
        out = {}
        valid = [p for p in self.points if p.valid]
        for a in valid:
            by = [
                b.name
                for b in valid
                if b is not a
                and b.tf <= a.tf
                and b.worst[r] <= a.worst[r]
                and (b.tf < a.tf or b.worst[r] < a.worst[r])
            ]
            if by:
                out[a.name] = by
        return out

    def to_frame(self):
        """One row per design: family, tf (s), worst residual per range (rad), final error (% of
        theta_f), stops, valid, and who dominates it per range."""
        import pandas as pd

        rows = []
        dom = {r: self.dominated(r) for r in self.ranges}
        for p in self.points:
            row = {"design": p.name, "family": p.family, "tf_s": p.tf}
            row |= {f"worst_residual_k±{100 * r:g}%_rad": p.worst[r] for r in self.ranges}
            row |= {"final_error_pct": 100 * p.final_error / self.theta_f, "stops": p.stops, "valid": p.valid}
            row |= {f"dominated_by_k±{100 * r:g}%": ", ".join(dom[r].get(p.name, [])) for r in self.ranges}
            rows.append(row)
        return pd.DataFrame(rows).set_index("design")

    def to_json(self) -> dict:
        return {
            "theta_f": self.theta_f,
            "umax": self.umax,
            "T": self.T,
            "plant_source": self.plant,
            "ranges": list(self.ranges),
            "residual_max": self.residual_max,
            "notes": self.notes,
            "designs": [
                {
                    "name": p.name, "family": p.family, "tf": p.tf, "valid": p.valid,
                    "worst_residual": {f"{r:g}": p.worst[r] for r in self.ranges},
                    "final_error": p.final_error, "stops": p.stops, "omega1_min": p.omega1_min,
                    "seconds": p.seconds,
                }
                for p in self.points
            ],
            "dominated": {f"{r:g}": self.dominated(r) for r in self.ranges},
        }

    def plot(self, ax=None, path=None, title: str | None = None):
        """Move time (s) against worst residual (rad, log) per range (:func:`twomass.analysis.plots.plot_tradeoff`)."""
        from twomass.analysis.plots import plot_tradeoff

        return plot_tradeoff(self, ax=ax, path=path, title=title)


def _worst(params, u, T: float, theta_f: float, ranges) -> dict:
    """Worst exact-simulation residual (rad) of ``u`` on :data:`POINTS` plants per range of k."""
    from twomass.design.residual import residual_over

    return {r: max(c["residual"] for c in residual_over(params, u, T, theta_f, {"k": r}, POINTS)) for r in ranges}


def _point(problem: DesignProblem, name: str, family: str, u, T: float, ranges, seconds: float) -> TradeoffPoint:
    """Play ``u`` on the nominal plant (validity) and over the ranges (worst residual)."""
    from twomass.design.search.certificate import exact_stops
    from twomass.design.shapers import played

    final, _ = played(problem.params, u, T, problem.theta_f)
    omega1_min, stops = exact_stops(problem, T, u)
    valid = stops == 0 and omega1_min >= 0 and abs(final) <= VALID_FINAL_ERROR * abs(problem.theta_f)
    worst = _worst(problem.params, u, T, problem.theta_f, ranges)
    return TradeoffPoint(name, family, len(u) * T, worst, final, stops, omega1_min, valid, seconds)


#: Designs :func:`tradeoff` makes: 4 LP kinds, 3 shapers, the residual-bounded LP.
STEPS = 8


def _lp_designs(problem: DesignProblem, T: float, step=lambda: None):
    """``(name, u, seconds)`` of the nominal, robust and minimax LP designs (``step()`` after each)."""
    from twomass.design.minimax import min_time_minimax
    from twomass.design.search import min_time

    out = []
    for name, change in (
        ("nominal", {}),
        ("robust k", {"robust": ("k",)}),
        ("robust k, order 2", {"robust": ("k",), "robust_order": 2}),
    ):
        t0 = time.perf_counter()
        d = min_time(problem.replace(**change), T=T)
        if d.feasible:
            out.append((name, d.u, time.perf_counter() - t0))
        step()
    t0 = time.perf_counter()
    m = min_time_minimax(problem, T, {"k": 0.1})
    if m.feasible:
        out.append(("minimax k ±10 %", m.u, time.perf_counter() - t0))
    step()
    return out


def tradeoff(
    problem: DesignProblem, T: float, *, residual_max: float | None = None, plant: str = "given in Python",
    ranges: tuple = RANGES, progress=None,
) -> Tradeoff:
    """Every design kind for the nominal ``problem`` at sample period ``T`` (s) on the trade-off.

    ``residual_max`` (rad) bounds the residual-bounded design over k ±10 %; by default it is the
    smallest worst residual over k ±10 % among the valid input shapers, so that the LP is asked to
    match the best shaper's robustness (with no valid shaper that design is left out, and a note
    says so). ``progress(done, STEPS)`` is called after each design (e.g.
    :class:`twomass.core.progress.Ticker`)."""
    from twomass.design.residual import min_time_residual
    from twomass.design.shapers import SHAPERS, shaped_move

    if problem.robust:
        raise ValueError("tradeoff takes the nominal problem: it builds the robust designs itself")
    if 0.1 not in ranges:
        raise ValueError(f"ranges must include 0.1 (the residual-bounded design's range), got {ranges!r}")
    points, done = [], []

    def step():
        done.append(1)
        if progress is not None:
            progress(len(done), STEPS)

    for name, u, seconds in _lp_designs(problem, T, step):
        points.append(_point(problem, name, "LP", u, T, ranges, seconds))
    for name in SHAPERS:
        t0 = time.perf_counter()
        move = shaped_move(problem, T, name)
        points.append(_point(problem, name.upper(), "shaper", move.u, T, ranges, time.perf_counter() - t0))
        step()
    out = Tradeoff([], problem.theta_f, problem.umax, T, plant, tuple(ranges))
    shapers = [p for p in points if p.family == "shaper" and p.valid]
    bound = residual_max if residual_max is not None else min((p.worst[0.1] for p in shapers), default=None)
    if bound is None:
        out.notes.append("residual-bounded design left out: no valid input shaper to match, and no bound given")
    elif not (math.isfinite(bound) and bound > 0):
        out.notes.append(f"residual-bounded design left out: the bound {bound!r} rad is not positive")
    else:
        t0 = time.perf_counter()
        res = min_time_residual(problem, T, {"k": 0.1}, float(bound))
        out.residual_max = float(bound)
        if res.feasible:
            points.insert(4, _point(problem, "residual-bounded", "LP", res.u, T, ranges, time.perf_counter() - t0))
        else:
            out.notes.append(f"residual-bounded design under {bound:.3g} rad not found: {res.status}")
    step()
    out.points = points
    return out


def markdown(t: Tradeoff, digits: int = 3) -> str:
    """The trade-off as a Markdown table: tf (s), worst residual per range (mrad), final error, and
    per range whether the design is on the front, dominated (by whom) or invalid."""
    head = ["design", "tf (s)"] + [f"worst residual, k ±{100 * r:g} % (mrad)" for r in t.ranges]
    head += ["final error (% of theta_f)"] + [f"k ±{100 * r:g} %" for r in t.ranges]
    dom = {r: t.dominated(r) for r in t.ranges}
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in t.points:
        cells = [p.name, f"{p.tf:.{digits}f}"] + [f"{1e3 * p.worst[r]:.{digits}g}" for r in t.ranges]
        cells.append(f"{100 * p.final_error / t.theta_f:+.2g}")
        cells += [_verdict(p, dom[r]) for r in t.ranges]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _verdict(p: TradeoffPoint, dominated: dict) -> str:
    """``invalid: ...``, ``dominated by ...`` or ``on the front``."""
    if not p.valid:
        return "invalid: " + (
            f"{p.stops} stops" if p.stops else "turns back" if p.omega1_min < 0 else "misses the target"
        )
    if p.name in dominated:
        return "dominated by " + "; ".join(f"‘{name}’" for name in dominated[p.name])
    return "on the front"
