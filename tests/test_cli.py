"""The `twomass design` contract, run as a real subprocess."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow]  # subprocesses of the CLI, or many LPs: not in `make test-fast`

ROOT = Path(__file__).resolve().parent.parent


def run(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "twomass.cli", *args], capture_output=True, text=True, cwd=cwd or ROOT, env=env
    )


JSON_KEYS = {
    "feasible",
    "tf",
    "N",
    "T",
    "robust",
    "objective",
    "lp_solves",
    "lp_rounds",
    "seconds",
    "lower_bound_tf",
    "max_violation",
    "u",
}


def test_default_is_table1_nominal():
    r = run("design", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert JSON_KEYS <= set(out)
    assert out["feasible"] and out["T"] == 1e-3 and out["N"] == 721 and out["robust"] == []
    assert out["objective"] == "feasibility" and len(out["u"]) == 721
    assert out["max_violation"] <= 1.0 and out["lower_bound_tf"] < out["tf"]  # a fraction of its tolerance
    assert out["acceptance"]["terminal_angle"] == {
        "violation": out["acceptance"]["terminal_angle"]["violation"],
        "tolerance": 1e-5,
        "unit": "rad",
    }
    assert all(v["violation"] <= v["tolerance"] for v in out["acceptance"].values())


def test_robust_alone_means_k_and_files(tmp_path):
    csv, png = tmp_path / "p.csv", tmp_path / "p.png"
    r = run("design", "--robust", "--T", "0.005", "--json", "--out", str(csv), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["robust"] == ["k"] and out["N"] == 154
    lines = csv.read_text().splitlines()
    assert lines[0] == "t,u" and len(lines) == 155
    assert png.stat().st_size > 10_000


def test_overrides_params_file_and_objective(tmp_path):
    from twomass import preset

    f = tmp_path / "rig.toml"
    preset().replace(k=2e-2).to_toml(f)
    r = run(
        "design",
        "--params",
        str(f),
        "--fc",
        "3e-4",
        "--T",
        "0.01",
        "--theta",  # a file without a [design] table: the move is given, not defaulted
        "1",
        "--umax",
        "3.8e-3",
        "--objective",
        "fuel",
        "--robust",
        "k,J2",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["objective"] == "fuel" and out["robust"] == ["k", "J2"] and out["objective_value"] > 0


def test_fixed_N_mode():
    out = json.loads(run("design", "--N", "100", "--json").stdout)
    assert out["N"] == 100 and out["mode"] == "fixed-N" and 0.0066 < out["T"] < 0.0075


def test_human_output():
    r = run("design", "--T", "0.01")
    assert r.returncode == 0 and "nominal design: tf = 0.73 s" in r.stdout


def test_no_design_exit_1_with_reason():
    r = run("design", "--umax", "1e-3", "--T", "0.01")
    assert r.returncode == 1 and "cannot break away" in r.stderr
    r = run("design", "--umax", "1e-3", "--T", "0.01", "--json")
    assert r.returncode == 1 and json.loads(r.stdout)["feasible"] is False


@pytest.mark.parametrize(
    "args, words",
    [
        (["--J1", "-1"], "J1 = -1.0: must be positive"),
        (["--fs", "1e-4"], "fs must be at least fc"),
        (["--T", "abc"], "--T: invalid float value: 'abc'"),
        (["--T", "0"], "T must be a positive step"),
        (["--robust", "fc"], "robust parameter must be one of"),
        (["--preset", "nosuch"], "unknown preset 'nosuch'"),
        (["--params", "missing.toml"], "params file not found"),
        (["--T", "1e-3", "--N", "10"], "not allowed with argument"),
        (["--objective", "fast"], "invalid choice: 'fast'"),
    ],
)
def test_bad_input_exit_2_one_line(args, words):
    r = run("design", *args)
    assert r.returncode == 2
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""


@pytest.mark.parametrize("command", [["design"], ["sweep", "--grid", "theta_f=1"], ["loop", "--rounds", "1"]])
def test_a_bad_period_is_refused_before_the_design_stack_loads(command):
    """``--T`` is checked as the arguments are read: exit 2, one line, and neither SciPy nor the
    design stack imported (they take about a second)."""
    code = (
        "import sys; from twomass.cli import main; "
        f"rc = main({command + ['--T', '-1']!r}); "
        "heavy = [m for m in ('scipy', 'twomass.design.lp', 'twomass.plant.model') if m in sys.modules]; "
        "print(rc, heavy)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "2 []", r.stdout + r.stderr
    assert r.stderr.strip() == "twomass: error: argument --T: T must be a positive step in seconds, got -1.0"


@pytest.mark.parametrize(
    "args, words",
    [
        (["--J1", "-1"], "J1 = -1.0: must be positive (N·m·s²)"),
        (["--k", "nan"], "k = nan: must be a finite number"),
        (["--umax", "-1"], "umax must be positive (N·m), got -1.0"),
        (["--max-spring-torque", "0"], "--max-spring-torque must be a positive torque in N·m, got 0.0"),
    ],
)
def test_a_bad_plant_or_problem_value_is_refused_before_scipy_loads(args, words):
    """Values the plant and the design problem judge are checked with NumPy alone: exit 2, one
    line naming the field, and SciPy (about a second to import) not loaded."""
    code = (
        "import sys; from twomass.cli import main; "
        f"rc = main({['design', '--T', '0.005', *args]!r}); "
        "print(rc, [m for m in sys.modules if m == 'scipy' or m.startswith('scipy.')][:3])"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "2 []", r.stdout + r.stderr
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def profile_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("prof") / "nominal.csv"
    assert run("design", "--T", "0.005", "--out", str(path)).returncode == 0
    return path


def test_simulate_single(profile_csv, tmp_path):
    png = tmp_path / "sim.png"
    r = run("simulate", "--profile", str(profile_csv), "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["T"] == pytest.approx(0.005) and out["events"][0]["kind"] == "breakaway"
    assert abs(out["final_error"]["theta1"]) < 0.01 and png.stat().st_size > 10_000
    off = json.loads(run("simulate", "--profile", str(profile_csv), "--fc", "5.5e-4", "--json").stdout)
    assert abs(off["final_error"]["theta1"]) > 0.05  # more friction than designed for: falls short
    assert off["residual_vibration"]["theta2_p2p"] > out["residual_vibration"]["theta2_p2p"]


def test_simulate_runs(profile_csv, tmp_path):
    r = run(
        "simulate",
        "--profile",
        str(profile_csv),
        "--runs",
        "5",
        "--seed",
        "2",
        "--out",
        str(tmp_path / "rs"),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out["runs"]) == 5 and out["summary"]["error1_min"] < out["summary"]["error1_max"]
    assert (tmp_path / "rs" / "run_004.csv").exists()


@pytest.mark.parametrize(
    "content, words",
    [
        ("a,b\n1,2\n", "needs columns t,u"),
        ("t,u\n0,1\n0.1,1\n0.3,1\n", "uniformly spaced"),
        ("t,u\n0,1\n", "two finite"),
    ],
)
def test_simulate_bad_profile(tmp_path, content, words):
    f = tmp_path / "p.csv"
    f.write_text(content)
    r = run("simulate", "--profile", str(f))
    assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _options(parser, name="twomass"):
    """(command, option, action) of every option of every command."""
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, p in a.choices.items():
                yield from _options(p, f"{name} {sub}")
        elif not isinstance(a, argparse._HelpAction) and a.dest != "version":
            yield name, a.option_strings or [a.dest], a


def test_every_option_says_what_it_is_and_its_default():
    import argparse

    from twomass.cli import build_parser

    silent = [(c, o) for c, o, a in _options(build_parser()) if not a.help or a.help == argparse.SUPPRESS]
    assert not silent, silent
    unsaid = [
        (c, o, a.default)
        for c, o, a in _options(build_parser())
        if a.default not in (None, False, []) and "default" not in a.help
    ]
    assert not unsaid, unsaid


def test_a_closed_pipe_ends_quietly(monkeypatch, capsys):
    """``twomass design | head``: the reader went away; no traceback, no error line, exit 1."""
    import sys

    from twomass.cli import main

    class Gone:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Gone())
    assert main(["design", "--T", "0.005"]) == 1
    assert capsys.readouterr().err == ""


@pytest.mark.rig
def test_rig_sim_says_what_it_serves_and_a_plant_mismatch_is_named(rig_sim, tmp_path):
    """rig-sim serving Table I, a profile designed for another plant: the abort names the mismatch."""
    import subprocess
    import sys

    light = tmp_path / "light.toml"
    light.write_text(
        "J1 = 3.1e-4\nJ2 = 1.6e-4\nk = 0.035\nfc = 1.2e-3\nfs = 2.0e-3\n"
        "[design]\ntheta_f = 2.5\numax = 8.0e-3\nT = 4.0e-3\n"
    )
    profile = tmp_path / "light.csv"
    assert main_code("design", "--params", str(light), "--out", str(profile)) == 0
    sim = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "rig-sim", "--plant-error", "k=-0.1", "--duration", "0.5"],
        capture_output=True, text=True, timeout=60,
    )
    first, serving = sim.stdout.splitlines()[:2]
    assert first.startswith("/dev/pts/")
    assert serving.startswith("serving: plant (preset table1") and "plant error: k -10 %" in serving
    port = rig_sim()
    r = subprocess.run(
        [sys.executable, "-m", "twomass.cli", "rig", "run", "--port", port, "--profile", str(profile)]
        + ["--repeat", "1", "--pause", "0", "--out", str(tmp_path / "runs")],
        capture_output=True, text=True, timeout=120,
    )
    assert r.returncode == 1 and "aborted" in r.stderr, r.stderr
    assert "the virtual rig serves another plant" in r.stderr and "--params" in r.stderr, r.stderr


def main_code(*args) -> int:
    from twomass.cli import main

    return main(list(args))


def test_exact_out_writes_the_continuous_profile_and_says_what_it_wrote(cli, tmp_path):
    import pandas as pd

    out = tmp_path / "p.csv"
    r = cli("design", "--T", "0.005", "--exact", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    tf = json.loads(r.stdout)["tf_exact"]
    pieces = pd.read_csv(tmp_path / "p.exact.csv")
    assert list(pieces.columns) == ["t_start", "duration", "u"]
    assert pieces.duration.sum() == pytest.approx(tf, rel=1e-12) and pieces.u.max() <= 3.8e-3 + 1e-15
    sampled = pd.read_csv(out)
    assert len(sampled) == 145  # the LP profile at 5 ms is still what p.csv holds, as the line says
    assert "the LP profile sampled every 0.005 s" in r.stderr and "p.exact.csv: the continuous profile" in r.stderr


def test_the_search_ceiling_says_how_to_lift_it(cli):
    """A very soft spring (k = 1e-5, T = 10 ms): no horizon under the default ceiling, and the
    refusal names --tf-max; with it the tool finds N = 861, the independent LP's answer."""
    r = cli("design", "--k", "1e-5", "--T", "0.01")
    assert r.returncode == 1 and "--tf-max" in r.stderr
    r = cli("design", "--k", "1e-5", "--T", "0.01", "--tf-max", "20", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["N"] == 861


def test_a_ctrl_c_while_the_command_loads_is_an_interruption_not_a_traceback():
    """Ctrl-C in the first tenths of a second (the command's modules still importing) used to end
    in a KeyboardInterrupt traceback; held from the moment twomass.cli loads, main answers it."""
    import subprocess
    import sys

    code = (
        "import os, signal, sys; sys.argv = ['twomass', 'design', '--T', '0.005']; "
        "import twomass.cli as c; os.kill(os.getpid(), signal.SIGINT); sys.exit(c.main())"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "interrupted (before the command started; nothing was done)" in r.stderr and r.stdout == ""


def test_a_ctrl_c_python_swallows_in_a_callback_still_ends_the_command_as_interrupted():
    """A KeyboardInterrupt raised in a callback (an import's clean-up, a __del__) is swallowed by
    Python with an "Exception ignored" traceback, and the command ran on to exit 0. Now it is
    quiet, and the command ends as interrupted (exit 1), saying its output may be incomplete; a
    Ctrl-C while the parser is built is an interruption too (it was a traceback)."""
    import subprocess
    import sys

    code = (
        "import signal, sys; sys.argv = ['twomass']; import twomass.cli as c\n"
        "import twomass.cli.feedback as f\n"
        "class Bomb:\n"
        "    def __del__(self): signal.raise_signal(signal.SIGINT)\n"
        "def run(args):\n"
        "    Bomb()\n"  # dropped at once: its __del__ raises in a callback
        "    print('result'); return 0\n"
        "f.run = run\n"
        "sys.exit(c.main(['feedback']))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
    assert "twomass: interrupted (the output above may be incomplete)" in r.stderr and r.stdout == "result\n"


def test_the_design_line_calls_pulses_saturated_only_at_umax(cli):
    """Table I at 5 ms peaks at 2.92 mN·m, below Umax 3.8: the line said "2 saturated pulses"."""
    r = cli("design", "--T", "0.005")
    assert r.returncode == 0 and "2 pulses at the peak (below Umax), 2 creep segments, peak 2.917 mN·m" in r.stdout
    assert "saturated" not in r.stdout.splitlines()[0] and "one sample less (N - 1) proved infeasible" in r.stdout
