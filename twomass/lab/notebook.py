"""The set-up every notebook of the series shares: where data and figures go.

>>> ws = Workspace("../data", figures=None)   # doctest: +SKIP
>>> ws.save(fig, "02_history")                # shown in the page; written only when figures is set

A figure is shown in the notebook as a PNG whatever the backend (a batch run uses Agg, where
matplotlib shows nothing by itself), and the paths a notebook prints are relative to the
notebook's folder: an executed page names no folder of the machine that built it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Move", "Workspace", "read_move"]


@dataclass(frozen=True)
class Move:
    """The plant and the move a notebook series is run for.

    Attributes
    ----------
    plant : Parameters
    theta_f : float
        Target angle, rad.
    umax : float
        Torque limit, N·m.
    T : float
        LP step, s (the ``[design]`` table's ``T``, else its hardware period).
    period : float
        Hardware period, s (``hardware_period``, else ``T``).
    source : str
        ``"preset table1"`` or ``"file NAME.toml"``: said on every page.
    name : str
        The plant's ``name`` in its file (else the file's stem).
    description : str
        The plant's ``description`` in its file ("" when it has none).
    """

    plant: object
    theta_f: float
    umax: float
    T: float
    period: float
    source: str
    name: str = ""
    description: str = ""

    @property
    def table1(self) -> bool:
        """The paper's plant and move: the checks that hold only for Table I apply."""
        return self.source == "preset table1"

    @property
    def chain(self) -> bool:
        """The plant is a chain of more than two disks (:class:`twomass.plant.chain.Chain`)."""
        return hasattr(self.plant, "natural_frequencies") and getattr(self.plant, "n", 2) > 2

    def describe(self) -> str:
        from twomass.core.quantity import fmt

        about = f" — {self.description}" if self.description else ""
        shown = self.plant.describe() if self.chain else self.plant
        return (
            f"plant {self.name!r}{about} ({self.source}): {shown}\nmove: θf {fmt(self.theta_f, 'rad')}, "
            f"Umax {fmt(self.umax, 'N·m')}, LP step {fmt(self.T * 1e3, 'ms')}, "
            f"hardware period {fmt(self.period * 1e3, 'ms')}"
        )

    @property
    def caption(self) -> str:
        """One line naming the plant and the move, above every figure of a page."""
        from twomass.core.quantity import fmt

        disks = f" ({self.plant.n} disks)" if self.chain else ""
        return f"plant {self.name}{disks}: θf = {fmt(self.theta_f, 'rad')}, Umax = {fmt(self.umax, 'N·m')}"


def read_move(plant_file=None) -> Move:
    """The move of a plant file (its ``[design]`` table: ``theta_f``, ``umax``, and ``T`` or
    ``hardware_period``), or Table I's when ``plant_file`` is None.

    Raises
    ------
    ValueError
        A file without one of the values, naming the key and the file (no value falls back to
        Table I's).
    """
    from twomass.plant.model import Parameters, design_table, preset_path
    from twomass.plant.model import plant_file as read_plant_file

    path = preset_path("table1") if plant_file is None else Path(plant_file)
    if _is_chain(path):
        return _chain_move(path)
    plant, design = Parameters.from_toml(path), design_table(path)
    source = "preset table1" if plant_file is None else f"file {path.name}"
    record = read_plant_file(path)
    T, period = _steps(design, plant_file)
    return Move(plant, design["theta_f"], design["umax"], T, period, source, record.name or path.stem, record.description or "")


def _steps(design: dict, where) -> tuple[float, float]:
    """``(T, period)`` of a ``[design]`` table (s), after checking it holds the move: ``theta_f``,
    ``umax`` and ``T`` or ``hardware_period``; ValueError naming the key and the file."""
    for key in ("theta_f", "umax"):
        if key not in design:
            raise ValueError(f"plant file {where}: [design] has no {key}; the notebooks need the move")
    if "T" not in design and "hardware_period" not in design:
        raise ValueError(f"plant file {where}: [design] has neither T nor hardware_period (s)")
    T = design.get("T", design.get("hardware_period"))
    return T, design.get("hardware_period", T)


def _is_chain(path: Path) -> bool:
    from twomass.core.schema.base import read_toml
    from twomass.core.schema.chain import is_chain

    data = read_toml(path, "params file")
    return is_chain(data) and len(data["J"]) > 2


def _chain_move(path: Path) -> Move:
    """The move of a chain plant file (more than two disks): its :class:`~twomass.plant.chain.Chain`."""
    from twomass.core.schema.base import read_toml
    from twomass.plant.chain import read_chain

    chain, design, name = read_chain(path)
    T, period = _steps(design, path)
    description = read_toml(path, "params file").get("description", "")
    return Move(chain, design["theta_f"], design["umax"], T, period, f"file {path.name}", name, description)


