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
# # 01 — The chain's minimum-time designs
#
# The paper's LP for a chain of n disks (DESIGN.md §6): every disk at rest at θf at tf, disk 1 sliding forward, the torque between 0 and Umax; nominal and robust to every spring. The least feasible horizon is proved, and each profile is checked in the exact stick–slip simulation.

# %% tags=["parameters"]
# Parameters (papermill style: the report overrides them)
PLANT = "../../docs/examples/three_disk.toml"  # a chain plant file with its [design] table
PORT = None          # serial port of a real rig; None: the virtual rig
RUNS = 25            # runs per design
STEP = None          # hardware period, s (None: the plant file's)
SEED = 1             # seed of the virtual rig
QUICK = False        # small and fast, for CI
DATA = "../../data"  # where run sets go
FIGURES = None       # directory for the figures (None: not saved)
WIDGETS = True       # live widgets; batch runs (papermill) use none (nbclient#312)

# %%
from IPython.display import display

from twomass.core.quantity import fmt
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.lab.notebook import Workspace
from twomass.plant.chain_simulate import simulate_chain

ws = Workspace(DATA, FIGURES, name="01_chain_design")
move = ws.problem(PLANT)
chain, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
n_disks = chain.n
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# ## The designs and their certificates

# %%
designs = {}
for kind, robust in (("nominal", ()), ("robust", ("k",))):
    designs[kind] = d = min_time_chain(ChainProblem(chain, THETA_F, UMAX, robust=robust), STEP)
    print(f"{kind}: tf {fmt(d.tf, 's')} (N = {d.N}), {len(d.trials)} LPs; {d.certificate()}")

# %% [markdown]
# ## Explore
# Move the target, the torque limit, the step or any spring: every change redesigns (its least horizon proved) and redraws. It starts at a step of at least 10 ms (about 0.2 s an update on two cores; the step's slider goes finer). In JupyterLab only; a batch report shows the robust design's figure instead.

# %%
if WIDGETS:
    from twomass.lab.widgets import ChainExplorer

    explorer = ChainExplorer(chain, theta_f=THETA_F, umax=UMAX, T=max(STEP, 10e-3))
    display(explorer)
else:
    ws.save(designs["robust"].plot().figure, "chain_robust_design")

# %% [markdown]
# ## Checked in the exact stick–slip simulation

# %%
checks = {kind: d.check() for kind, d in designs.items()}
for kind, c in checks.items():
    print(f"{kind}: every disk ends {c['exact_final_error']:.1e} of θf from rest at θf; "
          f"stops before tf: {c['exact_events_before_tf']}")
trajectory = simulate_chain(chain, designs["robust"].u, STEP, t_end=designs["robust"].tf + 0.5)
ws.save(trajectory.plot(theta_f=THETA_F).figure, "chain_robust_response")

# %% [markdown]
# ## Against the input shapers: time and robustness
#
# The nominal LP design, the designs robust to every spring to first and second order, and ZV, ZVD and EI on every mode (one shaper per mode, convolved), each played by the exact stick–slip simulation on 9 chains whose every spring is off by the same fraction, over ±10 % and ±20 %. The residual is the last disk's angle peak to peak after the move. In quick mode the comparison runs at a step of at least 10 ms.

# %%
from IPython.display import Markdown

from twomass.analysis.chain_tradeoff import chain_tradeoff
from twomass.analysis.tradeoff import markdown as tradeoff_table

TRADE_STEP = max(STEP, 10e-3) if QUICK else STEP
trade = chain_tradeoff(chain, THETA_F, UMAX, TRADE_STEP, plant=move.source)
ws.save(trade.plot(title=f"{n_disks} disks: time against robustness at {fmt(TRADE_STEP * 1e3, 'ms')}").figure,
        "chain_tradeoff")
display(Markdown(tradeoff_table(trade)))
for note in trade.notes:
    print("note:", note)
front = [p.name for p in trade.points if p.valid and p.name not in trade.dominated(0.1)]

# %% [markdown]
# ## The residual map: two springs wrong apart
#
# A chain's springs need not be wrong together (a shaft and a coupling). The last disk's residual after the move, in the exact simulation, over the errors of springs 1 and 2, for the nominal design and the one robust to every spring (quick mode: three errors a spring).

# %%
from twomass.analysis.chain_robustness import ERRORS, residual_map
from twomass.core.symbols import symbol

rmap = residual_map(chain, {kind: (d.u, d.T) for kind, d in designs.items()}, THETA_F,
                    errors=(-0.1, 0.0, 0.1) if QUICK else ERRORS)
ws.save(rmap.plot(title=f"{n_disks} disks: residual over the errors of springs 1 and 2").figure, "chain_residual_map")
for kind in designs:
    print(f"{kind}: worst residual of {symbol(f'theta{n_disks}')} over the map {fmt(rmap.worst(kind), 'rad', 3)} p-p")

# %% [markdown]
# ## Result

# %%
n = chain.n
ws.result(f"On {n} disks the certified minimum time is {fmt(designs['nominal'].tf, 's')} nominal and "
          f"{fmt(designs['robust'].tf, 's')} robust to every spring at the {fmt(STEP * 1e3, 'ms')} step, both proved "
          f"least; in the exact simulation every disk ends within "
          f"{max(c['exact_final_error'] for c in checks.values()):.0e} of θf, at rest. Over every spring ±10 % the "
          f"designs on the time–robustness front are {', '.join(front)}.")
ws.keep("disks", n)
ws.keep("nominal tf", designs["nominal"].tf, "s")
ws.keep("robust tf", designs["robust"].tf, "s")

# %%
assert all(d.proved_least for d in designs.values())
assert all(c["exact_final_error"] < 1e-9 and c["exact_events_before_tf"] == 0 for c in checks.values())
