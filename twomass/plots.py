"""Figures: each function takes data and optional axes, returns the axes, can save.

So far: the design figure (profile, predicted angles, spring torque).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_design", "savefig"]


def _axes(axes, n, figsize):
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(n, 1, sharex=True, figsize=figsize, constrained_layout=True)
    return np.atleast_1d(axes)


def plot_design(design, axes=None, title: str | None = None, label: str | None = None):
    """Torque profile (step), predicted angles and spring torque of a :class:`~twomass.search.Design`.

    Returns the three Axes: torque (N·m), angles (rad), spring torque (N·m)
    against time (s).
    """
    axes = _axes(axes, 3, (7, 7))
    if not design.feasible:
        axes[0].text(
            0.5,
            0.5,
            f"no design: {design.reason}",
            ha="center",
            va="center",
            wrap=True,
            transform=axes[0].transAxes,
        )
        return axes
    t = design.t
    p = design.problem
    label = label or ("robust (" + ",".join(p.robust) + ")" if p.robust else "nominal")
    axes[0].step(t[:-1], design.u * 1e3, where="post", label=label)
    axes[0].axhline(p.umax * 1e3, color="0.6", lw=0.8, ls="--")
    axes[0].axhline(p.params.fs * 1e3, color="0.6", lw=0.8, ls=":")
    axes[0].set_ylabel("torque u (mN·m)")
    axes[1].plot(t, design.x[:, 0], label=r"$\theta_1$")
    axes[1].plot(t, design.x[:, 1], label=r"$\theta_2$")
    axes[1].axhline(p.theta_f, color="0.6", lw=0.8, ls="--")
    axes[1].set_ylabel("angle (rad)")
    axes[1].legend(loc="lower right")
    axes[2].plot(t, design.spring_torque() * 1e3)
    axes[2].set_ylabel("spring torque (mN·m)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.axvline(design.tf, color="0.3", lw=0.8, ls="-.")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title or f"{label}: tf = {design.tf:.4g} s, N = {design.N}, T = {design.T:g} s")
    return axes


def savefig(axes_or_fig, path) -> None:
    """Save the figure holding ``axes_or_fig`` to ``path`` (PNG, SVG, PDF by suffix)."""
    fig = getattr(axes_or_fig, "figure", None) or np.atleast_1d(axes_or_fig)[0].figure
    fig.savefig(path, dpi=120)


def plot_trajectory(traj, axes=None, dt: float | None = None, label: str | None = None):
    """Angles, omega1 with stuck spans shaded, and spring torque of a simulated trajectory."""
    axes = _axes(axes, 3, (7, 7))
    dt = dt or min(traj.T, 1e-3)
    smp = traj.resample(dt)
    axes[0].plot(smp.t, smp.x[:, 0], label=(label + " " if label else "") + r"$\theta_1$")
    axes[0].plot(smp.t, smp.x[:, 1], label=(label + " " if label else "") + r"$\theta_2$")
    axes[0].set_ylabel("angle (rad)")
    axes[0].legend(loc="lower right")
    axes[1].plot(smp.t, smp.x[:, 2], label=label)
    axes[1].set_ylabel(r"$\omega_1$ (rad/s)")
    stuck = traj.mode == 0
    for k in np.nonzero(stuck[:-1])[0]:
        axes[1].axvspan(traj.t[k], traj.t[k + 1], color="tab:red", alpha=0.15, lw=0)
    axes[2].plot(smp.t, smp.spring_torque * 1e3, label=label)
    axes[2].set_ylabel("spring torque (mN·m)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return axes


def _save(fig, path):
    if path is not None:
        fig.savefig(path, dpi=120)


def plot_profiles(profiles: dict, ax=None, path=None):
    """Fig. 2: the input profiles ``{name: (u, T)}`` as held steps (mN·m)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(
            len(profiles),
            1,
            sharex=True,
            figsize=(7, 2.2 * len(profiles)),
            constrained_layout=True,
            squeeze=False,
        )
        ax = ax[:, 0]
    axes = np.atleast_1d(ax)
    lines = []
    for a, (name, (u, T)) in zip(axes, profiles.items(), strict=False):
        t = np.arange(len(u) + 1) * T
        lines += a.step(t, np.append(u, 0.0) * 1e3, where="post", label=name)
        a.set_ylabel("u (mN·m)")
        a.set_title(f"{name}: tf = {len(u) * T:.3f} s")
        a.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    _save(axes[0].figure, path)
    return lines


