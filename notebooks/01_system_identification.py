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
# # 01 — System identification
#
# The paper's Table I came from system identification of the rig. Here the same experiments run through the rig interface — a torque ramp to break-away (fs), constant-torque steps and coasting (J1 + J2, fc, and the two spring frequencies), then a least-squares fit of all five parameters to every recorded trajectory. On the virtual rig the answer is known (Table I), so the notebook checks it.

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

ws = Workspace(DATA, FIGURES, name="01_system_identification")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# On the virtual rig identification runs in lockstep — each sample one period of rig time, whatever the host is doing — and with the same friction every run: with run-to-run scatter there is no single true friction to recover.

# %%
from twomass.rig import open_rig
from twomass.plant.experiments import Variation

# PORT None: a virtual rig in lockstep on a pseudo-terminal (the same data on any machine, under
# any load); a port: the real rig, with data/rig.toml if present. The code below is the same.
session = open_rig(PORT, plant, seed=SEED, variation=Variation.none(), config_file=DATA / "rig.toml")
rig, cfg, virtual = session.rig, session.config, session.virtual
print(session.describe())

# %% [markdown]
# ## The experiments
# Each starts from rest after homing; the motor is at zero torque and disabled at the end of each, whatever happens.

# %%
from twomass.identification.identify import fit, initial_estimates
from twomass.rig.procedures import ramp_breakaway, torque_steps

fs0, ramp = ramp_breakaway(rig, cfg, T=STEP)
steps = torque_steps(rig, cfg, T=STEP)
print(f"break-away seen at {fs0 * 1e3:.3f} mN·m")
from twomass.analysis.plots import plot_experiments

save(plot_experiments([ramp, *steps]).figure, "01_experiments")

# %% [markdown]
# ## Linear regression for a start, least squares for the answer

# %%
init = initial_estimates(fs0, steps)
res = fit([ramp, *steps], init, cfg.counts_per_rev)
print("initial estimates (regression on the equations of motion):")
print({k: f"{v:.3g}" for k, v in init.items()})
print(res.table())
print(f"rms residual {res.rms_counts:.2f} encoder counts; reading lags {res.lags[0]*1e3:.2f} and {res.lags[1]*1e3:.2f} ms")
_ = res.to_toml(DATA / "identified.toml")
print(f"identified plant: {res.params}; written to {ws.shown(DATA / 'identified.toml')}")

# %% [markdown]
# The confidence intervals come from the Jacobian and the residual noise; they do not cover model error (timing of the serial link, quantisation), so the true error can be larger than the interval — compare with Table I below.

# %%
rel = {k: getattr(res.params, k) / getattr(plant, k) - 1 for k in ("J1", "J2", "k", "fc", "fs")}
print("relative error against Table I:", {k: f"{100 * v:+.2f} %" for k, v in rel.items()})

# %% [markdown]
# ## Result

# %%
worst = max(abs(v) for v in rel.values())
ws.result(f"The fit to {1 + len(steps)} experiments gives J1 {fmt(res.params.J1, 'N·m·s²', 3)}, "
          f"J2 {fmt(res.params.J2, 'N·m·s²', 3)}, k {fmt(res.params.k, 'N·m/rad', 3)}, fc {fmt(res.params.fc, 'N·m', 3)} "
          f"and fs {fmt(res.params.fs, 'N·m', 3)}, with an rms residual of {res.rms_counts:.2g} encoder counts; "
          f"every parameter is within {100 * worst:.2g} % of the plant file's value.")

# %%
# checks
if virtual is not None:
    assert all(abs(rel[k]) < 0.01 for k in ("J1", "J2", "k")), rel
    assert all(abs(rel[k]) < 0.05 for k in ("fc", "fs")), rel
session.close()
print("checks passed")
