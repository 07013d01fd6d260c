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
# # 02 — LP design (paper §II-A)
#
# The discretised dynamics as linear constraints — rest at the target at the final sample, positive velocity of inertia 1 at every sample, torque between 0 and Umax — and the shortest feasible maneuver found by searching the horizon.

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

ws = Workspace(DATA, FIGURES, name="02_lp_design")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# ## The condensed ("ARMA") matrices of eqs. 3–7
# The paper writes the terminal state and the velocity at every sample as functions of the inputs alone. The velocity rows are dense (O(N²)); the package solves the equivalent banded LP instead and keeps this form as a check.

# %%
from twomass.plant.model import condensed, natural_frequencies, rigid_body_time, zoh, state_space
Ad, Bd = zoh(*state_space(plant), move.T)
c = condensed(Ad, Bd, 8)
np.set_printoptions(precision=4, suppress=False, linewidth=120)
print("Ad =\n", Ad, "\nBd =", Bd.ravel())
print("Gamma (x(N+1) per unit of u(j) - fc), N = 8:\n", c.Gamma)
print("velocity rows V (eq. 7), first 5x5:\n", c.V[:5, :5])
print(f"natural frequency {natural_frequencies(plant)[1]:.2f} rad/s; rigid-body bound {rigid_body_time(plant, THETA_F, UMAX):.4f} s")

# %% [markdown]
# ## Minimum time at the LP step of the paper (1 ms) and at the hardware period

# %%
problem = DesignProblem(plant, theta_f=THETA_F, umax=UMAX)
d1 = min_time(problem, T=move.T)
dh = min_time(problem, T=STEP)
for d in (d1, dh):
    print(d, f"certified by {d.certificate}; worst re-check violation {d.max_violation:.1e} of its tolerance")

# %% [markdown]
# ### The search history
# Each trial is one LP; the reach LP gives the largest rest-to-rest distance a horizon allows, from which the next horizon is predicted.
# The first probe ("coarse") is a reach on a grid of about 150 samples: it only locates the answer. The last two,
# a reach just below the prediction and the design at it, are solved side by side (`min_time(parallel=True)`, the default);
# together they are the certificate.

# %%
from twomass.analysis.plots import plot_search_history

save(plot_search_history(d1).figure, "02_history")
for h in d1.history:
    print(f"{h.kind:>6} N = {h.N:4d}  T = {h.T * 1e3:g} ms  feasible = {h.feasible!s:5}  reach = {fmt(h.reach, 'rad')}  {h.seconds*1e3:.0f} ms ({h.engine})")

# %% [markdown]
# ## The pulse profile and the predicted response

# %%
save(d1.plot().figure, "02_nominal_1ms")
save(dh.plot().figure, "02_nominal_hw")

# %% [markdown]
# ### The pulse train, segment by segment
# The paper (§II, Fig. 2a) describes the non-robust profile as two saturated pulses with a linearly falling
# creep segment between them, where inertia 1 is held at its velocity floor. At a fixed horizon the LP has
# many optimal vertices; ours is the canonical one (least peak torque, the same with every solver; see
# `DesignProblem`), so the structure below is physics, not the solver's path.

# %%
st = d1.structure
print(f"peak torque {d1.peak_torque * 1e3:.4f} mN·m = {d1.peak_torque / problem.umax:.4f} umax")
print(st)
for seg in st.segments:
    print(f"  {seg.kind:>5} {seg.start * 1e3:8.2f} .. {seg.end * 1e3:8.2f} ms  level {seg.level * 1e3:.3f} mN·m")

# %% [markdown]
# ### The continuous minimum time
# The LP knows tf only to the sample grid. From its structure the switch times and the creep arc are refined to
# the continuous optimum tf* (a switch-time programme, `twomass.design.exact.refine`; `twomass design --exact`), checked
# by the LP at a horizon 1e-4 shorter (infeasible) and by the exact stick–slip simulation. The frictionless classic
# (m1 = m2 = k = 1, |u| ≤ 1, θf = 1) is the literature's benchmark: tf* = 4.2179 s, switches 1.0027, 2.1089, 3.2152 s.

# %%
from twomass.design.exact import refine
from twomass.plant.model import Parameters

classic = DesignProblem(Parameters(J1=1, J2=1, k=1, fc=0, fs=0), theta_f=1.0, umax=1.0, umin=-1.0,
                        velocity_constraint=False)
for name, d in (("classic", min_time(classic, T=0.01)), (f"{move.source}, nominal", d1)):
    e = refine(d)
    print(f"{name}: LP tf = {fmt(d.tf, 's', 6)} -> tf* = {fmt(e.tf, 's', 6)}; switches (s) {[round(t, 5) for t in e.switch_times]}")
    print(f"   {e.certificate}; exact simulation: final error {e.final_error:.1e}, {e.stops} stops")
exact1 = e
save(exact1.plot(title=f"{move.source}, nominal, continuous minimum time").figure, "02_exact")

# %% [markdown]
# **Where we differ from the paper.** The paper quotes tf = 0.572 s for the non-robust design. For Table I as we read it the rigid-body bound alone is 0.666 s, and our minimum time is 0.721 s at 1 ms; 0.572 s cannot come from these parameters (the printed table is partly garbled). We report what we compute and do not tune the parameters.

# %% [markdown]
# ## The exact simulation agrees with the LP's prediction

# %%
from twomass.plant.simulate import simulate
from twomass.design.lp import simulate_discrete
tr = simulate(plant, d1.u, d1.T, t_end=d1.tf + 0.5)
x_lp = simulate_discrete(problem, d1.T, d1.u)
gap = np.abs(tr.at(np.arange(d1.N + 1) * d1.T) - x_lp).max()
print(f"largest difference between exact stick-slip simulation and LP samples: {gap:.2e}")
print("events:", ", ".join(f"{e.kind} at {e.t:.4f} s" for e in tr.events))