def plot_extremes(runset, theta_f: float = 1.0, axes=None, path=None):
    """Figs. 3, 4: both angles of the runs with the largest and smallest steady-state error, and the best."""
    from .stats import extremes

    axes = _axes(axes, 2, (7, 5))
    ex = extremes(runset, theta_f)
    runs = {r.index: r for r in runset.runs}
    style = {"largest": "tab:red", "smallest": "tab:blue", "best": "tab:green"}
    artists = []
    for key, idx in ex.items():
        r = runs[idx]
        artists += axes[0].plot(r.t, r.theta1, color=style[key], label=f"{key} error (run {idx})")
        artists += axes[1].plot(r.t, r.theta2, color=style[key])
    for a, name in zip(axes, (r"$\theta_1$ (rad)", r"$\theta_2$ (rad)"), strict=True):
        a.axhline(theta_f, color="0.5", ls="--", lw=0.8)
        a.axvline(runset.tf, color="0.3", ls="-.", lw=0.8)
        a.set_ylabel(name)
        a.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{runset.name}: extreme runs of {len(runset.runs)}")
    axes[1].set_xlabel("time (s)")
    _save(axes[0].figure, path)
    return artists


def plot_box_evolution(evo, ax=None, every: int = 10, inset: float | None = 0.2, path=None, color="tab:blue"):
    """Figs. 5, 6: box-and-whisker of one signal over time, mean line, outliers as dots,
    and an inset on the initial motion (first ``inset`` seconds, every sample)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)

    def draw(a, idx, width):
        t = evo.t[idx]
        art = [a.vlines(t, evo.low[idx], evo.high[idx], color=color, lw=0.6)]
        art.append(
            a.bar(
                t,
                evo.q3[idx] - evo.q1[idx],
                bottom=evo.q1[idx],
                width=width,
                color=color,
                alpha=0.35,
                edgecolor=color,
                lw=0.5,
            )
        )
        art.append(a.hlines(evo.median[idx], t - width / 2, t + width / 2, color="k", lw=0.8))
        tmin, tmax = t.min(), t.max()
        pts = [(ti, v) for ti, v in evo.outliers if tmin <= ti <= tmax and np.any(np.isclose(t, ti))]
        if pts:
            art.append(a.plot(*zip(*pts, strict=True), ".", color="tab:red", ms=2)[0])
        art.append(a.plot(evo.t, evo.mean, color="k", lw=0.8, label="mean")[0])
        return art

    idx = np.arange(0, evo.t.size, max(1, every))
    width = 0.6 * every * (evo.t[1] - evo.t[0]) if evo.t.size > 1 else 0.01
    artists = draw(ax, idx, width)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{evo.signal} (rad)")
    ax.grid(True, alpha=0.3)
    if inset:
        ins = ax.inset_axes([0.55, 0.08, 0.42, 0.42])
        first = np.nonzero(evo.t <= inset)[0]
        step = max(1, len(first) // 40)
        w = 0.6 * step * (evo.t[1] - evo.t[0]) if evo.t.size > 1 else 0.01
        draw(ins, first[::step], w)
        ins.set_xlim(0, inset)
        ins.set_ylim(np.nanmin(evo.low[first]), np.nanmax(evo.high[first]) * 1.05 + 1e-6)
        ins.tick_params(labelsize=7)
        ins.set_title("initial motion", fontsize=7)
    _save(ax.figure, path)
    return artists


def plot_spring_torque(st, ax=None, path=None, label: str = ""):
    """Figs. 7, 8: max and mean |spring torque| across runs (mN·m), designed tf marked."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
    art = ax.plot(st.t, st.maximum * 1e3, label=f"{label} max".strip())
    art += ax.plot(st.t, st.mean * 1e3, label=f"{label} mean".strip())
    art.append(ax.axvline(st.tf, color="0.3", ls="-.", lw=0.8))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|spring torque| (mN·m)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    _save(ax.figure, path)
    return art