class Workspace:
    """Folders of one notebook run: run sets under ``data/runs``, figures (optional).

    Parameters
    ----------
    data : path-like
        Where run sets and identified parameters go (created).
    figures : path-like, optional
        Where :meth:`save` writes PNG figures (created); None: figures are not saved.
    """

    def __init__(self, data, figures=None, name: str | None = None):
        from twomass.core.threads import limit_process

        self.name = name  # the notebook's, for the results it keeps (keep)
        limit_process()  # one BLAS thread: the kernel beside a browser and the notebook's own work
        self.data = Path(data)
        (self.data / "runs").mkdir(parents=True, exist_ok=True)
        self.move = None  # the plant and move (problem), named above every figure
        self.figures = Path(figures) if figures else None
        if self.figures is not None:
            self.figures.mkdir(parents=True, exist_ok=True)

    def save(self, fig, name: str, dpi: int = 110) -> None:
        """Show ``fig`` in the notebook and write it as ``<figures>/<name>.png`` (when saving).

        The figure is shown as the same PNG that is written (so the page and the file agree),
        then closed, so that the inline backend does not show it a second time.
        """
        import io

        from twomass.analysis.plots import caption

        if self.move is not None:
            caption(fig, self.move.caption)
        self.check(fig, name)
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")  # nothing clipped
        png = buffer.getvalue()
        if self.figures is not None:
            (self.figures / f"{name}.png").write_bytes(png)
        _show_png(png)
        _close(fig)

    def check(self, fig, name: str) -> list:
        """The figure contract's problems of ``fig`` (:func:`~twomass.analysis.figure_check.check_figure`).

        Each is printed as one line under the figure. With ``TWOMASS_FIGURE_CHECK`` naming a file
        (the test suite does), one JSON line per figure is appended to it: the notebook, the
        figure and its problems.
        """
        import os

        from twomass.analysis.figure_check import check_figure

        problems = [str(p) for p in check_figure(fig)]
        for p in problems:
            print(f"figure {name}: {p}")
        record = os.environ.get("TWOMASS_FIGURE_CHECK")
        if record:
            line = json.dumps({"notebook": self.name, "figure": name, "problems": problems})
            with open(record, "a", encoding="utf-8") as f:
                f.write(line + "\n")
        return problems

    def fresh(self, path) -> Path:
        """``path`` if nothing is there yet, else ``path_2``, ``path_3``, ...: a folder no earlier run used."""
        path = Path(path)
        candidate, n = path, 1
        while candidate.exists():
            n += 1
            candidate = path.with_name(f"{path.name}_{n}")
        return candidate

    def problem(self, plant_file=None) -> Move:
        """The plant and move of this run (:func:`read_move`); every figure :meth:`save` shows
        names them from now on."""
        self.move = read_move(plant_file)
        return self.move

    def keep(self, label: str, value, unit: str = "") -> None:
        """Keep one key result (SI ``value`` in ``unit``) for the report's index page:
        ``<home>/results/<name>.json``, one file per notebook (two notebooks run at once)."""
        if self.figures is None or self.name is None:
            return
        folder = self.home / "results"
        folder.mkdir(exist_ok=True)
        path = folder / f"{self.name}.json"
        kept = json.loads(path.read_text()) if path.exists() else []
        kept = [k for k in kept if k["label"] != label] + [{"label": label, "value": value, "unit": unit}]
        path.write_text(json.dumps(kept, indent=1))

    def result(self, sentence: str) -> str:
        """The page's result, one or two sentences with their numbers: shown as the page's last
        paragraph (in the one notation, :func:`twomass.core.symbols.plain`) and kept for the
        report's index (:meth:`keep`, label ``"result"``)."""
        from twomass.core.symbols import plain

        sentence = plain(sentence.strip())
        try:
            from IPython import get_ipython
            from IPython.display import Markdown, display
        except ImportError:
            print(f"Result. {sentence}")
        else:
            if get_ipython() is not None:
                display(Markdown(f"**Result.** {sentence}"))
            else:
                print(f"Result. {sentence}")
        self.keep("result", sentence)
        return sentence

    def shown(self, path) -> str:
        """``path`` as a page prints it: relative to the folder that holds both the data and the
        figures (a report's folder, where its pages are), else to the notebook's folder."""
        return shown_path(path, self.home)

    @property
    def home(self) -> Path:
        """The folder paths are shown from: the report's (data and figures side by side), or cwd."""
        import os

        if self.figures is None:
            return Path.cwd()
        common = Path(os.path.commonpath([self.data.resolve(), self.figures.resolve()]))
        return common if common != Path(common.anchor) else Path.cwd()

    def describe(self) -> str:
        import twomass

        where = self.shown(self.figures) if self.figures is not None else "not saved"
        return f"twomass {twomass.__version__}; data in {self.shown(self.data)}; figures: {where}"


def shown_path(path, home=None) -> str:
    """``path`` as a page shows it: relative to ``home`` (default the working folder), never
    absolute; a path outside ``home`` is shown by its last two parts."""
    import os

    path = Path(path).resolve()
    home = Path(home or Path.cwd()).resolve()
    if path == home or home in path.parents:
        return os.path.relpath(path, home)
    return str(Path(*path.parts[-2:]))


def _show_png(png: bytes) -> None:
    """Display a PNG in the running notebook (nothing outside IPython)."""
    try:
        from IPython import get_ipython
        from IPython.display import Image, display
    except ImportError:
        return
    if get_ipython() is not None:
        display(Image(data=png, format="png"))


def _close(fig) -> None:
    """Release a pyplot figure (a bare Figure needs nothing)."""
    import matplotlib.pyplot as plt

    number = getattr(fig, "number", None)
    if number is not None and plt.fignum_exists(number):
        plt.close(fig)
