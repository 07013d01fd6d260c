"""A writer killed (SIGKILL) at any instant of a run leaves a set that loads: every complete run
analysable, the killed one incomplete with the rows that reached the disk."""

import os
import random
import shutil
import signal

import numpy as np
import pytest

from twomass.analysis.stats import per_run
from twomass.storage.runs import RunWriter, create_runset, load

pytestmark = [pytest.mark.slow]  # a forked child per kill

COLUMNS = ("t", "theta1", "theta2", "u")


def _killed_writer(path, when) -> int:
    """Fork a writer that appends run 1 to the set and SIGKILLs itself after ``when`` rows, or
    (``"closing"``) between the CSV's rename and the metadata's write; its wait status.

    A fork, not a fresh interpreter: the child has the writer loaded already, so a kill costs
    milliseconds, and it dies by SIGKILL all the same (nothing of Python's runs after it).
    """
    import twomass.storage.runs as runs

    pid = os.fork()
    if pid:
        return _reap(pid)
    try:  # the child: never returns into pytest
        if when == "closing":
            real = os.replace

            def replace_then_die(a, b):  # os.replace also writes the JSON files atomically: the CSV's only
                real(a, b)
                if str(b).endswith(".csv"):
                    os.kill(os.getpid(), signal.SIGKILL)

            runs.os.replace = replace_then_die
        with runs.RunWriter(path, 1, COLUMNS) as w:
            for i in range(300):
                if when != "closing" and i == int(when):
                    os.kill(os.getpid(), signal.SIGKILL)
                w.append((i * 5e-3, 1e-3 * i, 1e-3 * i, 2e-3))
            w.finish({})
    finally:
        os._exit(3)  # not killed: the parent's check fails on it


def _reap(pid: int, within: float = 60.0) -> int:
    """The child's wait status; a child still alive after ``within`` s is killed and the test fails."""
    import time

    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        time.sleep(0.002)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    pytest.fail(f"the forked writer did not end within {within:g} s (a lock held across the fork?)")


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A set with one complete run of 300 samples."""
    path = tmp_path_factory.mktemp("base") / "set"
    create_runset(
        path,
        source="virtual",
        profile_t=np.arange(3) * 5e-3,
        profile_u=[2e-3, 0, 0],
        T=5e-3,
        params={"J1": 1.35e-5, "J2": 7.13e-5, "k": 1e-2, "fc": 4.32e-4, "fs": 1.58e-3},
        extra={"theta_f": 1.0},
    )
    with RunWriter(path, 0, COLUMNS) as w:
        for i in range(300):
            w.append((i * 5e-3, 1.0, 1.0, 0.0))
        w.finish({})
    return path


#: The first samples (before and around the first flush of 50), the closing, and random instants.
INSTANTS = [0, 1, 2, 49, 50, 51, 299, "closing"] + random.Random(21).sample(range(3, 299), 92)


def test_a_writer_killed_at_100_instants_leaves_a_loadable_set(base, tmp_path):
    for when in INSTANTS:
        path = tmp_path / f"kill_{when}"
        shutil.copytree(base, path)
        status = _killed_writer(path, when)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, (when, status)  # killed
        rs = load(path)  # the whole set loads
        assert [run.complete for run in rs.runs] == [True, False], when
        killed = rs.runs[1]
        assert killed.meta["reason"].startswith("writer died"), killed.meta
        # never more rows than were written, and every row a whole one
        written = 300 if when == "closing" else int(when)
        assert len(killed.data) <= written and np.isfinite(killed.data.to_numpy()).all(), when
        if when == "closing":
            assert len(killed.data) == 300 and killed.meta["reason"] == "writer died while closing the run"
        rows = per_run(rs.only_complete())  # the complete run is analysable
        assert len(rows) == 1 and rows[0]["error1"] == pytest.approx(0.0)


def test_complete_must_be_a_boolean(base, tmp_path):
    import json

    from twomass.storage.runs import RunSetError

    path = tmp_path / "set"
    shutil.copytree(base, path)
    meta = json.loads((path / "run_000.json").read_text())
    (path / "run_000.json").write_text(json.dumps({**meta, "complete": "false"}))
    with pytest.raises(RunSetError, match="complete = 'false': must be true or false"):
        load(path)
