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
# # 02 — The designs on the rig: every disk's final error, every spring
#
# Each design is played RUNS times on the rig — the virtual rig over the MVP protocol, one encoder per disk, unless PORT names a real one — and the runs of both designs are compared run by run (the virtual rig draws run i's friction for both).

# %% tags=["parameters"]
PLANT = "../../docs/examples/three_disk.toml"
PORT = None
RUNS = 25
STEP = None
SEED = 1
QUICK = False
DATA = "../../data"
FIGURES = None
WIDGETS = True

# %%
from twomass.analysis.chain_runs import summarize_chain_set
from twomass.analysis.paired import changes
from twomass.analysis.plots import plot_box_evolution, plot_chain_errors, plot_chain_extremes, plot_chain_springs
from twomass.analysis.stats import box_over_time
from twomass.core.quantity import fmt
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.lab.notebook import Workspace
from twomass.plant.chain_experiments import chain_params
from twomass.plant.experiments import Variation
from twomass.rig import open_rig
from twomass.rig.runner import run_experiment
from twomass.rig.session import chain_rig_config

ws = Workspace(DATA, FIGURES, name="02_chain_runs")
move = ws.problem(PLANT)
chain, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
RUNS = 6 if QUICK else RUNS
print(ws.describe(), move.describe(), sep="\n")

# %%
profiles = {kind: min_time_chain(ChainProblem(chain, THETA_F, UMAX, robust=robust), STEP).u
            for kind, robust in (("nominal", ()), ("robust", ("k",)))}
session = open_rig(PORT, chain, seed=SEED, variation=Variation(warp=0.0),
                   config=chain_rig_config(PORT, ws.data / "rig.toml", UMAX))  # a real rig: DATA/rig.toml
sets = {}
with session:
    for kind, u in profiles.items():
        out = ws.fresh(ws.data / "runs" / f"chain_{kind}")
        sets[kind] = run_experiment(session.rig, u, STEP, out, config=session.config, repeat=RUNS, settle=1.0,
                                    params=chain_params(chain),
                                    extra_meta={"n_disks": chain.n, "theta_f": THETA_F,
                                                "chain": chain.arrays()})
for rs in sets.values():
    print("\n".join(summarize_chain_set(rs).lines()))

# %% [markdown]
# ## Every disk's final error, and the last disk over time

# %%
runsets = [sets["nominal"], sets["robust"]]
ws.save(plot_chain_errors(runsets, THETA_F).figure, "chain_final_errors")
for kind, rs in sets.items():
    ws.save(plot_box_evolution(box_over_time(rs, f"theta{chain.n}")).figure, f"chain_{kind}_theta{chain.n}")

# %% [markdown]
# ## The extreme runs and every spring's torque
# The paper's Figs. 3–4 (the runs with the largest overshoot and undershoot, here of the last disk, and
# the one closest to θf: every disk's angle) and Figs. 7–8 (the largest and mean spring torque across
# the runs, here for every spring).

# %%
for kind, rs in sets.items():
    ws.save(plot_chain_extremes(rs, THETA_F).figure, f"chain_{kind}_extremes")
    ws.save(plot_chain_springs(rs).figure, f"chain_{kind}_springs")

# %% [markdown]
# ## Robust against nominal, run by run

# %%
c = changes(sets["nominal"], sets["robust"], THETA_F)
print(c.to_markdown())
ws.save(c.plot().figure, "chain_changes")

# %% [markdown]
# ## Result

# %%
summary = {kind: summarize_chain_set(rs) for kind, rs in sets.items()}
last = chain.n
spread = {kind: s.error_ranges[-1] for kind, s in summary.items()}
ws.result(f"{RUNS} runs a design on {chain.n} disks, one encoder each: the last disk ends "
          f"{spread['nominal'][0]:+.2g} … {spread['nominal'][1]:+.2g} % of θf nominal and "
          f"{spread['robust'][0]:+.2g} … {spread['robust'][1]:+.2g} % robust (friction scatter, open loop).")
ws.keep("runs per design", RUNS)
ws.keep(f"nominal: median final error of disk {last}", summary["nominal"].errors[-1].estimate, "%")
ws.keep(f"robust: median final error of disk {last}", summary["robust"].errors[-1].estimate, "%")

# %%
assert all(len(rs.complete_runs) == RUNS for rs in sets.values())
assert list(sets["nominal"].runs[0].data.columns)[: chain.n + 1] == ["t", *(f"theta{i}" for i in range(1, chain.n + 1))]
