"""Executed notebooks are regression tests: the whole series, quick mode, in order."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import jupytext
import nbformat
import pytest

pytestmark = [pytest.mark.notebooks, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent


def _sources():
    return sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py"))


def test_notebooks_are_percent_scripts_with_a_parameters_cell():
    paths = _sources()
    assert [p.name[:2] for p in paths] == ["01", "02", "03", "04", "05", "06", "07", "08"]
    for p in paths:
        nb = jupytext.read(p)
        assert nb.metadata["jupytext"]["text_representation"]["format_name"] == "percent", p.name
        tags = [c.metadata.get("tags", []) for c in nb.cells]
        assert tags.count(["parameters"]) == 1, f"{p.name} needs one parameters cell"
        code = [c.source for c in nb.cells if c.cell_type == "code"]
        assert code[-1].startswith("# checks"), f"{p.name} must end with its checks"


def test_no_notebook_outputs_are_committed():
    """The .py sources carry no outputs; paired .ipynb files stay out of git."""
    tracked = subprocess.run(
        ["git", "ls-files", "notebooks"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    assert tracked and not [t for t in tracked if t.endswith(".ipynb")], tracked


def test_two_at_a_time_keeps_the_order_the_data_needs():
    """make report runs two notebooks at once: one that reads another's runs waits for it."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import run_notebooks as rn
    finally:
        sys.path.pop(0)
    assert sorted(rn.PRIORITY) == [p.name[:2] for p in _sources()]
    assert rn.startable(["04", "05", "06", "07"], {}) == ["04", "07"]
    assert rn.startable(["05", "06", "07"], {"04": None}) == ["07"]  # 04 still running
    assert rn.startable(["05", "06"], {"07": None}) == ["05", "06"]
    assert rn.NEEDS["05"] == {"04"} and rn.NEEDS["06"] == {"04"}  # both load DATA/runs of 04


def test_series_runs_in_quick_mode(tmp_path):
    """The series as make report runs it (two at a time), in quick mode."""
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "run_notebooks.py"),
            "--jobs",
            "2",
            "--quick",
            "--out",
            str(tmp_path / "report"),
            "--data",
            str(tmp_path / "data"),
        ],
        capture_output=True,
        text=True,
        timeout=1500,
        env={**os.environ, "TWOMASS_FIGURE_CHECK": str(tmp_path / "figures.jsonl")},
    )
    assert r.returncode == 0, r.stderr[-3000:]
    for name in (
        "01_system_identification",
        "02_lp_design",
        "03_robust_design",
        "04_hardware_runs",
        "05_analysis",
        "06_design_maps",
        "07_closed_loop",
        "08_feedback",
    ):
        html = tmp_path / "report" / f"{name}.html"
        assert html.stat().st_size > 50_000, name
        nb = nbformat.read(tmp_path / "report" / f"{name}.ipynb", as_version=4)
        text = "".join(
            o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
        )
        assert "checks passed" in text, name
        assert re.search(r"\d", result_line(nb)), f"{name} ends without a result in numbers"
        assert not report_clutter(nb), (name, report_clutter(nb))
        # every page shows its figures, prints no raw float and names no folder of this machine
        assert figures_shown(nb) >= 1, f"{name} shows no figure"
        assert "<img" in html.read_text(), f"{name}.html shows no figure"
        assert not raw_numbers(nb), (name, raw_numbers(nb)[:5])
        assert not machine_paths(nb, (str(ROOT), str(tmp_path))), (name, machine_paths(nb, (str(ROOT), str(tmp_path))))
    assert (tmp_path / "data" / "identified.toml").exists()
    assert len(list((tmp_path / "data" / "runs" / "robust").glob("run_*.csv"))) == 3
    assert len(list((tmp_path / "report" / "figures").glob("*.png"))) >= 10
    assert_figures_keep_the_contract(tmp_path / "figures.jsonl", at_least=30)


