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
# # 08 — Feedback beside the feedforward
#
# The paper's profiles are open loop, and that is where the final error stays: while inertia 1 slides, the error a
# friction deviation causes does not depend on the input, so no open-loop profile narrows it (notebook 03). Here a
# tracking law runs in the host's sample loop beside the profile: at every sample the torque is the profile's plus
# a correction from both encoders against the design's predicted trajectory, computed one sample late, clamped to
# the motor's range, with integral action that breaks static friction near the target; after a hold it is off.
# Every row below meets the same friction draws, so each change is a paired difference with its interval.

# %% tags=["parameters"]
# Parameters (papermill style: the test suite and the main job override them)
PLANT = None         # plant file (TOML with a [design] table); None: the paper's Table I
PORT = None          # serial port of a real rig; None: the virtual rig on a pseudo-terminal
RUNS = 25            # runs per row
STEP = None          # hardware period, s (None: the plant file\'s)
SEED = 1             # seed of the friction draws
QUICK = False        # small and fast, for CI
DATA = "../data"     # where run sets and identified parameters go
FIGURES = None       # directory for the figures (None: not saved)
WIDGETS = True       # live widgets and progress bars; batch runs (papermill) use none (nbclient#312)
PID = "auto"         # the PID row: "auto" (the fastest that keeps the margins), (kp, ki, kd) in SI, or None

# %%
import matplotlib
import matplotlib.pyplot
from IPython.display import Markdown, display

from twomass import Parameters, preset
from twomass.core.quantity import fmt
from twomass.lab.notebook import Workspace

ws = Workspace(DATA, FIGURES, name="08_feedback")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
RUNS = 5 if QUICK else RUNS
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# ## The law
# LQR on the exact ZOH model with the one-sample delay and an integral of θ1's error, a steady-state Kalman observer
# whose measurement noise is the encoders' quantisation; refused unless it is stable at k ±30 % and with one more
# sample of delay, with a gain margin of 2 and a phase margin of 30° (`twomass feedback` prints the same).

# %%
from twomass.design.feedback import check, design_law

law = design_law(plant, STEP, UMAX, source=move.source)
a = check(law)
print("closed-loop poles |z| at most: " + ", ".join(f"{k} {v:.4f}" for k, v in a["spectral_radius"].items()))
print(f"margins: gain x{a['gain_margin']:.3g}, phase {a['phase_margin']:.3g} deg at {a['crossover']:.3g} rad/s, "
      f"delay {fmt(a['delay_margin'], 's')}; stable with {a['delay_samples']} extra samples of delay")

# %% [markdown]
# The loop broken at the plant input, for python-control's tools (`loop_gain`): its Bode plot, the crossover that
# sets the phase margin marked. (`control.stability_margins(G, method="frd")` gives the margins above; its default
# polynomial method finds spurious crossovers on this loop.)

# %%
from twomass.analysis.plots import plot_loop_gain

save(plot_loop_gain(law, a).figure, "08_loop_bode")  # up to 0.8 of Nyquist

# %% [markdown]
# ## Five rows on paired draws
# Open-loop nominal and robust; the law alone (tracking a rigid-body move of the nominal profile's duration, no
# profile); and each profile with the law. At the design stiffness and with the true spring 10 % softer and stiffer.
# Final errors are read once the law is off (inertia 2: its mean over whole periods of its swing), the residual in the
# same window for every row; the move time is the profile and the law's hold.

# %%
from twomass.analysis.feedback import study

here = study(plant, THETA_F, UMAX, STEP, law, runs=RUNS, seed=SEED, plant=move.source)
for e in here.k_errors:
    display(Markdown(f"**{'at the design stiffness' if not e else f'k {100 * e:+g} %'}**\n\n" + here.table(e)))

# %%
display(Markdown(here.changes("open-loop nominal", "nominal + feedback").to_markdown()))
display(Markdown(here.changes("open-loop robust", "robust + feedback").to_markdown()))

# %% [markdown]
# ### A PID in place of the LQR
# A PID on inertia 1 (`twomass feedback --pid auto` or `--pid KP,KI,KD`), its derivative on the observer's velocity
# estimate, held to the same margins. `auto` takes the fastest on a grid around the LQR's own gains that keeps them;
# gains of your own that do not keep them leave the row out, with the reason. Same draws, the robust profile under
# both laws.

# %%
from twomass.design.feedback import pid_law, tune_pid

pid = None
if PID is not None:
    try:
        pid = tune_pid(plant, STEP, UMAX, source=move.source) if PID == "auto" else pid_law(
            plant, STEP, UMAX, *PID, source=move.source)
        b = check(pid)
        print(f"PID kp {fmt(pid.pid[0], 'N·m/rad')}, ki {fmt(pid.pid[1], 'N·m/(rad·s)')}, kd "
              f"{fmt(pid.pid[2], 'N·m·s/rad')}: largest pole |z| {b['spectral_radius']['nominal']:.4f} (LQR "
              f"{a['spectral_radius']['nominal']:.4f}); gain x{b['gain_margin']:.3g}, phase {b['phase_margin']:.3g} deg")
    except ValueError as exc:
        print(f"PID {PID} left out: {exc}")
        pid = None
