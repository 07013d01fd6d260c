"""Executed notebooks are regression tests: the whole series, quick mode, in order."""

import subprocess
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent


def test_notebooks_are_committed_without_outputs():
    for p in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(p, as_version=4)
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), p.name
        tags = [c.metadata.get("tags", []) for c in nb.cells]
        assert ["parameters"] in tags, f"{p.name} has no parameters cell"


def test_notebook_sources_are_generated():
    """The .ipynb files are what scripts/make_notebooks.py writes (edit there)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import make_notebooks

    for name, cells in make_notebooks.NOTEBOOKS.items():
        nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
        assert [c.source for c in nb.cells] == [src for _, src in cells], name


def test_series_runs_in_quick_mode(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "run_notebooks.py"),
            "--quick",
            "--out",
            str(tmp_path / "report"),
            "--data",
            str(tmp_path / "data"),
        ],
        capture_output=True,
        text=True,
        timeout=1500,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    for name in (
        "01_system_identification",
        "02_lp_design",
        "03_robust_design",
        "04_hardware_runs",
        "05_analysis",
    ):
        html = tmp_path / "report" / f"{name}.html"
        assert html.stat().st_size > 50_000, name
        nb = nbformat.read(tmp_path / "report" / f"{name}.ipynb", as_version=4)
        text = "".join(
            o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
        )
        assert "checks passed" in text, name
    assert (tmp_path / "data" / "identified.toml").exists()
    assert len(list((tmp_path / "data" / "runs" / "robust").glob("run_*.csv"))) == 3
    assert len(list((tmp_path / "report" / "figures").glob("*.png"))) >= 10
