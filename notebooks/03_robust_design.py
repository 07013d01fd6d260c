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
# # 03 — Robust design (paper §II-B)
#
# Sensitivity states `xs = dx/dk` obey the derivative of the equations of motion with respect to the stiffness. Augmented to the plant and forced to zero at the final sample, they make the residual vibration insensitive, to first order, to an error in k.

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
from IPython.display import Markdown, display

from twomass import DesignProblem, min_time
from twomass.core.quantity import fmt
from twomass.lab.notebook import Workspace

ws = Workspace(DATA, FIGURES, name="03_robust_design")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# ## The sensitivity states
# `xs' = A xs + (dA/dk) x`: the same dynamics, driven by the plant's own spring deflection. Two of the four combinations never move — `J1 θ1s + J2 θ2s = 0` (paper eq. 14) and its derivative — so zero vibration sensitivity, `d(θ1−θ2)/dk = d(ω1−ω2)/dk = 0`, is the paper's whole condition.

# %%
from twomass.plant.model import sensitivity_system
A8, B8 = sensitivity_system(plant, "k")
print("augmented A (8x8):\n", np.array2string(A8, precision=3))
robust_problem = DesignProblem(plant, theta_f=THETA_F, umax=UMAX, robust=("k",))
r1 = min_time(robust_problem, T=move.T)
# at the hardware period, with a velocity floor of 0.03 rad/s instead of 1e-3 (see below)
MARGIN = 0.03
rh = min_time(robust_problem.replace(eps=MARGIN), T=STEP)
nominal_h = min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX, eps=MARGIN), T=STEP)
if not (rh.feasible and nominal_h.feasible):  # another plant may not hold 0.03 rad/s: the default floor
    print(f"a floor of {MARGIN} rad/s admits no design here ({(nominal_h if not nominal_h.feasible else rh).reason}); "
          f"the default floor {robust_problem.eps:g} rad/s instead")
    MARGIN = robust_problem.eps
    rh = min_time(robust_problem, T=STEP)
    nominal_h = min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), T=STEP)
for d in (r1, rh, nominal_h):
    print(d, f"exact check: {d.stops} stops before tf, smallest omega1 {fmt(d.omega1_min, 'rad/s')}")
x_end = r1.x[-1]
print("sensitivity states at the end (k-scaled):", np.round(x_end[4:] * plant.k, 8))

# %%
save(r1.plot().figure, "03_robust_1ms")

# %% [markdown]
# ### The pulse train beside the paper's
# The paper's Fig. 2b shows four ramp-up periods for the robust design against two for the nominal one. Our
# canonical robust profile (least peak torque at the minimum horizon, solver-independent) for Table I as we read it:

# %%
print("nominal:", min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), T=move.T).structure)
print("robust: ", r1.structure)

# %% [markdown]
# ## The robustness curve
# Residual vibration (peak-to-peak spring torque after the designed end) when the true stiffness differs from the design's, by exact stick–slip simulation.
#
# Both designs keep `omega1 >= eps` between samples as well as at them (a sub-grid of 0.5 ms), so on the design plant inertia 1 never stops before tf. The minimum-time answers creep at the velocity floor in places; with the paper's floor of 1e-3 rad/s a 10 % stiffness error is enough to stop inertia 1 there, after which friction is no longer the known bias and the first-order robustness is lost by chance of the vertex. A floor of 0.03 rad/s costs no time at 5 ms (0.725 s and 0.770 s either way) and keeps the robust design ahead at ±10 %.

# %%
from twomass.analysis.robustness import robustness_curve
errors = np.linspace(-0.3, 0.3, 7 if QUICK else 25)
curve = robustness_curve(plant, {"nominal": (nominal_h.u, nominal_h.T), "robust": (rh.u, rh.T)}, errors=errors)
save(curve.plot().figure, "03_robustness_curve")
for e, a, b in zip(errors, curve.vibration["nominal"], curve.vibration["robust"], strict=True):
    print(f"k error {100*e:+5.0f} %: nominal {a*1e3:.4f}, robust {b*1e3:.4f} mN·m")

