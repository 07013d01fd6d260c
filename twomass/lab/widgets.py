"""ipywidgets panels: a design explorer and a run browser.

Both keep their logic in plain methods (``update``, ``show_run``) so tests can
drive them from code: set a slider's ``value`` and read ``explorer.design``.
Figures are drawn into an ``Output`` with the inline backend (no ipympl needed).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from twomass.analysis.plots import DESIGN_FIGSIZE, chain_torque_limits, design_layout, plot_design, plot_run
from twomass.core.limits import check_step
from twomass.design.lp import OBJECTIVES, DesignProblem
from twomass.design.search import min_time
from twomass.plant.model import Parameters

__all__ = ["DesignExplorer", "ChainExplorer", "RunBrowser"]

#: The sliders: (name, label, unit, (low, high) as multiples of the starting value). The range is
#: built around the user's problem, whatever its plant, so no starting value is ever clamped.
_SLIDERS = (
    ("J1", "J1", "N·m·s²", (0.2, 5.0)),
    ("J2", "J2", "N·m·s²", (0.2, 5.0)),
    ("k", "k", "N·m/rad", (0.2, 5.0)),
    ("fc", "fc", "N·m", (0.0, 4.0)),
    ("fs", "fs", "N·m", (0.0, 4.0)),
    ("umax", "Umax", "N·m", (0.25, 4.0)),
    ("theta_f", "theta_f", "rad", (0.1, 5.0)),
    ("T", "T", "s", (0.2, 4.0)),
)

#: Positions per slider (its step is the range over this, rounded to one significant digit).
_POSITIONS = 400


def _decade(value: float) -> float:
    """The power of ten at or below ``value`` (> 0): the unit a slider shows its value in."""
    return 10.0 ** math.floor(math.log10(value))


def _slider_spec(name: str, values: dict) -> tuple[float, float, float, float]:
    """``(scale, low, high, step)`` of one slider, the last three in units of ``scale``.

    J1, J2, k, Umax, theta_f, T: from ``low x`` to ``high x`` their starting value; fc and fs
    share a scale and a range (from 0 to 4 times the larger; half of Umax for a frictionless
    plant); T is shown in ms and theta_f in rad.
    """
    ranges = {n: r for n, _, _, r in _SLIDERS}
    lo_x, hi_x = ranges.get(name) or ranges[name.rstrip("0123456789")]  # a chain's k2: k's range
    if name in ("fc", "fs"):
        top = max(values["fc"], values["fs"]) or 0.5 * values["umax"]
        scale = _decade(top)
        low, high = 0.0, hi_x * top / scale
    else:
        scale = {"theta_f": 1.0, "T": 1e-3}.get(name) or _decade(abs(values[name]))
        low, high = sorted((lo_x * values[name] / scale, hi_x * values[name] / scale))  # theta_f < 0 too
    raw = (high - low) / _POSITIONS
    step = float(f"{raw:.0e}")
    return scale, low, high, step


def _label(label: str, unit: str, scale: float) -> str:
    if unit == "s":
        return f"{label} (ms)"
    if scale == 1.0:
        return f"{label} ({unit})"
    return f"{label} (1e{round(math.log10(scale))} {unit})"


class _SliderPanel:
    """Sliders in SI units around a starting problem: built once, read and moved by name."""

    def _build_sliders(self, values: dict, specs) -> None:
        """One slider per ``(name, label, unit)`` of ``specs``, its range around ``values[name]`` (SI)."""
        import ipywidgets as w

        self.sliders, self._scale = {}, {}
        for name, label, unit in specs:
            scale, lo, hi, step = _slider_spec(name, values)
            s = w.FloatSlider(value=values[name] / scale, min=lo, max=hi, step=step,
                              description=_label(label, unit, scale), continuous_update=False,
                              readout_format=".3g", style={"description_width": "130px"},
                              layout=w.Layout(width="420px"))
            s.observe(self._changed, names="value")
            self.sliders[name] = s
            self._scale[name] = scale
        # (shown, SI) of every slider's last value set from code: the SI value is returned exactly
        # while the slider shows it (value / scale * scale need not round-trip)
        self._exact = {name: (self.sliders[name].value, float(values[name])) for name in self.sliders}

    def value(self, name: str) -> float:
        """Slider value in SI units (exactly the value given, until the slider is moved)."""
        shown, si = self._exact[name]
        v = self.sliders[name].value
        return si if v == shown else v * self._scale[name]

    def set(self, name: str, value: float) -> None:
        """Move slider ``name`` to ``value`` in SI units (N·m·s², N·m/rad, N·m, rad, s): redesigns.

        Raises
        ------
        ValueError
            When ``value`` lies outside the slider's range (a slider would clamp it silently).
        """
        s, scale = self.sliders[name], self._scale[name]
        if not (s.min * scale <= value <= s.max * scale):
            raise ValueError(
                f"{name} = {value!r} is outside the explorer's range {s.min * scale:.4g} … {s.max * scale:.4g} "
                "(built around the starting problem): start an explorer there"
            )
        self._exact[name] = (value / scale, float(value))
        s.value = value / scale

    def _changed(self, change) -> None:
        self.update()

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)


class DesignExplorer(_SliderPanel):
    """Sliders for the plant and the design; every change redesigns and redraws.

    Attributes
    ----------
    sliders : dict of ipywidgets.FloatSlider
    robust : ipywidgets.Checkbox
    robust_order : ipywidgets.Dropdown
        1 or 2: the order to which the sensitivities to k vanish (enabled with ``robust``).
    objective : ipywidgets.Dropdown
    design : Design
        The last design (possibly infeasible, with its reason).
    seconds : float
        Wall time of the last update (design and drawing), s.
    design_seconds : float
        The design's share of it, s.
    """

    def __init__(self, params: Parameters, *, theta_f: float, umax: float, T: float, draw: bool = True):
        import ipywidgets as w

        # the starting point is the user's problem (plant, rad, N·m, s): nothing defaults to Table I,
        # and the sliders' ranges are built around it (a plant of any size starts where it is)
        values = {**params.as_dict(), "umax": umax, "theta_f": theta_f, "T": T}
        DesignProblem(params, theta_f=theta_f, umax=umax)  # refuses a bad problem before any widget
        check_step(T)
        self._build_sliders(values, [(name, label, unit) for name, label, unit, _ in _SLIDERS])
        self.robust = w.Checkbox(value=False, description="robust to k")
        self.robust_order = w.Dropdown(options=[("order 1", 1), ("order 2", 2)], value=1, disabled=True,
                                       description="robust", layout=w.Layout(width="180px"))
        self.objective = w.Dropdown(options=list(OBJECTIVES), value="feasibility", description="objective")
        self.robust.observe(self._robust_changed, names="value")
        self.robust_order.observe(self._changed, names="value")
        self.objective.observe(self._changed, names="value")
        self.status = w.HTML()
        self.out = w.Output()
        self._draw = draw
        self._figure = None  # one figure for the explorer's life, redrawn in place
        self.png = b""
        self.design = None
        self.seconds = self.design_seconds = 0.0
        controls = w.VBox([*self.sliders.values(), w.HBox([self.robust, self.robust_order]), self.objective,
                           self.status])
        self.widget = w.HBox([controls, self.out])
        self.update()

    def _robust_changed(self, change) -> None:
        self.robust_order.disabled = not self.robust.value  # a nominal design has no order
        self.update()

    def problem(self) -> DesignProblem:
        v = {n: self.value(n) for n in self.sliders}
        params = Parameters(J1=v["J1"], J2=v["J2"], k=v["k"], fc=v["fc"], fs=max(v["fs"], v["fc"]))
        return DesignProblem(
            params,
            theta_f=v["theta_f"],
            umax=v["umax"],
            robust=("k",) if self.robust.value else (),
            robust_order=self.robust_order.value if self.robust.value else 1,
            objective=self.objective.value,
        )

    def update(self) -> None:
        """Redesign with the current values and redraw."""
        t0 = time.perf_counter()
        try:
            hint = self.design.tf if (self.design is not None and self.design.feasible) else None
            self.design = min_time(self.problem(), T=self.value("T"), tf_hint=hint)
            d = self.design
            if d.feasible:
                self.status.value = (
                    f"<b>tf = {d.tf:.4g} s</b> (N = {d.N}), {d.pulses} pulses, "
                    f"{d.lp_solves} LP solves; rigid-body bound {d.lower_bound_tf:.4g} s"
                )
            else:
                self.status.value = f"<b>no design</b>: {d.reason}"
        except ValueError as exc:
            self.design = None
            self.status.value = f"<b>bad input</b>: {exc}"
        self.design_seconds = time.perf_counter() - t0
        if self._draw:
            self.redraw()
        self.seconds = time.perf_counter() - t0
        self.status.value += f" <small>({self.seconds * 1e3:.0f} ms)</small>"

    def redraw(self) -> None:
        """Draw the design to a PNG and show it in the output area (any backend, no ipympl).

        A design like the last one drawn (feasible, the same kind) moves the existing artists' data
        and limits (:meth:`_move_artists`); anything else draws the panels anew on the one figure."""
        if self.design is None:
            return
        if self._figure is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            # outside pyplot (never shown or leaked by the inline backend), drawn at the PNG's own 72 dpi
            self._figure = Figure(figsize=DESIGN_FIGSIZE, dpi=72)
            FigureCanvasAgg(self._figure)
            design_layout(self._figure)
        if not self._move_artists():
            self._draw_afresh()
        self.png = _agg_png(self._figure)
        self.out.clear_output(wait=True)
        with self.out:
            from IPython.display import Image, display

            display(Image(data=self.png))

    def _draw_afresh(self) -> None:
        """Remove the artists, keep the axes (their tick objects are reused: cla would rebuild
        them), and draw the design with :func:`plot_design`."""
        import matplotlib

        axes = self._figure.axes
        for a in axes:
            for art in [*a.lines, *a.collections, *a.texts, *a.patches]:
                art.remove()
            if a.get_legend() is not None:
                a.get_legend().remove()
            a.relim()
            a.set_autoscale_on(True)
            a.set_prop_cycle(None)  # the same colours as a fresh figure
        # the title at its default height (y = 1) rather than placed clear of the top panel's x tick
        # labels, which this layout does not draw: matplotlib measures the row's tick labels to place
        # an automatic title (3 ms of a 70 ms draw, 60 paired draws); the same pixels (tested)
        with matplotlib.rc_context({"axes.titley": 1.0}):
            plot_design(self.design, ax=axes)
        self._drawn_kind = self.design.kind if self.design.feasible else None

    def _move_artists(self) -> bool:
        """The last drawing's lines given this design's data, the limits and title redone: what
        :func:`plot_design` would draw, without making its artists and legends again (they are
        most of a redraw). False where that cannot be (nothing drawn yet, an infeasible design or
        the last one, another kind: its legend's label)."""
        d = self.design
        if not d.feasible or getattr(self, "_drawn_kind", None) != d.kind:
            return False
        a0, a1, a2 = self._figure.axes
        t, p = d.t, d.problem
        step, umax, fs, tf0 = a0.lines
        step.set_data(t[:-1], d.u * 1e3)
        umax.set_ydata([p.umax * 1e3] * 2)
        fs.set_ydata([p.params.fs * 1e3] * 2)
        th1, th2, target, tf1 = a1.lines
        th1.set_data(t, d.x[:, 0])
        th2.set_data(t, d.x[:, 1])
        target.set_ydata([p.theta_f] * 2)
        spring, tf2 = a2.lines
        spring.set_data(t, d.spring_torque() * 1e3)
        for line in (tf0, tf1, tf2):
            line.set_xdata([d.tf] * 2)
        for a in (a0, a1, a2):
            a.relim()
            a.autoscale_view()
        a0.set_title(f"{d.kind}: tf = {d.tf:.4g} s, N = {d.N}, T = {d.T:g} s")
        return True


class ChainExplorer(_SliderPanel):
    """Sliders for a chain's move and every spring; every change redesigns (the chain LP, its least
    horizon proved, :func:`twomass.design.chain.min_time_chain`) and redraws
    (:func:`twomass.analysis.plots.plot_chain_design`).

    Attributes
    ----------
    sliders : dict of ipywidgets.FloatSlider
        ``theta_f`` (rad), ``umax`` (N·m), ``T`` (s) and ``k1`` … ``k(n−1)`` (N·m/rad).
    robust : ipywidgets.Dropdown
        0 nominal, 1 robust to every spring, 2 to second order.
    design : ChainDesign or None
        The last design (None after a bad input, which the status says).
    seconds, design_seconds : float
        Wall time of the last update and the design's share of it, s.
    """

    def __init__(self, chain, *, theta_f: float, umax: float, T: float, draw: bool = True):
        import ipywidgets as w

        from twomass.design.chain import ChainProblem

        ChainProblem(chain, theta_f, umax)  # refuses a bad problem before any widget
        check_step(T)
        self.chain = chain
        values = {"theta_f": theta_f, "umax": umax, "T": T, **{f"k{i}": v for i, v in enumerate(chain.k, 1)}}
        specs = [("theta_f", "theta_f", "rad"), ("umax", "Umax", "N·m"), ("T", "T", "s")]
        self._build_sliders(values, specs + [(f"k{i}", f"k{i}", "N·m/rad") for i in range(1, chain.n)])
        self.robust = w.Dropdown(options=[("nominal", 0), ("robust to every spring", 1), ("… to second order", 2)],
                                 value=0, description="design")
        self.robust.observe(self._changed, names="value")
        self.status, self.out = w.HTML(), w.Output()
        self._draw, self._figure, self.png = draw, None, b""
        self.design, self.seconds, self.design_seconds = None, 0.0, 0.0
        self.widget = w.HBox([w.VBox([*self.sliders.values(), self.robust, self.status]), self.out])
        self.update()

    def problem(self):
        """The :class:`~twomass.design.chain.ChainProblem` of the sliders."""
        from twomass.design.chain import ChainProblem
        from twomass.plant.chain import Chain

        c = self.chain
        k = tuple(self.value(f"k{i}") for i in range(1, c.n))
        chain = Chain(J=c.J, k=k, fc=c.fc, fs=c.fs, c=c.c, b=c.b)
        order = self.robust.value
        return ChainProblem(chain, self.value("theta_f"), self.value("umax"), robust=("k",) if order else (),
                            robust_order=max(order, 1))

    def update(self) -> None:
        """Redesign with the current values and redraw."""
        from twomass.design.chain import min_time_chain

        t0 = time.perf_counter()
        try:
            self.design = d = min_time_chain(self.problem(), self.value("T"))
            self.status.value = (f"<b>tf = {d.tf:.4g} s</b> (N = {d.N}), {len(d.trials)} LP solves; {d.certificate()}"
                                 if d.feasible else f"<b>no design</b>: {d.certificate()}")
        except ValueError as exc:
            self.design = None
            self.status.value = f"<b>bad input</b>: {exc}"
        self.design_seconds = time.perf_counter() - t0
        if self._draw and self.design is not None:
            self.redraw()
        self.seconds = time.perf_counter() - t0
        self.status.value += f" <small>({self.seconds * 1e3:.0f} ms)</small>"

    def redraw(self) -> None:
        """Draw the design on the explorer's one figure, to a PNG in the output area: a design of the
        same kind as the last one drawn moves the lines' data (:meth:`_move_artists`); anything
        else is drawn anew."""
        if self._figure is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._figure = Figure(figsize=(7.5, 6), dpi=72)
            FigureCanvasAgg(self._figure)
            self._figure.subplots(3, 1, sharex=True)
            self._figure.subplots_adjust(left=0.12, right=0.8, top=0.94, bottom=0.08, hspace=0.12)
            for a in self._figure.axes:
                a.locator_params(nbins=4)
        if not self._move_artists():
            for a in self._figure.axes:
                a.clear()
                a.locator_params(nbins=4)
            self.design.plot(ax=self._figure.axes)
            self._drawn = (self.design.feasible, self.design.problem.robust, self.design.problem.robust_order)
        self.png = _agg_png(self._figure)
        self.out.clear_output(wait=True)
        with self.out:
            from IPython.display import Image, display

            display(Image(data=self.png))


    def _move_artists(self) -> bool:
        """The last drawing's lines given this design's samples, limits and title redone: what
        :func:`~twomass.analysis.plots.plot_chain_design` would draw, without its legends and
        artists made again. False where that cannot be (nothing drawn, no design, another kind)."""
        import numpy as np

        d = self.design
        if not d.feasible or getattr(self, "_drawn", None) != (True, d.problem.robust, d.problem.robust_order):
            return False
        n, pr = d.problem.chain.n, d.problem
        a0, a1, a2 = self._figure.axes
        t = np.arange(d.N + 1) * d.T
        step, umax, fs, tf0 = a0.lines
        step.set_data(t[:-1], np.asarray(d.u) * 1e3)
        umax.set_ydata([pr.umax * 1e3] * 2)
        fs.set_ydata([pr.chain.fs[0] * 1e3] * 2)
        for i, line in enumerate(a1.lines[:n]):
            line.set_data(t, d.x[:, i])
        a1.lines[n].set_ydata([pr.theta_f] * 2)
        springs = pr.chain.spring_torques(d.x)
        for i, line in enumerate(a2.lines[: n - 1]):
            line.set_data(t, springs[:, i] * 1e3)
        for line in (tf0, a1.lines[-1], a2.lines[-1]):
            line.set_xdata([d.tf] * 2)
        for a in (a0, a1, a2):
            a.relim()
            a.autoscale_view()
        a0.set_ylim(*chain_torque_limits(pr.umax))
        title = a0.get_title()
        a0.set_title(title[: title.index(": tf = ")] + f": tf = {d.tf:.4g} s, N = {d.N}, T = {d.T:g} s")
        return True

def _figure_png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72)
    return buf.getvalue()


