"""Continuous minimum time: the classic benchmark, Table I, the CLI contract."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from twomass import DesignProblem, min_time, preset
from twomass.exact import refine
from twomass.model import Parameters

CLASSIC = Parameters(J1=1.0, J2=1.0, k=1.0, fc=0.0, fs=0.0)


def _classic(robust=()):
    return DesignProblem(CLASSIC, theta_f=1.0, umax=1.0, umin=-1.0, velocity_constraint=False, robust=robust)


def test_classic_benchmark_matches_the_literature():
    # frictionless two-mass rest-to-rest, |u| <= 1: tf* = 4.2179, switches 1.0027, 2.1089, 3.2152
    d = min_time(_classic(), T=0.01)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert e.tf == pytest.approx(4.2179, rel=1e-5)
    assert e.switch_times == pytest.approx([1.0027, 2.1089, 3.2152], rel=5e-5)
    assert e.tf < d.tf  # the sample grid can only be slower
    assert e.final_error < 1e-9 and e.stops == 0  # the exact simulation ends at rest at the target


def test_classic_robust_to_k():
    e = refine(min_time(_classic(("k",)), T=0.01))
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert e.tf == pytest.approx(5.8660, rel=1e-5)
    assert len(e.switch_times) == 5  # six bang-bang arcs


def test_table1_nominal_refines_below_the_sample_grid():
    problem = DesignProblem(preset())
    d = min_time(problem, T=1e-3)
    e = refine(d)
    assert e.converged and e.certificate.startswith("LP infeasible")
    assert d.tf - 1e-3 < e.tf < d.tf
    assert "creep" in e.kinds  # the creep arc at the velocity floor survives refinement
    assert e.stops == 0 and e.final_error < 1e-5  # exact simulation (creep as 0.1 ms pieces)


@pytest.mark.slow
def test_table1_robust_is_certified_after_a_restart():
    """From 1 ms SLSQP stops at a local optimum; the restart from 2 ms / 0.5 ms finds the certified one."""
    d = min_time(DesignProblem(preset(), robust=("k",)), T=1e-3)
    first = refine(d, restarts=False)
    assert first.certificate.startswith("NOT certified")  # the LP at N = 768 does better than it
    e = refine(d)
    assert e.certificate.startswith("LP infeasible") and "restarted" in e.certificate
    assert e.tf < first.tf and d.tf - 1e-3 < e.tf < d.tf
    assert e.tf == pytest.approx(0.767720, abs=2e-6)
    assert e.stops == 0 and e.final_error < 1e-5


@pytest.mark.slow
def test_cli_exact_json_keys():
    cmd = [sys.executable, "-m", "twomass.cli", "design", "--J1", "1", "--J2", "1", "--k", "1", "--fc", "0"]
    cmd += ["--fs", "0", "--umax", "1", "--umin", "-1", "--no-velocity-constraint", "--T", "0.02"]
    out = json.loads(
        subprocess.run([*cmd, "--exact", "--json"], capture_output=True, text=True, check=True).stdout
    )
    assert out["tf_exact"] == pytest.approx(4.2179, rel=1e-5)
    assert out["switch_times"] == pytest.approx([1.0027, 2.1089, 3.2152], rel=5e-5)
    bad = subprocess.run([*cmd, "--exact", "--objective", "fuel"], capture_output=True, text=True)
    assert bad.returncode == 2 and "objective must be feasibility" in bad.stderr
