"""Write the notebook series (without outputs) from the cell sources below.

Run: ``python scripts/make_notebooks.py``. Edit here, not in the .ipynb files, so
the notebooks stay thin and reviewable; the logic lives in the package.
"""

from pathlib import Path

import nbformat as nbf

HERE = Path(__file__).resolve().parent.parent / "notebooks"

PARAMS = """# Parameters (papermill style: the test suite and the main job override them)
PORT = None          # serial port of a real rig; None: the virtual rig on a pseudo-terminal
RUNS = 25            # runs per design
STEP = 5e-3          # hardware period, s
SEED = 1             # seed of the virtual rig
QUICK = False        # small and fast, for CI
TIME_FACTOR = 1.0    # virtual rig only: its clock runs this much faster than the wall (CI: 2.5)
DATA = "../data"     # where run sets and identified parameters go
FIGURES = None       # directory for the figures (None: not saved)"""

COMMON = """import matplotlib
import matplotlib.pyplot
import numpy as np
from pathlib import Path

import twomass
from twomass import DesignProblem, min_time, preset
DATA = Path(DATA)
(DATA / "runs").mkdir(parents=True, exist_ok=True)
if FIGURES:
    Path(FIGURES).mkdir(parents=True, exist_ok=True)

def save(fig, name):
    if FIGURES:
        fig.savefig(Path(FIGURES) / f"{name}.png", dpi=110)

table1 = preset("table1")
print(f"twomass {twomass.__version__}; plant: {table1}")"""

RIG = """from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.virtual_rig import VirtualRig

if PORT is None:
    cfg = RigConfig(time_factor={factor}, timeout=0.2)  # generous: the rig shares this kernel's CPU
    virtual = VirtualRig(table1, cfg, seed=SEED{variation}).start()
    port = virtual.port
    print(f"virtual rig on {{port}} (clock x{{TIME_FACTOR}}): the same driver and runner as for hardware")
else:
    cfg = RigConfig.from_toml(DATA / "rig.toml") if (DATA / "rig.toml").exists() else RigConfig()
    virtual, port = None, PORT
    print(f"real rig on {{port}}; rig settings: {{cfg}}")"""


def nb(cells):
    book = nbf.v4.new_notebook()
    book.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    out = []
    for i, (kind, src) in enumerate(cells):
        if kind == "md":
            c = nbf.v4.new_markdown_cell(src)
        else:
            c = nbf.v4.new_code_cell(src)
            if kind == "params":
                c.metadata["tags"] = ["parameters"]
        c.id = f"cell-{i:02d}"  # stable ids: regenerating changes nothing that did not change
        out.append(c)
    book.cells = out
    return book


