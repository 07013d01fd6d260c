"""A plant that is not Table I, end to end: the file's [design] table and the profile's intent
carry theta_f, Umax and T from design through rig-sim, rig run, simulate and analyze, with no
option repeated; what disagrees or is missing is refused by name."""

import json

import pytest

from twomass.design.intent import FORMAT, Intent, sidecar
from twomass.storage.runs import load

pytestmark = [pytest.mark.slow, pytest.mark.rig]  # CLI subprocesses and the virtual rig on a pty

#: The user's plant of the issue: heavier, stiffer, a 2 rad move at a 10 ms period, Umax above
#: Table I's (a rig limit defaulting to Table I's 3.8e-3 N·m would refuse its profile).
PLANT = """\
name = "lab rig B"
J1 = 2e-4
J2 = 5e-4
k = 0.35
fc = 1.2e-3
fs = 1.6e-3

[design]
theta_f = 2.0
umax = 6e-3
T = 1e-2
hardware_period = 1e-2
"""


@pytest.fixture
def plant(tmp_path):
    f = tmp_path / "plant.toml"
    f.write_text(PLANT)
    return f


def _ok(r):
    assert r.returncode == 0, r.stderr
    return r


def _refused(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line, line
    for w in words:
        assert w in line, line
    return line


def test_design_honours_the_files_design_table_and_records_its_intent(cli, plant, tmp_path):
    out = json.loads(_ok(cli("design", "--params", plant, "--out", tmp_path / "b.csv", "--json")).stdout)
    assert (out["theta_f"], out["umax"], out["T"]) == (2.0, 6e-3, 1e-2)
    assert out["plant_source"] == f"file {plant}" and out["intent"]["params"]["J1"] == 2e-4
    intent = Intent.load(tmp_path / "b.csv")
    assert intent.theta_f == 2.0 and intent.umax == 6e-3 and intent.T == 1e-2 and intent.kind == "nominal"
    assert json.loads(sidecar(tmp_path / "b.csv").read_text())["format"] == FORMAT
    # the command line overrides the file, and says so
    line = _ok(cli("design", "--params", plant, "--theta", "1.5", "--k", "0.3")).stdout
    assert "θf 1.5 rad, Umax 6 mN·m, T 0.01 s" in line and "+ overrides k" in line


@pytest.mark.parametrize(
    "design, words",
    [
        ("theta = 2\n", ["unknown key [design] theta", "plant.toml"]),
        ("theta_f = true\n", ["[design] theta_f = True: must be a number"]),
        ("T = -0.01\n", ["[design] T = -0.01: must be positive"]),
    ],
)
def test_a_bad_design_table_is_refused(cli, tmp_path, design, words):
    f = tmp_path / "plant.toml"
    f.write_text(PLANT.split("[design]")[0] + "[design]\n" + design)
    _refused(cli("design", "--params", f), *words)


def test_what_the_file_does_not_give_is_refused_not_defaulted(cli, tmp_path):
    f = tmp_path / "bare.toml"
    f.write_text(PLANT.split("[design]")[0])
    _refused(
        cli("design", "--params", f, "--T", "0.01"), "--theta is not given", "bare.toml has no [design] table"
    )
    _refused(cli("design", "--params", f, "--T", "0.01", "--theta", "2"), "--umax is not given")
    _refused(cli("design", "--params", f, "--theta", "2", "--umax", "6e-3"), "--T is not given")
    _refused(cli("sweep", "--params", f, "--grid", "theta_f=1,2"), "T of the cells is not given")
    _refused(
        cli("sweep", "--params", f, "--grid", "theta_f=1,2", "--T", "0.01"), "umax of the cells is not given"
    )


def test_design_rig_run_simulate_analyze_on_the_users_plant(cli, rig_sim, plant, tmp_path):
    profile = tmp_path / "b.csv"
    _ok(cli("design", "--params", plant, "--out", profile))
    port = rig_sim("--params", plant, "--plant-error", "k=-0.1")  # the true spring 10 % softer
    _ok(cli("rig", "run", "--port", port, "--profile", profile, "--repeat", "2", "--out", tmp_path / "runs"))
    rs = load(tmp_path / "runs")
    assert rs.theta_f == 2.0 and rs.intent["umax"] == 6e-3 and rs.meta["params"]["J1"] == 2e-4
    assert rs.meta["rig_config"]["torque_limit"] == 6e-3  # the design's Umax, not Table I's
    _ok(cli("simulate", "--profile", profile, "--runs", "3", "--out", tmp_path / "sim", "--json"))
    assert load(tmp_path / "sim").theta_f == 2.0

    out = json.loads(_ok(cli("analyze", tmp_path / "runs", tmp_path / "sim", "--json")).stdout)
    assert out["theta_f"] == 2.0 and out["sets"][0]["counts_per_rev"] == 8192
    assert out["table"] and out["runs"] == [2, 3]  # the comparison ran, against the 2 rad target
    one = json.loads(_ok(cli("analyze", tmp_path / "runs", "--json")).stdout)["summary"]
    # errors in % of the 2 rad move (against 1 rad they read +57 .. +173 %)
    assert -10 < one["error1_pct_min"] <= one["error1_pct_max"] < 10
    text = _ok(cli("analyze", tmp_path / "runs")).stdout
    assert "θf 2 rad" in text and "encoder resolution 0.000767 rad (8192 counts/rev)" in text


def test_sets_of_different_moves_are_refused(cli, plant, tmp_path):
    _ok(cli("design", "--params", plant, "--out", tmp_path / "b.csv"))
    _ok(cli("design", "--T", "0.005", "--out", tmp_path / "t1.csv"))
    _ok(cli("simulate", "--profile", tmp_path / "b.csv", "--runs", "2", "--out", tmp_path / "b"))
    _ok(cli("simulate", "--profile", tmp_path / "t1.csv", "--runs", "2", "--out", tmp_path / "t1"))
    _refused(cli("analyze", tmp_path / "b", tmp_path / "t1"), "different moves", "theta_f 2 vs 1 rad")
    _ok(cli("design", "--params", plant, "--theta", "1", "--out", tmp_path / "b1.csv"))
    _ok(cli("simulate", "--profile", tmp_path / "b1.csv", "--runs", "2", "--out", tmp_path / "b1"))
    _refused(cli("analyze", tmp_path / "b1", tmp_path / "t1"), "different problems", "umax: 0.006 vs 0.0038")
    _ok(cli("analyze", tmp_path / "b1", tmp_path / "t1", "--allow-mismatch"))
    # a target the profile was not designed for is refused, not recorded
    _refused(
        cli(
            "simulate",
            "--profile",
            tmp_path / "b.csv",
            "--theta",
            "1",
            "--runs",
            "2",
            "--out",
            tmp_path / "x",
        ),
        "designed for theta_f = 2 rad",
    )


def test_a_profile_without_its_intent_needs_the_move_given(cli, plant, tmp_path):
    profile = tmp_path / "b.csv"
    _ok(cli("design", "--params", plant, "--out", profile))
    sidecar(profile).unlink()
    _refused(cli("simulate", "--profile", profile), "no plant", "--preset NAME or --params FILE")
    bare = tmp_path / "bare.toml"
    bare.write_text(PLANT.split("[design]")[0])
    _refused(cli("simulate", "--profile", profile, "--params", bare), "no target angle", "--theta")
    out = json.loads(_ok(cli("simulate", "--profile", profile, "--params", plant, "--json")).stdout)
    assert out["theta_f"] == 2.0  # from the plant file's [design] table
    sidecar(profile).write_text('{"a": 1}')
    _refused(cli("simulate", "--profile", profile, "--params", plant), "not a twomass intent")


@pytest.mark.parametrize(
    "args, words",
    [
        (("--robust", ",,"), "a parameter name is empty"),
        (("--robust-range=",), "--robust-range is empty"),
        (("--robust-range", "k=0.1,k=0.2"), "robust range k given twice"),
    ],
)
def test_empty_and_repeated_robust_options_are_refused_not_made_nominal(cli, args, words):
    _refused(cli("design", "--T", "0.005", *args), *words)


def test_the_intersample_step_help_gives_the_default_the_code_uses(cli):
    import re

    from twomass.design.lp import DEFAULT_INTERSAMPLE_STEP

    text = " ".join(_ok(cli("design", "--help")).stdout.split())
    said = re.search(r"sub-grid of this spacing, s \(default ([0-9.e+-]+),", text)
    assert said and float(said.group(1)) == DEFAULT_INTERSAMPLE_STEP, text[-600:]


def test_settings_that_would_be_ignored_are_refused(cli):
    _refused(cli("rig-sim", "--time-factor", "2", "--duration", "1"), "--time-factor goes with --clock wall")
    _refused(
        cli("sweep", "--grid", "theta_f=nan,1", "--T", "0.005"), "values must be finite numbers, got nan"
    )
