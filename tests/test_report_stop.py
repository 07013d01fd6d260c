"""``twomass report`` stopped and finished: SIGINT or SIGTERM stops it within seconds with every
notebook worker and kernel, one line says how to finish, and ``--resume`` runs only the rest.
A two-notebook series stands in for the real one (01 sleeps until a file says otherwise)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.notebooks, pytest.mark.slow]

NOTEBOOK = '''# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% tags=["parameters"]
PLANT = None
PORT = None
QUICK = False
DATA = "data"
FIGURES = None
WIDGETS = False

# %%
import time
from pathlib import Path

while not Path("{name}.go").exists():
    time.sleep(0.1)
print("{name} done")
'''


def _series(folder: Path) -> Path:
    folder.mkdir()
    for name in ("01_first", "02_second"):
        (folder / f"{name}.py").write_text(NOTEBOOK.format(name=name))
    return folder


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (its notebook workers and their kernels, in sessions of their own)."""
    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, ppid in parent.items() if ppid in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if state != "Z":  # a zombie has ended; its parent reaps it
            alive.add(pid)
    return alive


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_report_ends_its_workers_says_how_to_finish_and_resumes(tmp_path, sig):
    notebooks = _series(tmp_path / "nb")
    out = tmp_path / "report"
    proc = subprocess.Popen([sys.executable, "-m", "twomass.cli", "report", "--out", str(out), "--notebooks",
                             str(notebooks), "--jobs", "2"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len(list((out).glob("*.ipynb"))) < 2 and time.monotonic() < deadline:  # both notebooks executing
        time.sleep(0.2)
    deadline = time.monotonic() + 60
    below = _descendants(proc.pid)
    while len(below) < 4 and time.monotonic() < deadline:  # two workers and their two kernels
        time.sleep(0.2)
        below = _descendants(proc.pid)
    assert len(below) >= 4, below
    t0 = time.monotonic()
    proc.send_signal(sig)
    err = proc.communicate(timeout=30)[1]
    stopped = time.monotonic() - t0
    assert proc.returncode == 1 and stopped < 5.0, (stopped, err)
    assert "Traceback" not in err and f"twomass report --resume {out}" in err, err
    time.sleep(1.0)
    assert _alive(below) == set()  # every worker and every kernel has ended
    assert json.loads((out / "report.json").read_text())["done"] == []
    refused = subprocess.run([sys.executable, "-m", "twomass.cli", "report", "--out", str(out)],
                             capture_output=True, text=True)
    assert refused.returncode == 2 and f"twomass report --resume {out}" in refused.stderr
    for name in ("01_first", "02_second"):
        (notebooks / f"{name}.go").touch()
    r = subprocess.run([sys.executable, "-m", "twomass.cli", "report", "--resume", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    record = json.loads((out / "report.json").read_text())
    assert record["done"] == ["01", "02"] and record["complete"] and (out / "index.html").is_file()
    again = subprocess.run([sys.executable, "-m", "twomass.cli", "report", "--resume", str(out)],
                           capture_output=True, text=True)
    assert again.returncode == 2 and "complete" in again.stderr
