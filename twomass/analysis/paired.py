"""Two run sets compared as a measurement: the change of B against A with a 95 % interval.

>>> c = changes(load("runs/nominal"), load("runs/robust"))   # doctest: +SKIP
>>> print(c.to_markdown())                                    # doctest: +SKIP

Runs are **paired** when both sets record the same random draws for the same run index
(``seed`` and ``friction`` in each run's JSON: :func:`twomass.plant.experiments.draw_run`, the
virtual rig and ``twomass simulate`` with one seed). Then run *i* of A and run *i* of B met the
same friction and plant; otherwise (a real rig, other seeds) the sets are compared apart.

Each measure's change, its interval and its verdict come from one procedure of
:mod:`twomass.analysis.inference` (its ``estimand`` says which quantity the change is): paired
medians, the median of the paired differences with the sign-test interval; unpaired medians, the
Hodges–Lehmann shift with Brunner–Munzel's interval (Mann–Whitney's below ten runs a side); the
spread, ``std(B) - std(A)`` with a BCa bootstrap interval (paired runs only). The verdict is exactly "the interval excludes zero" (every measure is
smaller-is-better): ``better``, ``worse`` or ``no clear change``; with fewer than
:data:`MIN_RUNS` runs a side it is ``too few runs``. The measures of one comparison are a family:
each change also says whether it holds after Holm's adjustment across them (``holm``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from twomass.analysis import inference
from twomass.storage.runs import RunSet, measure

__all__ = ["Change", "Changes", "changes", "pairing", "run_measures", "MEASURES"]

#: Fewest runs a side (pairs, when paired) for a verdict.
MIN_RUNS = inference.MIN_RUNS

#: ``(key, label, unit, statistic)`` of every measure compared; all are smaller-is-better.
MEASURES = (
    ("abs_error1_pct", "|final error| of inertia 1 (median)", "% of theta_f", "median"),
    ("error1_pct", "final error of inertia 1: spread (std)", "% of theta_f", "std"),
    ("theta2_p2p", "residual vibration, theta2 p-p (median)", "rad", "median"),
    ("peak_spring", "peak spring torque (median)", "N·m", "median"),
    ("spring_p2p", "residual spring torque p-p (median)", "N·m", "median"),
)
# Not here: stops before tf. The encoder cannot tell a stop from the creep at the velocity floor
# (1e-3 rad/s moves one count of 8192/rev in 0.77 s), so a stop count from the readings alone
# would count creeps; the loop counts them on the fitted model (identification.loop.round_metrics).


@dataclass(frozen=True)
class Change:
    """One measure of B against A.

    Attributes
    ----------
    measure, unit : str
    a, b : float
        The statistic (median or std over runs) of each set, in ``unit``.
    change : float
        The estimate of ``estimand`` (in ``unit``): the median of the paired differences, the
        Hodges–Lehmann shift (unpaired) or ``std(B) - std(A)``. It is not in general ``b - a``
        for a median: the median of differences is not the difference of medians.
    low, high : float
        The interval of ``change`` from the same procedure (NaN where the runs give none).
    p_value : float or None
        The same procedure's p-value: the smallest ``1 - confidence`` whose interval excludes zero.
    verdict : str
        ``"better"`` (the interval is below zero), ``"worse"`` (above), ``"no clear change"`` or
        ``"too few runs"`` (fewer than :data:`MIN_RUNS` a side, or no interval).
    estimand : str
        Key of :data:`twomass.analysis.inference.ESTIMANDS`.
    confidence : float
        The interval's confidence (95 %, or the step above it an exact interval reaches).
    method : str
        The procedure, in words.
    holm_p : float or None
        ``p_value`` adjusted by Holm across the measures of the comparison.
    """

    measure: str
    unit: str
    a: float
    b: float
    change: float
    low: float
    high: float
    p_value: float | None
    verdict: str
    estimand: str = "median_paired_difference"
    confidence: float = math.nan
    method: str = ""
    holm_p: float | None = None

    @property
    def relative(self) -> float:
        """``change / a`` in %, NaN when ``a`` is 0."""
        return 100.0 * self.change / abs(self.a) if self.a else math.nan

    @property
    def holds_family_wise(self) -> bool:
        """A better or worse verdict that Holm's adjustment across the comparison keeps."""
        return self.verdict in ("better", "worse") and self.holm_p is not None and self.holm_p <= 0.05

    @property
    def holm(self) -> str:
        """``"holds"``, ``"does not hold"`` (a verdict that Holm's adjustment takes back) or ``"–"``."""
        if self.verdict not in ("better", "worse"):
            return "–"
        return "holds" if self.holds_family_wise else "does not hold"

    @property
    def statistic(self) -> str:
        """What ``a`` and ``b`` are: ``"std"`` for the spread, else ``"median"``."""
        return "std" if self.estimand == "std_difference" else "median"

    def text(self) -> str:
        """``+1.2 (-0.3 … +2.7) unit``: the change and its interval in one display unit."""
        return _interval_text(self)

    def to_json(self) -> dict:
        """One change of ``--json``: its estimand named, the interval with its confidence."""
        return {
            "measure": self.measure,
            "unit": self.unit,
            "a": self.a,
            "b": self.b,
            "statistic": self.statistic,
            "estimand": self.estimand,
            "estimand_text": inference.ESTIMANDS.get(self.estimand, self.estimand),
            "change": self.change,
            "ci95": [self.low, self.high],
            "confidence": self.confidence,
            "method": self.method,
            "p_value": self.p_value,
            "holm_p": self.holm_p,
            "verdict": self.verdict,
            "holm": self.holm,
        }


