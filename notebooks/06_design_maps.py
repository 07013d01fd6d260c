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
# # 06 — Design maps and Monte Carlo
#
# How does the design change with the task? Minimum time against the target angle and the torque
# limit, nominal and robust to stiffness, and the price of robustness — each cell a certified
# minimum-time design, computed on a Dask cluster (a local one here; `twomass sweep --scheduler
# ADDRESS` or `sweep(..., scheduler=ADDRESS)` runs the same on yours). Then, before any rig time is
# booked, the predicted distribution of final errors over many plants drawn from the friction scatter,
# against the 25-run rig experiment of notebook 04.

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

ws = Workspace(DATA, FIGURES, name="06_design_maps")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# ## Minimum time over (theta_f, Umax), nominal and robust
# One Dask local cluster (a worker process per core) serves every sweep of this notebook.

# %%
from twomass.scale.sweep import dask_client, monte_carlo, sweep

axes = {
    # around the move: Table I's 0.5 .. 2 rad and 3 .. 4.5 mN·m, scaled to this plant's theta_f and Umax
    "theta_f": [THETA_F * f for f in ([0.5, 1.0, 2.0] if QUICK else [0.5, 0.75, 1.0, 1.5, 2.0])],
    "umax": [UMAX * f for f in ([3.0 / 3.8, 1.0] if QUICK else [3.0 / 3.8, 3.4 / 3.8, 1.0, 4.5 / 3.8])],
    "robust": ["", "k"],
}
with dask_client() as client:
    address = client.scheduler.address
    maps = sweep(axes, params=plant, base={"T": STEP}, out=DATA / "sweeps" / "tf_map", scheduler=address, progress=WIDGETS)
    d_nom = min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), T=STEP)
    d_rob = min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX, robust=("k",)), T=STEP)
    mc = monte_carlo({"nominal": (d_nom.u, d_nom.T), "robust": (d_rob.u, d_rob.T)}, plant,
                     {"fc": 0.10, "fs": 0.10}, theta_f=THETA_F, plants=200 if QUICK else 2000, seed=SEED, scheduler=address)
frame = maps.frame
print(f"{len(frame)} cells, {int(frame.feasible.sum())} with a design, "
      f"{frame.lp_solves.mean():.2f} LP solves per cell, {int((frame.stops > 0).sum())} with a stop before tf")

# %%
from twomass.scale.sweep import SweepResult

from twomass.analysis.plots import plot_sweep

fig, axs = matplotlib.pyplot.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
shared = {"vmin": frame.tf.min(), "vmax": frame.tf.max()}  # one colour range for the two tf maps
for ax, kind in zip(axs[:2], ["", "k"], strict=True):
    part = SweepResult(frame[frame.robust == kind], {"umax": axes["umax"], "theta_f": axes["theta_f"]})
    plot_sweep(part, "tf", x="umax", y="theta_f", ax=ax, **shared)
    ax.set_title(f"tf (s), {'robust to k' if kind else 'nominal'}, T = {STEP * 1e3:g} ms")
nominal = frame[frame.robust == ""].set_index(["theta_f", "umax"])["tf"]
robust = frame[frame.robust == "k"].set_index(["theta_f", "umax"])["tf"]
cost = (robust / nominal - 1.0).rename("robustness cost").reset_index()
SweepResult(cost, {"umax": axes["umax"], "theta_f": axes["theta_f"]}).plot("robustness cost", x="umax", y="theta_f", ax=axs[2])
axs[2].set_title("price of robustness: tf robust / tf nominal - 1")
save(fig, "06_design_maps")
print(cost.pivot(index="theta_f", columns="umax", values="robustness cost").round(3))

# %% [markdown]
# ## Predicted final errors over the friction scatter, against the rig
# The same designs simulated exactly on plants whose Coulomb and static friction scatter by 10 %
# (the virtual rig's spread), against the runs of notebook 04 on the virtual rig (which also has a
# 5 % warped disk and encoder quantisation).

# %%
from IPython.display import display

from twomass.storage.runs import load
from twomass.analysis.stats import per_run

summary = mc.summary()
counts = [c for c in summary.columns if c in ("plants", "runs_with_stops")]
summary[counts] = summary[counts].astype(int)
display(summary.T.style.format(lambda v: v if isinstance(v, str) else f"{v:.4g}"))
from twomass.analysis.plots import plot_predicted_measured

measured = {name: [r["error1_pct"] for r in per_run(load(DATA / "runs" / name).only_complete())]
            if (DATA / "runs" / name).exists() else None for name in ("nominal", "robust")}
save(plot_predicted_measured(mc, measured).figure, "06_monte_carlo")

# %% [markdown]
# ## Result

# %%
s = mc.summary()
ws.result(f"Over {len(frame)} design cells the minimum time runs from {fmt(frame.tf.min(), 's', 3)} to "
          f"{fmt(frame.tf.max(), 's', 3)}, robustness to k adding {100 * cost['robustness cost'].min():.2g} to "
          f"{100 * cost['robustness cost'].max():.2g} %; on {int(s.plants.iloc[0])} plants with friction scattered by "
          f"10 %, 90 % of the final errors of θ₁ lie in {s.error1_pct_p5['nominal']:+.2g} … "
          f"{s.error1_pct_p95['nominal']:+.2g} % of θf nominal and {s.error1_pct_p5['robust']:+.2g} … "
          f"{s.error1_pct_p95['robust']:+.2g} % robust.")

# %%
# checks
assert frame.feasible.all()
if move.table1:
    assert (frame.stops == 0).all()
assert (robust >= nominal).all()  # robustness never shortens the move
for kind in ("", "k"):  # a longer move takes longer
    tf = frame[(frame.robust == kind) & (frame.umax == UMAX)].sort_values("theta_f").tf.to_numpy()
    assert np.all(np.diff(tf) > 0), tf
s = mc.summary()
assert (s.plants == (200 if QUICK else 2000)).all() and (s.error1_pct_p5 < 0).all() and (s.error1_pct_p95 > 0).all()
print("checks passed")