# %% [markdown]
# ## Velocity reversal allowed (the paper's ref. [14])
# Drop "inertia 1 always slides forward": per sample it slides forward, slides backward or sticks
# (binaries, a mixed-integer LP for HiGHS, `twomass.design.reversal`), and friction follows the mode. On coarse
# grids HiGHS proves the shortest move; the exact stick–slip simulation re-checks each answer. With
# Table I's forward-only motor reversal does not pay at 50 ms; with a motor that also pulls back
# (`umin = -Umax`) it does. On finer grids the MILP starts from a coarser grid's modes (`coarse=M`:
# the grid of M·T first); the last case below is proved that way. Table I at the 5 ms hardware period
# (`twomass design --allow-reversal --T 0.005 --intersample-step 0.0025 --coarse-factor 4`, 1.5 min):
# 0.72 s against 0.725 s, confirmed by the exact simulation, not proved.

# %%
from twomass.design.reversal import min_time_reversal

both_ways = DesignProblem(plant, theta_f=THETA_F, umax=UMAX, umin=-problem.umax, intersample_step=5e-3)
cases = {"Table I, 50 ms": (DesignProblem(plant, theta_f=THETA_F, umax=UMAX, intersample_step=2.5e-3), 0.05, None),
         "Umin = -Umax, 50 ms": (both_ways, 0.05, None),
         "Umin = -Umax, 20 ms": (both_ways, 0.02, None),
         "Umin = -Umax, 10 ms from 50 ms": (both_ways, 0.01, 5)}
if QUICK or not move.table1:  # the two cheap cases (on another plant: grids of the same number of samples)
    scale = 1.0 if move.table1 else d1.tf / 0.721  # Table I's 0.721 s move over 50 and 20 ms grids
    cases = {name: (prob, round(T * scale, 3), c) for name, (prob, T, c) in cases.items()
             if name in ("Umin = -Umax, 50 ms", "Umin = -Umax, 20 ms")}
milp = {}  # a work limit (branch-and-bound nodes), not a time limit: the same answer on any machine
for name, (prob, T, coarse) in cases.items():
    milp[name] = r = min_time_reversal(prob, T, time_limit=float("inf"), node_limit=20_000, coarse=coarse)
    print(f"{name}: {r.tf:.3f} s against {r.positive_velocity_tf:.3f} s with positive velocity; "
          f"{ {m: r.modes.count(m) for m in ('forward', 'backward', 'stuck')} }; {r.certificate}; "
          f"exact: {r.exact['reversals']} reversals, final error {r.exact['final_error1']:.1e} rad "
          f"({'verified' if r.exact['verified'] else 'NOT verified'}); {r.seconds:.1f} s")
save(milp["Umin = -Umax, 20 ms"].plot(plant, title=f"reversal allowed, Umin = -Umax, {cases['Umin = -Umax, 20 ms'][1] * 1e3:g} ms").figure, "02_reversal")

# %% [markdown]
# ## Try it: the design explorer
# Drag a slider: the design is recomputed and redrawn (T = 5 ms by default, a fraction of a second per update).

# %%
if WIDGETS:
    from IPython.display import display

    from twomass.lab.widgets import DesignExplorer

    explorer = DesignExplorer(plant, theta_f=problem.theta_f, umax=problem.umax, T=STEP)
    display(explorer)
else:  # a batch run (papermill): no live widgets, the explorer's first figure instead
    save(dh.plot().figure, "02_explorer")

# %% [markdown]
# ## Result

# %%
ws.result(f"The certified minimum time is {fmt(d1.tf, 's')} at the {fmt(move.T * 1e3, 'ms')} LP step ({d1.pulses} "
          f"pulse{'s' if d1.pulses != 1 else ''}) and {fmt(dh.tf, 's')} at the {fmt(STEP * 1e3, 'ms')} hardware period; "
          f"with the switch times off the sample grid the continuous minimum is {fmt(exact1.tf, 's')}.")

# %%
# checks
ws.keep("nominal tf at the LP step", d1.tf, "s")
ws.keep("nominal tf at the hardware period", dh.tf, "s")
ws.keep("nominal continuous minimum time tf*", exact1.tf, "s")
ws.keep("nominal saturated pulses", d1.pulses)
assert d1.feasible and d1.max_violation <= 1 and d1.tf >= d1.lower_bound_tf
if move.table1:  # the paper's plant and move: our answer for it
    assert abs(d1.tf - 0.721) < 1e-9, d1.tf
    assert d1.pulses == 2 and st.creeps[0].duration > 0.1  # two pulses, a long creep between them
assert exact1.converged and exact1.certificate.startswith("LP infeasible") and exact1.tf < d1.tf
assert gap < 1e-9
assert not WIDGETS or explorer.design.feasible
assert all(r.exact["verified"] for r in milp.values())
if move.table1:
    assert milp["Umin = -Umax, 20 ms"].tf < milp["Umin = -Umax, 20 ms"].positive_velocity_tf
if not QUICK and move.table1:
    assert milp["Table I, 50 ms"].optimal and milp["Table I, 50 ms"].tf == milp["Table I, 50 ms"].positive_velocity_tf
    fine = milp["Umin = -Umax, 10 ms from 50 ms"]
    assert fine.optimal and fine.tf < milp["Umin = -Umax, 20 ms"].tf and "from the grid of 0.05 s" in fine.certificate
print("checks passed")
