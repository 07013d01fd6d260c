"""Figures, all through one contract (as python-control's ``ControlPlot``).

Every plot function takes the data, an optional ``ax`` (one Axes, or a
sequence of them for multi-panel figures: drawn into instead of a new figure)
and an optional ``path`` (saved there), and returns a :class:`Plot` with the
``figure``, its ``axes`` and the ``lines`` (artists) drawn.  Units are in the
axis labels: time in s, angles in rad, torques in mN·m.  The widgets and the
command line draw through these functions too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from twomass.core.symbols import label as symbol_label
from twomass.core.symbols import plain

__all__ = [
    "Plot",
    "caption",
    "savefig",
    "plot_design",
    "plot_exact",
    "design_figure",
    "design_layout",
    "plot_trajectory",
    "plot_chain_trajectory",
    "plot_chain_errors",
    "plot_chain_extremes",
    "plot_chain_springs",
    "plot_chain_residual_map",
    "plot_chain_design",
    "plot_profiles",
    "plot_extremes",
    "plot_box_evolution",
    "plot_spring_torque",
    "plot_robustness_curve",
    "plot_friction_curve",
    "plot_reversal",
    "plot_omega1",
    "plot_spread",
    "plot_run",
    "plot_runs",
    "plot_sweep",
    "plot_monte_carlo",
    "paper_figures",
    "paper_plots",
    "plot_learned",
    "plot_loop",
    "plot_changes",
    "plot_search_history",
    "plot_experiments",
    "plot_predicted_measured",
    "plot_loop_gain",
    "label_points",
    "design_colour",
]


@dataclass
class Plot:
    """What every plot function returns.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : ndarray of Axes
        The panels drawn into, in order.
    lines : list
        The artists drawn (lines, bars, images ...).

    Indexing and ``len`` go to :attr:`axes` (``plot[0]`` is the first panel).
    """

    figure: object
    axes: np.ndarray
    lines: list = field(default_factory=list)

    def savefig(self, path, dpi: int = 120):
        """Save the figure (PNG, SVG, PDF by suffix), nothing clipped; returns ``path``."""
        self.figure.savefig(path, dpi=dpi, bbox_inches="tight")
        return path

    def __getitem__(self, i):
        return self.axes[i]

    def __len__(self) -> int:
        return len(self.axes)

    def __iter__(self):
        return iter(self.axes)


def _panels(ax, n: int, figsize, sharex: bool = True) -> np.ndarray:
    """``n`` Axes: the ones given, or a new constrained-layout figure of ``n`` rows."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(n, 1, sharex=sharex, figsize=figsize, constrained_layout=True, squeeze=False)
        return ax[:, 0]
    return np.atleast_1d(ax)


#: One colour per kind of design on every page: the first word that matches the design's name wins.
DESIGN_COLOURS = (
    ("order 2", "tab:purple"),
    ("minimax", "tab:brown"),
    ("residual", "tab:pink"),
    ("band", "tab:green"),
    ("zvd", "tab:olive"),
    ("zv", "tab:cyan"),
    ("ei", "tab:gray"),
    ("pid", "tab:red"),
    ("robust", "tab:orange"),
    ("nominal", "tab:blue"),
)


def design_colour(name) -> str | None:
    """The colour of a design kind on every figure (``"robust k, friction band"`` is the band's);
    None (matplotlib's cycle) for a name of none of the kinds."""
    words = re.findall(r"[a-z0-9]+", str(name).lower())
    text = " ".join(words)
    for key, colour in DESIGN_COLOURS:
        if (" " in key and key in text) or key in words:
            return colour
    return None


def _columns(ax, n: int, figsize) -> np.ndarray:
    """``n`` Axes side by side: the ones given, or a new constrained-layout figure of ``n`` columns."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(1, n, figsize=figsize, constrained_layout=True, squeeze=False)
        return ax[0]
    return np.atleast_1d(ax)


def _done(axes, lines, path) -> Plot:
    axes = np.atleast_1d(axes)
    for ax in axes:
        _one_notation(ax)
    plot = Plot(axes[0].figure, axes, list(lines))
    if path is not None:
        plot.savefig(path)
    return plot


def _legend(ax, **kwargs):
    """The legend of ``ax`` outside it, to the right (it covers no data); ``kwargs`` as matplotlib's."""
    kwargs.setdefault("fontsize", 8)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), **kwargs)


