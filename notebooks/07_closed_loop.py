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
# # 07 — Close the loop: learn the plant from the runs, design for what was learned
#
# The paper stops at 25 runs of one design for one model. Here the workbench goes on: it learns
# *which* plant the rig is, and how much it varies from run to run, from the runs it recorded
# (`twomass.identification.runfit`: output-error fit of each run's sliding and stuck stretches, per run and pooled;
# `fs` from break-away ramps), designs for that (`design --for-spread`) and runs again
# (`twomass.identification.loop.run_loop`, the same steps as `twomass loop`).
#
# On the virtual rig (`PORT = None`) the true plant is **hidden** from the loop and differs from
# the plant file's (Table I by default): k −15 %, J2 +10 %, fc and fs +20 %, friction scatter 10 %
# from run to run and a warped disk (5 %). The loop starts from the plant file's plant. On a real rig (`PORT` set) the truth is unknown and
# the comparison with it below is skipped.

# %% tags=["parameters"]
# Parameters (papermill style: the test suite and the main job override them)
PLANT = None         # plant file (TOML with a [design] table); None: the paper's Table I
PORT = None  # serial port of a real rig; None: the virtual rig on a pseudo-terminal
RUNS = 25  # runs per design and per ramp set
ROUNDS = 2  # design, learn, redesign
STEP = None  # hardware period, s (None: the plant file's)
SEED = 7  # seed of the virtual rig
QUICK = False  # small and fast, for CI
DATA = "../data"  # where run sets and identified parameters go
FIGURES = None  # directory for the figures (None: not saved)
WIDGETS = True  # unused here (no widgets); kept so the series takes the same parameters

# %%
import dataclasses

import matplotlib
import matplotlib.pyplot

from twomass.core.quantity import fmt
from twomass.plant.experiments import Variation
from twomass.lab.notebook import Workspace
from twomass.rig import open_rig

ws = Workspace(DATA, FIGURES, name="07_closed_loop")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
runs = 5 if QUICK else RUNS
hidden = dataclasses.replace(
    plant, k=0.85 * plant.k, J2=1.10 * plant.J2, fc=1.2 * plant.fc, fs=1.2 * plant.fs
)
session = open_rig(
    PORT,
    hidden,
    seed=SEED,
    variation=Variation(fc_spread=0.10, fs_spread=0.10, warp=0.05),
    config_file=DATA / "rig.toml",
    umax=UMAX,
)
truth = hidden if session.virtual is not None else None  # only the virtual rig knows it
print(ws.describe(), session.describe(), move.describe(), "the loop starts from this plant", sep="\n")

# %% [markdown]
# ## The loop
# Round 1 designs for Table I (nominal minimum time at the rig's period) and plays it `RUNS` times,
# then `RUNS` slow break-away ramps (for the static friction: a minimum-time maneuver breaks away at
# its first sample, which brackets `fs` by nothing). The plant is learned from every set so far and
# round 2 designs for it and for its spread, with the spring torque capped at what round 1's design
# puts on the learned plant (so the redesign loads the shaft no more).

# %%
import time

from twomass.identification.loop import run_loop

t0 = time.perf_counter()
out = ws.fresh(DATA / "loop")  # a new folder: runs are never overwritten
loop = run_loop(
    session,
    plant,
    theta_f=THETA_F,
    umax=UMAX,
    T=STEP,
    out=out,
    rounds=ROUNDS,
    repeat=runs,
    pause=0.5,
    plant_source=move.source,
    progress=print,
)
session_seconds = time.perf_counter() - t0
session.close()
print(f"{ROUNDS} rounds in {session_seconds:.0f} s; everything is in {ws.shown(out)}")

# %% [markdown]
# ## The rounds compared

# %%
print(loop.table())

# %% [markdown]
# ### What each step of the redesign buys
# Round 2's design is three steps at once: the identified plant, a friction band sized from the
# runs' friction scatter, and a spring torque cap. The loop also played (a) the nominal design for the
# identified plant and (b) the same with the band, on round 1's draws like the kept design (c), so each
# step is measured against round 1 pair by pair. The cap column says how far the runs' peak spring
# torque lies from the cap the kept design holds on the learned model.

# %%
from IPython.display import Markdown, display

display(Markdown(loop.ablation_table()))