def _agg_png(fig) -> bytes:
    """Render an Agg-backed figure and encode it as PNG with light compression (fast), bytes."""
    import io

    import numpy as np
    from PIL import Image

    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    buf = io.BytesIO()
    Image.fromarray(rgba[..., :3]).save(buf, format="png", compress_level=1)
    return buf.getvalue()


def _png(make) -> bytes:
    import matplotlib.pyplot as plt

    fig = make()
    try:
        return _figure_png(fig)
    finally:
        plt.close(fig)


class RunBrowser:
    """Pick a run set and a run; see both angles, the torque and the spring torque."""

    def __init__(self, root: str | Path = "data/runs"):
        import ipywidgets as w

        from twomass.storage.runs import RunSetError, load

        self._load, self._error = load, RunSetError
        self.root = Path(root)
        sets = (
            sorted(p.name for p in self.root.glob("*") if (p / "runset.json").exists())
            if self.root.is_dir()
            else []
        )
        self.set_choice = w.Dropdown(options=sets, description="run set")
        self.run_choice = w.IntSlider(min=0, max=0, description="run")
        self.info = w.HTML()
        self.out = w.Output()
        self.png = b""
        self.runset = None
        self.set_choice.observe(lambda c: self.open_set(), names="value")
        self.run_choice.observe(lambda c: self.show_run(), names="value")
        self.widget = w.VBox([w.HBox([self.set_choice, self.run_choice]), self.info, self.out])
        if sets:
            self.open_set()

    def open_set(self) -> None:
        try:
            self.runset = self._load(self.root / self.set_choice.value)
        except self._error as exc:
            self.runset = None
            self.info.value = f"<b>cannot load</b>: {exc}"
            return
        self.run_choice.max = max(len(self.runset.runs) - 1, 0)
        self.show_run()

    def show_run(self) -> None:
        if self.runset is None or not self.runset.runs:
            return
        r = self.runset.runs[self.run_choice.value]
        state = "complete" if r.complete else f"INCOMPLETE: {r.meta.get('reason')}"
        self.info.value = f"run {r.index}: {len(r.data)} samples, {state}"

        def make():
            return plot_run(self.runset, r.index).figure

        self.png = _png(make)
        self.out.clear_output(wait=True)
        with self.out:
            from IPython.display import Image, display

            display(Image(data=self.png))

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)
