"""A chain's run sets measured and compared: every disk's final error, every spring's torque, the
last disk's residual vibration.

The measures of one run are :func:`twomass.storage.runs.measure_chain`'s; a set's summary gives
each measure's median with its sign-test interval (:func:`twomass.analysis.inference.median_interval`),
and two sets are compared by :func:`twomass.analysis.paired.changes`, which takes the chain's
measures (:func:`chain_measures`) for chain sets: the same procedures, intervals and verdicts as
for the two-mass plant.

>>> [key for key, *_ in chain_measures(3)][:3]
['abs_error1_pct', 'abs_error2_pct', 'abs_error3_pct']
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twomass.analysis.inference import Estimate, median_interval
from twomass.plant.chain_experiments import chain_of_set
from twomass.storage.runs import RunSet, measure_chain

__all__ = ["chain_measures", "chain_run_measures", "ChainSetSummary", "summarize_chain_set", "chain_n",
           "chain_extremes", "chain_spring_envelopes"]


def chain_n(runset: RunSet) -> int:
    """Disks of a run set: its ``n_disks`` record, else 2 (a two-mass set)."""
    n = runset.meta.get("n_disks", 2)
    return n if isinstance(n, int) and not isinstance(n, bool) and n >= 2 else 2


def chain_measures(n: int) -> tuple:
    """``(key, label, unit, statistic)`` of every measure two chain sets are compared on (all
    smaller-is-better): every disk's absolute final error, disk 1's and disk n's error spread, the last
    disk's residual vibration, every spring's peak and residual torque."""
    rows = [(f"abs_error{i}_pct", f"|final error| of disk {i} (median)", "% of theta_f", "median")
            for i in range(1, n + 1)]
    rows += [(f"error{i}_pct", f"final error of disk {i}: spread (std)", "% of theta_f", "std") for i in (1, n)]
    rows.append((f"theta{n}_p2p", f"residual vibration, theta{n} p-p (median)", "rad", "median"))
    for i in range(1, n):
        rows.append((f"peak_spring{i}", f"peak torque of spring {i} (median)", "N·m", "median"))
        rows.append((f"spring{i}_p2p", f"residual torque of spring {i} p-p (median)", "N·m", "median"))
    return tuple(rows)


def chain_run_measures(runset: RunSet, theta_f: float | None = None, k=None) -> dict[int, dict]:
    """Every run's measures (:func:`chain_measures`' keys), by run index (runs of two samples or more).

    ``k``: the stiffnesses that turn deflections into torque, N·m/rad (default the set's chain's)."""
    theta_f = runset.theta_f if theta_f is None else theta_f
    chain = chain_of_set(runset)
    if chain is None:
        raise ValueError(f"run set {runset.path} records no chain (a two-mass set)")
    k = chain.k if k is None else k
    cpr = runset.counts_per_rev or 0
    out = {}
    for r in runset.runs:
        if len(r.data) < 2:
            continue
        m = measure_chain(r, theta_f, runset.tf, k, cpr)
        m.update({f"abs_error{i}_pct": abs(m[f"error{i}_pct"]) for i in range(1, chain.n + 1)})
        out[r.index] = m
    return out


@dataclass(frozen=True)
class ChainSetSummary:
    """One chain set's runs: each disk's final error (% of θf), the last disk's residual vibration
    (rad p-p), each spring's residual torque (N·m p-p); every one a median with its interval.

    Attributes
    ----------
    name : str
    n : int
        Disks.
    runs : int
    theta_f : float
        Target, rad.
    errors : tuple of Estimate
        Final error of disk 1 … n, % of θf (estimand ``median``).
    error_ranges : tuple of (float, float)
        Least and largest final error of each disk, % of θf.
    residual : Estimate
        ``theta{n}`` p-p after tf, rad.
    springs : tuple of Estimate
        Spring 1 … n−1 torque p-p after tf, N·m.
    reversed_runs : int
        Runs in which disk 1 went back by more than two counts.
    """

    name: str
    n: int
    runs: int
    theta_f: float
    errors: tuple
    error_ranges: tuple
    residual: Estimate
    springs: tuple
    reversed_runs: int

    def to_json(self) -> dict:
        def est(e: Estimate) -> dict:
            return {"median": e.estimate, "low": e.low, "high": e.high, "confidence": e.confidence}

        return {
            "name": self.name, "n_disks": self.n, "runs": self.runs, "theta_f": self.theta_f,
            "final_error_pct": {f"theta{i + 1}": est(e) | {"min": lo, "max": hi}
                                for i, (e, (lo, hi)) in enumerate(zip(self.errors, self.error_ranges, strict=True))},
            f"theta{self.n}_p2p": est(self.residual),
            "spring_p2p": {f"spring{i + 1}": est(e) for i, e in enumerate(self.springs)},
            "reversed_runs": self.reversed_runs,
        }

    def lines(self) -> list[str]:
        """The summary in words, one line per quantity."""
        from twomass.core.quantity import fmt
        from twomass.core.symbols import symbol

        def interval(e: Estimate, unit: str, digits: int = 3) -> str:
            return (f"{fmt(e.estimate, unit, digits)} [{fmt(e.low, unit, digits)}, {fmt(e.high, unit, digits)}] "
                    f"({100 * e.confidence:.0f} %)")

        out = [f"{self.name}: {self.runs} runs on {self.n} disks, θf {fmt(self.theta_f, 'rad')}; medians with "
               "their sign-test intervals"]
        for i, (e, (lo, hi)) in enumerate(zip(self.errors, self.error_ranges, strict=True), start=1):
            out.append(f"  final error of {symbol(f'theta{i}')}: {interval(e, '%', 3)} of θf "
                       f"(runs {lo:+.3g} … {hi:+.3g} %)")
        out.append(f"  residual vibration of {symbol(f'theta{self.n}')}: {interval(self.residual, 'rad')} p-p")
        for i, e in enumerate(self.springs, start=1):
            out.append(f"  residual torque of spring {i}: {interval(e, 'N·m')} p-p")
        out.append(f"  disk 1 reversed in {self.reversed_runs} of {self.runs} runs (by more than two encoder counts)")
        return out


def summarize_chain_set(runset: RunSet, theta_f: float | None = None) -> ChainSetSummary:
    """A chain set's :class:`ChainSetSummary` against ``theta_f`` (rad; default the set's own)."""
    theta_f = runset.theta_f if theta_f is None else theta_f
    per = chain_run_measures(runset, theta_f)
    if not per:
        raise ValueError(f"run set {runset.path}: no run with two samples or more")
    n = chain_n(runset)

    def column(key):
        return np.array([m[key] for m in per.values()], dtype=float)

    errors = tuple(median_interval(column(f"error{i}_pct")) for i in range(1, n + 1))
    ranges = tuple((float(column(f"error{i}_pct").min()), float(column(f"error{i}_pct").max())) for i in range(1, n + 1))
    residual = median_interval(column(f"theta{n}_p2p")[np.isfinite(column(f"theta{n}_p2p"))])
    springs = tuple(median_interval(column(f"spring{i}_p2p")[np.isfinite(column(f"spring{i}_p2p"))])
                    for i in range(1, n))
    return ChainSetSummary(runset.name, n, len(per), theta_f, errors, ranges, residual, springs,
                           int(sum(m["reversed"] for m in per.values())))


def chain_extremes(runset: RunSet, theta_f: float | None = None) -> dict:
    """Runs with the largest, the smallest and the least absolute final error of the last disk (the
    paper's Figs. 3 and 4 for a chain): ``{"largest": index, "smallest": index, "best": index}``
    (signed: the largest overshoot, the largest undershoot, the closest to θf)."""
    per = chain_run_measures(runset, theta_f)
    if not per:
        raise ValueError(f"run set {runset.path}: no run with two samples or more")
    n = chain_n(runset)
    e = {i: m[f"error{n}_pct"] for i, m in per.items()}
    return {"largest": max(e, key=e.get), "smallest": min(e, key=e.get), "best": min(e, key=lambda i: abs(e[i]))}


def chain_spring_envelopes(runset: RunSet, dt: float | None = None) -> list:
    """Every spring's largest and mean ``|k_i (θ_i − θ_(i+1))|`` across the runs against time, N·m
    (the paper's Figs. 7 and 8 for a chain): one
    :class:`~twomass.analysis.stats.SpringTorqueEnvelope` per spring, on the runs' common time base."""
    from twomass.analysis.stats import SpringTorqueEnvelope, align

    chain = chain_of_set(runset)
    if chain is None:
        raise ValueError(f"run set {runset.path} records no chain (a two-mass set)")
    angles = [align(runset, f"theta{i}", dt) for i in range(1, chain.n + 1)]
    t = angles[0][0]
    out = []
    for i, k in enumerate(chain.k):
        s = np.abs(k * (angles[i][1] - angles[i + 1][1]))
        with np.errstate(all="ignore"):
            out.append(SpringTorqueEnvelope(t, np.nanmax(s, axis=0), np.nanmean(s, axis=0), runset.tf))
    return out
