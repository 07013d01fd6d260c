"""Certified answers do not depend on how many BLAS threads the process has."""

import json
import os
import subprocess
import sys

import pytest

from twomass.core import threads

#: The key designs, computed by the library alone (no entry point that limits the process): every
#: certified number as hex floats, and the BLAS threads the process really had outside them.
SCRIPT = r"""
import json
import numpy as np
from threadpoolctl import threadpool_info
from twomass import DesignProblem, min_time, preset
from twomass.design.exact import refine
from twomass.design.minimax import min_time_minimax
from twomass.design.reversal import min_time_reversal

def hexes(a):
    return [float(v).hex() for v in np.ravel(a)]

p = preset("table1")
out = {"blas_threads": sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})}
for name, robust, order in (("nominal", (), 1), ("robust", ("k",), 1), ("robust2", ("k",), 2)):
    d = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=robust, robust_order=order), T=1e-3)
    e = refine(d)
    out[name] = {"N": d.N, "u": hexes(d.u), "tf_exact": e.tf.hex(), "switch_times": hexes(e.switch_times),
                 "converged": e.converged, "certificate": e.certificate}
m = min_time_minimax(DesignProblem(p, theta_f=1.0, umax=3.8e-3), 5e-3, {"k": 0.3}, 5e-3)
out["minimax"] = {"N": m.N, "beta": float(m.beta).hex(), "u": hexes(m.u)}
from twomass.design.residual import min_time_residual
b = min_time_residual(DesignProblem(p, theta_f=1.0, umax=3.8e-3), 5e-3, {"k": 0.1}, 0.01)
out["residual"] = {"N": b.N, "worst": float(b.worst).hex(), "u": hexes(b.u)}
r = min_time_reversal(DesignProblem(p, theta_f=1.0, umax=3.8e-3, umin=-3.8e-3, intersample_step=5e-3), 0.05,
                      time_limit=float("inf"), node_limit=20_000)
out["reversal"] = {"N": r.N, "optimal": r.optimal, "u": hexes(r.u)}
print(json.dumps(out))
"""


def _run(n: int) -> dict:
    env = threads.child_env(threads=n)
    env.pop(threads.OVERRIDE_VAR, None)
    r = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


@pytest.mark.slow
def test_certified_results_are_the_same_with_1_2_and_4_blas_threads():
    runs = {n: _run(n) for n in (1, 2, 4)}
    for n, out in runs.items():
        # the process really had n threads outside the designs (OpenBLAS gives no more than the cores)
        assert out.pop("blas_threads") == [min(n, os.cpu_count())]
    for kind in ("nominal", "robust", "robust2"):
        assert runs[1][kind]["converged"] and runs[1][kind]["certificate"].startswith("LP infeasible")
    assert runs[1]["reversal"]["optimal"]
    assert runs[2] == runs[1] and runs[4] == runs[1]  # bit for bit: N, profiles, tf*, switch times


def test_one_thread_inside_and_the_limit_back_after():
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    @threads.single_threaded
    def inside():
        return blas()

    with threadpool_limits(limits=2, user_api="blas"):  # a process with two threads (the suite has one)
        before = blas()  # {2}, or {1, 2} with a single-threaded BLAS loaded by another test
        assert 2 in before
        assert inside() == {1}
        with threads.one_thread(), threads.one_thread():  # nested: the outermost gives the limit back
            assert blas() == {1}
        assert blas() == before


def test_child_env_and_a_bad_override(monkeypatch):
    env = threads.child_env({}, threads=3)
    assert all(env[name] == "3" for name in threads.ENV_VARS)
    monkeypatch.setenv(threads.OVERRIDE_VAR, "two")
    with pytest.raises(ValueError, match="TWOMASS_BLAS_THREADS must be a positive integer, got 'two'"):
        threads.blas_threads()
    monkeypatch.setenv(threads.OVERRIDE_VAR, "2")
    assert threads.blas_threads() == 2 and os.environ[threads.OVERRIDE_VAR] == "2"


#: Table I robust at 1 ms and the neighbour that was not certified under other BLAS kernels
#: (theta_f 0.9: 435 iterations, 4.1 s and not certified with Sandy Bridge's before the tidy-up
#: and the stall test), refined as another machine's OpenBLAS would round them.
KERNEL_SCRIPT = r"""
import json
from twomass import DesignProblem, min_time, preset
from twomass.design.exact import refine

out = {}
for theta in (1.0, 0.9):
    d = min_time(DesignProblem(preset("table1"), theta_f=theta, umax=3.8e-3, robust=("k",)), T=1e-3)
    e = refine(d)
    out[str(theta)] = {"tf": e.tf, "certified": e.certified, "stops": e.stops}
print(json.dumps(out))
"""


@pytest.mark.slow
@pytest.mark.parametrize("kernel", ["Haswell", "Sandybridge", "Nehalem"])
def test_the_refinement_gives_the_same_answer_with_another_machines_blas_kernels(kernel):
    """OpenBLAS picks its kernels by CPU (an AVX-512 machine SkylakeX's, Haswell's an AVX2 one),
    and SLSQP's path follows their rounding: the number of iterations differs from machine to
    machine (Table I robust: 37 under SkylakeX's, 46, 37 and 37 under these), but each answer is
    certified and the same to 1e-9 (measured: 2e-12 at most). Before the path rows left out the
    move's end and crawls were solved again (``exact._PathRows``, ``exact._Stall``) they agreed
    to 1e-5 only (Table I robust at 5 ms: 0.7677976 s under SkylakeX's, 0.7677258 s under
    Haswell's)."""
    env = {**threads.child_env(threads=1), "OPENBLAS_CORETYPE": kernel}
    r = subprocess.run(
        [sys.executable, "-c", KERNEL_SCRIPT], env=env, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    for theta, tf in (("1.0", 0.76771968569), ("0.9", 0.74723309033)):
        assert out[theta]["certified"] and out[theta]["stops"] == 0, (kernel, theta, out[theta])
        assert out[theta]["tf"] == pytest.approx(tf, rel=1e-9)
