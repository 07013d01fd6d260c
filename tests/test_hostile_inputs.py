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
        (["--J2", "-1e-5"], ["J2 must be positive", "-1e-05"]),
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
        ("J1 = true\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\n", ["J1 must be a number", "True"]),
        (
            "J1 = 1.35e-5\nJ2 = 7.13e-5\nk = 0.01\nfc = 4.32e-4\nfs = 1.58e-3\nb_1 = 0\n",
            ["unknown key 'b_1'"],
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
        ('checksum = "no"\n', ["checksum must be true or false", "'no'"]),
        ("retries = 2.5\n", ["retries must be a whole number", "2.5"]),
        ("torque_limit = 100\n", ["torque_limit 100", "limit 10 V"]),
        ("enable_wait = 1e6\n", ["enable_wait must be 0..10 s"]),
        ("timeout = true\n", ["timeout must be a number"]),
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