# %% [markdown]
# The rounds ran on one virtual rig with one seed, and run *i* of every set draws run *i*'s friction:
# round 2's runs met the same friction as round 1's, so the change is measured pair by pair, with
# its 95 % interval. (On a real rig the runs cannot be paired; the same table then compares them as
# independent samples and says so.)

# %%
from IPython.display import Markdown, display

from twomass.analysis.paired import changes
from twomass.storage.runs import load

# the spring torques of both rounds with one stiffness: the last learned one (as the rounds' table)
rounds_changes = changes(load(loop.rounds[0].maneuver).only_complete(), load(loop.rounds[-1].maneuver).only_complete(),
                         k=loop.rounds[-1].learned.params.k)
display(Markdown(rounds_changes.to_markdown()))
save(rounds_changes.plot().figure, "loop_changes")
cap = loop.rounds[-1].spring_torque_max
if cap is not None:  # the cap holds on the learned model at the samples; the runs are the true plant
    # the runs' peak with the stiffness the cap was set on (the plant this round designed for),
    # as the ablation table's last column
    peak = 1e-3 * next(a for a in loop.rounds[-1].ablation if a["step"] == "(c)")["peak_spring_torque_mNm"]
    print(f"round {loop.rounds[-1].index}'s spring torque cap {fmt(cap, 'N·m')} (learned model, at the samples); "
          f"its runs peaked at {fmt(peak, 'N·m')}, {100 * (peak / cap - 1):+.1f} % against the cap")

# %%
fig = loop.plot(truth=truth).figure
save(fig, "loop_rounds")
matplotlib.pyplot.show()

# %% [markdown]
# ## What was learned, against the hidden truth
# Round 1's identification (from round 1's maneuver and ramp runs only) and the last round's (all
# sets). The intervals are the larger of the fit's and the runs' spread; the virtual rig's truth
# is the centre of its friction scatter.

# %%
first = loop.rounds[0].learned
print(first.table())
rp = first.replay_summary()  # every kept run simulated exactly on the learned plant, its own friction
print(
    f"replayed: median rms {rp['median_rms_counts']:.3g} counts, worst {rp['max_rms_counts']:.3g} "
    f"({rp['worst_run']}) of {rp['runs']} runs"
)
if truth is not None:
    for k in ("J1", "J2", "k", "fc", "fs"):
        v, t = getattr(first.params, k), getattr(truth, k)
        print(
            f"{k}: learned {v:.4g}, hidden {t:.4g} ({100 * (v / t - 1):+.2f} %), "
            f"95 % interval covers it: {abs(v - t) <= first.ci95[k]}"
        )

# %% [markdown]
# ## Result

# %%
by = {r.measure: r for r in rounds_changes.rows}
e1, vib = by["|final error| of inertia 1 (median)"], by["residual vibration, theta2 p-p (median)"]
ws.result(f"After {len(loop.rounds)} rounds, the last round against the first on "
          f"{'paired' if rounds_changes.paired else 'unpaired'} runs (change, 95 % interval): the median |final "
          f"error| of θ₁ {e1.text()}, {e1.verdict}; the residual vibration of θ₂ {vib.text()}, {vib.verdict}.")

# %%
# checks
m1, m2 = loop.rounds[0].metrics, loop.rounds[-1].metrics
assert all(r.metrics["runs"] == runs for r in loop.rounds)
if truth is not None:  # one virtual rig, one seed: the rounds met the same draws
    assert rounds_changes.paired, rounds_changes.pairing_note
verdict = {r.measure: r.verdict for r in rounds_changes.rows}
ws.keep("loop: |final error| of inertia 1, last round against round 1", f"{e1.text()}, {e1.verdict}")
ws.keep("loop: residual vibration, last round against round 1", f"{vib.text()}, {vib.verdict}")
if truth is not None and not QUICK and move.table1:
    for k, tol in (("J1", 0.02), ("J2", 0.02), ("k", 0.02), ("fc", 0.05), ("fs", 0.05)):
        assert abs(getattr(first.params, k) / getattr(truth, k) - 1) < tol, k
    assert verdict["|final error| of inertia 1 (median)"] == "better", rounds_changes
    assert verdict["residual vibration, theta2 p-p (median)"] == "better", rounds_changes
    assert m2["runs_stopped"] <= m1["runs_stopped"], (m1, m2)
    # the cap is the learned model's at the samples: the runs peak within 5 % of round 1's
    assert m2["peak_spring_torque"] <= 1.05 * m1["peak_spring_torque"], (m1, m2)
print("checks passed")