def assert_figures_keep_the_contract(checked: Path, at_least: int) -> None:
    """Every figure the pages showed (one JSON line each, written by ``Workspace.check``) has no
    overlapping or clipped text, no axis without a label, no legend over data, one notation."""
    records = [json.loads(line) for line in checked.read_text().splitlines()]
    assert len(records) >= at_least, f"only {len(records)} figures were checked"
    bad = [f"{r['notebook']}/{r['figure']}: {p}" for r in records for p in r["problems"]]
    assert not bad, "\n".join(bad)


#: What a reader should not meet in a report: numpy scalar reprs, default object reprs, progress bars.
CLUTTER = ("np.float64(", "np.int64(", " object at 0x", "it/s]", "s/it]", "█")


def report_clutter(nb) -> list[str]:
    """Outputs of an executed notebook that hold any of :data:`CLUTTER` (stream text and text/plain)."""
    found = []
    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            text = o.get("text", "") + str(o.get("data", {}).get("text/plain", ""))
            found += [f"{mark!r} in: {text.strip()[:120]}" for mark in CLUTTER if mark in text]
    return found


def _texts(nb) -> list[str]:
    """Every text a reader sees in a notebook's outputs: streams, plain text, Markdown, HTML."""
    out = []
    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            data = o.get("data", {})
            out.append(o.get("text", "") + str(o.get("evalue", "")))
            out += [str(data[kind]) for kind in ("text/plain", "text/markdown", "text/html") if kind in data]
    return out


def result_line(nb) -> str:
    """The page's result (``Workspace.result``): the last output before its checks; "" if none."""
    said = [t for t in _texts(nb) if t.startswith("**Result.** ")]
    return said[-1] if said else ""


def figures_shown(nb) -> int:
    """Figures a notebook shows in its page (PNG outputs)."""
    return sum(
        "image/png" in o.get("data", {})
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
    )


#: A decimal number standing alone (not part of a name, a hash or a longer number).
NUMBER = re.compile(r"(?<![\w.])[-+]?(\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def significant_digits(mantissa: str) -> int:
    """Digits of ``"0.0023393207"`` that carry information (7 here; ``"200.0000"``: 7 as printed)."""
    return len(mantissa.replace(".", "").lstrip("0"))


def raw_numbers(nb, limit: int = 6) -> list[str]:
    """Numbers in the outputs printed with more than ``limit`` significant digits (integers and
    counts too: ``"200.0000"`` is a count printed as a float)."""
    found = []
    for text in _texts(nb):
        text = re.sub(r"<style.*?</style>", "", text, flags=re.S)
        for m in NUMBER.finditer(text):
            if "." in m.group(1) and significant_digits(m.group(1)) > limit:
                found.append(m.group(0))
    return found


def machine_paths(nb, roots) -> list[str]:
    """Outputs naming a folder of the machine that ran the notebook (any of ``roots``, or a
    ``PosixPath`` repr)."""
    return [t.strip()[:160] for t in _texts(nb) if "PosixPath(" in t or any(r in t for r in roots)]


def test_a_report_for_a_plant_that_is_not_table_1(tmp_path):
    """``twomass report --params`` on the light-load plant: every page names that plant and its
    2.5 rad move, shows its figures, prints no raw float and no machine path; the index links
    every page and shows the key results with their units."""
    out = tmp_path / "light"
    plant = ROOT / "docs" / "examples" / "light_plant.toml"
    checked = tmp_path / "figures.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "report", "--params", str(plant), "--out", str(out), "--quick"],
        capture_output=True,
        text=True,
        timeout=1500,
        env={**os.environ, "TWOMASS_FIGURE_CHECK": str(checked)},
    )
    assert r.returncode == 0, r.stderr[-3000:]
    pages = sorted(out.glob("[0-9][0-9]_*.ipynb"))
    assert [p.name[:2] for p in pages] == ["01", "02", "03", "04", "05", "06", "07", "08"]
    for p in pages:
        nb = nbformat.read(p, as_version=4)
        text = "\n".join(_texts(nb))
        lines = text.splitlines()
        said = "plant 'light' — Light-load two-mass plant (not Table I): J2 < J1, a soft spring (file light_plant.toml): J1 0.00031"
        assert any(line.startswith(said) for line in lines), p.name
        assert any(line.startswith("move: θf 2.5 rad, Umax 8 mN·m") for line in lines), p.name
        assert figures_shown(nb) >= 1, p.name
        assert re.search(r"\d", result_line(nb)), f"{p.name} ends without a result in numbers"
        assert not raw_numbers(nb), (p.name, raw_numbers(nb)[:5])
        assert not machine_paths(nb, (str(ROOT), str(tmp_path))), p.name
    index = (out / "index.html").read_text()
    assert "light_plant.toml" in index and "plant light, θf 2.5 rad, Umax 8 mN·m" in index
    assert_figures_keep_the_contract(checked, at_least=30)
    assert all(f'href="{p.with_suffix(".html").name}"' in index for p in pages)
    assert "nominal tf at the hardware period" in index and " s</td>" in index
    assert index.count("<b>Result.</b>") == 8
    runs = json.loads((out / "data" / "runs" / "robust" / "runset.json").read_text())
    assert runs["virtual_rig"]["model_plant"]["J1"] == 3.1e-4  # the runs were of that plant