# %% [markdown]
# ## Beyond first order: minimax over ±30 % in k
# The sensitivity design is exact only at the design stiffness. The minimax design samples the plant over
# the range (k at −30, −15, 0, +15, +30 %), drives every model with one input (each keeps `omega1 >= eps`
# at and between the samples), and bounds the worst residual vibration at tf — still an LP. Here the
# shortest move whose worst residual deflection over the sampled plants is at most 5 mrad (the input
# there is the one of least worst residual), beside the sensitivity design at the same horizon and at
# its own.

# %%
from twomass.design import lp
from twomass.design.minimax import min_time_minimax

BOUND = 5e-3  # rad of residual deflection (about 0.05 mN·m of spring torque) at every sampled plant
mm = min_time_minimax(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), STEP, {"k": 0.3}, bound=BOUND)
sens_same = lp.solve(robust_problem, mm.N, STEP)
print(f"minimax: tf = {mm.tf:.3f} s (sensitivity design {rh.tf:.3f} s), worst residual deflection over the "
      f"sampled plants {mm.beta:.3g} rad, bound {BOUND:g} rad ({mm.lp_solves} LPs, {mm.seconds:.1f} s)")
curve_mm = robustness_curve(plant, {"sensitivity, same tf": (sens_same.u, STEP), "minimax ±30 %": (mm.u, STEP),
                                     "sensitivity, its own tf": (rh.u, rh.T)}, errors=errors)
save(curve_mm.plot().figure, "03_minimax_curve")
worst = {name: v.max() * 1e3 for name, v in curve_mm.vibration.items()}
print("worst residual spring torque over ±30 % (mN·m):", ", ".join(f"{k} {v:.4g}" for k, v in worst.items()))

# %% [markdown]
# ## The velocity margin over time
# omega1 of the exact stick–slip simulation for the hardware-period designs above (floor MARGIN) and the
# minimax design: inertia 1 never stops before tf.

# %%
from twomass.analysis.plots import plot_omega1

art = plot_omega1(plant, {"nominal": (nominal_h.u, STEP), "robust (sensitivity)": (rh.u, STEP),
                           "minimax": (mm.u, STEP)}, floor=MARGIN)
save(art.figure, "03_velocity_margin")

# %% [markdown]
# ## Friction: a band of sliding, and the error no input removes
# While inertia 1 slides, a friction `fc + d` moves every state by `-d G(t)`, `G` the plant's response to
# a unit torque — the same for every input. So "inertia 1 keeps sliding for every constant friction in
# `fc (1 ± delta)`" is the nominal LP with an input-independent margin on `omega1`, up to a landing
# window (the last `delta` of the move, where the models with more friction stop early); `u(1)` breaks
# `fs (1 + delta)`. The same fact says what no open-loop design can do: the band's edge ends
# `delta fc |G_theta1(tf)|` from the target whatever the input (dashed below), so the final-error spread
# shrinks only with `tf` — the minimum-time design is already the best there. What the band buys is no
# stop in the middle of the move.

# %%
from twomass.analysis.robustness import friction_curve
from twomass.design.band import band_check

DELTA = 0.1
band = min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX, friction_range=DELTA), T=STEP)
print(band, f"\nfinal error at the band's edge: ±{band.friction_error_bound:.3f} rad whatever the input")
corners = {name: band_check(band.problem, STEP, d.u) for name, d in
           {f"nominal (floor {MARGIN:g})": nominal_h, f"robust to k (floor {MARGIN:g})": rh, "friction band ±10 %": band}.items()}
for name, cs in corners.items():
    print(f"{name:>26}: stops before the landing window at the corners "
          f"{[c['stops'] for c in cs]}, final errors {[round(c['final_error'], 3) for c in cs]} rad")
f_errors = np.linspace(-0.2, 0.2, 5 if QUICK else 17)
fcurve = friction_curve(plant, {"nominal": (nominal_h.u, STEP), "robust to k": (rh.u, STEP),
                                 "friction band ±10 %": (band.u, STEP)}, errors=f_errors, theta_f=THETA_F)
