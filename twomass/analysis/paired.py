"""Two run sets compared as a measurement: the change of B against A with a 95 % interval.

>>> c = changes(load("runs/nominal"), load("runs/robust"))   # doctest: +SKIP
>>> print(c.to_markdown())                                    # doctest: +SKIP

Runs are **paired** when both sets record the same random draws for the same run index
(``seed`` and ``friction`` in each run's JSON: :func:`twomass.plant.experiments.draw_run`, the
virtual rig and ``twomass simulate`` with one seed). Then run *i* of A and run *i* of B met the
same friction and plant, and the interval comes from a bootstrap over the *pairs* and the test is
Wilcoxon's signed-rank test; otherwise (a real rig, other seeds) the sets are resampled apart and
the test is Mann–Whitney's. Every measure is smaller-is-better; a change is called ``better`` or
``worse`` only when its interval excludes zero and its test agrees (p < 0.05), else ``no clear
change``; with fewer than :data:`MIN_RUNS` runs a side it is ``too few runs`` (a signed-rank test
of five pairs cannot reach p < 0.05, and a bootstrap of three pairs has three values to draw).

The bootstrap is seeded (:data:`BOOTSTRAP_SEED`): the same runs give the same intervals on any
machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twomass.storage.runs import RunSet, measure

__all__ = ["Change", "Changes", "changes", "pairing", "run_measures", "MEASURES"]

#: Resamples of the bootstrap, and its seed (fixed: intervals are reproducible).
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_SEED = 20261224

#: Fewest runs a side (pairs, when paired) for a verdict.
MIN_RUNS = 6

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
        The statistic (median, std or mean over runs) of each set, in ``unit``.
    change : float
        Paired medians: the median of the run-by-run differences ``b_i - a_i`` (what the
        signed-rank test is about); otherwise ``b - a``; in ``unit``.
    low, high : float
        95 % bootstrap interval of ``change``.
    p_value : float or None
        Signed-rank (paired) or Mann–Whitney (unpaired) p; None for the spread and where the
        differences are all zero.
    verdict : str
        ``"better"`` (interval below zero and p < 0.05), ``"worse"`` (above), ``"no clear change"``
        or ``"too few runs"`` (fewer than :data:`MIN_RUNS` a side).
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

    @property
    def relative(self) -> float:
        """``change / a`` in %, NaN when ``a`` is 0."""
        return 100.0 * self.change / abs(self.a) if self.a else math.nan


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
            "paired: bootstrap over run pairs, signed-rank test"
            if self.paired
            else "unpaired: bootstrap of each set, Mann-Whitney test"
        )

    def to_markdown(self) -> str:
        from twomass.core.quantity import fmt, number

        lines = [
            f"{self.b_name} against {self.a_name}, {self.method}; {self.pairing_note}",
            "",
            f"| measure | {self.a_name} | {self.b_name} | change (95 % interval) | p | verdict |",
            "|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            p = "–" if r.p_value is None else number(r.p_value, 2)
            measure = r.measure.replace("|", "\\|")  # a magnitude's bars are not the table's
            lines.append(
                f"| {measure} | {fmt(r.a, r.unit, 3)} | {fmt(r.b, r.unit, 3)} | {_interval_text(r)} "
                f"| {p} | {r.verdict} |"
            )
        return "\n".join(lines)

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
            "pairing": self.pairing_note,
            "runs": [self.n_a, self.n_b],
            "pairs": self.n_pairs,
            "measures": [
                {
                    "measure": r.measure,
                    "unit": r.unit,
                    "a": r.a,
                    "b": r.b,
                    "change": r.change,
                    "ci95": [r.low, r.high],
                    "p_value": r.p_value,
                    "verdict": r.verdict,
                }
                for r in self.rows
            ],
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
    """Every measure of :data:`MEASURES`, B against A, with its 95 % interval.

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
        rounds) compare torque, not each its own model's.
    """
    pairs, note = pairing(a, b)
    if paired is True and not pairs:
        raise ValueError(f"cannot pair {a.path} and {b.path}: {note}")
    if paired is False:
        pairs, note = [], "unpaired as asked"
    k = float(a.meta["params"]["k"]) if k is None else float(k)
    ma, mb = run_measures(a, theta_f, k), run_measures(b, theta_f, k)
    pairs = [i for i in pairs if i in ma and i in mb]
    rows = [_change(key, label, unit, stat, ma, mb, pairs) for key, label, unit, stat in MEASURES]
    return Changes(a.name, b.name, bool(pairs), note, len(ma), len(mb), len(pairs), rows)


_STATS = {"median": np.median, "std": lambda x, axis=None: np.std(x, axis=axis, ddof=1)}


def paired_change(label: str, unit: str, xa, xb, stat: str = "median") -> Change:
    """B against A for one measure on paired runs (``xa[i]`` and ``xb[i]`` met the same draw): the
    median of the differences with its 95 % bootstrap interval, the signed-rank test and the
    verdict, as :func:`changes` gives them for run sets."""
    xa, xb = np.asarray(xa, dtype=float), np.asarray(xb, dtype=float)
    if xa.shape != xb.shape:
        raise ValueError(f"paired_change: {xa.size} and {xb.size} runs: pairs need the same runs")
    pairs = list(range(xa.size))
    return _change("x", label, unit, stat, {i: {"x": v} for i, v in enumerate(xa)},
                   {i: {"x": v} for i, v in enumerate(xb)}, pairs)


def _change(key, label, unit, stat, ma: dict, mb: dict, pairs: list) -> Change:
    f = _STATS[stat]
    if pairs:
        xa = np.array([ma[i][key] for i in pairs], dtype=float)
        xb = np.array([mb[i][key] for i in pairs], dtype=float)
    else:
        xa = np.array([m[key] for m in ma.values()], dtype=float)
        xb = np.array([m[key] for m in mb.values()], dtype=float)
    low, high = _interval(xa, xb, f, bool(pairs), stat)
    a, b = float(f(xa)), float(f(xb))
    change = float(np.median(xb - xa)) if pairs and stat == "median" else b - a
    tiny = 1e-9 * max(abs(a), abs(b))  # a change or limit that is rounding of zero is zero
    change, low, high = (0.0 if abs(v) < tiny else v for v in (change, low, high))
    p = None if stat == "std" else _p_value(xa, xb, bool(pairs))
    verdict = "too few runs" if min(xa.size, xb.size) < MIN_RUNS else _verdict(low, high, p)
    return Change(label, unit, a, b, change, low, high, p, verdict)


def _interval(xa, xb, f, paired: bool, stat: str) -> tuple[float, float]:
    """The 95 % percentile interval of the change over bootstrap resamples: of the median of the
    run-by-run differences (paired medians), else of ``f(B) - f(A)`` (pairs drawn jointly when
    paired)."""
    if min(xa.size, xb.size) < 2:
        return math.nan, math.nan
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    ia = rng.integers(0, xa.size, (BOOTSTRAP_RESAMPLES, xa.size))
    ib = ia if paired else rng.integers(0, xb.size, (BOOTSTRAP_RESAMPLES, xb.size))
    if paired and stat == "median":
        d = np.median(xb[ib] - xa[ia], axis=1)
    else:
        d = f(xb[ib], axis=1) - f(xa[ia], axis=1)
    low, high = np.percentile(d, [2.5, 97.5])
    return float(low), float(high)


def _p_value(xa, xb, paired: bool) -> float | None:
    from scipy import stats

    if paired:
        d = xb - xa
        if not np.any(d):
            return None
        return float(stats.wilcoxon(xb, xa).pvalue)
    if min(xa.size, xb.size) < 1:
        return None
    return float(stats.mannwhitneyu(xb, xa, alternative="two-sided").pvalue)


def _verdict(low: float, high: float, p: float | None) -> str:
    """Better or worse when the interval excludes zero and the test (where there is one) agrees."""
    if p is not None and not p < 0.05:
        return "no clear change"
    if high < 0:
        return "better"
    if low > 0:
        return "worse"
    return "no clear change"
