"""Bad input: one line naming the field, the value and the limit, before any work, exit 2."""

import pytest

from twomass.rig.config import RigConfig

pytestmark = [pytest.mark.slow]  # subprocesses of the CLI, or many LPs: not in `make test-fast`


@pytest.fixture(scope="module")
def profile_csv(tmp_path_factory):
    from twomass import DesignProblem, min_time, preset

    path = tmp_path_factory.mktemp("p") / "p.csv"
    min_time(DesignProblem(preset(), theta_f=1.0, umax=3.8e-3), T=5e-3).to_csv(path)
    return path


def _one_line_refusal(r, *words):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize(
    "args, words",
    [
        (["--T", "0.005", "--theta", "1e6"], ["theta_f, T", "1.33e+05 samples", "limit 100000"]),
        (["--T", "1e-7"], ["6.66e+06 samples", "limit 100000"]),
        (["--N", "10000000"], ["N = 10000000", "limit 100000"]),
        (["--J1", "1e300"], ["samples", "limit 100000"]),
        (["--J2", "-1e-5"], ["J2 = -1e-05: must be positive"]),
        (["--tf-max", "-1"], ["tf_max must be a positive time"]),
        (["--preset", "../../x"], ["preset must be a name", "'../../x'"]),
        (["--min-velocity", "-1"], ["eps must be non-negative"]),
        (["--intersample-step", "-0.001"], ["intersample_step must be non-negative"]),
    ],
)
def test_design_refusals(cli, args, words):
    _one_line_refusal(cli("design", *args, timeout=30), *words)


def test_negative_numbers_in_any_notation_are_values(cli):
    r = cli("design", "--T", "1e-2", "--umin", "-3.8e-3", "--no-velocity-constraint", "--json")
    assert r.returncode == 0, r.stderr


def test_search_ceiling_is_the_users(cli):
    r = cli("design", "--T", "5e-3", "--tf-max", "0.7")
    assert r.returncode == 1 and "search ceiling tf_max = 0.7 s" in r.stderr
    assert cli("design", "--T", "5e-3", "--tf-max", "0.8").returncode == 0


@pytest.mark.parametrize(
    "args, words",
    [
        (["--settle", "1e7"], ["--settle", "0 to 600 s", "10000000.0"]),
        (["--settle", "inf"], ["--settle", "inf"]),
        (["--seed", "-1"], ["--seed", "-1"]),
        (["--runs", "0"], ["--runs", "1 to 10000", "got 0"]),
        (["--runs", "100000"], ["--runs", "100000"]),
    ],
)
def test_simulate_refusals(cli, profile_csv, args, words):
    _one_line_refusal(cli("simulate", "--profile", profile_csv, *args), *words)


def test_bad_profile_cells(cli, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u\n0,0.001\n0.005,x\n")
    _one_line_refusal(cli("simulate", "--profile", bad), "row 3 is not a pair of numbers")


@pytest.mark.parametrize(
    "text, words",
    [
        ("J1 = true\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\n", ["J1 = True: must be a number"]),
        (
            "J1 = 1.35e-5\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\nb_1 = 0\n",
            ["unknown key b_1"],
        ),
    ],
)
def test_strict_parameter_files(cli, tmp_path, text, words):
    f = tmp_path / "p.toml"
    f.write_text(text)
    _one_line_refusal(cli("design", "--params", f, "--T", "0.01"), *words)


@pytest.mark.parametrize(
    "text, words",
    [
        ('checksum = "no"\n', ["checksum = 'no': must be true or false", "'no'"]),
        ("retries = 2.5\n", ["retries = 2.5: must be a whole number", "2.5"]),
        ("torque_limit = 100\n", ["torque_limit 100", "limit 10 V"]),
        ("enable_wait = 1e6\n", ["enable_wait = 1000000.0: must be at most 10 s"]),
        ("timeout = true\n", ["timeout = True: must be a number"]),
    ],
)
def test_strict_rig_config(cli, tmp_path, profile_csv, text, words):
    f = tmp_path / "rig.toml"
    f.write_text(text)
    r = cli(
        "rig", "run", "--port", "/dev/null", "--profile", profile_csv, "--out", tmp_path / "r", "--config", f
    )
    _one_line_refusal(r, *words)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--pause", "1e9"], ["--pause", "0 to 600 s"]),
        (["--repeat", "0"], ["--repeat", "1 to 10000"]),
        (["--settle", "-1"], ["--settle"]),
    ],
)
def test_rig_run_refusals(cli, tmp_path, profile_csv, args, words):
    r = cli("rig", "run", "--port", "/dev/null", "--profile", profile_csv, "--out", tmp_path / "r", *args)
    _one_line_refusal(r, *words)


def test_rig_config_rejects_torques_beyond_the_amplifier():
    with pytest.raises(ValueError, match="needs a 15.79 V set-point"):
        RigConfig(torque_limit=0.1)


