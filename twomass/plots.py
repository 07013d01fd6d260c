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
