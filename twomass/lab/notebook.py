"""The set-up every notebook of the series shares: where data and figures go.

>>> ws = Workspace("../data", figures=None)   # doctest: +SKIP
>>> ws.save(fig, "02_history")                # written only when figures is set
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

    def save(self, fig, name: str, dpi: int = 110) -> Path | None:
        """Write ``fig`` as ``<figures>/<name>.png``; returns the path (None when not saving)."""
        if self.figures is None:
            return None
        path = self.figures / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        return path

    def fresh(self, path) -> Path:
        """``path`` if nothing is there yet, else ``path_2``, ``path_3``, ...: a folder no earlier run used."""
        path = Path(path)
        candidate, n = path, 1
        while candidate.exists():
            n += 1
            candidate = path.with_name(f"{path.name}_{n}")
        return candidate

    def describe(self) -> str:
        import twomass

        where = self.figures if self.figures is not None else "not saved"
        return f"twomass {twomass.__version__}; data in {self.data}; figures: {where}"
