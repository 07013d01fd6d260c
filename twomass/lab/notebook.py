"""The set-up every notebook of the series shares: where data and figures go.

>>> ws = Workspace("../data", figures=None)   # doctest: +SKIP
>>> ws.save(fig, "02_history")                # shown in the page; written only when figures is set

A figure is shown in the notebook as a PNG whatever the backend (a batch run uses Agg, where
matplotlib shows nothing by itself), and the paths a notebook prints are relative to the
notebook's folder: an executed page names no folder of the machine that built it.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["Workspace"]


class Workspace:
    """Folders of one notebook run: run sets under ``data/runs``, figures (optional).

    Parameters
    ----------
    data : path-like
        Where run sets and identified parameters go (created).
    figures : path-like, optional
        Where :meth:`save` writes PNG figures (created); None: figures are not saved.
    """

    def __init__(self, data, figures=None):
        from twomass.core.threads import limit_process

        limit_process()  # one BLAS thread: the kernel beside a browser and the notebook's own work
        self.data = Path(data)
        (self.data / "runs").mkdir(parents=True, exist_ok=True)
        self.figures = Path(figures) if figures else None
        if self.figures is not None:
            self.figures.mkdir(parents=True, exist_ok=True)

    def save(self, fig, name: str, dpi: int = 110) -> None:
        """Show ``fig`` in the notebook and write it as ``<figures>/<name>.png`` (when saving).

        The figure is shown as the same PNG that is written (so the page and the file agree),
        then closed, so that the inline backend does not show it a second time.
        """
        import io

        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
        png = buffer.getvalue()
        if self.figures is not None:
            (self.figures / f"{name}.png").write_bytes(png)
        _show_png(png)
        _close(fig)

    def fresh(self, path) -> Path:
        """``path`` if nothing is there yet, else ``path_2``, ``path_3``, ...: a folder no earlier run used."""
        path = Path(path)
        candidate, n = path, 1
        while candidate.exists():
            n += 1
            candidate = path.with_name(f"{path.name}_{n}")
        return candidate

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
