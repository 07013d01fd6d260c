# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 — Analysis (paper §III-B)
#
# Extreme runs, box-and-whisker evolution, spring torque, steady-state errors and the comparison table, from the run sets of notebook 04.

# %% tags=["parameters"]
# Parameters (papermill style: the test suite and the main job override them)
PLANT = None         # plant file (TOML with a [design] table); None: the paper's Table I
PORT = None          # serial port of a real rig; None: the virtual rig on a pseudo-terminal
RUNS = 25            # runs per design
STEP = None          # hardware period, s (None: the plant file\'s)
SEED = 1             # seed of the virtual rig
QUICK = False        # small and fast, for CI
DATA = "../data"     # where run sets and identified parameters go
FIGURES = None       # directory for the figures (None: not saved)
WIDGETS = True       # live widgets and progress bars; batch runs (papermill) use none (nbclient#312)

# %%
import matplotlib
import matplotlib.pyplot
import numpy as np

from twomass import DesignProblem, min_time
from twomass.core.quantity import fmt
from twomass.lab.notebook import Workspace

ws = Workspace(DATA, FIGURES, name="05_analysis")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
print(ws.describe(), move.describe(), sep="\n")

# %%
import pandas as pd

from twomass.storage.runs import load
from twomass.analysis.stats import compare, per_run
from twomass.analysis import plots
nominal, robust = load(DATA / "runs" / "nominal"), load(DATA / "runs" / "robust")
print(nominal, robust)

# %%
from IPython.display import Markdown, display

shown = plots.paper_figures(nominal, robust, save=save)  # checked, shown, and written when FIGURES is set

# %% [markdown]
# ## The comparison table

# %%
table = compare(nominal, robust)
display(Markdown(table.to_markdown()))

# %% [markdown]
# ## Predicted (virtual, pure simulation) against measured spread
# The same profiles in `virtual_experiments` — no serial link, no timing — against the runs above.

# %%
from twomass.plant.experiments import virtual_experiments
pred = {name: per_run(virtual_experiments(plant, rs.profile_u, rs.T, theta_f=rs.theta_f, runs=len(rs.runs), seed=SEED + 100,
                                          out=DATA / "runs" / f"{name}_predicted", progress=WIDGETS))
        for name, rs in (("nominal", nominal), ("robust", robust))}
groups = {"nominal predicted": pred["nominal"], "nominal measured": per_run(nominal),
          "robust predicted": pred["robust"], "robust measured": per_run(robust)}
art = plots.plot_spread(groups)
save(art.figure, "05_spread")

# %% [markdown]
# ## Our numbers against the paper's
# The paper reports steady-state errors of about ±10–20 % (non-robust) and ±10 % (robust), less residual vibration for the robust design and a peak spring torque about 17 % lower. The cell below states what these runs show, computed from the table. On the virtual rig the spread comes from the friction scatter we chose (10 % on fc and fs, a 5 % warped disk), which no design can desensitise (DESIGN.md §3); where our runs do not reproduce a claim of the paper, this is where it shows.

# %% [markdown]
# Each claim is a measurement: the change of the robust design against the nominal one with its 95 %
# interval. Notebook 04 played both designs on one virtual rig with one seed, so run *i* of both met
# the same friction draw: the runs are **paired**. For a median the change is the median of the
# paired differences, with the sign test's interval; for the spread, std(robust) − std(nominal) with a
# BCa bootstrap interval (given from 20 pairs: with fewer it is not calibrated). The verdict is exactly
# "the interval excludes zero"; the `holm` column says whether it holds after Holm's adjustment across
# the five measures. How often these intervals hold the true value is measured in
# `benchmarks/bench_stat_coverage.py`.

# %%
from twomass.analysis import inference
from twomass.analysis.paired import changes
from twomass.core.quantity import fmt_range

paired = changes(nominal, robust)
display(Markdown(paired.to_markdown()))
save(paired.plot().figure, "05_changes")
for r in paired.rows:
    print(f"{r.measure}: robust against nominal {r.relative:+.0f} % of nominal's, {r.verdict}")
from twomass.analysis.budget import error_budget

budgets = {name: error_budget(rs) for name, rs in (("nominal", nominal), ("robust", robust))}
for b in budgets.values():  # None on a real rig: it records no friction draw
    if b is not None:
        print(b)
for name in ("nominal", "robust"):
    print(f"final error of inertia 1, {name}: {fmt_range(*table.value('steady-state error inertia 1: range', name, '% of theta_f'), '% of theta_f', 3)}")
print("paper: about ±10–20 % error nominal, ±10 % robust; robust peak spring torque about 17 % lower")

# %% [markdown]
# ## The friction-band design against both
# Notebook 03's design that keeps inertia 1 sliding for every constant friction within ±10 %, played the
# same number of times in notebook 04. Its promise is no stop in the middle of the move, not a smaller
# spread: the error at the band's edge, `0.1 fc |G_theta1(tf)|`, is the same for every input of a given
# `tf` (notebook 03), so the spread below is set by `tf` and by the friction the runs draw (10 % scatter,
# a 5 % warped disk, some draws beyond ±10 %), and the band design pays a few ms of `tf` for its margin.

# %%
from twomass.analysis.stats import error_spread

band_rs = load(DATA / "runs" / "friction_band")
spread = error_spread({"nominal": nominal, "robust to k": robust, "friction band ±10 %": band_rs})
display(Markdown(spread.round(3).to_markdown(index=False)))
art = plots.plot_spread({"nominal": per_run(nominal), "robust to k": per_run(robust),
                         "friction band ±10 %": per_run(band_rs)})
save(art.figure, "05_spread_friction_band")

