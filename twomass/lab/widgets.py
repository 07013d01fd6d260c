"""ipywidgets panels: a design explorer and a run browser.

Both keep their logic in plain methods (``update``, ``show_run``) so tests can
drive them from code: set a slider's ``value`` and read ``explorer.design``.
Figures are drawn into an ``Output`` with the inline backend (no ipympl needed).
"""

from __future__ import annotations

import time
from pathlib import Path

from twomass.analysis.plots import DESIGN_FIGSIZE, design_layout, plot_design, plot_run
from twomass.design.lp import OBJECTIVES, DesignProblem
from twomass.design.search import min_time
from twomass.plant.model import Parameters

__all__ = ["DesignExplorer", "RunBrowser"]

#: slider fields: (name, description, scale shown, min, max, step) in display units
_SLIDERS = (
    ("J1", "J1 (1e-5 N·m·s²)", 1e-5, 0.3, 5.0, 0.05),
    ("J2", "J2 (1e-5 N·m·s²)", 1e-5, 1.0, 20.0, 0.1),
    ("k", "k (1e-2 N·m/rad)", 1e-2, 0.2, 5.0, 0.05),
    ("fc", "fc (1e-4 N·m)", 1e-4, 0.0, 15.0, 0.1),
    ("fs", "fs (1e-4 N·m)", 1e-4, 0.0, 30.0, 0.1),
    ("umax", "Umax (1e-3 N·m)", 1e-3, 1.0, 8.0, 0.05),
    ("theta_f", "theta_f (rad)", 1.0, 0.1, 5.0, 0.05),
    ("T", "T (ms)", 1e-3, 1.0, 20.0, 0.5),
)


class DesignExplorer:
    """Sliders for the plant and the design; every change redesigns and redraws.

    Attributes
    ----------
    sliders : dict of ipywidgets.FloatSlider
    robust : ipywidgets.Checkbox
    objective : ipywidgets.Dropdown
    design : Design
        The last design (possibly infeasible, with its reason).
    seconds : float
        Wall time of the last update (design and drawing), s.
    """

    def __init__(self, params: Parameters, *, theta_f: float, umax: float, T: float, draw: bool = True):
        import ipywidgets as w

        # the starting point is the user's problem (plant, rad, N·m, s): nothing defaults to Table I
        values = {**params.as_dict(), "umax": umax, "theta_f": theta_f, "T": T}
        self.sliders = {}
        for name, desc, scale, lo, hi, step in _SLIDERS:
            s = w.FloatSlider(
                value=values[name] / scale,
                min=lo,
                max=hi,
                step=step,
                description=desc,
                continuous_update=False,
                readout_format=".3g",
                style={"description_width": "130px"},
                layout=w.Layout(width="420px"),
            )
            s.observe(self._changed, names="value")
            self.sliders[name] = s
        self._scale = {name: scale for name, _, scale, *_ in _SLIDERS}
        self.robust = w.Checkbox(value=False, description="robust to k")
        self.objective = w.Dropdown(options=list(OBJECTIVES), value="feasibility", description="objective")
        self.robust.observe(self._changed, names="value")
        self.objective.observe(self._changed, names="value")
        self.status = w.HTML()
        self.out = w.Output()
        self._draw = draw
        self._figure = None  # one figure for the explorer's life, redrawn in place
        self.png = b""
        self.design = None
        self.seconds = 0.0
        controls = w.VBox([*self.sliders.values(), w.HBox([self.robust, self.objective]), self.status])
        self.widget = w.HBox([controls, self.out])
        self.update()

    def value(self, name: str) -> float:
        """Slider value in SI units."""
        return self.sliders[name].value * self._scale[name]

    def _changed(self, change) -> None:
        self.update()

    def problem(self) -> DesignProblem:
        v = {n: self.value(n) for n in self.sliders}
        params = Parameters(J1=v["J1"], J2=v["J2"], k=v["k"], fc=v["fc"], fs=max(v["fs"], v["fc"]))
        return DesignProblem(
            params,
            theta_f=v["theta_f"],
            umax=v["umax"],
            robust=("k",) if self.robust.value else (),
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
        if self._draw:
            self.redraw()
        self.seconds = time.perf_counter() - t0
        self.status.value += f" <small>({self.seconds * 1e3:.0f} ms)</small>"

    def redraw(self) -> None:
        """Draw the design to a PNG and show it in the output area (any backend, no ipympl)."""
        if self.design is None:
            return
        if self._figure is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            # outside pyplot (never shown or leaked by the inline backend), drawn at the PNG's own 72 dpi
            self._figure = Figure(figsize=DESIGN_FIGSIZE, dpi=72)
            FigureCanvasAgg(self._figure)
            design_layout(self._figure)
        axes = self._figure.axes
        for a in axes:  # remove the artists, keep the axes: their tick objects are reused (cla would rebuild them)
            for art in [*a.lines, *a.collections, *a.texts, *a.patches]:
                art.remove()
            if a.get_legend() is not None:
                a.get_legend().remove()
            a.relim()
            a.set_autoscale_on(True)
            a.set_prop_cycle(None)  # the same colours as a fresh figure
        plot_design(self.design, ax=axes)
        self.png = _agg_png(self._figure)
        self.out.clear_output(wait=True)
        with self.out:
            from IPython.display import Image, display

            display(Image(data=self.png))

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)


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