@pytest.mark.parametrize("example", ["three_disk", "four_disk"])
def test_a_report_for_a_chain_names_its_disks_on_every_page(tmp_path, example):
    """``twomass report --params`` on a chain runs the chain's series (notebooks/chain/): design,
    runs on the virtual rig with one encoder per disk, feedback and identification; every page
    names the n disks, shows figures that keep the contract and ends with a result in numbers."""
    out = tmp_path / example
    plant = ROOT / "docs" / "examples" / f"{example}.toml"
    checked = tmp_path / "figures.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "report", "--params", str(plant), "--out", str(out), "--quick"],
        capture_output=True, text=True, timeout=900, env={**os.environ, "TWOMASS_FIGURE_CHECK": str(checked)},
    )
    assert r.returncode == 0, r.stderr[-3000:]
    n = {"three_disk": 3, "four_disk": 4}[example]
    pages = sorted(out.glob("[0-9][0-9]_*.ipynb"))
    assert [p.name for p in pages] == ["01_chain_design.ipynb", "02_chain_runs.ipynb", "03_chain_feedback.ipynb"]
    for p in pages:
        nb = nbformat.read(p, as_version=4)
        text = "\n".join(_texts(nb))
        assert f"{n} disks: J " in text, p.name
        assert figures_shown(nb) >= 1, p.name
        assert re.search(r"\d", result_line(nb)) and f"{n} disks" in result_line(nb), p.name
        assert not raw_numbers(nb), (p.name, raw_numbers(nb)[:5])
        assert not machine_paths(nb, (str(ROOT), str(tmp_path))), p.name
    index = (out / "index.html").read_text()
    assert f"{example}.toml" in index and f"{n} disks" in index and index.count("<b>Result.</b>") == 3
    assert_figures_keep_the_contract(checked, at_least=6)
    runs = json.loads((out / "data" / "runs" / "chain_nominal" / "runset.json").read_text())
    assert runs["n_disks"] == n and runs["source"] == "rig"


def test_report_refuses_before_any_notebook_starts(tmp_path, cli):
    bad = tmp_path / "no_design.toml"
    bad.write_text("J1 = 3.1e-4\nJ2 = 1.6e-4\nk = 0.035\nfc = 1.2e-3\nfs = 2.0e-3\n")
    r = cli("report", "--params", bad, "--out", tmp_path / "r")
    assert r.returncode == 2 and "[design] has no theta_f" in r.stderr and not (tmp_path / "r").exists()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "index.html").write_text("an earlier report")
    r = cli("report", "--out", tmp_path / "full")
    assert r.returncode == 2 and "never written over" in r.stderr
    assert (tmp_path / "full" / "index.html").read_text() == "an earlier report"
