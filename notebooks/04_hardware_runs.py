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
# # 04 — Hardware runs
#
# The nominal and k-robust designs (and the friction-band design of notebook 03), designed at the hardware period, played RUNS times each through the serial driver and the experiment runner — on the virtual rig (a pseudo-terminal serving the MVP 2001 protocol, stick–slip physics, per-run friction scatter) unless PORT names a real one. The paper kept every 5th sample of its 1 ms designs for its 5 ms loop; notebook 02's package tests show that designing at 5 ms directly leaves far less error, so that is what we play.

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

ws = Workspace(DATA, FIGURES, name="04_hardware_runs")
DATA, save = ws.data, ws.save
move = ws.problem(PLANT)  # the plant and its [design] move; Table I's when PLANT is None
plant, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
print(ws.describe(), move.describe(), sep="\n")

# %%
from twomass.rig import open_rig
from twomass.plant.experiments import Variation

# PORT None: a virtual rig in lockstep on a pseudo-terminal (the same data on any machine, under
# any load); a port: the real rig, with data/rig.toml if present. The code below is the same.
session = open_rig(PORT, plant, seed=SEED, config_file=DATA / "rig.toml", umax=UMAX)
rig, cfg, virtual = session.rig, session.config, session.virtual
print(session.describe())

# %%
from twomass.core.progress import run_bar
from twomass.rig.runner import run_experiment
designs = {"nominal": min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX), T=STEP),
           "robust": min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX, robust=("k",)), T=STEP),
           # sliding for every constant friction within +-10 % (notebook 03)
           "friction_band": min_time(DesignProblem(plant, theta_f=THETA_F, umax=UMAX, friction_range=0.1), T=STEP)}
runsets = {}
for name, d in designs.items():
    print(f"{name}: {d}")
    runsets[name] = run_experiment(rig, d.u, d.T, DATA / "runs" / name, config=cfg, repeat=3 if QUICK else RUNS,
                                   pause=0.5, settle=1.0, params=plant.as_dict(), name=name,
                                   progress=run_bar(3 if QUICK else RUNS, desc=name, notebook=True) if WIDGETS else None,
                                   extra_meta={"intent": d.intent(move.source).to_dict(), "design_tf": d.tf},
                                   existing="refuse")  # a second session does not mix into these sets
for rs in runsets.values():
    late = [r.meta["lateness_max"] for r in rs.runs]
    print(f"{rs}: {rs.meta['clock']} clock, worst sample lateness {max(late)*1e3:.1f} ms, "
          f"overruns {sum(r.meta['overruns'] for r in rs.runs)}")

# %% [markdown]
# ## The plant is not the model: a spring 10 % softer
# The robust design exists for stiffness error. On the virtual rig the true spring can be made softer
# than the design model (`Variation(k_offset=-0.1)`, `twomass rig-sim --plant-error k=-0.1`); the same
# two profiles, 25 runs each, show what the robust design buys on the runs themselves (notebook 05).
#
# The second pair is the **paper's rig**: the deviation that best reproduces the paper's 25-run ranges
# (`Variation.paper()`, `twomass rig-sim --paper-rig`: the spring 10 % softer and 5 % friction scatter,
# found by `scripts/search_paper_rig.py`). It is what the paper's picture needs to hold; the default
# rig above (the model's spring, 10 % scatter) is what holds without it. Played with the search's seed,
# the rig's runs are the search's simulated runs: common draws, the same plant run by run.
# On a real rig (`PORT` set) the plant error is whatever it is, so these pairs are virtual only.

# %%
deviations = {"k-10": ("k -10 %", Variation(k_offset=-0.1), SEED + 1),
              "paper": ("paper's rig", Variation.paper(), SEED)}
deviated = {}
if virtual is not None:
    for key, (label, variation, seed) in deviations.items():
        other = open_rig(None, plant, seed=seed, variation=variation, umax=UMAX)
        for name in ("nominal", "robust"):
            d = designs[name]
            deviated[name, key] = run_experiment(
                other.rig, d.u, d.T, DATA / "runs" / f"{name}_{key}", config=other.config,
                repeat=3 if QUICK else RUNS, pause=0.5, settle=1.0, params=plant.as_dict(), name=f"{name}, {label}",
                progress=run_bar(3 if QUICK else RUNS, desc=f"{name}, {label}", notebook=True) if WIDGETS else None,
                extra_meta={"intent": d.intent(move.source).to_dict(), "design_tf": d.tf},
                existing="refuse")
            print(deviated[name, key], "true k", fmt(other.virtual.plant.k, "N·m/rad"))
        assert other.virtual.u == 0.0 and not other.virtual.enabled
        other.close()

# %%
if WIDGETS:
    from IPython.display import display

    from twomass.lab.widgets import RunBrowser

    browser = RunBrowser(DATA / "runs")
    display(browser)
else:  # a batch run (papermill): no live widgets, the run sets' summaries instead
    for rs in runsets.values():
        print(rs, "final errors (rad):", ", ".join(f"{r.theta1[-1] - rs.theta_f:+.4f}" for r in rs.runs))
    from twomass.analysis import plots
    save(plots.plot_runs(runsets["robust"], title="robust design: every run").figure, "04_robust_runs")

# %% [markdown]
# ## Result

# %%
final = {name: 100 * float(np.median([r.theta1[-1] - rs.theta_f for r in rs.complete_runs])) / THETA_F
         for name, rs in runsets.items()}
ws.result(f"{len(runsets['nominal'].complete_runs)} runs of each design on the "
          f"{'virtual' if virtual is not None else 'real'} rig: the median final error of θ₁ is "
          f"{fmt(final['nominal'], '%', 3, signed=True)} of θf for the nominal design and "
          f"{fmt(final['robust'], '%', 3, signed=True)} for the robust one.")

# %%
# checks
for rs in runsets.values():
    assert len(rs.complete_runs) == (3 if QUICK else RUNS), rs
if virtual is not None:
    assert virtual.u == 0.0 and not virtual.enabled  # left at zero torque, disabled
session.close()
print("checks passed")