def plot_robustness_curve(curve, ax=None, path=None):
    """Residual vibration against the relative error of one parameter, for each profile."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    art = []
    for name, v in curve.vibration.items():
        art += ax.plot(100 * curve.errors, v * 1e3, marker=".", label=name)
    ax.set_xlabel(f"error in {curve.parameter} (%)")
    ax.set_ylabel("residual spring torque p-p (mN·m)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    _save(ax.figure, path)
    return art


def plot_spread(groups: dict, key: str = "error1_pct", ax=None, path=None):
    """Predicted (virtual) against measured spread: one box per group of per-run measures."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    data = [[m[key] for m in rows] for rows in groups.values()]
    art = ax.boxplot(data, whis=1.5)
    ax.set_xticks(range(1, len(groups) + 1), list(groups), rotation=15)
    ax.set_ylabel(key.replace("_pct", " (% of theta_f)"))
    ax.grid(True, alpha=0.3)
    _save(ax.figure, path)
    return art


def paper_figures(nominal, robust, out_dir, theta_f: float = 1.0, fmt: str = "png") -> list:
    """Write every figure of the paper's §III for two run sets; returns the paths."""
    from pathlib import Path

    import matplotlib.pyplot as plt

    from .stats import box_over_time, per_run, spring_torque

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def done(name):
        p = out / f"{name}.{fmt}"
        plt.gcf().savefig(p, dpi=120)
        plt.close(plt.gcf())
        paths.append(p)

    plot_profiles({"nominal": (nominal.profile_u, nominal.T), "robust": (robust.profile_u, robust.T)})
    done("fig2_profiles")
    for fig, rs in (("fig3", nominal), ("fig4", robust)):
        plot_extremes(rs, theta_f)
        done(f"{fig}_extremes_{rs.name}")
    for fig, rs in (("fig5", nominal), ("fig6", robust)):
        f, axes = plt.subplots(2, 1, figsize=(7, 6), constrained_layout=True)
        for a, sig in zip(axes, ("theta1", "theta2"), strict=True):
            plot_box_evolution(box_over_time(rs, sig), ax=a, every=max(1, int(0.02 / rs.T)))
        axes[0].set_title(f"{rs.name}: {len(rs.runs)} runs, box and whisker per time point")
        done(f"{fig}_boxes_{rs.name}")
    for fig, rs in (("fig7", nominal), ("fig8", robust)):
        plot_spring_torque(spring_torque(rs), label=rs.name)
        plt.gca().set_title(f"{rs.name}: max and mean |spring torque| across runs")
        done(f"{fig}_spring_{rs.name}")
    plot_spread({nominal.name: per_run(nominal, theta_f), robust.name: per_run(robust, theta_f)})
    done("spread_error1")
    return paths


def plot_sweep(result, value: str = "tf", x: str | None = None, y: str | None = None, ax=None, path=None):
    """A sweep's ``value`` as a heat map over two grid axes (a line over one); infeasible cells blank."""
    import matplotlib.pyplot as plt

    ax = ax if ax is not None else plt.subplots(figsize=(6, 4), constrained_layout=True)[1]
    table = result.map(value, x, y)
    if getattr(table, "ndim", 1) == 1:
        ax.plot(table.index, table.to_numpy(dtype=float), "o-")
        ax.set_xlabel(table.index.name)
        ax.set_ylabel(value)
    else:
        data = table.to_numpy(dtype=float)
        im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(
            range(len(table.columns)), [f"{v:g}" if isinstance(v, float) else v for v in table.columns]
        )
        ax.set_yticks(range(len(table.index)), [f"{v:g}" if isinstance(v, float) else v for v in table.index])
        ax.set_xlabel(table.columns.name)
        ax.set_ylabel(table.index.name)
        for (i, j), v in np.ndenumerate(data):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", color="w", fontsize=8)
        ax.figure.colorbar(im, ax=ax, label=value)
    _save(ax.figure, path)
    return ax


def plot_monte_carlo(mc, value: str = "error1", ax=None, path=None, bins: int = 40):
    """Histogram of a Monte Carlo measure per design (errors in % of theta_f)."""
    import matplotlib.pyplot as plt

    ax = ax if ax is not None else plt.subplots(figsize=(6, 3.5), constrained_layout=True)[1]
    scale, unit = (100.0 / mc.theta_f, "% of theta_f") if value.startswith("error") else (1e3, "mN·m")
    for name, group in mc.frame.groupby("design"):
        ax.hist(group[value].to_numpy() * scale, bins=bins, alpha=0.55, label=f"{name} ({len(group)} plants)")
    ax.set_xlabel(f"{value} ({unit})")
    ax.set_ylabel("plants")
    ax.legend()
    ax.grid(alpha=0.3)
    _save(ax.figure, path)
    return ax