@dataclass
class Changes:
    """Every measure of B against A, and how the runs were matched.

    Attributes
    ----------
    a_name, b_name : str
    paired : bool
        Runs matched by their recorded draws (see the module).
    pairing_note : str
        Why paired or not, in words (sets of other sizes are named here).
    n_a, n_b, n_pairs : int
        Runs of each set used, and pairs (0 when unpaired).
    rows : list of Change
    """

    a_name: str
    b_name: str
    paired: bool
    pairing_note: str
    n_a: int
    n_b: int
    n_pairs: int
    rows: list = field(default_factory=list)

    @property
    def method(self) -> str:
        return (
            "paired: median of the paired differences, sign-test interval"
            if self.paired
            else "unpaired: Hodges–Lehmann shift, Brunner–Munzel interval (Mann–Whitney's below 10 runs a side)"
        ) + "; spread: BCa bootstrap"

    @property
    def change_column(self) -> str:
        """What the change column holds, named in its header."""
        location = "median of paired differences B − A" if self.paired else "Hodges–Lehmann shift B − A"
        return f"change: {location}; spread: std(B) − std(A) (95 % interval)"

    @property
    def holm_line(self) -> str:
        """One line: the family the adjustment ran over, and what it kept."""
        shown = [r for r in self.rows if r.verdict in ("better", "worse")]
        kept = sum(r.holds_family_wise for r in shown)
        return (
            f"{len(self.rows)} measures compared at once: Holm's adjustment across them keeps "
            f"{kept} of the {len(shown)} changes whose interval excludes zero (column holm)."
        )

    def to_markdown(self) -> str:
        from twomass.core.quantity import fmt, number

        lines = [
            f"{self.b_name} against {self.a_name}, {self.method}; {self.pairing_note}",
            "",
            f"| measure | statistic | {self.a_name} | {self.b_name} | {self.change_column} | p | verdict | holm |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            p = "–" if r.p_value is None else number(r.p_value, 2)
            measure = r.measure.replace("|", "\\|")  # a magnitude's bars are not the table's
            lines.append(
                f"| {measure} | {r.statistic} | {fmt(r.a, r.unit, 3)} | {fmt(r.b, r.unit, 3)} | {_interval_text(r)} "
                f"| {p} | {r.verdict} | {r.holm} |"
            )
        return "\n".join(lines + ["", self.holm_line])

    def __str__(self) -> str:
        return self.to_markdown()

    def _repr_markdown_(self) -> str:  # a notebook shows the table
        return self.to_markdown()

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame([r.__dict__ | {"relative_pct": r.relative} for r in self.rows])

    def to_json(self) -> dict:
        """The contract of ``twomass analyze --json``'s ``changes``: numbers are numbers."""
        return {
            "a": self.a_name,
            "b": self.b_name,
            "paired": self.paired,
            "method": self.method,
            "change_is": self.change_column,
            "pairing": self.pairing_note,
            "runs": [self.n_a, self.n_b],
            "pairs": self.n_pairs,
            "measures": [r.to_json() for r in self.rows],
            "family": {"adjustment": "holm", "measures": len(self.rows), "statement": self.holm_line},
        }

    def plot(self, ax=None, path=None):
        """Each measure's change in % of A with its interval (:func:`twomass.analysis.plots.plot_changes`)."""
        from twomass.analysis.plots import plot_changes

        return plot_changes(self, ax=ax, path=path)


def _interval_text(r: Change) -> str:
    """``+1.2 (-0.3 … +2.7) unit``: the change and its interval in the display unit."""
    from twomass.core.quantity import display_unit, number

    shown, factor = display_unit(r.unit)
    change, low, high = (number(v * factor, 3, signed=True) for v in (r.change, r.low, r.high))
    if not (math.isfinite(r.low) and math.isfinite(r.high)):
        need = ""
        if r.estimand == "std_difference":  # paired: from SPREAD_MIN_RUNS pairs; unpaired: none calibrated
            need = f"; a spread's needs {inference.SPREAD_MIN_RUNS} paired runs"
        return f"{change} {shown} (no interval{need})"
    return f"{change} ({low} … {high}) {shown}"


def run_measures(runset: RunSet, theta_f: float | None = None, k: float | None = None) -> dict[int, dict]:
    """Every run's measures of :data:`MEASURES`, by run index (runs with two samples or more).

    Spring torques are ``k (theta1 - theta2)`` with ``k`` (N·m/rad; default the set's model
    ``k``); ``peak_spring`` is the run's largest magnitude.
    """
    theta_f = runset.theta_f if theta_f is None else theta_f
    k = float(runset.meta["params"]["k"]) if k is None else float(k)
    cpr = runset.counts_per_rev or 0
    out = {}
    for r in runset.runs:
        if len(r.data) < 2:
            continue
        m = measure(r, theta_f, runset.tf, k, cpr)
        out[r.index] = {
            "abs_error1_pct": abs(m["error1_pct"]),
            "error1_pct": m["error1_pct"],
            "theta2_p2p": m["theta2_p2p"],
            "spring_p2p": m["spring_p2p"],
            "peak_spring": float(np.max(np.abs(k * (r.theta1 - r.theta2)))),
        }
    return out


def pairing(a: RunSet, b: RunSet) -> tuple[list[int], str]:
    """The run indices that met the same draws in both sets (empty: unpaired), and why, in words.

    A run is matched when both sets hold a run of that index whose recorded ``seed`` and
    ``friction`` draws are equal. The sets are paired when every index both sets hold is matched;
    runs only one set holds (sets of different sizes, a run left out as incomplete, runs a resumed
    loop appended) are left out of the pairs, and the note names how many.
    """
    ra, rb = {r.index: r for r in a.runs}, {r.index: r for r in b.runs}
    sizes = f"{a.name}: {len(ra)} runs, {b.name}: {len(rb)} runs"
    if not all(_draw(r) for r in (*ra.values(), *rb.values())):
        return [], f"unpaired: not every run records its draws (a real rig does not), {sizes}"
    common = sorted(set(ra) & set(rb))
    same = [i for i in common if _draw(ra[i]) == _draw(rb[i])]
    if not same or len(same) < len(common):
        return [], f"unpaired: the runs met different random draws (other seeds or rigs), {sizes}"
    if len(same) < max(len(ra), len(rb)):
        return same, f"paired on the {len(same)} runs both sets hold ({sizes})"
    return same, f"{len(same)} pairs: run i of both sets met the same friction and plant"


def _draw(run):
    seed, friction = run.meta.get("seed"), run.meta.get("friction")
    if seed is None or not isinstance(friction, dict):
        return None
    return (tuple(seed) if isinstance(seed, list) else seed, tuple(sorted(friction.items())))


def changes(
    a: RunSet, b: RunSet, theta_f: float | None = None, paired: bool | None = None, k: float | None = None
) -> Changes:
    """Every measure of :data:`MEASURES`, B against A, with its 95 % interval (module doc).

    Parameters
    ----------
    a, b : RunSet
        The reference and the set compared with it (complete runs, as given).
    theta_f : float, optional
        Target angle, rad (default: the sets' own).
    paired : bool, optional
        None (default): paired when the runs' recorded draws match (:func:`pairing`); False:
        unpaired whatever they record. True is refused when the draws do not match.
    k : float, optional
        Stiffness that turns both sets' deflections into spring torque, N·m/rad (default A's model
        ``k``): one stiffness for both, so that sets designed for different plants (a loop's
        rounds) compare torque, not each its own model's. For chain sets (more than two disks),
        the stiffnesses of every spring, and the measures are the chain's
        (:func:`twomass.analysis.chain_runs.chain_measures`).
    """
    pairs, note = pairing(a, b)
    if paired is True and not pairs:
        raise ValueError(f"cannot pair {a.path} and {b.path}: {note}")
    if paired is False:
        pairs, note = [], "unpaired as asked"
    measures, ma, mb = _measures_of(a, b, theta_f, k)
    pairs = [i for i in pairs if i in ma and i in mb]
    rows = [_change(label, unit, stat, *_measure_arrays(key, ma, mb, pairs), bool(pairs))
            for key, label, unit, stat in measures]
    return Changes(a.name, b.name, bool(pairs), note, len(ma), len(mb), len(pairs), with_holm(rows))


def _measures_of(a: RunSet, b: RunSet, theta_f, k):
    """The measures compared and every run's values: :data:`MEASURES` for two-mass sets, the
    chain's (:func:`twomass.analysis.chain_runs.chain_measures`) for chain sets of one length; a
    chain and a set of another length are not compared (ValueError naming both)."""
    from twomass.analysis.chain_runs import chain_measures, chain_n, chain_run_measures

    na, nb = chain_n(a), chain_n(b)
    if na != nb:
        raise ValueError(f"run sets {a.path} ({na} disks) and {b.path} ({nb} disks) are not one plant's: "
                         "a comparison needs sets of one chain length")
    if "chain" in a.meta or "chain" in b.meta:
        return chain_measures(na), chain_run_measures(a, theta_f, k), chain_run_measures(b, theta_f, k)
    k = float(a.meta["params"]["k"]) if k is None else float(k)
    return MEASURES, run_measures(a, theta_f, k), run_measures(b, theta_f, k)


_STATS = {"median": np.median, "std": lambda x, axis=None: np.std(x, axis=axis, ddof=1)}


def paired_change(label: str, unit: str, xa, xb, stat: str = "median") -> Change:
    """B against A for one measure on paired runs (``xa[i]`` and ``xb[i]`` met the same draw): the
    estimate, its interval and its verdict as :func:`changes` gives them for run sets (one
    measure: no family to adjust, so ``holm_p`` is its own p-value)."""
    xa, xb = np.asarray(xa, dtype=float), np.asarray(xb, dtype=float)
    if xa.shape != xb.shape:
        raise ValueError(f"paired_change: {xa.size} and {xb.size} runs: pairs need the same runs")
    return with_holm([_change(label, unit, stat, xa, xb, True)])[0]


def with_holm(rows: list) -> list:
    """``rows`` with ``holm_p`` set: Holm's adjustment of their p-values as one family."""
    adjusted = inference.holm([r.p_value for r in rows])
    return [replace(r, holm_p=p) for r, p in zip(rows, adjusted, strict=True)]


def _measure_arrays(key, ma: dict, mb: dict, pairs: list):
    """The measure of every run (of every pair both of whose runs have it, when paired): a run
    that cannot give it (an incomplete run ends before tf: no residual) is left out of it."""
    if pairs:
        xa = np.array([ma[i][key] for i in pairs], dtype=float)
        xb = np.array([mb[i][key] for i in pairs], dtype=float)
        both = np.isfinite(xa) & np.isfinite(xb)
        return xa[both], xb[both]
    xa = np.array([m[key] for m in ma.values()], dtype=float)
    xb = np.array([m[key] for m in mb.values()], dtype=float)
    return xa[np.isfinite(xa)], xb[np.isfinite(xb)]


def _change(label, unit, stat, xa, xb, paired: bool) -> Change:
    """One measure: the estimate, its interval and its verdict from one procedure (:mod:`inference`)."""
    f = _STATS[stat]
    if stat == "std":
        e = inference.spread_difference(xa, xb, paired)
    else:
        e = inference.compare_location(xa, xb, paired)
    a, b = (float(f(x)) if x.size >= (2 if stat == "std" else 1) else math.nan for x in (xa, xb))
    tiny = 1e-9 * max(abs(a), abs(b)) if math.isfinite(a) and math.isfinite(b) else 0.0
    change, low, high = (0.0 if abs(v) < tiny else v for v in (e.estimate, e.low, e.high))
    e = replace(e, estimate=change, low=low, high=high)  # the verdict read off the interval as printed
    return Change(label, unit, a, b, change, low, high, e.p_value, e.verdict, e.estimand, e.confidence, e.method)