NOTEBOOKS = {
    "01_system_identification": [
        (
            "md",
            "# 01 — System identification\n\nThe paper's Table I came from system identification of the rig. "
            "Here the same experiments run through the rig interface — a torque ramp to break-away (fs), "
            "constant-torque steps and coasting (J1 + J2, fc, and the two spring frequencies), then a "
            "least-squares fit of all five parameters to every recorded trajectory. On the virtual rig "
            "the answer is known (Table I), so the notebook checks it.",
        ),
        ("params", PARAMS),
        ("code", COMMON),
        (
            "md",
            "Identification runs the virtual rig in real time (its timing errors then resemble a real "
            "link's) and with the same friction every run: with run-to-run scatter there is no single true "
            "friction to recover.",
        ),
        (
            "code",
            RIG.format(
                factor="1.0",
                variation=", variation=__import__('twomass.virtual', fromlist=['Variation']).Variation.none()",
            ),
        ),
        (
            "md",
            "## The experiments\nEach starts from rest after homing; the motor is at zero torque and disabled "
            "at the end of each, whatever happens.",
        ),
        (
            "code",
            """from twomass.identify import fit, initial_estimates, ramp_breakaway, torque_steps

with MvpRig(port, cfg) as rig:
    fs0, ramp = ramp_breakaway(rig, cfg, T=STEP)
    steps = torque_steps(rig, cfg, T=STEP)
print(f"break-away seen at {fs0 * 1e3:.3f} mN·m")
fig, axes = matplotlib.pyplot.subplots(1, 3, figsize=(12, 3), constrained_layout=True)
for ax, r in zip(axes, [ramp, *steps], strict=True):
    ax.plot(r.t_read, r.theta1, label="theta1")
    ax.plot(r.t_read, r.theta2, label="theta2")
    ax.set_title(r.name)
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("angle (rad)")
axes[0].legend()
save(fig, "01_experiments")""",
        ),
        ("md", "## Linear regression for a start, least squares for the answer"),
        (
            "code",
            """init = initial_estimates(fs0, steps)
res = fit([ramp, *steps], init, cfg.counts_per_rev)
print("initial estimates (regression on the equations of motion):")
print({k: f"{v:.3g}" for k, v in init.items()})
print(res.table())
print(f"rms residual {res.rms_counts:.2f} encoder counts; reading lags {res.lags[0]*1e3:.2f} and {res.lags[1]*1e3:.2f} ms")
res.to_toml(DATA / "identified.toml")""",
        ),
        (
            "md",
            "The confidence intervals come from the Jacobian and the residual noise; they do not cover model "
            "error (timing of the serial link, quantisation), so the true error can be larger than the "
            "interval — compare with Table I below.",
        ),
        (
            "code",
            """rel = {k: getattr(res.params, k) / getattr(table1, k) - 1 for k in ("J1", "J2", "k", "fc", "fs")}
print("relative error against Table I:", {k: f"{100 * v:+.2f} %" for k, v in rel.items()})""",
        ),
        (
            "code",
            """# checks
if virtual is not None:
    assert all(abs(rel[k]) < 0.03 for k in ("J1", "J2", "k")), rel
    assert all(abs(rel[k]) < 0.10 for k in ("fc", "fs")), rel
    virtual.stop()
print("checks passed")""",
        ),
    ],
    "02_lp_design": [
        (
            "md",
            "# 02 — LP design (paper §II-A)\n\nThe discretised dynamics as linear constraints — rest at the "
            "target at the final sample, positive velocity of inertia 1 at every sample, torque between 0 "
            "and Umax — and the shortest feasible maneuver found by searching the horizon.",
        ),
        ("params", PARAMS),
        ("code", COMMON),
        (
            "md",
            '## The condensed ("ARMA") matrices of eqs. 3–7\nThe paper writes the terminal state and the '
            "velocity at every sample as functions of the inputs alone. The velocity rows are dense "
            "(O(N²)); the package solves the equivalent banded LP instead and keeps this form as a check.",
        ),
        (
            "code",
            """from twomass.model import condensed, natural_frequencies, rigid_body_time, zoh, state_space
Ad, Bd = zoh(*state_space(table1), 1e-3)
c = condensed(Ad, Bd, 8)
np.set_printoptions(precision=4, suppress=False, linewidth=120)
print("Ad =\\n", Ad, "\\nBd =", Bd.ravel())
print("Gamma (x(N+1) per unit of u(j) - fc), N = 8:\\n", c.Gamma)
print("velocity rows V (eq. 7), first 5x5:\\n", c.V[:5, :5])
print(f"natural frequency {natural_frequencies(table1)[1]:.2f} rad/s; rigid-body bound {rigid_body_time(table1, 1.0, 3.8e-3):.4f} s")""",
        ),
        ("md", "## Minimum time at the LP step of the paper (1 ms) and at the hardware period"),
        (
            "code",
            """problem = DesignProblem(table1, theta_f=1.0, umax=3.8e-3)
d1 = min_time(problem, T=1e-3)
dh = min_time(problem, T=STEP)
for d in (d1, dh):
    print(d, f"certified by {d.certificate}; worst re-check violation {d.max_violation:.1e}")""",
        ),
        (
            "md",
            "### The search history\nEach trial is one LP; the reach LP gives the largest rest-to-rest "
            "distance a horizon allows, from which the next horizon is predicted.",
        ),
        (
            "code",
            """fig, ax = matplotlib.pyplot.subplots(figsize=(6, 3), constrained_layout=True)
for i, h in enumerate(d1.history):
    ax.plot(i + 1, h.tf, "o", color="tab:green" if h.feasible else "tab:red")
    ax.annotate(h.kind, (i + 1, h.tf), textcoords="offset points", xytext=(5, 3), fontsize=8)
ax.axhline(d1.lower_bound_tf, ls="--", color="0.5", label="rigid-body bound")
ax.set_xlabel("LP solve")
ax.set_ylabel("tf tried (s)")
ax.legend()
ax.grid(alpha=0.3)
save(fig, "02_history")
for h in d1.history:
    print(f"{h.kind:>6} N = {h.N:4d}  feasible = {h.feasible!s:5}  reach = {h.reach}  {h.seconds*1e3:.0f} ms ({h.engine})")""",
        ),
        ("md", "## The pulse profile and the predicted response"),
        (
            "code",
            """save(d1.plot()[0].figure, "02_nominal_1ms")
save(dh.plot()[0].figure, "02_nominal_hw")""",
        ),
        (
            "md",
            "**Where we differ from the paper.** The paper quotes tf = 0.572 s for the non-robust design. "
            "For Table I as we read it the rigid-body bound alone is 0.666 s, and our minimum time is "
            "0.721 s at 1 ms; 0.572 s cannot come from these parameters (the printed table is partly "
            "garbled). We report what we compute and do not tune the parameters.",
        ),
        ("md", "## The exact simulation agrees with the LP's prediction"),
        (
            "code",
            """from twomass.simulate import simulate
from twomass.lp import simulate_discrete
tr = simulate(table1, d1.u, d1.T, t_end=d1.tf + 0.5)
x_lp = simulate_discrete(problem, d1.T, d1.u)
gap = np.abs(tr.at(np.arange(d1.N + 1) * d1.T) - x_lp).max()
print(f"largest difference between exact stick-slip simulation and LP samples: {gap:.2e}")
print("events:", [(round(e.t, 4), e.kind) for e in tr.events])""",
        ),
        (
            "md",
            "## Try it: the design explorer\nDrag a slider: the design is recomputed and redrawn "
            "(T = 5 ms by default, a fraction of a second per update).",
        ),
        (
            "code",
            """from twomass.widgets import DesignExplorer
explorer = DesignExplorer(table1, T=STEP)
explorer""",
        ),
        (
            "code",
            """# checks
assert d1.feasible and d1.max_violation < 1e-5 and d1.tf >= d1.lower_bound_tf
assert abs(d1.tf - 0.721) < 1e-9, d1.tf
assert gap < 1e-9
assert explorer.design.feasible
print("checks passed")""",
        ),
    ],
    "03_robust_design": [
        (
            "md",
            "# 03 — Robust design (paper §II-B)\n\nSensitivity states `xs = dx/dk` obey the derivative of the "
            "equations of motion with respect to the stiffness. Augmented to the plant and forced to zero at "
            "the final sample, they make the residual vibration insensitive, to first order, to an error in k.",
        ),
        ("params", PARAMS),
        ("code", COMMON),
        (
            "md",
            "## The sensitivity states\n`xs' = A xs + (dA/dk) x`: the same dynamics, driven by the "
            "plant's own spring deflection. Two of the four combinations never move — "
            "`J1 θ1s + J2 θ2s = 0` (paper eq. 14) and its derivative — so zero vibration sensitivity, "
            "`d(θ1−θ2)/dk = d(ω1−ω2)/dk = 0`, is the paper's whole condition.",
        ),
        (
            "code",
            """from twomass.model import sensitivity_system
A8, B8 = sensitivity_system(table1, "k")
print("augmented A (8x8):\\n", np.array2string(A8, precision=3))
robust_problem = DesignProblem(table1, robust=("k",))
r1 = min_time(robust_problem, T=1e-3)
rh = min_time(robust_problem, T=STEP)
nominal_h = min_time(DesignProblem(table1), T=STEP)
for d in (r1, rh):
    print(d)
x_end = r1.x[-1]
print("sensitivity states at the end (k-scaled):", np.round(x_end[4:] * table1.k, 8))""",
        ),
        ("code", """save(r1.plot()[0].figure, "03_robust_1ms")"""),
        (
            "md",
            "## The robustness curve\nResidual vibration (peak-to-peak spring torque after the designed end) "
            "when the true stiffness differs from the design's, by exact stick–slip simulation.",
        ),
        (
            "code",
            """from twomass.robustness import robustness_curve
errors = np.linspace(-0.3, 0.3, 7 if QUICK else 25)
curve = robustness_curve(table1, {"nominal": (nominal_h.u, nominal_h.T), "robust": (rh.u, rh.T)}, errors=errors)
save(curve.plot()[0].figure, "03_robustness_curve")
for e, a, b in zip(errors, curve.vibration["nominal"], curve.vibration["robust"], strict=True):
    print(f"k error {100*e:+5.0f} %: nominal {a*1e3:.4f}, robust {b*1e3:.4f} mN·m")""",
        ),
        (
            "md",
            "Friction is a bias no input can cancel: a friction error shows up as steady-state error, not as "
            "something the LP can desensitise (notebook 05 shows it on 25 runs).",
        ),
        (
            "code",
            """# checks
i10 = [int(np.argmin(abs(errors - e))) for e in (-0.1, 0.1)]
for i in i10:
    assert curve.vibration["robust"][i] < curve.vibration["nominal"][i], (errors[i], curve.vibration)
assert np.allclose(x_end[4:] * table1.k, 0, atol=1e-5)
assert rh.pulses > nominal_h.pulses and rh.tf > nominal_h.tf
print("checks passed")""",
        ),
    ],
    "04_hardware_runs": [
        (
            "md",
            "# 04 — Hardware runs\n\nBoth designs, designed at the hardware period, played RUNS times each "
            "through the serial driver and the experiment runner — on the virtual rig (a pseudo-terminal "
            "serving the MVP 2001 protocol, stick–slip physics, per-run friction scatter) unless PORT names a "
            "real one. The paper kept every 5th sample of its 1 ms designs for its 5 ms loop; notebook 02's "
            "package tests show that designing at 5 ms directly leaves far less error, so that is what we play.",
        ),
        ("params", PARAMS),
        ("code", COMMON),
        ("code", RIG.format(factor="TIME_FACTOR", variation="")),
        (
            "code",
            """from twomass.rig.runner import run_experiment
designs = {"nominal": min_time(DesignProblem(table1), T=STEP),
           "robust": min_time(DesignProblem(table1, robust=("k",)), T=STEP)}
runsets = {}
with MvpRig(port, cfg) as rig:
    for name, d in designs.items():
        print(f"{name}: {d}")
        runsets[name] = run_experiment(rig, d.u, d.T, DATA / "runs" / name, config=cfg, repeat=3 if QUICK else RUNS,
                                       pause=0.5, settle=1.0, params=table1.as_dict(), name=name,
                                       extra_meta={"theta_f": 1.0, "design_tf": d.tf})
for rs in runsets.values():
    late = [r.meta["lateness_max"] for r in rs.runs]
    print(f"{rs}: worst sample lateness {max(late)*1e3:.1f} ms, overruns {sum(r.meta['overruns'] for r in rs.runs)}")""",
        ),
        (
            "code",
            """from twomass.widgets import RunBrowser
browser = RunBrowser(DATA / "runs")
browser""",
        ),
        (
            "code",
            """# checks
for rs in runsets.values():
    assert len(rs.complete_runs) == (3 if QUICK else RUNS), rs
if virtual is not None:
    assert virtual.u == 0.0 and not virtual.enabled  # left at zero torque, disabled
    virtual.stop()
print("checks passed")""",
        ),
    ],
    "05_analysis": [
        (
            "md",
            "# 05 — Analysis (paper §III-B)\n\nExtreme runs, box-and-whisker evolution, spring torque, "
            "steady-state errors and the comparison table, from the run sets of notebook 04.",
        ),
        ("params", PARAMS),
        ("code", COMMON),
        (
            "code",
            """import pandas as pd

from twomass.runs import load
from twomass.stats import compare, per_run
from twomass import plots
nominal, robust = load(DATA / "runs" / "nominal"), load(DATA / "runs" / "robust")
print(nominal, robust)""",
        ),
        (
            "code",
            """plots.plot_profiles({"nominal": (nominal.profile_u, nominal.T), "robust": (robust.profile_u, robust.T)})""",
        ),
        (
            "code",
            """from IPython.display import Image, Markdown, display

paths = plots.paper_figures(nominal, robust, FIGURES or (DATA / "figures"))
for p in paths:
    display(Image(filename=str(p)))""",
        ),
        ("md", "## The comparison table"),
        (
            "code",
            """table = compare(nominal, robust)
display(Markdown(table.to_markdown()))""",
        ),
        (
            "md",
            "## Predicted (virtual, pure simulation) against measured spread\nThe same profiles in "
            "`virtual_experiments` — no serial link, no timing — against the runs above.",
        ),
        (
            "code",
            """from twomass.virtual import virtual_experiments
pred = {name: per_run(virtual_experiments(table1, rs.profile_u, rs.T, runs=len(rs.runs), seed=SEED + 100,
                                          out=DATA / "runs" / f"{name}_predicted"))
        for name, rs in (("nominal", nominal), ("robust", robust))}
groups = {"nominal predicted": pred["nominal"], "nominal measured": per_run(nominal),
          "robust predicted": pred["robust"], "robust measured": per_run(robust)}
art = plots.plot_spread(groups)
save(art["boxes"][0].axes.figure, "05_spread")""",
        ),
        (
            "md",
            "## Our numbers against the paper's\nThe paper reports steady-state errors of about ±10–20 % "
            "(non-robust) and ±10 % (robust), less residual vibration for the robust design and a peak "
            "spring torque about 17 % lower. The cell below states what these runs show, computed from the "
            "table. On the virtual rig the spread comes from the friction scatter we chose (10 % on fc and "
            "fs, a 5 % warped disk), which no design can desensitise (DESIGN.md §3); where our runs do not "
            "reproduce a claim of the paper, this is where it shows.",
        ),
        (
            "code",
            """df = table.to_frame().set_index("quantity")
for q in ("residual vibration, theta2 peak-to-peak (median)", "peak spring torque magnitude, all runs",
          "mean spring torque magnitude during the maneuver", "mean spring torque magnitude after tf",
          "steady-state error inertia 1: range"):
    row = df.loc[q]
    if isinstance(row, pd.DataFrame):
        row = row.iloc[-1]  # the % of theta_f line
    c = row["change %"]
    word = "smaller" if c < 0 else "larger"
    print(f"{q}: nominal {row.nominal}, robust {row.robust} {row.unit}: robust {abs(c):.0f} % {word}")
print("paper: about +-10-20 % error nominal, +-10 % robust; robust peak spring torque about 17 % lower")""",
        ),
        (
            "code",
            """# checks
df = table.to_frame()
after = df[df.quantity == "mean spring torque magnitude after tf"].iloc[0]
print(after.to_dict())
assert len(nominal.runs) == len(robust.runs) > 0
assert np.isfinite(df[df.quantity.str.startswith("peak")].iloc[0].nominal)
print("checks passed")""",
        ),
    ],
}


def main():
    HERE.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        nbf.write(nb(cells), HERE / f"{name}.ipynb")
        print(HERE / f"{name}.ipynb")


if __name__ == "__main__":
    main()