def _one_notation(ax) -> None:
    """Every title, label, text and legend entry of ``ax`` in the one notation
    (:func:`twomass.core.symbols.plain`): θ₁, not theta1.  Tick labels are named so where they are set."""
    texts = [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
    legend = ax.get_legend()
    if legend is not None:
        texts += [legend.get_title(), *legend.get_texts()]
    for text in texts:
        text.set_text(plain(text.get_text()))
    for line in ax.lines:
        line.set_label(plain(str(line.get_label())))


def savefig(plot, path, dpi: int = 120) -> None:
    """Save a :class:`Plot`, a Figure, an Axes or a sequence of Axes to ``path``."""
    fig = getattr(plot, "figure", None)
    if fig is None:
        fig = np.atleast_1d(plot)[0].figure
    fig.savefig(path, dpi=dpi, bbox_inches="tight")


def caption(fig, text: str) -> None:
    """``text`` as one grey line above everything ``fig`` draws (the plant and the move a page is
    for); a second call replaces it.  It takes no room from the panels and covers nothing."""
    old = getattr(fig, "_twomass_caption", None)
    if old is not None:
        old.remove()
    fig.draw_without_rendering()
    box = fig.get_tightbbox(fig.canvas.get_renderer())  # inches, everything drawn
    x, y = box.x0 / fig.get_figwidth(), (box.y1 + 0.05) / fig.get_figheight()
    fig._twomass_caption = fig.text(x, y, text, ha="left", va="bottom", fontsize=8.5, color="0.35")


def plot_exact(exact, ax=None, title: str | None = None, path=None) -> Plot:
    """Torque (mN·m) of a continuous minimum-time profile (:class:`~twomass.design.exact.ExactDesign`) over time (s)."""
    axes = _panels(ax, 1, (7, 2.6))
    u = np.array([p[0] for p in exact.pieces])
    t = np.concatenate([[0.0], np.cumsum([p[1] for p in exact.pieces])])
    lines = axes[0].step(t, np.append(u, u[-1]) * 1e3, where="post", label=f"tf* = {exact.tf:.6g} s")
    for ts in exact.switch_times:
        axes[0].axvline(ts, color="0.7", lw=0.6, ls=":")
    axes[0].set_xlabel("time (s)")
    axes[0].set_ylabel("torque u (mN·m)")
    _legend(axes[0])
    if title:
        axes[0].set_title(title)
    return _done(axes, lines, path)


def plot_reversal(result, params, ax=None, title: str | None = None, path=None) -> Plot:
    """A reversal MILP design (:class:`~twomass.design.reversal.ReversalResult`) and its exact simulation.

    Torque (mN·m) with the backward and stuck samples shaded, and omega1
    (rad/s) of the exact stick–slip simulation of ``params``, over time (s).
    """
    from twomass.plant.simulate import simulate

    axes = _panels(ax, 2, (7, 4))
    T, N = result.T, result.N
    t = np.arange(N + 1) * T
    lines = axes[0].step(t, np.append(result.u, 0.0) * 1e3, where="post", label=f"tf = {result.tf:.4g} s")
    for j, mode in enumerate(result.modes):
        if mode != "forward":
            color = "tab:red" if mode == "backward" else "0.6"
            axes[0].axvspan(j * T, (j + 1) * T, color=color, alpha=0.15, lw=0)
    axes[0].set_ylabel("torque u (mN·m)")
    _legend(axes[0], title="shaded: backward (red), stuck (grey)", fontsize=8)
    tr = simulate(params, result.u, T, t_end=result.tf + 0.1)
    ts = np.linspace(0.0, tr.t_end, 2000)
    lines += axes[1].plot(ts, tr.at(ts)[:, 2])
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[1].set_ylabel("ω₁ (rad/s), exact")
    axes[1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    for a in axes:
        a.grid(True, alpha=0.3)
    return _done(axes, lines, path)


def plot_omega1(params, profiles: dict, ax=None, floor=None, landing=None, ylabel=None, path=None) -> Plot:
    """omega1 (rad/s, symlog) of the exact stick–slip simulation of each profile ``{name: (u, T)}`` to its tf (s).

    ``floor`` (rad/s) draws a velocity floor; ``landing`` (s) draws that instant
    and adds to each label the stops of inertia 1 before it.
    """
    from twomass.plant.simulate import simulate

    ax = _panels(ax, 1, (8, 3))[0]
    lines = []
    for name, (u, T) in profiles.items():
        tr = simulate(params, u, T, t_end=len(u) * T)
        t = np.linspace(0, tr.t_end, 4000)
        label = name
        if landing is not None:
            label = f"{name}: {tr.stops_before(landing)} stops before the landing window"
        lines += ax.plot(t, tr.at(t)[:, 2], label=label, color=design_colour(name))
    if floor is not None:
        ax.axhline(floor, color="0.4", ls="--", lw=1, label=f"floor {floor:g} rad/s")
    if landing is not None:
        ax.axvline(landing, color="0.4", ls=":", lw=1, label="landing window")
    ax.set_yscale("symlog", linthresh=1e-2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel or "ω₁ (rad/s)")
    _legend(ax, fontsize=8)
    return _done(ax, lines, path)


def plot_design(design, ax=None, title: str | None = None, label: str | None = None, path=None) -> Plot:
    """Torque profile (step), predicted angles and spring torque of a :class:`~twomass.design.search.Design`.

    Three panels against time (s): torque (mN·m), angles (rad), spring torque (mN·m).
    """
    axes = _panels(ax, 3, (7, 7))
    lines = []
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
        return _done(axes, lines, path)
    t = design.t
    p = design.problem
    label = label or design.kind  # nominal, robust to k, with its friction band or spring torque cap
    lines += axes[0].step(t[:-1], design.u * 1e3, where="post", label=label)
    axes[0].axhline(p.umax * 1e3, color="0.6", lw=0.8, ls="--", label="Umax")
    axes[0].axhline(p.params.fs * 1e3, color="0.6", lw=0.8, ls=":", label="fs (break-away)")
    axes[0].set_ylabel("torque u (mN·m)")
    lines += axes[1].plot(t, design.x[:, 0], label="θ₁")
    lines += axes[1].plot(t, design.x[:, 1], label="θ₂")
    axes[1].axhline(p.theta_f, color="0.6", lw=0.8, ls="--", label="θf")
    axes[1].set_ylabel("angle (rad)")
    lines += axes[2].plot(t, design.spring_torque() * 1e3)
    axes[2].set_ylabel("spring torque (mN·m)")
    axes[2].set_xlabel("time (s)")
    for i, a in enumerate(axes):
        a.axvline(design.tf, color="0.3", lw=0.8, ls="-.", label="tf" if i == 0 else None)
        a.grid(True, alpha=0.3)
    _legend(axes[0], fontsize=7)
    _legend(axes[1], fontsize=7)
    axes[0].set_title(title or f"{label}: tf = {design.tf:.4g} s, N = {design.N}, T = {design.T:g} s")
    return _done(axes, lines, path)


def plot_chain_design(design, ax=None, title: str | None = None, path=None) -> Plot:
    """Torque profile (step, mN·m), every disk's angle (rad) and every spring's torque (mN·m) at the
    samples of a :class:`~twomass.design.chain.ChainDesign` (the design model, disk 1 sliding)."""
    from twomass.core.symbols import symbol

    axes = _panels(ax, 3, (7, 7))
    lines = []
    pr = design.problem
    if not design.feasible:
        axes[0].text(0.5, 0.5, f"no design: {design.certificate()}", ha="center", va="center", wrap=True,
                     transform=axes[0].transAxes)
        return _done(axes, lines, path)
    n, t = pr.chain.n, np.arange(design.N + 1) * design.T
    kind = f"robust to {', '.join(pr.robust)}" if pr.robust else "nominal"
    kind += " (order 2)" if pr.robust_order == 2 else ""
    lines += axes[0].step(t[:-1], np.asarray(design.u) * 1e3, where="post", label=kind)
    axes[0].axhline(pr.umax * 1e3, color="0.6", lw=0.8, ls="--", label="Umax")
    axes[0].axhline(pr.chain.fs[0] * 1e3, color="0.6", lw=0.8, ls=":", label="fs₁ (break-away)")
    axes[0].set_ylim(*chain_torque_limits(pr.umax))
    axes[0].set_ylabel("torque u (mN·m)")
    for i in range(n):
        lines += axes[1].plot(t, design.x[:, i], label=symbol(f"theta{i + 1}"))
    axes[1].axhline(pr.theta_f, color="0.6", lw=0.8, ls="--", label="θf")
    axes[1].set_ylabel("angle (rad)")
    springs = pr.chain.spring_torques(design.x)
    for i in range(n - 1):
        lines += axes[2].plot(t, springs[:, i] * 1e3, label=f"spring {i + 1}")
    axes[2].set_ylabel("spring torque (mN·m)")
    axes[2].set_xlabel("time (s)")
    for i, a in enumerate(axes):
        a.axvline(design.tf, color="0.3", lw=0.8, ls="-.", label="tf" if i == 0 else None)
        a.grid(True, alpha=0.3)
        _legend(a, fontsize=7)
    axes[0].set_title(title or f"{n} disks, {kind}: tf = {design.tf:.4g} s, N = {design.N}, T = {design.T:g} s")
    return _done(axes, lines, path)


def chain_torque_limits(umax: float) -> tuple[float, float]:
    """The torque panel's range of a chain design figure, mN·m: 0 … Umax with 5 % margins (the
    profile lies inside; the Umax line always shows)."""
    return -0.05 * umax * 1e3, 1.05 * umax * 1e3


#: Size of the fixed-layout design figure, inches.
DESIGN_FIGSIZE = (6.5, 6)


def design_layout(fig) -> np.ndarray:
    """The three panels of :func:`plot_design` in a fixed layout on ``fig``, fast to redraw.

    Constrained layout would cost more than the design itself; four ticks per
    axis keep the text (most of the drawing time) short.
    """
    axes = fig.subplots(3, 1, sharex=True)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.94, bottom=0.08, hspace=0.12)
    for a in axes:
        a.locator_params(nbins=4)
    return axes


def design_figure(design) -> Plot:
    """:func:`plot_design` in :func:`design_layout`, on a new pyplot figure."""
    import matplotlib.pyplot as plt

    return plot_design(design, ax=design_layout(plt.figure(figsize=DESIGN_FIGSIZE)))


def plot_trajectory(traj, ax=None, dt: float | None = None, label: str | None = None, path=None) -> Plot:
    """Angles (rad), omega1 (rad/s) with stuck spans shaded, and spring torque (mN·m) against time (s)."""
    axes = _panels(ax, 3, (7, 7))
    dt = dt or min(traj.T, 1e-3)
    smp = traj.resample(dt)
    lines = axes[0].plot(smp.t, smp.x[:, 0], label=(label + " " if label else "") + "θ₁")
    lines += axes[0].plot(smp.t, smp.x[:, 1], label=(label + " " if label else "") + "θ₂")
    axes[0].set_ylabel("angle (rad)")
    _legend(axes[0])
    lines += axes[1].plot(smp.t, smp.x[:, 2], label=label)
    axes[1].set_ylabel("ω₁ (rad/s)")
    stuck = traj.mode == 0
    for k in np.nonzero(stuck[:-1])[0]:
        axes[1].axvspan(traj.t[k], traj.t[k + 1], color="tab:red", alpha=0.15, lw=0)
    lines += axes[2].plot(smp.t, smp.spring_torque() * 1e3, label=label)
    axes[2].set_ylabel("spring torque (mN·m)")
    axes[2].set_xlabel("time (s)")
    for a in axes:
        a.grid(True, alpha=0.3)
    return _done(axes, lines, path)


def plot_chain_trajectory(traj, theta_f: float | None = None, ax=None, path=None) -> Plot:
    """A chain's exact response: every disk's angle (rad, θf dashed), ω₁ (rad/s) with disk 1's stuck
    spans shaded, and every spring's torque (mN·m), against time (s).

    ``traj`` is a :class:`twomass.plant.chain_simulate.ChainTrajectory`."""
    from twomass.core.symbols import symbol

    axes = _panels(ax, 3, (7, 7))
    n = traj.chain.n
    t, x = traj.resample(min(traj.T, 1e-3))
    lines = []
    for i in range(n):
        lines += axes[0].plot(t, x[:, i], label=symbol(f"theta{i + 1}"))
    if theta_f is not None:
        axes[0].axhline(theta_f, color="0.5", ls="--", lw=0.8, label="θf")
    axes[0].set_ylabel("angle (rad)")
    axes[0].set_title(f"{n} disks: exact stick–slip simulation")
    _legend(axes[0])
    lines += axes[1].plot(t, x[:, n], color="tab:blue")
    axes[1].set_ylabel("ω₁ (rad/s)")
    if 1 in traj.friction_disks:
        stuck = traj.modes[:, traj.friction_disks.index(1)] == 0
        for k in np.nonzero(stuck[:-1])[0]:
            axes[1].axvspan(traj.t[k], traj.t[k + 1], color="tab:red", alpha=0.15, lw=0)
    for i, torque in enumerate(traj.spring_torques(x).T, start=1):
        lines += axes[2].plot(t, torque * 1e3, label=f"spring {i}")
    axes[2].set_ylabel("spring torque (mN·m)")
    axes[2].set_xlabel("time (s)")
    _legend(axes[2])
    for a in axes:
        a.grid(True, alpha=0.3)
    return _done(axes, lines, path)


def _horizontal() -> dict:
    """``boxplot``'s keyword for horizontal boxes: ``orientation`` from Matplotlib 3.10, ``vert`` before."""
    import matplotlib

    major, minor = (int(v) for v in matplotlib.__version__.split(".")[:2])
    return {"orientation": "horizontal"} if (major, minor) >= (3, 10) else {"vert": False}


def plot_chain_errors(runsets, theta_f: float, ax=None, path=None) -> Plot:
    """Every disk's final error (% of θf) per chain run set, box-and-whisker with every run as a
    dot; one panel per disk. ``runsets``: chain sets of one length."""
    from twomass.analysis.chain_runs import chain_n, chain_run_measures
    from twomass.core.symbols import symbol

    n = chain_n(runsets[0])
    axes = _panels(ax, n, (7, 1.9 * n + 0.6))
    artists = []
    for i, a in enumerate(axes, start=1):
        values = [[m[f"error{i}_pct"] for m in chain_run_measures(rs, theta_f).values()] for rs in runsets]
        parts = a.boxplot(values, widths=0.5, showfliers=False, **_horizontal())
        artists += parts["boxes"]
        for j, (rs, v) in enumerate(zip(runsets, values, strict=True), start=1):
            artists += a.plot(v, np.full(len(v), j) + np.linspace(-0.15, 0.15, len(v)), ".", ms=4,
                              color=design_colour(rs.name))
        a.axvline(0.0, color="0.5", lw=0.8, ls="--")
        a.set_yticks(range(1, len(runsets) + 1), [rs.name for rs in runsets])
        a.set_ylabel(symbol(f"theta{i}"))
        a.grid(True, axis="x", alpha=0.3)
    axes[0].set_title(f"final error of every disk, {n} disks, {len(runsets[0].runs)} runs a set")
    axes[-1].set_xlabel("final error (% of θf)")
    return _done(axes, artists, path)


def plot_chain_extremes(runset, theta_f: float | None = None, ax=None, path=None) -> Plot:
    """Figs. 3, 4 for a chain: every disk's angle (rad) in the runs with the largest and smallest final
    error of the last disk, and the one closest to θf; one panel per disk."""
    from twomass.analysis.chain_runs import chain_extremes, chain_n
    from twomass.core.symbols import symbol

    n = chain_n(runset)
    axes = _panels(ax, n, (7, 1.7 * n + 0.8))
    theta_f = runset.theta_f if theta_f is None else theta_f
    runs = {r.index: r for r in runset.runs}
    style = {"largest": "tab:red", "smallest": "tab:blue", "best": "tab:green"}
    label = {"largest": "largest overshoot", "smallest": "largest undershoot", "best": "closest to θf"}
    artists = []
    for key, idx in chain_extremes(runset, theta_f).items():
        r = runs[idx]
        for i, a in enumerate(axes, start=1):
            artists += a.plot(r.t, r.data[f"theta{i}"], color=style[key],
                              label=f"{label[key]} of disk {n} (run {idx})" if i == 1 else None)
    for i, a in enumerate(axes, start=1):
        a.axhline(theta_f, color="0.5", ls="--", lw=0.8, label="θf" if i == 1 else None)
        a.axvline(runset.tf, color="0.3", ls="-.", lw=0.8, label="designed tf" if i == 1 else None)
        a.set_ylabel(f"{symbol(f'theta{i}')} (rad)")
        a.grid(True, alpha=0.3)
    _legend(axes[0], fontsize=7)
    axes[0].set_title(f"{runset.name}: extreme runs of {len(runset.runs)}, {n} disks")
    axes[-1].set_xlabel("time (s)")
    return _done(axes, artists, path)


def plot_chain_springs(runset, ax=None, path=None) -> Plot:
    """Figs. 7, 8 for a chain: every spring's largest and mean torque magnitude across the runs
    (mN·m) against time (s), tf marked; one panel per spring."""
    from twomass.analysis.chain_runs import chain_n, chain_spring_envelopes

    n = chain_n(runset)
    axes = _panels(ax, n - 1, (7, 1.7 * (n - 1) + 0.8))
    artists = []
    for i, (a, st) in enumerate(zip(axes, chain_spring_envelopes(runset), strict=True), start=1):
        artists += a.plot(st.t, st.maximum * 1e3, label="max over runs" if i == 1 else None)
        artists += a.plot(st.t, st.mean * 1e3, label="mean" if i == 1 else None)
        artists.append(a.axvline(st.tf, color="0.3", ls="-.", lw=0.8, label="designed tf" if i == 1 else None))
        a.set_ylabel(f"spring {i} (mN·m)")
        a.grid(True, alpha=0.3)
    _legend(axes[0], fontsize=7)
    axes[0].set_title(f"{runset.name}: |spring torque| over {len(runset.runs)} runs")
    axes[-1].set_xlabel("time (s)")
    return _done(axes, artists, path)


def plot_chain_residual_map(rmap, ax=None, path=None, title: str | None = None) -> Plot:
    """The last disk's residual (rad p-p, log colour shared by every panel, three decades below the
    largest; smaller values, as at the design chain, take the lowest colour) over two springs'
    errors (%), one heat map per profile; the design chain marked at the centre
    (:class:`twomass.analysis.chain_robustness.ChainResidualMap`)."""
    from matplotlib.colors import LogNorm

    from twomass.core.symbols import symbol

    names = list(rmap.residual)
    axes = _panels(ax, len(names), (6.2, 3.3 * len(names)), sharex=True)
    values = np.concatenate([r.ravel() for r in rmap.residual.values()])
    top = max(float(values.max()), 1e-12)
    norm = LogNorm(vmin=max(float(values.min()), 1e-3 * top), vmax=top)
    a_spring, b_spring = rmap.springs
    edges = _edges(100 * rmap.errors)
    artists = []
    for a, name in zip(axes, names, strict=True):
        mesh = a.pcolormesh(edges, edges, np.maximum(rmap.residual[name], norm.vmin), norm=norm, cmap="viridis")
        artists.append(mesh)
        artists += a.plot([0.0], [0.0], "+", color="w", ms=10, mew=2)
        a.set_ylabel(f"error of k{a_spring} (%)")
        a.set_title(f"{name}: worst {rmap.worst(name):.2g} rad", fontsize=9)
        a.figure.colorbar(mesh, ax=a, label=f"{symbol(f'theta{rmap.chain.n}')} residual (rad p-p)", extend="min")
    axes[-1].set_xlabel(f"error of k{b_spring} (%)")
    if title:
        axes[0].figure.suptitle(title, fontsize=10)
    return _done(axes, artists, path)


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around sorted ``centres`` (midpoints; the outer cells as wide as their neighbours)."""
    mid = (centres[1:] + centres[:-1]) / 2 if len(centres) > 1 else np.array([])
    first = centres[0] - (mid[0] - centres[0] if len(mid) else 0.5)
    last = centres[-1] + (centres[-1] - mid[-1] if len(mid) else 0.5)
    return np.concatenate([[first], mid, [last]])


def plot_profiles(profiles: dict, ax=None, path=None) -> Plot:
    """Fig. 2: the input profiles ``{name: (u, T)}`` (N·m, s) as held steps, one panel each (mN·m)."""
    axes = _panels(ax, len(profiles), (7, 2.2 * len(profiles)))
    lines = []
    for a, (name, (u, T)) in zip(axes, profiles.items(), strict=False):
        t = np.arange(len(u) + 1) * T
        lines += a.step(t, np.append(u, 0.0) * 1e3, where="post", label=name, color=design_colour(name))
        a.set_ylabel("u (mN·m)")
        a.set_title(f"{name}: tf = {len(u) * T:.3f} s")
        a.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return _done(axes, lines, path)


def plot_extremes(runset, theta_f: float | None = None, ax=None, path=None) -> Plot:
    """Figs. 3, 4: both angles (rad) of the runs with the largest and smallest steady-state error, and the best."""
    from twomass.analysis.stats import extremes

    axes = _panels(ax, 2, (7, 5))
    theta_f = runset.theta_f if theta_f is None else theta_f  # the set's own target unless given
    ex = extremes(runset, theta_f)
    runs = {r.index: r for r in runset.runs}
    style = {"largest": "tab:red", "smallest": "tab:blue", "best": "tab:green"}
    # signed errors: "smallest" is the most negative one, not the one nearest zero
    label = {"largest": "largest overshoot", "smallest": "largest undershoot", "best": "closest to θf"}
    artists = []
    for key, idx in ex.items():
        r = runs[idx]
        artists += axes[0].plot(r.t, r.theta1, color=style[key], label=f"{label[key]} (run {idx})")
        artists += axes[1].plot(r.t, r.theta2, color=style[key])
    for i, (a, name) in enumerate(zip(axes, ("θ₁ (rad)", "θ₂ (rad)"), strict=True)):
        a.axhline(theta_f, color="0.5", ls="--", lw=0.8, label="θf" if i == 0 else None)
        a.axvline(runset.tf, color="0.3", ls="-.", lw=0.8, label="designed tf" if i == 0 else None)
        a.set_ylabel(name)
        a.grid(True, alpha=0.3)
    _legend(axes[0], fontsize=8)
    axes[0].set_title(f"{runset.name}: extreme runs of {len(runset.runs)}")
    axes[1].set_xlabel("time (s)")
    return _done(axes, artists, path)


def plot_box_evolution(
    evo, ax=None, every: int = 10, inset: float | None = 0.2, path=None, color="tab:blue"
) -> Plot:
    """Figs. 5, 6: box-and-whisker of one signal over time, mean line, outliers as dots,
    and an inset on the initial motion (first ``inset`` seconds, every sample)."""
    ax = _panels(ax, 1, (7, 3.5))[0]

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

    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    idx = np.arange(0, evo.t.size, max(1, every))
    width = 0.6 * every * (evo.t[1] - evo.t[0]) if evo.t.size > 1 else 0.01
    artists = draw(ax, idx, width)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(symbol_label(evo.signal, "rad"))
    ax.grid(True, alpha=0.3)
    key = [
        Line2D([], [], color="k", lw=0.8, label="mean"),
        Line2D([], [], color="k", lw=0.8, marker="_", ls="none", ms=8, label="median"),
        Patch(facecolor=color, alpha=0.35, edgecolor=color, label="quartiles"),
        Line2D([], [], color=color, lw=0.6, label="whiskers (1.5 IQR)"),
        Line2D([], [], color="tab:red", marker=".", ls="none", ms=4, label="outliers"),
    ]
    _legend(ax, handles=key, fontsize=7)
    if inset:
        ins = ax.inset_axes([0.55, 0.17, 0.42, 0.38])  # clear of the main x tick labels
        first = np.nonzero(evo.t <= inset)[0]
        step = max(1, len(first) // 40)
        w = 0.6 * step * (evo.t[1] - evo.t[0]) if evo.t.size > 1 else 0.01
        draw(ins, first[::step], w)
        ins.set_xlim(0, inset)
        ins.set_ylim(np.nanmin(evo.low[first]), np.nanmax(evo.high[first]) * 1.05 + 1e-6)
        ins.tick_params(labelsize=7)
        ins.xaxis.set_major_locator(MaxNLocator(4))
        ins.set_xlabel("time (s)", fontsize=7, labelpad=1)
        ins.text(0.03, 0.95, f"initial motion, first {inset:g} s", transform=ins.transAxes, fontsize=7,
                 va="top", bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    return _done(ax, artists, path)


def plot_spring_torque(st, ax=None, path=None, label: str = "") -> Plot:
    """Figs. 7, 8: max and mean spring torque magnitude across runs (mN·m) against time (s), tf marked."""
    ax = _panels(ax, 1, (7, 3))[0]
    art = ax.plot(st.t, st.maximum * 1e3, label=f"{label} max".strip())
    art += ax.plot(st.t, st.mean * 1e3, label=f"{label} mean".strip())
    art.append(ax.axvline(st.tf, color="0.3", ls="-.", lw=0.8, label="designed tf"))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|spring torque| (mN·m)")
    _legend(ax, fontsize=8)
    ax.grid(True, alpha=0.3)
    return _done(ax, art, path)


def plot_friction_curve(curve, ax=None, path=None) -> Plot:
    """Final error of inertia 1 (% of theta_f) against the friction error (%), per profile.

    Dashed: the input-independent part of the error (sliding to the end).
    """
    ax = _panels(ax, 1, (6, 3.5))[0]
    art = []
    scale = 100 / (abs(curve.theta_f) or 1.0)
    for name, e in curve.final_error.items():
        (line,) = ax.plot(100 * curve.errors, scale * e, marker=".", label=name, color=design_colour(name))
        art.append(line)
        art += ax.plot(100 * curve.errors, scale * curve.floor[name], ls="--", lw=0.8, color=line.get_color())
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("error in fc and fs (%)")
    ax.set_ylabel("final error of θ₁ (% of θf)")
    _legend(ax, title="dashed: sliding to the end")
    ax.grid(True, alpha=0.3)
    return _done(ax, art, path)


def plot_robustness_curve(curve, ax=None, path=None) -> Plot:
    """Residual vibration (mN·m peak-to-peak) against the relative error of one parameter (%), per profile."""
    ax = _panels(ax, 1, (6, 3.5))[0]
    art = []
    for name, v in curve.vibration.items():
        art += ax.plot(100 * curve.errors, v * 1e3, marker=".", label=name, color=design_colour(name))
    ax.set_xlabel(f"error in {curve.parameter} (%)")
    ax.set_ylabel("residual spring torque p-p (mN·m)")
    _legend(ax)
    ax.grid(True, alpha=0.3)
    return _done(ax, art, path)


#: Axis labels, with units, of the per-run measures :func:`plot_spread` draws.
SPREAD_LABELS = {
    "error1_pct": "final error of θ₁ (% of θf)",
    "error2_pct": "final error of θ₂ (% of θf)",
    "error1": "final error of θ₁ (rad)",
    "error2": "final error of θ₂ (rad)",
    "theta2_p2p": "residual θ₂ peak-to-peak after tf (rad)",
    "spring_p2p": "residual spring torque peak-to-peak after tf (N·m)",
}


def plot_spread(groups: dict, key: str = "error1_pct", ax=None, path=None, title: str | None = None) -> Plot:
    """Predicted (virtual) against measured spread: one box per group of per-run measures.

    ``lines`` are the boxes; the whole matplotlib boxplot dict is ``plot.boxplot``.
    """
    ax = _panels(ax, 1, (6, 3.5))[0]
    data = [[m[key] for m in rows] for rows in groups.values()]
    art = ax.boxplot(data, whis=1.5, patch_artist=True, medianprops={"color": "k"})
    for box, name in zip(art["boxes"], groups, strict=True):
        box.set_facecolor(design_colour(name) or "0.85")
        box.set_alpha(0.45)
    ax.set_xticks(range(1, len(groups) + 1), list(groups), rotation=15)
    ax.set_ylabel(SPREAD_LABELS.get(key, key.replace("_pct", " (% of θf)")))
    ax.set_xlabel("run set")
    what = SPREAD_LABELS.get(key, key).split(" (")[0]
    sizes = sorted({len(d) for d in data})
    runs = f"{sizes[0]} runs each" if len(sizes) == 1 else f"{', '.join(str(len(d)) for d in data)} runs"
    ax.set_title(title or f"{what}: one box per run set ({runs})", fontsize=9)
    ax.grid(True, alpha=0.3)
    plot = _done(ax, art["boxes"], path)
    plot.boxplot = art
    return plot


def paper_figures(nominal, robust, out_dir=None, theta_f: float | None = None, fmt: str = "png", save=None) -> list:
    """Every figure of the paper's §III for two run sets.

    Parameters
    ----------
    nominal, robust : RunSet
    out_dir : path-like, optional
        Where each figure is written as ``<name>.<fmt>``; the paths are returned.
    theta_f : float, optional
        Target angle, rad (else each set's recorded one).
    save : callable, optional
        ``save(figure, name)`` instead of writing (a notebook's ``Workspace.save``, which checks,
        shows and writes each figure); the names are returned.
    """
    from pathlib import Path

    import matplotlib.pyplot as plt

    if (out_dir is None) == (save is None):
        raise ValueError("paper_figures: give out_dir or save, one of them")
    done = []
    for name, plot in paper_plots(nominal, robust, theta_f):
        if save is not None:
            save(plot.figure, name)
            done.append(name)
            continue
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        done.append(plot.savefig(out / f"{name}.{fmt}"))
        plt.close(plot.figure)
    return done


def paper_plots(nominal, robust, theta_f: float | None = None):
    """The paper's §III figures for two run sets, one ``(name, Plot)`` at a time."""
    from twomass.analysis.stats import box_over_time, per_run, spring_torque_envelope

    yield "fig2_profiles", plot_profiles({"nominal": (nominal.profile_u, nominal.T), "robust": (robust.profile_u, robust.T)})
    for fig, rs in (("fig3", nominal), ("fig4", robust)):
        yield f"{fig}_extremes_{rs.name}", plot_extremes(rs, theta_f)
    for fig, rs in (("fig5", nominal), ("fig6", robust)):
        axes = _panels(None, 2, (7, 6), sharex=False)
        for a, sig in zip(axes, ("theta1", "theta2"), strict=True):
            plot_box_evolution(box_over_time(rs, sig), ax=a, every=max(1, int(0.02 / rs.T)))
        axes[0].set_title(f"{rs.name}: {len(rs.runs)} runs, box and whisker per time point")
        yield f"{fig}_boxes_{rs.name}", _done(axes, [], None)
    for fig, rs in (("fig7", nominal), ("fig8", robust)):
        plot = plot_spring_torque(spring_torque_envelope(rs), label=rs.name)
        plot.axes[0].set_title(f"{rs.name}: max and mean |spring torque| across runs")
        yield f"{fig}_spring_{rs.name}", plot
    groups = {nominal.name: per_run(nominal, theta_f), robust.name: per_run(robust, theta_f)}
    yield "spread_error1", plot_spread(groups)


#: Sweep grid inputs and results with their units, for axis and colour-bar labels.
SWEEP_LABELS = {
    "theta_f": "θf (rad)",
    "umax": "Umax (mN·m)",
    "umin": "Umin (mN·m)",
    "T": "T (s)",
    "J1": "J1 (N·m·s²)",
    "J2": "J2 (N·m·s²)",
    "k": "k (N·m/rad)",
    "fc": "fc (mN·m)",
    "fs": "fs (mN·m)",
    "eps": "velocity floor eps (rad/s)",
    "intersample_step": "sub-grid step (s)",
    "tf": "minimum time tf (s)",
    "N": "samples N",
    "peak_torque": "peak torque (N·m)",
    "seconds": "design time (s)",
}


def _sweep_label(name) -> str:
    return SWEEP_LABELS.get(name, str(name))


#: Sweep axes shown in mN·m (their values are N·m): torques on plot axes are in mN·m.
TORQUE_AXES = ("umax", "umin", "fc", "fs")


def _tick(name, v) -> str:
    """A grid value as a tick label, in the axis's display unit."""
    if not isinstance(v, float):
        return str(v)
    return f"{v * 1e3:g}" if name in TORQUE_AXES else f"{v:g}"


def plot_sweep(
    result, value: str = "tf", x: str | None = None, y: str | None = None, ax=None, path=None,
    vmin: float | None = None, vmax: float | None = None,
) -> Plot:
    """A sweep's ``value`` as a heat map over two grid axes (a line over one); infeasible cells blank.

    ``vmin``/``vmax`` fix the colour range (maps shown side by side share one)."""
    ax = _panels(ax, 1, (6, 4))[0]
    table = result.map(value, x, y)
    lines = []
    if getattr(table, "ndim", 1) == 1:
        xs = np.asarray(table.index, dtype=float) * 1e3 if table.index.name in TORQUE_AXES else table.index
        lines += ax.plot(xs, table.to_numpy(dtype=float), "o-")
        ax.set_xlabel(_sweep_label(table.index.name))
        ax.set_ylabel(_sweep_label(value))
    else:
        data = table.to_numpy(dtype=float)
        im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis", vmin=vmin, vmax=vmax)
        lines.append(im)
        ax.set_xticks(range(len(table.columns)), [_tick(table.columns.name, v) for v in table.columns])
        ax.set_yticks(range(len(table.index)), [_tick(table.index.name, v) for v in table.index])
        ax.set_xlabel(_sweep_label(table.columns.name))
        ax.set_ylabel(_sweep_label(table.index.name))
        for (i, j), v in np.ndenumerate(data):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", color="w", fontsize=8)
        ax.figure.colorbar(im, ax=ax, label=_sweep_label(value))
    return _done(ax, lines, path)


def plot_monte_carlo(mc, value: str = "error1", ax=None, path=None, bins: int = 40) -> Plot:
    """Histogram of a Monte Carlo measure per design (errors in % of theta_f, torques in mN·m)."""
    ax = _panels(ax, 1, (6, 3.5))[0]
    lines = []
    scale, unit = (100.0 / mc.theta_f, "% of θf") if value.startswith("error") else (1e3, "mN·m")
    for name, group in mc.frame.groupby("design"):
        *_, patches = ax.hist(
            group[value].to_numpy() * scale, bins=bins, alpha=0.55, label=f"{name} ({len(group)} plants)",
            color=design_colour(name),
        )
        lines += list(patches)
    ax.set_xlabel(f"{value} ({unit})")
    ax.set_ylabel("number of plants")
    ax.set_title(f"Monte Carlo, θf = {mc.theta_f:g} rad", fontsize=9)
    _legend(ax)
    ax.grid(alpha=0.3)
    return _done(ax, lines, path)


def plot_run(runset, index: int, ax=None, path=None) -> Plot:
    """One run of a set: both angles (rad), the torque (mN·m) and the spring torque (mN·m) against time (s)."""
    r = next(r for r in runset.runs if r.index == index)
    k = float(runset.meta["params"]["k"])
    axes = _panels(ax, 3, (7, 6))
    lines = axes[0].plot(r.t, r.theta1, label="θ₁")
    lines += axes[0].plot(r.t, r.theta2, label="θ₂")
    axes[0].set_ylabel("angle (rad)")
    _legend(axes[0])
    lines += axes[1].step(r.t, r.u * 1e3, where="post")
    axes[1].set_ylabel("u (mN·m)")
    lines += axes[2].plot(r.t, k * (r.theta1 - r.theta2) * 1e3)
    axes[2].set_ylabel("spring (mN·m)")
    axes[2].set_xlabel("time (s)")
    for i, a in enumerate(axes):
        a.axvline(runset.tf, color="0.3", ls="-.", lw=0.8, label="designed tf" if i == 0 else None)
        a.grid(True, alpha=0.3)
    _legend(axes[0], fontsize=7)
    return _done(axes, lines, path)


def plot_runs(runset, ax=None, path=None, title: str | None = None) -> Plot:
    """Every run of a set: theta1 and theta2 (rad) against time (s), designed tf marked."""
    axes = _panels(ax, 2, (7, 5))
    lines = []
    for r in runset.runs:
        lines += axes[0].plot(r.t, r.theta1, lw=0.6, color="tab:blue", alpha=0.5)
        lines += axes[1].plot(r.t, r.theta2, lw=0.6, color="tab:orange", alpha=0.5)
    axes[0].set_ylabel("θ₁ (rad)")
    axes[1].set_ylabel("θ₂ (rad)")
    axes[1].set_xlabel("time (s)")
    for i, a in enumerate(axes):
        a.axvline(runset.tf, color="0.3", ls="-.", lw=0.8, label="designed tf" if i == 0 else None)
        a.grid(True, alpha=0.3)
    _legend(axes[0], fontsize=7)
    axes[0].set_title(title or f"{len(runset.runs)} runs of {runset.name}")
    return _done(axes, lines, path)


def plot_learned(learned, truth=None, ax=None, path=None) -> Plot:
    """A learned plant (:class:`twomass.identification.runfit.LearnedPlant`): per-run estimates and the pooled 95 %
    interval of each parameter, in % of the pooled value; the ``truth`` (a hidden plant) as a cross."""
    from twomass.core.symbols import SYMBOLS

    ax = _panels(ax, 1, (6, 3.2))[0]
    names = [k for k in ("J1", "J2", "k", "fc", "fs") if k in learned.ci95]
    lines = []
    for i, k in enumerate(names):
        v = getattr(learned.params, k)
        per = [f.values[k] for f in learned.kept if k in f.values]
        if per:
            lines.append(
                ax.plot(np.full(len(per), i) + 0.15, 100 * (np.array(per) / v - 1), ".", color="0.6", ms=3)[0]
            )
        ci = 100 * learned.ci95[k] / v
        lines.append(ax.errorbar([i], [0.0], yerr=[[ci], [ci]], fmt="o", color="C0", capsize=4))
        if truth is not None:
            lines.append(ax.plot([i], [100 * (getattr(truth, k) / v - 1)], "x", color="C3", ms=8)[0])
    ax.set_xticks(
        range(len(names)),
        [SYMBOLS.get(k, k) + ("" if k != "fs" or learned.fs_identified else " (bound)") for k in names],
    )
    ax.set_xlabel("parameter")
    ax.set_ylabel("% of the pooled estimate")
    ax.axhline(0, color="k", lw=0.5)
    ax.grid(True, alpha=0.3)
    ax.set_title(
        "learned plant: pooled ±95 % (blue), per run (grey)" + (", hidden truth (red x)" if truth else "")
    )
    return _done(ax, lines, path)


def plot_loop(result, truth=None, ax=None, path=None) -> Plot:
    """The loop's rounds (:class:`twomass.identification.loop.LoopResult`): each round's final errors of inertia 1 as a
    box, its residual vibration of inertia 2 as a box, and the last learned plant against ``truth``.

    The boxes are the runs' own figures kept in each round's metrics
    (:func:`twomass.identification.loop.round_metrics`): nothing is measured again here.
    """
    fig_axes = _panels(ax, 3, (7, 8), sharex=False)
    errs = [r.metrics["errors1_pct"] for r in result.rounds]
    res = [[1e3 * v for v in r.metrics["residuals_rad"]] for r in result.rounds]
    import textwrap

    labels = [f"round {r.index}\n" + "\n".join(textwrap.wrap(plain(r.design_kind), 34)) for r in result.rounds]
    a = fig_axes[0].boxplot(errs, whis=1.5)
    fig_axes[0].set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    fig_axes[0].set_ylabel("final error, inertia 1\n(% of θf)")
    fig_axes[0].axhline(0, color="k", lw=0.5)
    b = fig_axes[1].boxplot(res, whis=1.5)
    fig_axes[1].set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    fig_axes[1].set_ylabel("residual vibration,\ninertia 2 (mrad p-p)")
    for axis in fig_axes[:2]:
        axis.grid(True, alpha=0.3)
        axis.set_xlabel("round of the loop and its design")
    plot_learned(result.rounds[-1].learned, truth=truth, ax=fig_axes[2])
    return _done(fig_axes, a["boxes"] + b["boxes"], path)


def plot_changes(changes, ax=None, path=None) -> Plot:
    """B against A, one row per measure: the change in % of A's value with its 95 % interval.

    Green: better (the interval is below zero), red: worse, grey: no clear change. The title says
    whether the runs were paired and the Holm adjustment's result
    (:class:`twomass.analysis.paired.Changes`); a row whose runs give no interval says so.
    """
    colours = {"better": "tab:green", "worse": "tab:red", "no clear change": "0.45", "too few runs": "0.75"}
    axes = _panels(ax, 1, (7.5, 0.45 * len(changes.rows) + 1.6))
    a = axes[0]
    lines = []
    for y, r in enumerate(changes.rows):
        scale = 100.0 / abs(r.a) if r.a else np.nan
        lo, mid, hi = (v * scale for v in (r.low, r.change, r.high))
        colour = colours[r.verdict]
        lines += a.plot([lo, hi], [y, y], color=colour, lw=2.5, solid_capstyle="butt")
        lines += a.plot([mid], [y], "o", color=colour)
    for verdict, colour in colours.items():  # one legend entry per verdict
        a.plot([], [], "o-", color=colour, label=verdict)
    a.axvline(0.0, color="k", lw=0.8)
    names = [plain(r.measure) + ("" if np.isfinite(r.low) and np.isfinite(r.high) else " (no interval)")
             for r in changes.rows]
    a.set_yticks(range(len(changes.rows)), names, fontsize=8)
    a.set_ylabel("measure")
    a.invert_yaxis()
    location = "median of paired differences" if changes.paired else "Hodges–Lehmann shift"
    a.set_xlabel(f"change of {changes.b_name} against {changes.a_name} (% of {changes.a_name}'s value):\n"
                 f"{location}; spread: std difference; 95 % interval", fontsize=8)
    kept = sum(r.holds_family_wise for r in changes.rows)
    clear = sum(r.verdict in ("better", "worse") for r in changes.rows)
    a.set_title(f"{'paired' if changes.paired else 'unpaired'}: {changes.n_pairs or changes.n_b} runs; "
                f"{kept} of {clear} clear changes hold after Holm", fontsize=9)
    a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="verdict", title_fontsize=8)
    a.grid(alpha=0.3, axis="x")
    return _done(axes, lines, path)


def plot_tradeoff(t, ax=None, path=None, title: str | None = None) -> Plot:
    """Move time (s) against worst residual vibration (theta2 peak to peak after the move, rad, log
    scale), one panel per range of k; LP designs round, shapers square, invalid designs hollow and
    named so, the non-dominated valid designs joined as the front (:class:`twomass.analysis.tradeoff.Tradeoff`)."""
    axes = _panels(ax, len(t.ranges), (6.5, 3.2 * len(t.ranges)), sharex=True)
    art = []
    for a, r in zip(axes, t.ranges, strict=True):
        dominated = t.dominated(r)
        for p in t.points:
            y = max(p.worst[r], 1e-9)
            marker = "o" if p.family == "LP" else "s"
            face = "none" if not p.valid else ("0.6" if p.name in dominated else "C0" if p.family == "LP" else "C1")
            art += a.plot([p.tf], [y], marker=marker, markerfacecolor=face, markeredgecolor="k", linestyle="none")
        front = sorted((p for p in t.points if p.valid and p.name not in dominated), key=lambda p: p.tf)
        if front:
            art += a.step([p.tf for p in front], [max(p.worst[r], 1e-9) for p in front], where="post",
                          color="C2", alpha=0.6, label="front (not dominated)")
        a.set_yscale("log")
        a.margins(x=0.12, y=0.15)
        a.set_ylabel(f"worst residual over k ±{100 * r:g} %\n(rad p-p)")
        a.grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("move time tf (s)")
    axes[0].set_title(
        title or f"time against robustness: θf {t.theta_f:g} rad, Umax {1e3 * t.umax:.3g} mN·m, "
        f"T {1e3 * t.T:g} ms", fontsize=9)
    for a in axes:
        a.plot([], [], "o", mfc="C0", mec="k", ls="none", label="LP design")
        a.plot([], [], "s", mfc="C1", mec="k", ls="none", label="input shaper")
        a.plot([], [], "o", mfc="0.6", mec="k", ls="none", label="dominated")
        a.plot([], [], "o", mfc="none", mec="k", ls="none", label="invalid (fails its check)")
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for a, r in zip(axes, t.ranges, strict=True):
        label_points(a, [(p.tf, max(p.worst[r], 1e-9)) for p in t.points],
                     [p.name + ("" if p.valid else " (invalid)") for p in t.points])
    return _done(axes, art, path)


def plot_closed_loop_boxes(study, row: str, k_error: float = 0.0, path=None, title: str | None = None) -> Plot:
    """Figs. 5, 6 for one row of a :class:`twomass.analysis.feedback.FeedbackStudy`: box-and-whisker
    over time of theta1 and theta2 as the encoders read them (rad), over its paired runs."""
    from twomass.analysis.stats import box_evolution

    runs = study.runs[k_error][row]
    axes = _panels(None, 2, (7, 6))
    art = []
    for i, (a, signal) in enumerate(zip(axes, ("theta1", "theta2"), strict=True)):
        vals = np.array([r.y[:, i] for r in runs])
        art += plot_box_evolution(box_evolution(runs[0].t, vals, signal), ax=a, every=10, inset=None).lines
    what = f"k {100 * k_error:+g} %" if k_error else "at the design stiffness"
    axes[0].set_title(title or f"{row}: {len(runs)} runs on paired draws, {what}", fontsize=9)
    return _done(axes, art, path)


def label_points(ax, xy, labels, fontsize: float = 7) -> list:
    """Name each point ``xy[i]`` (data coordinates) with ``labels[i]``, each label beside its
    point where it covers no earlier label and stays inside the axes (tried right, left, above,
    below); points at one place share one label.  Returns the texts."""
    renderer = ax.figure.canvas.get_renderer()
    ax.figure.draw_without_rendering()
    frame = ax.get_window_extent(renderer)
    merged: dict = {}
    for (x, y), text in zip(xy, labels, strict=True):
        merged.setdefault((round(float(x), 9), round(float(y), 12)), []).append(text)
    placed, texts = [], []
    offsets = [((5, 3), "left", "bottom"), ((-5, 3), "right", "bottom"), ((5, -3), "left", "top"),
               ((-5, -3), "right", "top"), ((0, 8), "center", "bottom"), ((0, -8), "center", "top")]
    # farther out, for points that crowd (a chain's designs within a few ms of each other)
    offsets += [((dx, dy), ha, va) for dy in (12, -12, 20, -20) for dx, ha in ((5, "left"), (-5, "right"), (0, "center"))
                for va in (("bottom",) if dy > 0 else ("top",))]
    for (x, y), names in merged.items():
        for offset, ha, va in offsets:
            t = ax.annotate(", ".join(names), (x, y), textcoords="offset points", xytext=offset, fontsize=fontsize,
                            ha=ha, va=va, annotation_clip=False)
            box = t.get_window_extent(renderer)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            if inside and not any(box.overlaps(b) for b in placed):
                break
            if (offset, ha, va) != offsets[-1]:
                t.remove()
        placed.append(box)
        texts.append(t)
    return texts


def plot_search_history(design, ax=None, path=None) -> Plot:
    """The minimum-time search of a :class:`~twomass.design.search.Design`: the final time (s) each
    LP solve tried, in the order solved, feasible green and infeasible red, with the rigid-body
    lower bound."""
    from matplotlib.ticker import MaxNLocator

    ax = _panels(ax, 1, (6.5, 3.2))[0]
    lines = []
    for feasible, colour, name in ((True, "tab:green", "feasible"), (False, "tab:red", "infeasible")):
        trials = [(i + 1, h.tf) for i, h in enumerate(design.history) if h.feasible == feasible]
        if trials:
            lines += ax.plot(*zip(*trials, strict=True), "o", color=colour, label=f"{name} horizon")
    label_points(ax, [(i + 1, h.tf) for i, h in enumerate(design.history)], [h.kind for h in design.history], 8)
    lines.append(ax.axhline(design.lower_bound_tf, ls="--", color="0.5", label="rigid-body bound"))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.margins(x=0.15, y=0.15)
    ax.set_xlabel("LP solve (in the order solved)")
    ax.set_ylabel("final time tried tf (s)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title(f"search for the minimum time: tf = {design.tf:.4g} s, N = {design.N}", fontsize=9)
    return _done(ax, lines, path)


def plot_experiments(records, ax=None, path=None) -> Plot:
    """Identification experiments (:class:`~twomass.rig.procedures.Record`): θ₁ and θ₂ (rad)
    against the time each was read (s), one panel per experiment."""
    axes = _columns(ax, len(records), (4 * len(records), 3))
    lines = []
    for a, r in zip(axes, records, strict=True):
        lines += a.plot(r.t_read, r.theta1, label="θ₁")
        lines += a.plot(r.t_read, r.theta2, label="θ₂")
        a.set_title(r.name, fontsize=9)
        a.set_xlabel("time (s)")
        a.set_ylabel("angle (rad)")
        a.grid(alpha=0.3)
    _legend(axes[0], fontsize=8)
    return _done(axes, lines, path)


def plot_predicted_measured(mc, measured: dict, ax=None, path=None) -> Plot:
    """Final error of θ₁ (% of θf): the Monte Carlo's plants (``mc``, a
    :class:`~twomass.scale.sweep.MonteCarlo`) against the runs measured on the rig, one panel per
    design; ``measured`` maps a design name to its runs' final errors (% of θf)."""
    names = list(measured)
    axes = _columns(ax, len(names), (6 * len(names), 3.5))
    lines = []
    for a, name in zip(axes, names, strict=True):
        group = mc.frame[mc.frame.design == name]
        *_, p = a.hist(100 * group.error1 / mc.theta_f, bins=40, density=True, alpha=0.5,
                       label=f"Monte Carlo ({len(group)} plants)")
        lines += list(p)
        if measured[name] is not None and len(measured[name]):
            *_, p = a.hist(measured[name], bins=12, density=True, alpha=0.5,
                           label=f"virtual rig ({len(measured[name])} runs)")
            lines += list(p)
        a.set_title(f"{name}: final error of θ₁", fontsize=9)
        a.set_xlabel("final error of θ₁ (% of θf)")
        a.set_ylabel("density (1/%)")
        a.legend(loc="upper left", bbox_to_anchor=(0.0, -0.22), fontsize=8, ncols=2)
        a.grid(alpha=0.3)
    return _done(axes, lines, path)


def plot_loop_gain(law, margins: dict, ax=None, path=None, omega=None) -> Plot:
    """Bode plot of the loop broken at the plant input (:func:`twomass.design.feedback.loop_gain`):
    magnitude (dB) and phase (degrees) against frequency (rad/s), with the crossover, the phase
    margin and (when finite) the gain margin of ``margins`` (:func:`twomass.design.feedback.assess`)
    marked."""
    import control

    from twomass.design.feedback import loop_gain

    axes = _panels(ax, 2, (7, 5))
    w = np.geomspace(0.1, 0.8 * np.pi / law.T, 2000) if omega is None else np.asarray(omega)
    h = np.asarray(control.frequency_response(loop_gain(law), w).complex).ravel()
    db, phase = 20 * np.log10(np.abs(h)), np.degrees(np.unwrap(np.angle(h)))
    lines = axes[0].semilogx(w, db, color="C0", label="loop gain |G|")
    lines += axes[1].semilogx(w, phase, color="C0", label="phase of G")
    wc, pm = margins["crossover"], margins["phase_margin"]
    for a in axes:
        a.axvline(wc, color="C2", lw=0.9, ls="--", label=f"crossover {wc:.3g} rad/s")
        a.grid(True, which="both", alpha=0.3)
    axes[0].axhline(0.0, color="0.4", lw=0.8)
    if np.isfinite(wc):
        at = np.interp(np.log(wc), np.log(w), phase)
        reference = -180.0 + 360.0 * np.round((at + 180.0) / 360.0)  # the -180° (mod 360°) nearest
        axes[1].axhline(reference, color="0.4", lw=0.8)
        axes[1].plot([wc, wc], [reference, at], color="C3", lw=2.5, label=f"phase margin {pm:.3g}°")
    gm = margins["gain_margin"]
    if np.isfinite(gm):
        axes[0].plot([], [], " ", label=f"gain margin ×{gm:.3g} ({20 * np.log10(gm):.3g} dB)")
    axes[0].set_ylabel("magnitude (dB)")
    axes[1].set_ylabel("phase (°)")
    axes[1].set_xlabel("frequency (rad/s)")
    for a in axes:
        a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[0].set_title(f"loop broken at the plant input, T = {1e3 * law.T:.3g} ms", fontsize=9)
    return _done(axes, lines, path)
