"""Every command the README shows runs as written: its ```bash blocks in order, in one fresh folder,
as a reader following it would (a later block uses the files an earlier one wrote).

Only the sizes shrink (``--repeat 25`` → 2, ``--runs 25`` → 2, ``--plants 100000`` → 300), so that
the suite stays minutes long; every option, file and path is the README's. ``make`` and ``source``
lines are the set-up's own (CI runs ``make test`` and the notebooks' tests run the report). A line
ending in ``&`` starts a virtual rig in the background; the next line waits for its port file.
"""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.rig]

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
SIZES = ((r"--repeat 25\b", "--repeat 2"), (r"--runs 25\b", "--runs 2"), (r"--plants 100000\b", "--plants 300"))
SET_UP = ("make ", "source ")


def blocks() -> list[list[str]]:
    """The README's ```bash blocks, each a list of its command lines."""
    found = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    return [[line for line in b.splitlines() if line.strip()] for b in found]


def _runnable(block: list[str]) -> list[str]:
    return [line for line in block if not line.lstrip().startswith(SET_UP)]


def _script(block: list[str]) -> str:
    lines = ["set -euo pipefail", "trap 'kill $(jobs -p) 2>/dev/null || true' EXIT"]
    for line in _runnable(block):
        for pattern, small in SIZES:
            line = re.sub(pattern, small, line)
        if "terminal 1" in line:  # the two-terminal block: the first terminal runs in the background
            line = line.split("#")[0].rstrip() + " &"
        lines.append(line)
        if line.split("#")[0].rstrip().endswith("&"):
            lines.append("for _ in $(seq 400); do [ -s port ] && break; sleep 0.05; done; [ -s port ]")
    return "\n".join(lines) + "\n"


def test_the_readme_has_no_placeholder():
    """No `...`, no `[--option]`, no upper-case stand-ins such as PORT or TRUE.toml in a command."""
    for block in blocks():
        for line in _runnable(block):
            command = line.split("#")[0]
            assert "..." not in command and not re.search(r"\[--", command), line
            assert not re.search(r"\b(PORT|FILE|DIR|TRUE)\b", command), line


def test_every_readme_block_runs_as_written(tmp_path):
    shutil.copytree(ROOT / "docs" / "examples", tmp_path / "docs" / "examples")
    env = {**os.environ, "PATH": f"{ROOT / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}", "MPLBACKEND": "Agg"}
    ran = 0
    for index, block in enumerate(blocks()):
        if not _runnable(block):
            continue  # set-up commands only (make, source): CI runs them
        (tmp_path / "port").unlink(missing_ok=True)
        r = subprocess.run(["bash", "-c", _script(block)], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=900)
        assert r.returncode == 0, f"block {index}:\n{_script(block)}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
        ran += len(_runnable(block))
    assert ran >= 20, ran
