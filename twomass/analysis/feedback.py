"""What the feedback buys: open-loop profiles, the law alone, and profile plus law, played on the same
friction draws (run ``i`` of every row meets the friction and plant of run ``i``), at the design
stiffness and off it; each measure per run, and every change against open loop as a paired
difference with its 95 % interval (:mod:`twomass.analysis.paired`).

Rows (:data:`ROWS`):

- ``open-loop nominal`` / ``open-loop robust``: the LP's minimum-time profiles, nothing else;
- ``feedback alone``: no profile; the same law tracks a rigid-body move of the nominal profile's
  duration (both inertias on a smooth quintic from 0 to theta_f, at rest at both ends);
- ``nominal + feedback`` / ``robust + feedback``: each profile with the law tracking its prediction;
- ``robust + NAME`` for each further law given to :func:`study` (``others``, e.g. a PID law of
  :func:`twomass.design.feedback.pid_law`): the robust profile with that law, on the same draws.

Measures per run (SI units): ``error1`` (theta1 at the end less theta_f, rad), ``error2`` (theta2's
mean over the last whole periods of its swing about a held inertia 1, less theta_f, rad),
``residual`` (theta2 peak to peak in the window after the law is off, rad; the same window for
the open-loop rows), ``peak_spring`` (the largest ``abs(k (theta1 - theta2))``, N·m), ``torque_used``
(the integral of ``abs(u)``, N·m·s), ``peak_torque`` (the largest ``abs(u)``, N·m) and ``move_time`` (s: the profile's end,
then the law's hold, until the torque is off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twomass.plant.model import Parameters

__all__ = ["ROWS", "MEASURES", "FeedbackStudy", "study", "rigid_body_reference", "run_measures"]

ROWS = ("open-loop nominal", "open-loop robust", "feedback alone", "nominal + feedback", "robust + feedback")
#: measure -> (label, unit)
MEASURES = {
    "error1": ("final error of inertia 1", "rad"),
    "error2": ("final mean of inertia 2 less theta_f", "rad"),
    "residual": ("residual vibration, theta2 p-p", "rad"),
    "peak_spring": ("peak spring torque", "N·m"),
    "torque_used": ("torque used, integral of |u|", "N·m·s"),
    "peak_torque": ("peak |u|", "N·m"),
    "move_time": ("move time (profile, then hold)", "s"),
}


def rigid_body_reference(theta_f: float, tf: float, T: float, samples: int) -> np.ndarray:
    """Both inertias on the quintic rest-to-rest move from 0 to ``theta_f`` (rad) in ``tf`` (s),
    at rest at ``theta_f`` after it: the reference of ``feedback alone``, at ``samples`` steps of
    ``T`` (s)."""
    t = np.minimum(np.arange(samples) * T / tf, 1.0)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    v = (30 * t**2 - 60 * t**3 + 30 * t**4) / tf
    x = np.zeros((samples, 4))
    x[:, 0] = x[:, 1] = theta_f * s
    x[:, 2] = x[:, 3] = theta_f * v
    return x


def run_measures(r, true: Parameters, theta_f: float, off: float) -> dict:
    """The measures (see the module) of one :class:`twomass.design.closed_loop.ClosedLoopRun` whose
    torque is off from ``off`` (s) on, on the plant ``true``."""
    after = r.t >= off - 1e-12
    period = 2 * math.pi / math.sqrt(true.k / true.J2)  # theta2 about a held inertia 1, s
    whole = max(1, int((r.t[-1] - off) // period)) * period
    tail = r.t >= r.t[-1] - whole
    return {
        "error1": float(r.x[-1, 0] - theta_f),
        "error2": float(r.x[tail, 1].mean() - theta_f),
        "residual": float(np.ptp(r.x[after, 1])),
        "peak_spring": float(np.abs(true.k * (r.x[:, 0] - r.x[:, 1])).max()),
        "torque_used": float(np.abs(r.u).sum() * (r.t[1] - r.t[0])),
        "peak_torque": float(np.abs(r.u).max()),
        "move_time": float(off),
    }


@dataclass
class FeedbackStudy:
    """The rows on paired draws (:func:`study`).

    Attributes
    ----------
    measures : dict
        ``measures[k_error][row]`` is the list of per-run measure dicts (:func:`run_measures`),
        run ``i`` of every row on the same draw.
    k_errors : tuple of float
        Relative errors of the true stiffness the rows were played at.
    theta_f, umax, T : float
        The move (rad), the torque limit (N·m) and the period (s).
    plant : str
        Where the design plant came from.
    tf : dict
        Each profile's end, s (``feedback alone``: the nominal's).
    runs : dict
        ``runs[k_error][row]`` the :class:`~twomass.design.closed_loop.ClosedLoopRun` of each run
        (kept for the figures).
    """

    measures: dict
    k_errors: tuple
    theta_f: float
    umax: float
    T: float
    plant: str
    tf: dict = field(default_factory=dict)
    runs: dict = field(default_factory=dict, repr=False)

    def worst(self, k_error: float, row: str, key: str) -> float:
        """The largest absolute value of the measure over the runs (rad, N·m, ...)."""
        return float(max(abs(m[key]) for m in self.measures[k_error][row]))

    def median(self, k_error: float, row: str, key: str) -> float:
        return float(np.median([m[key] for m in self.measures[k_error][row]]))

    def change(self, k_error: float, a: str, b: str, key: str, absolute: bool = True):
        """Row ``b`` against row ``a`` on the same draws: the median of the run-by-run differences
        of the measure (of its magnitude with ``absolute``) with its sign-test interval
        (:class:`twomass.analysis.paired.Change`)."""
        from twomass.analysis.paired import paired_change

        xa = np.array([m[key] for m in self.measures[k_error][a]])
        xb = np.array([m[key] for m in self.measures[k_error][b]])
        if absolute:
            xa, xb = np.abs(xa), np.abs(xb)
        label, unit = MEASURES[key]
        return paired_change(("|" + label + "|") if absolute else label, unit, xa, xb)

    def changes(self, a: str, b: str, k_error: float = 0.0):
        """Row ``b`` against row ``a`` on the same draws, every measure that both rows share the
        meaning of (:class:`twomass.analysis.paired.Changes`: a table in a notebook)."""
        from twomass.analysis.paired import Changes, with_holm

        n = len(self.measures[k_error][a])
        rows = [self.change(k_error, a, b, key, absolute=key in ("error1", "error2"))
                for key in ("error1", "error2", "residual", "peak_spring", "torque_used")]
        what = f"at k {100 * k_error:+g} %" if k_error else "at the design stiffness"
        return Changes(a, b, True, f"{n} pairs: run i of both rows met the same friction and plant, {what}",
                       n, n, n, with_holm(rows))

    def table(self, k_error: float = 0.0) -> str:
        """Markdown: per row the worst absolute final errors (% of theta_f), the median residual (mrad),
        peak spring torque and peak torque (mN·m), torque used (mN·m·s) and move time (s)."""
        head = ("row", "worst abs. error 1 (%)", "worst abs. error 2 (%)", "median residual (mrad)",
                "peak spring torque (mN·m)", "peak torque (mN·m)", "torque used (mN·m·s)", "move time (s)")
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        pct = 100 / abs(self.theta_f)
        for row in self.measures[k_error]:
            cells = [
                row,
                f"{pct * self.worst(k_error, row, 'error1'):.3g}",
                f"{pct * self.worst(k_error, row, 'error2'):.3g}",
                f"{1e3 * self.median(k_error, row, 'residual'):.3g}",
                f"{1e3 * self.worst(k_error, row, 'peak_spring'):.3g}",
                f"{1e3 * self.worst(k_error, row, 'peak_torque'):.3g}",
                f"{1e3 * self.median(k_error, row, 'torque_used'):.3g}",
                f"{self.median(k_error, row, 'move_time'):.3g}",
            ]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def plot(self, row: str, k_error: float = 0.0, path=None, title: str | None = None):
        """The paper's box-and-whisker over time of theta1 and theta2 for one row
        (:func:`twomass.analysis.plots.plot_closed_loop_boxes`)."""
        from twomass.analysis.plots import plot_closed_loop_boxes

        return plot_closed_loop_boxes(self, row, k_error, path=path, title=title)


def study(
    params: Parameters, theta_f: float, umax: float, T: float, law, *, runs: int = 25, seed: int = 1,
    variation=None, k_errors=(0.0, -0.1, 0.1), plant: str = "given in Python", rows=ROWS, others=None,
) -> FeedbackStudy:
    """Every row of :data:`ROWS` on ``runs`` paired draws of ``variation`` (default
    :class:`twomass.plant.experiments.Variation` ()), at each relative error of the true stiffness.

    ``law`` (:class:`twomass.design.feedback.FeedbackLaw`) must be for ``T``; the profiles are
    designed for ``params`` at ``T`` (nominal and robust to k). ``others`` (name to law, each for
    ``T``) adds a row ``robust + NAME`` per law."""
    from twomass.design.closed_loop import play, reference
    from twomass.design.feedback import FeedbackLaw
    from twomass.design.lp import DesignProblem
    from twomass.design.search import min_time
    from twomass.plant.experiments import Variation, draw_run, run_rng

    others = dict(others or {})
    for name, lw in {"law": law, **others}.items():
        if abs(lw.T - T) > 1e-9 * T:
            raise ValueError(f"{name}: the law is for a period of {lw.T:g} s, the study's is {T:g} s")
        if lw.settle != law.settle:  # every row is logged over the same window
            raise ValueError(f"{name}: the law holds {lw.settle:g} s, the study's law {law.settle:g} s")
    variation = variation or Variation()
    nominal = min_time(DesignProblem(params, theta_f, umax), T=T)
    robust = min_time(DesignProblem(params, theta_f, umax, robust=("k",)), T=T)
    open_law = FeedbackLaw(T, umax, np.zeros(6), np.zeros((4, 2)), 0.0, params)  # the profile alone
    after = law.settle + variation.settle
    n_nom = len(nominal.u) + math.ceil(after / T)
    plays = {
        "open-loop nominal": (open_law, nominal.u, None, nominal.tf),
        "open-loop robust": (open_law, robust.u, None, robust.tf),
        "feedback alone": (law, np.zeros(len(nominal.u)), rigid_body_reference(theta_f, nominal.tf, T, n_nom),
                           nominal.tf),
        "nominal + feedback": (law, nominal.u, None, nominal.tf),
        "robust + feedback": (law, robust.u, None, robust.tf),
        **{f"robust + {name}": (lw, robust.u, None, robust.tf) for name, lw in others.items()},
    }
    rows = (*rows, *(f"robust + {name}" for name in others))
    for row, (lw, u, xs, tf) in plays.items():  # each row's reference, once for every stiffness
        if xs is None and row in rows:
            plays[row] = (lw, u, reference(params, u, T, theta_f, len(u) + math.ceil(after / T)), tf)
    out = FeedbackStudy({}, tuple(k_errors), theta_f, umax, T, plant,
                        tf={"nominal": nominal.tf, "robust": robust.tf})
    for e in k_errors:
        out.measures[e], out.runs[e] = {}, {}
        for row in rows:
            lw, u, xs, tf = plays[row]
            off = tf + lw.settle
            ms, rs = [], []
            for i in range(runs):
                fr, true, _ = draw_run(params, variation, run_rng(seed, i))
                true = true.replace(k=true.k * (1 + e)) if e else true
                r = play(lw, true, u, theta_f, friction=fr, counts_per_rev=variation.counts_per_rev,
                         after=after, x_star=xs, saturation=variation.saturation)
                ms.append(run_measures(r, true, theta_f, off))
                rs.append(r)
            out.measures[e][row], out.runs[e][row] = ms, rs
    return out
