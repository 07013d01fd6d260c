"""The cases of the input contract (issue 48), each tried as a user met it: a law file, a loop's
record, a report's port and packages, a minimax whose nominal design does not exist. Each is
refused in one line naming the file, the key or the option — or played, when it is right."""

from __future__ import annotations

import json

import pytest

from twomass import DesignProblem, min_time
from twomass.design.feedback import design_law

T = 5e-3


@pytest.fixture(scope="module")
def files(tmp_path_factory, table1):
    """A profile designed for Table I at 5 ms (with its intent) and the law for it."""
    from twomass.design.intent import Intent

    folder = tmp_path_factory.mktemp("contract")
    design = min_time(DesignProblem(table1, 1.0, 3.8e-3), T=T)
    profile = folder / "nominal.csv"
    design.to_csv(profile)
    Intent.of(DesignProblem(table1, 1.0, 3.8e-3), T, "preset table1", "nominal").save(profile)
    law = folder / "law.toml"
    law.write_text(design_law(table1, T, 3.8e-3).to_toml())
    return profile, law


def _edited(law, tmp_path, key: str, line: str):
    text = "\n".join(line if row.startswith(f"{key} = ") else row for row in law.read_text().splitlines())
    path = tmp_path / "edited.toml"
    path.write_text(text + "\n")
    return path


@pytest.mark.parametrize(
    "key, line, words",
    [
        ("K", "K = {a = 1}", "[law] K = {'a': 1}: must be a list"),  # was a TypeError
        ("K", 'K = ["1", 2, 3, 4, 5, 6]', "[law] K[0] = '1': must be a number, not str"),
        ("K", "K = [true, 2, 3, 4, 5, 6]", "[law] K[0] = True: must be a number, not bool"),
        ("settle", "settle = 1e300", "[law] settle = 1e+300: must be at most 600 s"),  # was an OverflowError
        ("settle", "settle = 1e6", "[law] settle = 1000000.0: must be at most 600 s"),  # ran for minutes
        ("umax", "umax = 1e-12", "is not above the plant's static friction fs = 0.00158 N·m"),  # did nothing
    ],
)
def test_a_bad_law_file_is_refused_naming_the_key(cli, files, tmp_path, key, line, words):
    profile, law = files
    r = cli("simulate", "--profile", profile, "--feedback", _edited(law, tmp_path, key, line))
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_law_for_another_plant_is_refused_unless_allowed(cli, files, tmp_path):
    profile, law = files
    other = _edited(law, tmp_path, "k", "k = 0.02")
    r = cli("simulate", "--profile", profile, "--feedback", other)
    assert r.returncode == 2 and "designed on another plant" in r.stderr and "k 0.02 vs 0.01 N·m/rad" in r.stderr
    assert "--allow-other-plant" in r.stderr
    r = cli("simulate", "--profile", profile, "--feedback", other, "--allow-other-plant")
    assert r.returncode == 0 and "warning: --feedback: the law was designed on another plant" in r.stderr


def test_a_law_whose_range_would_clip_the_profile_is_refused(cli, files, tmp_path):
    profile, law = files
    r = cli("simulate", "--profile", profile, "--feedback", _edited(law, tmp_path, "umax", "umax = 0.002"))
    assert r.returncode == 2 and "would clip the profile's peak" in r.stderr


def test_the_right_law_is_played(cli, files):
    profile, law = files
    r = cli("simulate", "--profile", profile, "--feedback", law)
    assert r.returncode == 0 and "final error" in r.stdout, r.stderr


def _stopped_loop(tmp_path, record) -> str:
    folder = tmp_path / "loop"
    folder.mkdir()
    (folder / "loop_args.json").write_text(record if isinstance(record, str) else json.dumps(record))
    return str(folder)


@pytest.mark.parametrize(
    "record, words",
    [
        ("{not json", "is not valid JSON"),  # was an AttributeError, or a message naming no file
        ([1, 2], "loop_args.json: must be a table"),
        ({"rounds": 2, "repeat": 3, "virtual": "/x.toml", "speed": 3}, "unknown key speed"),  # was ignored
        ({"rounds": "2", "repeat": 3}, "rounds = '2': must be a whole number"),
        ({"rounds": 2, "repeat": 3, "umax": -1}, "umax = -1: must be positive (N·m)"),
    ],
)
def test_a_malformed_loop_record_is_refused_on_resume_naming_the_file(cli, tmp_path, record, words):
    folder = _stopped_loop(tmp_path, record)
    r = cli("loop", "--resume", folder)
    assert r.returncode == 2 and words in r.stderr and "loop_args.json" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_report_tries_its_port_before_any_notebook(cli, tmp_path):
    r = cli("report", "--out", tmp_path / "r", "--quick", "--port", "/dev/null")  # was a papermill traceback
    assert r.returncode == 2 and "--port: cannot open /dev/null" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "r").exists()


def test_report_names_each_missing_package_before_any_notebook(tmp_path, monkeypatch, capsys):
    import importlib.util

    from twomass.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "nbconvert" else real(name, *a))
    assert main(["report", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "twomass report needs nbconvert: pip install 'twomass[notebooks]'" in err


def test_a_minimax_whose_nominal_design_does_not_exist_says_why(table1):
    """``compare --k 1e-9`` failed here with a TypeError: the nominal search found no N."""
    from twomass.design.minimax import min_time_minimax

    problem = DesignProblem(table1.replace(fc=0.0), 1.0, 3.8e-3)  # nothing decelerates the inertias
    assert not min_time(problem, T=T).feasible
    m = min_time_minimax(problem, T, {"k": 0.1})
    assert not m.feasible and "the nominal design is infeasible" in m.status


def test_a_lower_torque_limit_beyond_any_drive_is_refused(cli):
    r = cli("design", "--umin", "-1e9")  # was designed with
    assert r.returncode == 2 and "--umin must be a torque within ±1000 N·m" in r.stderr


def test_analyze_against_another_target_than_the_sets_record_says_so(cli, files, tmp_path):
    profile, _ = files
    assert cli("simulate", "--profile", profile, "--runs", "3", "--out", tmp_path / "s").returncode == 0
    r = cli("analyze", tmp_path / "s", "--theta", "2")  # was silent
    assert r.returncode == 0 and "records theta_f = 1 rad; analysed against --theta 2 rad" in r.stderr


def test_report_without_a_folder_is_refused_in_one_line(cli):
    r = cli("report")
    assert r.returncode == 2 and "twomass report needs --out DIR (a new folder), or --resume DIR" in r.stderr
