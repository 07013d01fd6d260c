"""Statistics of run sets: the analyses of the paper's §III (../shared/DESIGN.md §4).

* per time point over the runs: box-and-whisker numbers as the paper defines
  them — quartiles from all data, whiskers at the extremes of the
  non-outliers, outliers (beyond 1.5 IQR from the box) kept as points — and
  the mean trajectory;
* the runs with the largest and smallest steady-state error;
* max and mean ``|k (theta1 - theta2)|`` across runs against time;
* a nominal-against-robust comparison table.

Runs of unequal length or sample times are put on one time base by linear
interpolation; past a run's end it contributes nothing (NaN), and the number
of runs behind each time point is kept — nothing is truncated silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twomass.core.profiles import structure
from twomass.core.quantity import display_unit
from twomass.storage.runs import RunSet, measure

__all__ = [
    "Box",
    "box",
    "BoxEvolution",
    "align",
    "box_over_time",
    "extremes",
    "SpringTorqueEnvelope",
    "spring_torque_envelope",
    "per_run",
    "Comparison",
    "compare",
    "error_spread",
]


@dataclass(frozen=True)
class Box:
    """Box-and-whisker numbers of one sample (the paper's definition).

    Attributes
    ----------
    q1, median, q3 : float
        Quartiles from all data (linear interpolation, numpy's default).
    low, high : float
        Whiskers: the smallest and largest values within 1.5 IQR of the box.
    minimum, maximum : float
        Extremes of all data, outliers included.
    outliers : ndarray
        Values beyond the whiskers.
    mean : float
    n : int
        Number of values.
    """

    q1: float
    median: float
    q3: float
    low: float
    high: float
    minimum: float
    maximum: float
    outliers: np.ndarray
    mean: float
    n: int


def box(values, whisker: float = 1.5) -> Box:
    """Box-and-whisker numbers of ``values`` (NaNs ignored)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = math.nan
        return Box(nan, nan, nan, nan, nan, nan, nan, np.zeros(0), nan, 0)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    iqr = q3 - q1
    lo_fence, hi_fence = q1 - whisker * iqr, q3 + whisker * iqr
    inside = v[(v >= lo_fence) & (v <= hi_fence)]
    return Box(
        float(q1),
        float(med),
        float(q3),
        float(inside.min()),
        float(inside.max()),
        float(v.min()),
        float(v.max()),
        np.sort(v[(v < lo_fence) | (v > hi_fence)]),
        float(v.mean()),
        int(v.size),
    )


def align(runset: RunSet, column: str, dt: float | None = None, t_end: float | None = None):
    """Runs of a set on one time base.

    Returns
    -------
    t : ndarray
        Common times, s (step ``dt``, default the profile step).
    values : ndarray, shape (runs, len(t))
        Linear interpolation of each run; NaN outside a run's own span.
    """
    dt = dt or runset.T
    runs = runset.runs
    if not runs:
        raise ValueError(f"run set {runset.name!r} has no runs")
    end = t_end if t_end is not None else max(r.t[-1] for r in runs if len(r.data))
    t = np.arange(0.0, end + dt * 1e-6, dt)
    out = np.full((len(runs), t.size), np.nan)
    for i, r in enumerate(runs):
        if len(r.data) < 2:
            continue
        rt, rv = r.t, r.data[column].to_numpy(dtype=float)
        # a run covers its own span, give or take half a step (logged times jitter a little)
        inside = (t >= rt[0] - dt / 2) & (t <= rt[-1] + dt / 2)
        out[i, inside] = np.interp(t[inside], rt, rv)
    return t, out


@dataclass(frozen=True)
class BoxEvolution:
    """Box-and-whisker statistics of one signal at every time point.

    Attributes (arrays over ``t``): q1, median, q3, low, high, minimum, maximum, mean, n;
    ``outliers`` is a list of (t, value) pairs.
    """

    t: np.ndarray
    q1: np.ndarray
    median: np.ndarray
    q3: np.ndarray
    low: np.ndarray
    high: np.ndarray
    minimum: np.ndarray
    maximum: np.ndarray
    mean: np.ndarray
    n: np.ndarray
    outliers: list
    signal: str

    def plot(self, ax=None, **kw):
        from twomass.analysis.plots import plot_box_evolution

        return plot_box_evolution(self, ax=ax, **kw)


def box_over_time(runset: RunSet, signal: str = "theta1", dt: float | None = None) -> BoxEvolution:
    """Box-and-whisker of ``signal`` (a run column) at each time of the common base."""
    t, vals = align(runset, signal, dt)
    return box_evolution(t, vals, signal)


def box_evolution(t, vals, signal: str) -> BoxEvolution:
    """Box-and-whisker at each time ``t`` (s) of ``vals`` (shape (runs, len(t)); NaN: no value)."""
    t, vals = np.asarray(t, dtype=float), np.asarray(vals, dtype=float)
    boxes = [box(vals[:, j]) for j in range(t.size)]
    get = {
        f: np.array([getattr(b, f) for b in boxes])
        for f in ("q1", "median", "q3", "low", "high", "minimum", "maximum", "mean", "n")
    }
    outliers = [(t[j], float(o)) for j, b in enumerate(boxes) for o in b.outliers]
    return BoxEvolution(t, outliers=outliers, signal=signal, **get)


def held(runset: RunSet) -> float:
    """How long a feedback law held the target after the profile, s (0: an open-loop set)."""
    law = runset.meta.get("feedback")
    return float(law.get("settle", 0.0)) if isinstance(law, dict) else 0.0


def feedback_summary(runset: RunSet) -> dict | None:
    """What a feedback law did in a set played with one (None: an open-loop set).

    Returns ``hold_s`` (the law's hold after the profile, s), the correction's share of the torque
    per run (``sum |u - u*| / sum |u|``, fraction: ``share_median``, ``share_max``), and how long
    after the profile the correction stayed above 1 % of the law's range (``active_s_median``,
    ``active_s_max``, s: the part of the hold the law worked in)."""
    law = runset.meta.get("feedback")
    if not isinstance(law, dict):
        return None
    T, tf, umax = runset.T, runset.tf, float(law["umax"])
    shares, active = [], []
    for r in runset.runs:
        u = np.asarray(r.data["u"], dtype=float)
        u_star = np.zeros(u.size)
        n = min(u.size, runset.profile_u.size)
        u_star[:n] = runset.profile_u[:n]
        corr = np.abs(u - u_star)
        shares.append(float(corr.sum() / np.abs(u).sum()) if np.abs(u).sum() else 0.0)
        after = np.nonzero((r.t >= tf) & (corr > 0.01 * umax))[0]
        active.append(float(r.t[after[-1]] + T - tf) if after.size else 0.0)
    return {
        "hold_s": held(runset),
        "share_median": float(np.median(shares)),
        "share_max": float(np.max(shares)),
        "active_s_median": float(np.median(active)),
        "active_s_max": float(np.max(active)),
    }


def per_run(runset: RunSet, theta_f: float | None = None) -> list[dict]:
    """The per-run summary: :func:`twomass.storage.runs.measure` of every run with two samples or more.

    The residual vibration is read after the profile's end, or for a set played with a feedback
    law (its metadata's ``feedback``) after the law's hold, once the law is off.

    Errors in rad and % of theta_f, residual vibration (rad, N·m), reversal; virtual runs
    also carry ``reversed_true`` (below one encoder count).
    """
    theta_f = theta_f if theta_f is not None else runset.theta_f  # recorded with the set, or refused
    k = float(runset.meta["params"]["k"])
    tf = runset.tf + held(runset)  # with a feedback law, the residual is read once it is off
    cpr = runset.counts_per_rev or 0  # unknown: reversals judged without an encoder count
    out = []
    for r in runset.runs:
        if len(r.data) < 2:
            continue
        row = {"index": r.index, "complete": r.complete, **measure(r, theta_f, tf, k, cpr)}
        if "reversed_true" in r.meta:  # virtual runs know the truth below one encoder count
            row["reversed_true"] = bool(r.meta["reversed_true"])
        out.append(row)
    return out


def extremes(runset: RunSet, theta_f: float | None = None) -> dict:
    """Runs with the largest, the smallest and the least absolute steady-state error of inertia 1.

    Returns ``{"largest": index, "smallest": index, "best": index}`` (signed errors:
    largest overshoot, largest undershoot, closest to the target).
    """
    rows = per_run(runset, theta_f)
    if not rows:
        raise ValueError(f"run set {runset.name!r} has no usable runs")
    e = {r["index"]: r["error1"] for r in rows}
    return {
        "largest": max(e, key=e.get),
        "smallest": min(e, key=e.get),
        "best": min(e, key=lambda i: abs(e[i])),
    }


@dataclass(frozen=True)
class SpringTorqueEnvelope:
    """Max and mean ``|k (theta1 - theta2)|`` across runs against time (N·m)."""

    t: np.ndarray
    maximum: np.ndarray
    mean: np.ndarray
    tf: float

    def plot(self, ax=None, **kw):
        from twomass.analysis.plots import plot_spring_torque

        return plot_spring_torque(self, ax=ax, **kw)


def spring_torque_envelope(runset: RunSet, dt: float | None = None) -> SpringTorqueEnvelope:
    """Max and mean spring torque magnitude across the runs, N·m, on a common time base (s)."""
    k = float(runset.meta["params"]["k"])
    t, th1 = align(runset, "theta1", dt)
    _, th2 = align(runset, "theta2", dt)
    s = np.abs(k * (th1 - th2))
    with np.errstate(all="ignore"):
        return SpringTorqueEnvelope(t, np.nanmax(s, axis=0), np.nanmean(s, axis=0), runset.tf)


@dataclass
class Comparison:
    """Nominal against robust: the paper's comparison, as a table."""

    rows: list  # (quantity, unit, nominal, robust, change %); a range is a (low, high) pair
    #: the two sets' names, the table's column heads (the JSON keys stay "nominal" and "robust")
    names: tuple = ("nominal", "robust")

    def to_frame(self):
        """The rows as a frame, SI numbers (a range as a ``(low, high)`` pair); :meth:`to_markdown`
        is the table as a reader sees it."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=["quantity", "unit", "nominal", "robust", "change %"])

    def to_json(self) -> list[dict]:
        """The rows as dicts, numbers as numbers (a range as ``[low, high]``); a change that is
        not defined (from zero, 0/0) is None (JSON null)."""
        out = []
        for q, unit, a, b, c in self.rows:
            undefined = c is None or (isinstance(c, float) and not math.isfinite(c))
            out.append(
                {
                    "quantity": q,
                    "unit": unit,
                    "nominal": list(a) if isinstance(a, tuple) else a,
                    "robust": list(b) if isinstance(b, tuple) else b,
                    "change_pct": None if undefined else c,
                }
            )
        return out

    def value(self, quantity: str, column: str, unit: str | None = None):
        """The number (or ``(low, high)``) of one row, SI units: ``value("designed tf", "robust")``."""
        for q, u, a, b, _ in self.rows:
            if q == quantity and (unit is None or u == unit):
                return a if column == "nominal" else b
        raise KeyError(f"no row {quantity!r}" + (f" in {unit}" if unit else ""))

    def to_markdown(self) -> str:
        lines = [f"| quantity | unit | {self.names[0]} | {self.names[1]} | change |", "|---|---|---|---|---|"]
        for q, unit, a, b, c in self.rows:
            fc = "" if c is None or (isinstance(c, float) and not math.isfinite(c)) else f"{c:+.0f} %"
            shown = display_unit(unit)[0]
            lines.append(f"| {q} | {shown} | {_value_text(a, unit)} | {_value_text(b, unit)} | {fc} |")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_markdown()


def _value_text(v, unit: str) -> str:
    """A table cell: a number or a range in the unit shown, 4 significant digits."""
    from twomass.core.quantity import number

    factor = display_unit(unit)[1]
    if isinstance(v, tuple):
        return f"{number(v[0] * factor, 3, True)} … {number(v[1] * factor, 3, True)}"
    return number(v * factor)


def _pct(a, b):
    return 100.0 * (b - a) / abs(a) if a else math.nan


def compare(nominal: RunSet, robust: RunSet, theta_f: float | None = None) -> Comparison:
    """Steady-state error ranges, residual vibration, peak and mean spring torque, pulses.

    ``theta_f`` (rad) defaults to the sets' own; two sets of different
    target angles are refused (``ValueError`` naming both) unless it is given.
    """
    if theta_f is None and nominal.theta_f != robust.theta_f:
        raise ValueError(
            f"run sets {nominal.path} and {robust.path} were designed for different moves "
            f"(theta_f {nominal.theta_f:g} vs {robust.theta_f:g} rad)"
        )
    rows = []
    meas = {name: per_run(rs, theta_f) for name, rs in (("n", nominal), ("r", robust))}

    def rng(name, key):
        v = [m[key] for m in meas[name]]
        return min(v), max(v)

    for key, label in (
        ("error1", "steady-state error inertia 1"),
        ("error2", "steady-state error inertia 2"),
    ):
        for unit, k2 in (("rad", key), ("% of theta_f", key + "_pct")):
            (a0, a1), (b0, b1) = rng("n", k2), rng("r", k2)
            rows.append(
                (
                    f"{label}: range",
                    unit,
                    (a0, a1),
                    (b0, b1),
                    _pct(a1 - a0, b1 - b0),
                )
            )
    for key, label, unit in (
        ("theta2_p2p", "residual vibration, theta2 peak-to-peak (median)", "rad"),
        ("spring_p2p", "residual spring torque peak-to-peak (median)", "N·m"),
    ):
        a = float(np.median([m[key] for m in meas["n"]]))
        b = float(np.median([m[key] for m in meas["r"]]))
        rows.append((label, unit, a, b, _pct(a, b)))
    sn, sr = spring_torque_envelope(nominal), spring_torque_envelope(robust)
    a, b = float(np.nanmax(sn.maximum)), float(np.nanmax(sr.maximum))
    rows.append(("peak spring torque magnitude, all runs", "N·m", a, b, _pct(a, b)))
    a = float(np.nanmean(sn.mean[sn.t <= sn.tf]))
    b = float(np.nanmean(sr.mean[sr.t <= sr.tf]))
    rows.append(("mean spring torque magnitude during the maneuver", "N·m", a, b, _pct(a, b)))
    a = float(np.nanmean(sn.mean[sn.t > sn.tf])) if np.any(sn.t > sn.tf) else math.nan
    b = float(np.nanmean(sr.mean[sr.t > sr.tf])) if np.any(sr.t > sr.tf) else math.nan
    rows.append(("mean spring torque magnitude after tf", "N·m", a, b, _pct(a, b)))
    rows.append(
        (
            "inertia 1 reversed (runs)",
            "runs",
            float(sum(m["reversed"] for m in meas["n"])),
            float(sum(m["reversed"] for m in meas["r"])),
            None,
        )
    )
    rows.append(
        (
            "saturated pulses in the profile",
            "count",
            float(structure(nominal.profile_u, 1.0).pulses),
            float(structure(robust.profile_u, 1.0).pulses),
            None,
        )
    )
    rows.append(("designed tf", "s", nominal.tf, robust.tf, _pct(nominal.tf, robust.tf)))
    return Comparison(rows, (nominal.name, robust.name))


def error_spread(runsets: dict, theta_f: float | None = None):
    """Steady-state error of inertia 1 per design, % of theta_f: one row per run set.

    Columns: ``design``, ``tf`` (s, designed), ``runs``, ``min``, ``max``,
    ``range``, ``iqr`` (interquartile range), ``std`` (all % of theta_f).
    """
    import pandas as pd

    rows = []
    for name, rs in runsets.items():
        e = np.array([m["error1_pct"] for m in per_run(rs, theta_f)])
        q1, q3 = np.percentile(e, [25, 75])
        rows.append(
            {
                "design": name,
                "tf": rs.tf,
                "runs": e.size,
                "min": e.min(),
                "max": e.max(),
                "range": np.ptp(e),
                "iqr": q3 - q1,
                "std": e.std(ddof=1) if e.size > 1 else math.nan,
            }
        )
    return pd.DataFrame(rows)