save(fcurve.plot().figure, "03_friction_curve")

# %%
from twomass.design.lp import landing_samples

hi = plant.replace(fc=plant.fc * (1 + DELTA), fs=plant.fs * (1 + DELTA))
landing = (band.N - landing_samples(band.problem, band.N)) * STEP  # s, the band design's window
art = plot_omega1(hi, {f"nominal (floor {MARGIN:g})": (nominal_h.u, STEP), "friction band ±10 %": (band.u, STEP)},
                  landing=landing, ylabel="omega1 (rad/s), friction +10 %")
save(art.figure, "03_friction_margin")

# %% [markdown]
# ## Time against robustness: the LP's designs beside the input shapers
# What an engineer tries first is an input shaper (ZV, ZVD, EI) on the rigid-body move. Here every design
# kind for this plant and move is played by the exact stick–slip simulation on 9 stiffnesses over k ±10 %
# and ±20 %: move time against the worst residual vibration (θ2 peak to peak after the move). Beside the
# first-order robust design, the second order (`robust_order=2`: d²/dk² of the vibration zero at tf too,
# the LP's analogue of ZVD) and the shortest move whose residual over k ±10 % stays under the best valid
# shaper's (`design --residual-max R --over k=0.1`). A design that stops, turns back or misses the target
# on the nominal plant is *invalid* (hollow marker) and never dominates; `twomass compare` prints the same
# table.

# %%
from twomass.analysis.tradeoff import markdown as tradeoff_table
from twomass.analysis.tradeoff import tradeoff

trade = tradeoff(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), STEP, plant=move.source)
save(trade.plot().figure, "03_tradeoff")
display(Markdown(tradeoff_table(trade)))
for note in trade.notes:
    print("note:", note)

# %% [markdown]
# ## Result

# %%
points = {p.name: p for p in trade.points}
nom_p, rob_p = points["nominal"], points["robust k"]
ws.result(f"Robust to k, the move takes {fmt(rob_p.tf, 's')} at the hardware period against {fmt(nom_p.tf, 's')} "
          f"nominal ({100 * (rob_p.tf / nom_p.tf - 1):+.2g} %); over k ±10 % its worst residual vibration is "
          f"{fmt(rob_p.worst[0.1], 'rad', 3)} against {fmt(nom_p.worst[0.1], 'rad', 3)} for the nominal design.")

# %%
# checks
ws.keep("robust tf at the LP step", r1.tf, "s")
ws.keep("robust tf at the hardware period", rh.tf, "s")
ws.keep("robust saturated pulses", r1.pulses)
i10 = [int(np.argmin(abs(errors - e))) for e in (-0.1, 0.1)]
assert np.allclose(x_end[4:] * plant.k, 0, atol=1e-5)  # the sensitivity states end at zero
assert rh.tf > nominal_h.tf and band.tf >= nominal_h.tf  # robustness and margins cost time
if move.table1:  # what these designs buy on the paper's plant
    for i in i10:
        assert curve.vibration["robust"][i] < curve.vibration["nominal"][i], (errors[i], curve.vibration)
    assert worst["minimax ±30 %"] < 0.5 * min(worst["sensitivity, same tf"], worst["sensitivity, its own tf"])
    assert all(d.stops == 0 for d in (r1, rh, nominal_h))
    assert all(c["stops"] == 0 for c in corners["friction band ±10 %"])
points = {p.name: p for p in trade.points}
ws.keep("robust order 2 tf at the hardware period", points["robust k, order 2"].tf, "s")
ws.keep("robust order 2 worst residual over k ±10 %", points["robust k, order 2"].worst[0.1], "rad")
assert all(p.valid for p in trade.points if p.family == "LP")  # every LP design holds on the exact simulation
if move.table1:  # the heavy load and fs = 3.7 fc: the shapers stop between their impulses
    assert not any(p.valid for p in trade.points if p.family == "shaper")
    assert points["robust k, order 2"].worst[0.1] < points["robust k"].worst[0.1]
print("checks passed")