# %% [markdown]
# ## A spring 10 % softer than designed for
# Notebook 04 played both profiles on a virtual rig whose true stiffness is 0.9 k (and the same friction
# scatter). The robust design keeps its residual vibration small there; the nominal one does not.

# %%
soft_pair = {}
if (DATA / "runs" / "nominal_k-10").exists():  # virtual rigs only (notebook 04)
    soft_pair = {name: load(DATA / "runs" / f"{name}_k-10") for name in ("nominal", "robust")}
    soft_table = compare(soft_pair["nominal"], soft_pair["robust"])
    display(Markdown(soft_table.to_markdown()))
    soft_changes = changes(soft_pair["nominal"], soft_pair["robust"])
    display(Markdown(soft_changes.to_markdown()))
    residual = {name: float(np.median([r["theta2_p2p"] for r in per_run(rs)])) for name, rs in soft_pair.items()}
    print("median residual theta2 peak-to-peak with k -10 %: "
          + ", ".join(f"{name} {v:.4g} rad" for name, v in residual.items()))
    art = plots.plot_spread({f"{name}, k -10 %": per_run(rs) for name, rs in soft_pair.items()},
                            key="theta2_p2p")
    save(art.figure, "05_spread_k_offset")

# %% [markdown]
# ## What the paper's claim needs, and what holds without it
# The paper reports final errors of about −10 … +20 % for the nominal design and about ±10 % for the
# robust one. On the default virtual rig (the model's spring, 10 % friction scatter) the robust design
# does not narrow the range: friction decides it. Notebook 04 also played both designs on the **paper's
# rig** (`Variation.paper()`: the spring 10 % softer, 5 % friction scatter), the deviation a small search
# (`scripts/search_paper_rig.py`) found closest to the paper's ranges. Each pair is paired run by run.

# %%
from twomass.plant.experiments import Variation

settings = {"default rig": ("nominal", "robust")}
if (DATA / "runs" / "nominal_paper").exists():  # virtual rigs only (notebook 04)
    settings["paper's rig"] = ("nominal_paper", "robust_paper")
pv = Variation.paper()
print(f"paper's rig: the true spring {100 * pv.k_offset:+g} % against the model, fc and fs scatter "
      f"{100 * pv.fc_spread:g} %, warped disk {100 * pv.warp:g} %")
spreads = {}
for label, (a_name, b_name) in settings.items():
    a, b = load(DATA / "runs" / a_name), load(DATA / "runs" / b_name)
    ch = changes(a, b)
    spreads[label] = next(r for r in ch.rows if r.measure.startswith("final error of inertia 1: spread"))
    for name, rs in (("nominal", a), ("robust", b)):
        e = [m["error1_pct"] for m in per_run(rs)]
        print(f"{label}, {name}: final error {fmt_range(min(e), max(e), '% of theta_f', 3)} over {len(e)} runs")
    r = spreads[label]
    print(f"{label}: spread (std) {fmt(r.a, '%', 3)} → {fmt(r.b, '%', 3)}, std(robust) − std(nominal) "
          f"{r.text()}, {r.verdict}")
    budget = error_budget(b)
    if budget is not None:
        print(f"  {budget}")
print("paper: nominal about -10 … +20 %, robust about ±10 % of theta_f")
if len(settings) > 1:
    groups = {f"{name}, {label}": per_run(load(DATA / "runs" / n))
              for label, names in settings.items() for name, n in zip(("nominal", "robust"), names, strict=True)}
    save(plots.plot_spread(groups, title="final error of inertia 1: the default rig and the paper's").figure,
         "05_spread_paper_rig")

# %% [markdown]
# ## Result

# %%
by = {r.measure: r for r in paired.rows}
e1, vib = by["|final error| of inertia 1 (median)"], by["residual vibration, theta2 p-p (median)"]
ws.result(f"Robust against nominal on {paired.n_pairs or len(robust.runs)} {'paired' if paired.paired else 'unpaired'} "
          f"runs (change, 95 % interval): the median |final error| of θ₁ {e1.text()}, {e1.verdict}; the residual "
          f"vibration of θ₂ {vib.text()}, {vib.verdict}.")

# %%
# checks
for name, rs in (("nominal", nominal), ("robust", robust)):
    low, high = table.value("steady-state error inertia 1: range", name, "% of theta_f")
    ws.keep(f"{name}: final error of inertia 1, {len(rs.runs)} runs", f"{low:+.3g} … {high:+.3g}", "% of theta_f")
for r in paired.rows:
    ws.keep(f"nominal: {r.measure}", r.a, r.unit)
    ws.keep(f"robust: {r.measure}", r.b, r.unit)
    ws.keep(f"robust against nominal: {r.measure} ({'paired' if paired.paired else 'unpaired'}), "
            f"{inference.ESTIMANDS[r.estimand]}",
            f"{r.text()}, {r.verdict}" + ("" if r.holm == "–" else f", {r.holm} after Holm"))
if soft_pair and move.table1:
    assert residual["robust"] < 0.5 * residual["nominal"], residual  # what the robust design buys
assert len(band_rs.runs) == len(nominal.runs) and spread["range"].notna().all()
assert band_rs.tf >= nominal.tf  # the margin is paid in time, never free
df = table.to_frame()
after = df[df.quantity == "mean spring torque magnitude after tf"].iloc[0]
print(f"{after.quantity}: nominal {fmt(after.nominal, after.unit)}, robust {fmt(after.robust, after.unit)}")
assert paired.paired and paired.n_pairs == len(nominal.runs)  # one rig session, one seed: common draws
assert len(nominal.runs) == len(robust.runs) > 0
assert np.isfinite(df[df.quantity.str.startswith("peak")].iloc[0].nominal)
print("checks passed")
