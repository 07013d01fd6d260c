"""Nothing on disk is destroyed or mixed: appends, one writer, killed writers, confined files."""

import json
import subprocess
import sys

import numpy as np
import pytest

from twomass.plant.experiments import virtual_experiments
from twomass.plant.model import preset
from twomass.storage.runs import RunSetError, RunWriter, create_runset, load, next_index, writer_lock

pytestmark = [pytest.mark.slow]  # subprocesses of the CLI, or many LPs: not in `make test-fast`


def _set(path, u=(1e-3, 0.0)):
    return create_runset(
        path, source="rig", profile_t=[0, 0.005], profile_u=list(u), T=5e-3, params={"k": 0.01}
    )


def _run(path, i, rows=((0, 0, 0, 1e-3), (0.005, 0.01, 0.0, 0.0))):
    with RunWriter(path, i) as w:
        w.extend(rows)
        w.finish()


def test_runs_are_appended_never_replaced(tmp_path):
    path = _set(tmp_path / "s")
    _run(path, 0)
    _run(path, 1)
    before = (path / "runset.json").read_text()
    assert _set(tmp_path / "s") == path and next_index(path) == 2  # same profile: reused as it is
    assert (path / "runset.json").read_text() == before
    with pytest.raises(RunSetError, match="never overwritten"):
        RunWriter(path, 0)
    _run(path, next_index(path))
    assert [r.index for r in load(path).runs] == [0, 1, 2]
    with pytest.raises(RunSetError, match="refusing to add"):
        create_runset(
            path,
            source="rig",
            profile_t=[0, 0.005],
            profile_u=[1e-3, 0.0],
            T=5e-3,
            params={},
            existing="refuse",
        )


def test_foreign_files_and_other_sets_are_left_alone(tmp_path, table1):
    notes = tmp_path / "mine" / "run_notes.txt"
    notes.parent.mkdir()
    notes.write_text("do not delete")
    with pytest.raises(RunSetError, match="not an empty directory"):
        virtual_experiments(table1, [2e-3, 0.0], 5e-3, theta_f=1.0, runs=1, out=notes.parent)
    assert notes.read_text() == "do not delete" and sorted(p.name for p in notes.parent.iterdir()) == [
        "run_notes.txt"
    ]
    rig_set = _set(tmp_path / "rig")
    _run(rig_set, 0)
    with pytest.raises(RunSetError, match="another profile"):
        virtual_experiments(table1, [2e-3, 0.0, 1e-3], 5e-3, theta_f=1.0, runs=1, out=rig_set)
    assert len(load(rig_set).runs) == 1


def test_one_writer_per_set(tmp_path):
    path = _set(tmp_path / "s")
    code = (
        "import sys, time; from twomass.storage.runs import writer_lock\n"
        "with writer_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(30)\n"
    )
    other = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert other.stdout.readline().strip() == "held"
        with pytest.raises(RunSetError, match=f"another writer holds this run set \\(pid {other.pid}\\)"):
            with writer_lock(path):
                pass
    finally:
        other.kill()
        other.wait()
    with writer_lock(path):  # released when its holder died
        pass


def test_a_killed_writer_leaves_a_loadable_set(tmp_path):
    path = _set(tmp_path / "s")
    _run(path, 0)
    code = (
        "import os, sys; from twomass.storage.runs import RunWriter\n"
        "w = RunWriter(sys.argv[1], 1, flush_every=1)\n"
        "w.append([0, 0, 0, 1e-3]); w.append([0.005, 0.01, 0, 0]); w._f.write('0.01,0.0')\n"
        "w._f.flush(); os._exit(9)  # as SIGKILL: nothing closed\n"
    )
    assert subprocess.run([sys.executable, "-c", code, str(path)]).returncode == 9
    rs = load(path)
    assert rs.runs[0].complete and len(rs.complete_runs) == 1
    dead = rs.runs[1]
    assert not dead.complete and "writer died" in dead.meta["reason"] and len(dead.data) == 2
    assert next_index(path) == 2  # the next run does not reuse the dead one's files


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda m: m.update(file="../other/run_001.csv"), "is not this run's"),
        (lambda m: m.pop("sha256"), "no sha256"),
        (lambda m: m.update(samples=None), "samples = None: must be a whole number"),
        (lambda m: m.update(index=7), "does not match the file name"),
    ],
)
def test_run_metadata_is_confined_and_complete(tmp_path, edit, words):
    path = _set(tmp_path / "s")
    _run(path, 0)
    other = _set(tmp_path / "other", u=(2e-3, 0.0))
    _run(other, 1, rows=((0, 9, 9, 1e-3), (0.005, 9, 9, 0.0)))
    meta = json.loads((path / "run_000.json").read_text())
    edit(meta)
    (path / "run_000.json").write_text(json.dumps(meta))
    with pytest.raises(RunSetError, match=words):
        load(path)


def test_presets_are_names_not_paths(tmp_path):
    (tmp_path / "x.toml").write_text("J1 = 1\n")
    for bad in ("../../x", str(tmp_path / "x"), "table1/../x", ""):
        with pytest.raises(ValueError, match="preset must be a name"):
            preset(bad)
    assert np.isclose(preset("table1").k, 0.01)


@pytest.mark.slow
def test_no_command_writes_over_a_run_or_a_device(tmp_path, cli):
    """identify --out used to rename its temporary file over whatever the path was: a device node
    became a regular file, a recorded run or runset.json was replaced (exit 0). Now every writing
    command refuses a path inside a run set, and anything that exists but is not a regular file."""
    import os
    import subprocess
    import sys

    from twomass import DesignProblem, min_time, preset
    from twomass.plant.experiments import virtual_experiments

    d = min_time(DesignProblem(preset("table1"), theta_f=1.0, umax=3.8e-3), T=5e-3)
    rs = virtual_experiments(preset("table1"), d.u, d.T, theta_f=1.0, runs=2, seed=1, out=tmp_path / "rs")
    before = {p.name: p.read_bytes() for p in (tmp_path / "rs").iterdir() if p.is_file()}
    os.mkfifo(tmp_path / "pipe")
    targets = [tmp_path / "rs" / "run_000.csv", tmp_path / "rs" / "runset.json", tmp_path / "rs" / "new.toml"]
    for target in [*targets, tmp_path / "pipe"]:
        r = subprocess.run(
            [sys.executable, "-m", "twomass.cli", "identify", "--from-runs", str(rs.path), "--out", str(target)],
            capture_output=True, text=True, timeout=120,
        )
        assert r.returncode == 2 and "Traceback" not in r.stderr, (target, r.stderr)
        assert ("inside the run set" in r.stderr) or ("not a regular file" in r.stderr), r.stderr
    r = cli("design", "--T", "0.005", "--out", tmp_path / "rs" / "p.csv")
    assert r.returncode == 2 and "inside the run set" in r.stderr
    r = cli("analyze", rs.path, "--figures", tmp_path / "rs" / "figs")
    assert r.returncode == 2 and "inside the run set" in r.stderr
    assert {p.name: p.read_bytes() for p in (tmp_path / "rs").iterdir() if p.is_file()} == before
    assert (tmp_path / "pipe").is_fifo()