if pid is not None:
    versus = study(plant, THETA_F, UMAX, STEP, law, runs=RUNS, seed=SEED, plant=move.source, k_errors=(0.0,),
                   rows=("open-loop robust", "robust + feedback"), others={"PID": pid})
    display(Markdown(versus.table(0.0)))
    display(Markdown(versus.changes("robust + PID", "robust + feedback").to_markdown()))

# %% [markdown]
# ### The best pair over time (the paper's box-and-whisker plots)

# %%
best = min(("nominal + feedback", "robust + feedback"), key=lambda r: here.worst(0.0, r, "error1"))
save(here.plot(best).figure, "08_boxes_feedback")
save(here.plot("open-loop nominal").figure, "08_boxes_open_loop")

# %% [markdown]
# ## On the rig
# The same law in the rig's sample loop: the nominal profile with the law, RUNS times through the serial driver (the
# virtual rig in lockstep unless PORT names a real one). The torque limit, the watchdog and the verified safe stop
# hold as for the open loop; a reading the limits refuse stops the run before it reaches the law.

# %%
import math

from twomass import DesignProblem, min_time
from twomass.analysis.stats import box_over_time, feedback_summary
from twomass.design.closed_loop import Tracker, law_record, reference
from twomass.rig import open_rig
from twomass.rig.runner import run_experiment

nominal = min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), T=STEP)
x_star = reference(plant, nominal.u, STEP, THETA_F, len(nominal.u) + math.ceil((law.settle + 1.0) / STEP))
session = open_rig(PORT, plant, seed=SEED, config_file=DATA / "rig.toml", umax=UMAX)
print(session.describe())
meta = {"intent": nominal.intent(move.source).to_dict(), "design_tf": nominal.tf, "feedback": law_record(law)}
rig_set = run_experiment(session.rig, nominal.u, STEP, DATA / "runs" / "nominal_feedback", config=session.config,
                         repeat=RUNS, pause=0.5, settle=1.0, params=plant.as_dict(), name="nominal + feedback",
                         extra_meta=meta, existing="refuse", controller=lambda: Tracker(law, nominal.u, x_star))
session.close()
fb = feedback_summary(rig_set)
print(f"{rig_set}: the correction is {100 * fb['share_median']:.1f} % of the torque (median); the law held "
      f"{fb['hold_s']:g} s and worked {fb['active_s_median']:.2g} s of it")
save(box_over_time(rig_set, "theta1").plot().figure, "08_rig_theta1")

# %% [markdown]
# ## A plant that is not this one
# The same study on a second plant: the light-load plant of `docs/examples/light_plant.toml` beside Table I, or
# Table I beside a plant of your own.

# %%
if move.table1:
    other, o_theta, o_umax, o_step, o_name = (Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3),
                                              2.5, 8e-3, 4e-3, "light-load plant")
else:
    other, o_theta, o_umax, o_step, o_name = preset("table1"), 1.0, 3.8e-3, 5e-3, "preset table1"
other_law = design_law(other, o_step, o_umax, source=o_name)
check(other_law)
there = study(other, o_theta, o_umax, o_step, other_law, runs=RUNS, seed=SEED, plant=o_name, k_errors=(0.0,))
print(f"{o_name}: theta_f {fmt(o_theta, 'rad')}, Umax {fmt(o_umax, 'N·m')}, T {fmt(o_step, 's')}")
display(Markdown(there.table(0.0)))

# %% [markdown]
# ## Result

# %%
pct = 100 / abs(THETA_F)
ws.result(f"With the law the worst final error of θ₁ is {fmt(pct * here.worst(0.0, 'nominal + feedback', 'error1'), '%', 2)} "
          f"of θf for the nominal profile and {fmt(pct * here.worst(0.0, 'robust + feedback', 'error1'), '%', 2)} for "
          f"the robust one, against {fmt(pct * here.worst(0.0, 'open-loop nominal', 'error1'), '%', 2)} open loop; on "
          f"the rig the law's correction is {100 * fb['share_median']:.2g} % of the torque (median).")

# %%
# checks
pct = 100 / abs(THETA_F)
for row in ("nominal + feedback", "robust + feedback"):
    ws.keep(f"{row}: worst final error of inertia 1", pct * here.worst(0.0, row, "error1"), "%")
ws.keep("open-loop nominal: worst final error of inertia 1", pct * here.worst(0.0, "open-loop nominal", "error1"), "%")
assert all(here.worst(e, r, "peak_torque") <= UMAX * (1 + 1e-12) for e in here.k_errors for r in here.measures[e])
if move.table1:  # what the issue asks on the paper's plant, at the hardware period
    assert here.worst(0.0, best, "error1") < 0.02 * THETA_F and here.worst(0.0, best, "error2") < 0.02 * THETA_F
    assert all(here.worst(e, best, "error1") < 0.03 * THETA_F for e in (-0.1, 0.1))
    fb_res, ol_res = here.median(0.0, "robust + feedback", "residual"), here.median(0.0, "open-loop robust", "residual")
    assert fb_res <= ol_res
    assert pid is not None  # a PID that keeps the margins exists on Table I
if pid is not None:
    ws.keep("robust + PID: worst final error of inertia 1", pct * versus.worst(0.0, "robust + PID", "error1"), "%")
    assert all(versus.worst(0.0, r, "peak_torque") <= UMAX * (1 + 1e-12) for r in versus.measures[0.0])
print("checks passed")
