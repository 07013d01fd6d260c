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
# # 03 — Feedback on every encoder, and the chain learned from its runs
#
# The tracking law on the chain's 2n states (an observer on every encoder) beside the nominal profile, on the open-loop runs' friction draws; then every J and k identified from the open-loop runs.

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
from twomass.analysis.plots import plot_chain_errors
from twomass.core.quantity import fmt
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.design.chain_feedback import chain_closed_loop_experiments, check_chain, design_chain_law
from twomass.identification.chain_fit import identify_chain
from twomass.lab.notebook import Workspace
from twomass.plant.chain_experiments import ChainVariation, chain_experiments

ws = Workspace(DATA, FIGURES, name="03_chain_feedback")
move = ws.problem(PLANT)
chain, THETA_F, UMAX, STEP = move.plant, move.theta_f, move.umax, STEP or move.period
RUNS = 8 if QUICK else RUNS
print(ws.describe(), move.describe(), sep="\n")

# %% [markdown]
# ## The law and its margins

# %%
law = design_chain_law(chain, STEP, UMAX)
margins = check_chain(law)
print(f"gain margin x{margins['gain_margin']:.3g}, phase margin {margins['phase_margin']:.3g} deg at "
      f"{margins['crossover']:.3g} rad/s; largest pole {max(margins['spectral_radius'].values()):.4f}")

# %% [markdown]
# ## Open loop and with the law, on the same friction draws

# %%
u = min_time_chain(ChainProblem(chain, THETA_F, UMAX), STEP).u
variation = ChainVariation(counts_per_rev=16000)
open_loop = chain_experiments(chain, u, STEP, theta_f=THETA_F, runs=RUNS, seed=SEED, variation=variation,
                              out=ws.fresh(ws.data / "runs" / "chain_open_loop"))
closed = chain_closed_loop_experiments(law, chain, u, theta_f=THETA_F, runs=RUNS, seed=SEED, variation=variation,
                                       out=ws.fresh(ws.data / "runs" / "chain_with_law"))
c = changes(open_loop, closed, THETA_F)
print(c.to_markdown())
ws.save(plot_chain_errors([open_loop, closed], THETA_F).figure, "chain_law_final_errors")

# %% [markdown]
# ## Every J and k from the open-loop runs

# %%
fit = identify_chain([open_loop])
print("\n".join(fit.lines()))
worst = max(abs(a / b - 1) for a, b in zip((*fit.J, *fit.k), (*chain.J, *chain.k), strict=True))

# %% [markdown]
# ## Result

# %%
s_open, s_closed = summarize_chain_set(open_loop), summarize_chain_set(closed)
lo, hi = s_closed.error_ranges[-1]
lo0, hi0 = s_open.error_ranges[-1]
ws.result(f"With the law the last of the {chain.n} disks ends {lo:+.2g} … {hi:+.2g} % of θf over {RUNS} runs, "
          f"against {lo0:+.2g} … {hi0:+.2g} % open loop on the same draws; the runs give every J and k within "
          f"{100 * worst:.2g} % of the plant's.")
ws.keep("gain margin", margins["gain_margin"])
ws.keep("phase margin", margins["phase_margin"], "deg")
ws.keep("identified J and k: largest error", 100 * worst, "%")

# %%
row = next(r for r in c.rows if r.measure == f"|final error| of disk {chain.n} (median)")
assert row.verdict == "better", row
assert worst < 0.01