@pytest.mark.parametrize(
    "args, words",
    [
        (
            ["--T", "1e6"],  # refused as a period no move has a sample in, before the sub-grid's own limit
            ["T = 1e+06 s: a rest-to-rest move needs at least 4 samples", "for 1e+06 ms give --T 1000"],
        ),
        (["--T", "0.005", "--intersample-step", "1e-12"], ["1e-12 s", "5e+09 check points", "limit 10000"]),
        (
            ["--T", "0.005", "--allow-reversal", "--coarse-factor", "1000000000"],
            ["--coarse-factor", "2 to 1000"],
        ),
        (["--T", "0.005", "--theta", "1e308"], ["theta_f = 1e+308", "not finite", "limit 100000"]),
        (["--T", "0.005", "--J2", "1e308"], ["J2 = 1e+308", "not finite"]),
    ],
)
def test_every_dimension_that_scales_memory_is_guarded(cli, args, words):
    """Each used to try to allocate 15-149 GiB (issue 21)."""
    args = (
        ["--theta", "1", "--umax", "3.8e-3", *args] if "--theta" not in args else ["--umax", "3.8e-3", *args]
    )
    _one_line_refusal(cli("design", *args, timeout=60), *words)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--J1", "1e-300"], ["J1 = 1e-300", "natural frequency", "limit 1000"]),
        (["--theta", "nan"], ["--theta", "nan"]),
        (["--theta", "0"], ["--theta", "0.0"]),
    ],
)
def test_degenerate_simulations_are_refused_not_reported_as_nan(cli, profile_csv, args, words):
    _one_line_refusal(cli("simulate", "--profile", profile_csv, "--json", *args), *words)


def test_a_profile_beyond_its_designs_torque_is_refused(cli, profile_csv, tmp_path):
    import shutil

    bad = tmp_path / "big.csv"
    lines = profile_csv.read_text().splitlines()
    t, _ = lines[3].split(",")
    lines[3] = f"{t},1e308"
    bad.write_text("\n".join(lines) + "\n")
    shutil.copy(profile_csv.with_suffix(".json"), bad.with_suffix(".json"))
    _one_line_refusal(cli("simulate", "--profile", bad, "--json"), "u = 1e+308 N·m at row 4", "Umax of")


@pytest.mark.parametrize(
    "args, words",
    [
        (["--duration", "nan"], ["--duration", "nan"]),
        (["--duration", "-1"], ["--duration", "-1.0"]),
        (["--fault", "drop_byte=2"], ["drop_byte is a probability", "2.0"]),
        (["--fault", "late_by=1e9"], ["late_by must be 0 .. 60 s"]),
        (["--fault", "kind=late"], ["kind and at_frame go together"]),
        (["--fault", "drop_byte=0.1", "--fault", "drop_byte=0.2"], ["drop_byte given twice"]),
    ],
)
def test_rig_sim_refusals(cli, args, words):
    _one_line_refusal(cli("rig-sim", "--preset", "table1", *args, timeout=30), *words)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"velocity_limit": 1e9}, "velocity_limit = 1000000000.0: must be at most 10000 rad/s"),
        ({"angle_limit": 1e300}, "angle_limit = 1e+300: must be at most 10000 rad"),
        ({"units_per_volt": 1e7}, "units_per_volt = 10000000.0: must be at most 1e+06"),
        ({"reply_delay": -1}, "reply_delay = -1: must be non-negative"),
    ],
)
def test_rig_config_has_physical_upper_bounds(change, words):
    with pytest.raises(ValueError, match=words.replace("+", r"\+")):
        RigConfig(**change)


def test_no_accepted_configuration_can_command_past_the_controllers_integers():
    from twomass.core.schema.rig import MAX_COMMAND_UNITS, MAX_SETPOINT_VOLTS, RigFields

    top = {"units_per_volt": next(m.le for m in RigFields.model_fields["units_per_volt"].metadata if hasattr(m, "le"))}
    assert MAX_SETPOINT_VOLTS * top["units_per_volt"] < MAX_COMMAND_UNITS
    cfg = RigConfig(
        units_per_volt=top["units_per_volt"], volts_per_newton_metre=1.0, torque_limit=MAX_SETPOINT_VOLTS
    )
    assert abs(cfg.torque_to_units(cfg.torque_limit)) < MAX_COMMAND_UNITS


@pytest.mark.parametrize(
    "spread, words",
    [
        ("spread = 3", "[identified] spread = 3: must be a table"),
        ("[identified.spread.k]\nmean = 0.01\nstd = inf\nn = 25", "[identified.spread.k] std = inf: must be a finite number"),
        ("[identified.spread.k]\nmean = 0.01\nstd = 0.001\nn = 0", "[identified.spread.k] n = 0: must be at least 2"),
        ('[identified.spread.k]\nmean = 0.01\nstd = 0.001\nn = "four"', "n = 'four': must be a whole number"),
        ("[identified.spread.k]\nmean = true\nstd = 0.001\nn = 25", "[identified.spread.k] mean = True: must be a number"),
        ("[identified.spread.k]\nmean = 1e300\nstd = 0.001\nn = 25", "not within x10 of the plant's k"),
    ],
)
def test_a_malformed_identified_spread_is_refused_by_name(tmp_path, cli, spread, words):
    path = tmp_path / "p.toml"
    path.write_text(
        "J1 = 1.35e-5\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\n"
        "[design]\ntheta_f = 1.0\numax = 3.8e-3\nT = 5e-3\n[identified]\n" + spread + "\n"
    )
    _one_line_refusal(cli("design", "--params", path, "--for-spread"), words)


def test_a_run_set_whose_profile_record_is_not_a_table_is_refused(tmp_path, cli):
    import json

    from twomass import DesignProblem, min_time, preset
    from twomass.plant.experiments import virtual_experiments

    d = min_time(DesignProblem(preset("table1"), theta_f=1.0, umax=3.8e-3), T=5e-3)
    rs = virtual_experiments(preset("table1"), d.u, d.T, theta_f=1.0, runs=1, seed=1, out=tmp_path / "rs")
    meta = json.loads((rs.path / "runset.json").read_text())
    meta["profile"] = "profile.csv"
    (rs.path / "runset.json").write_text(json.dumps(meta))
    _one_line_refusal(cli("analyze", rs.path), "profile must be a table")
