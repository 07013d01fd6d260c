"""A chain of n disks: the model, the plant file's array form, the design LP and its least horizon.

The independent formulation here is built from DESIGN.md §6's equations, not from the tool's code:
the chain's matrices written out by hand, the condensed ("ARMA") LP on the torques alone (the
tool's keeps the states as variables), the sensitivities by complex step of the condensed map
(the tool integrates sensitivity states), a different HiGHS method (dual simplex; the tool's first
is the interior point), and the least horizon by solving every N upward from the rigid-body bound.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linprog

from twomass import DesignProblem, min_time, preset
from twomass.core.schema.base import SchemaError
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.plant.chain import Chain, read_chain
from twomass.plant.model import Parameters, state_space

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "docs" / "examples" / "three_disk.toml"
FOUR = ROOT / "docs" / "examples" / "four_disk.toml"


# -- the independent formulation ---------------------------------------------------------------
def _matrices(J, k, c, p=None, h=0.0):
    """A, B of the chain written out disk by disk; ``p`` (``"k2"``, ``"J1"``) perturbed by ``h``
    (complex: the complex step)."""
    J = np.array(J, dtype=complex)
    k, c = np.array(k, dtype=complex), np.array(c, dtype=complex)
    if p is not None:
        (k if p[0] == "k" else J)[int(p[1:]) - 1] += h
    n = len(J)
    A = np.zeros((2 * n, 2 * n), dtype=complex)
    for i in range(n):
        A[i, n + i] = 1.0
        for j, (kk, cc) in ((i - 1, (k[i - 1], c[i - 1])) if i > 0 else (None, (0, 0)),
                            (i + 1, (k[i], c[i])) if i < n - 1 else (None, (0, 0))):
            if j is None:
                continue
            A[n + i, i] -= kk / J[i]
            A[n + i, j] += kk / J[i]
            A[n + i, n + i] -= cc / J[i]
            A[n + i, n + j] += cc / J[i]
    B = np.zeros(2 * n, dtype=complex)
    B[n] = 1.0 / J[0]
    return A, B


def _zoh(A, B, T):
    d = len(B)
    M = np.zeros((d + 1, d + 1), dtype=complex)
    M[:d, :d], M[:d, d] = A * T, B * T
    E = expm(M)
    return E[:d, :d], E[:d, d]


def _complex_step_rows(J, k, c, T, N, p, shift=0.0):
    """``d/dp`` of the condensed map's rows (the final state per unit torque of each sample) by
    complex step, at ``p`` moved by the real ``shift``."""
    n = len(J)
    J, k = list(J), list(k)
    (k if p[0] == "k" else J)[int(p[1:]) - 1] += shift
    h = 1e-20
    Phip, Gamp = _zoh(*_matrices(J, k, c, p, 1j * h), T)
    pw, rows = np.eye(2 * n, dtype=complex), np.zeros((2 * n, N), dtype=complex)
    for i in range(N - 1, -1, -1):
        rows[:, i] = pw @ Gamp
        pw = Phip @ pw
    return rows.imag / h


def _reference_feasible(J, k, c, fc, fs, theta_f, umax, T, N, robust=(), eps=1e-3, substep=5e-4, order=1):
    """The condensed LP of one horizon, on the torques only: feasible or not (HiGHS dual simplex).
    Order 2: the second derivatives by a central difference (step 1e-5 of p) of the complex step's
    first ones, accurate to about 1e-8."""
    n = len(J)
    A, B = _matrices(J, k, c)
    Phi, Gam = (m.real for m in _zoh(A, B, T))
    powers = [np.eye(2 * n)]
    for _ in range(N):
        powers.append(Phi @ powers[-1])
    # x_j = sum_{i<j} Phi^(j-1-i) Gam (u_i - fc): rows on u and their constant
    X = np.zeros((N + 1, 2 * n, N))
    for j in range(1, N + 1):
        for i in range(j):
            X[j, :, i] = powers[j - 1 - i] @ Gam
    const = -fc * X.sum(axis=2)
    eq_rows, eq_rhs = [X[N]], [np.r_[np.full(n, theta_f), np.zeros(n)] - const[N]]
    S = np.zeros((2 * (n - 1), 2 * n))
    for i in range(n - 1):
        S[i, i], S[i, i + 1] = 1, -1
        S[n - 1 + i, n + i], S[n - 1 + i, n + i + 1] = 1, -1
    derivatives = [_complex_step_rows(J, k, c, T, N, p) for p in robust]  # d/dp of the final stretches
    if order == 2:
        for p in robust:
            h = 1e-5 * (k if p[0] == "k" else J)[int(p[1:]) - 1]
            up, down = (_complex_step_rows(J, k, c, T, N, p, s) for s in (h, -h))
            derivatives.append((up - down) / (2 * h))
    for dX in derivatives:
        eq_rows.append(S @ dX)
        eq_rhs.append(S @ dX.sum(axis=1) * fc)
    ub_rows = [-X[j, n] for j in range(1, N)]
    ub_rhs = [const[j, n] - eps for j in range(1, N)]
    points = int(round(T / substep)) - 1
    for f in np.arange(1, points + 1) / (points + 1):  # the floor inside the samples 1 … N-2
        Pf, Gf = (m.real for m in _zoh(A, B, f * T))
        for j in range(1, N - 1):
            row = (Pf @ X[j])[n].copy()
            row[j] += Gf[n]
            ub_rows.append(-row)
            ub_rhs.append(-eps + (Pf @ const[j])[n] - Gf[n] * fc)
    A_eq, b_eq = np.vstack(eq_rows), np.concatenate(eq_rhs)
    scale = np.abs(A_eq).max(axis=1)
    bounds = [(fs, umax)] + [(0.0, umax)] * (N - 1)
    res = linprog(np.zeros(N), A_ub=np.array(ub_rows), b_ub=np.array(ub_rhs), A_eq=A_eq / scale[:, None],
                  b_eq=b_eq / scale, bounds=bounds, method="highs-ds")
    assert res.status in (0, 2), res.message
    return res.status == 0


def _reference_least(chain, theta_f, umax, T, robust=(), order=1, start=None):
    """The least feasible N: every horizon from the rigid-body bound (or ``start``) upward until one
    is feasible."""
    J, k, c = chain.J, chain.k, chain.c
    N = math.ceil(math.sqrt(2 * theta_f * sum(J) * (1 / (umax - chain.fc[0]) + 1 / chain.fc[0])) / T - 1e-9)
    N = max(N, start or 0)
    while not _reference_feasible(J, k, c, chain.fc[0], chain.fs[0], theta_f, umax, T, N, robust, order=order):
        N += 1
    return N


# -- the model ----------------------------------------------------------------------------------
def test_two_disks_are_the_two_mass_plant():
    p = Parameters(J1=1.35e-5, J2=7.13e-5, k=1e-2, fc=4.32e-4, fs=1.58e-3, c=2e-5, b1=1e-5)
    chain = Chain.from_parameters(p)
    A, B = chain.matrices()
    A2, B2 = state_space(p)
    assert np.allclose(A, A2, rtol=1e-14, atol=0) and np.allclose(B.ravel(), np.ravel(B2), rtol=1e-14, atol=0)
    assert chain.to_parameters() == p
    w = chain.natural_frequencies()
    assert w.shape == (1,) and w[0] == pytest.approx(math.sqrt(p.k * (1 / p.J1 + 1 / p.J2)), rel=1e-12)


def test_the_chain_matrices_are_the_equations_written_out():
    chain, _, _ = read_chain(FOUR)
    A, B = chain.matrices()
    A_ref, B_ref = _matrices(chain.J, chain.k, chain.c)
    assert np.allclose(A, A_ref.real, rtol=1e-14, atol=1e-12) and np.allclose(B.ravel(), B_ref.real)
    assert chain.state_names() == tuple(f"theta{i}" for i in range(1, 5)) + tuple(f"omega{i}" for i in range(1, 5))
    for name in ("k2", "J3"):
        dA, dB = chain.derivative(name)
        h = 1e-20
        Ap, Bp = _matrices(chain.J, chain.k, chain.c, name, 1j * h)
        assert np.allclose(dA, Ap.imag / h, rtol=1e-10, atol=1e-6) and np.allclose(dB.ravel(), Bp.imag / h)


# -- the plant file -----------------------------------------------------------------------------
def _file(tmp_path, text):
    path = tmp_path / "plant.toml"
    path.write_text(text + '\n[design]\ntheta_f = 1.0\numax = 3.8e-3\nT = 5e-3\n')
    return path


def test_a_two_disk_array_file_is_the_same_plant_and_the_same_design(tmp_path, cli):
    arrays = _file(tmp_path, "J = [1.35e-5, 7.13e-5]\nk = [1.0e-2]\nfc = 4.32e-4\nfs = 1.58e-3")
    assert Parameters.from_toml(arrays) == preset("table1")
    r = cli("design", "--params", arrays, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["tf"] == pytest.approx(0.725, abs=1e-12)


@pytest.mark.parametrize("text, words", [
    ("J = [1e-3, 2e-3]\nk = [1.0, 2.0]", "k has 2 values; 2 disks have 1"),
    ("J = [1e-3, -2e-3, 1e-3]\nk = [1.0, 2.0]", "J[1] = -0.002: must be positive (N·m·s²)"),
    ("J = [1e-3, 2e-3]\nk = [0.0]", "k[0] = 0.0: must be positive (N·m/rad)"),
    ("J = [1e-3, 2e-3]\nJ1 = 1e-3\nk = [1.0]", "J1 beside the array J"),
    ("J = [1e-3, 2e-3, 3e-3]\nk = [1.0, 1.0]\nc = [0.1]", "c has 1 values; 3 disks have 2"),
    ("J = [1e-3, 2e-3, 3e-3]\nk = [1.0, 1.0]\nfc = [0.02, 0.0, 0.0]\nfs = [0.01, 0.0, 0.0]", "fs of disk 1"),
])
def test_a_bad_chain_file_is_refused_naming_the_key_and_nothing_is_written(tmp_path, cli, text, words):
    path = _file(tmp_path, text)
    r = cli("design", "--params", path, "--out", tmp_path / "p.csv")
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "p.csv").exists()


def test_friction_on_another_disk_is_refused_naming_the_disk(tmp_path):
    path = _file(tmp_path, "J = [1e-3, 2e-3, 3e-3]\nk = [1.0, 1.0]\nfc = [0.01, 0.005, 0.0]\nfs = [0.02, 0.01, 0.0]")
    chain, _, _ = read_chain(path)
    with pytest.raises(ValueError, match="friction on disk 2"):
        ChainProblem(chain, 1.0, 0.5)


def test_a_chain_of_three_is_refused_by_the_two_mass_commands(tmp_path, cli):
    r = cli("simulate", "--params", THREE, "--profile", tmp_path / "none.csv")
    assert r.returncode == 2
    with pytest.raises(SchemaError, match="a chain of 3 disks"):
        Parameters.from_toml(THREE)


# -- the design ---------------------------------------------------------------------------------
@pytest.mark.parametrize("robust", [(), ("k",)])
def test_two_disks_give_the_two_mass_designs_minimum_time(robust):
    """An independent implementation of the paper's LP (the chain's) meets the two-mass tool's
    certified N on Table I: 145 and 154 samples at 5 ms (0.725 s and 0.770 s)."""
    p = preset("table1")
    two = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=robust), T=5e-3)
    chain = min_time_chain(ChainProblem(Chain.from_parameters(p), 1.0, 3.8e-3, robust=robust), 5e-3)
    assert chain.N == two.N and chain.proved_least
    assert chain.check()["final_error"] < 1e-12


CASES = {
    "three nominal": (THREE, {}, ()),
    "three robust k": (THREE, {}, ("k",)),
    "three robust k2": (THREE, {}, ("k2",)),
    "three damped robust k": (THREE, {"c": (3e-3, 3e-3)}, ("k",)),
    "four nominal": (FOUR, {}, ()),
    "four robust k": (FOUR, {}, ("k",)),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_least_horizon_agrees_with_an_independent_lp(case):
    path, change, robust = CASES[case]
    chain, design, _ = read_chain(path)
    if change:
        chain = Chain(J=chain.J, k=chain.k, fc=chain.fc, fs=chain.fs, c=change["c"], b=chain.b)
    T = 10e-3 if path == FOUR else 5e-3
    d = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"], robust=robust), T)
    assert d.proved_least, d.certificate()
    assert d.N == _reference_least(chain, design["theta_f"], design["umax"], T, d.problem.robust)
    check = d.check()
    assert check["final_error"] < 1e-12 and check["omega1_min"] > 0  # at rest to round-off, never stopping
    assert np.all(d.u >= -1e-15) and np.all(d.u <= design["umax"] * (1 + 1e-12)) and d.u[0] >= chain.fs[0]


def test_the_search_finds_the_least_horizon_where_feasibility_is_not_monotone(monkeypatch):
    """Feasible horizons: 125 alone, then every N from 133 on. Bisection from the bound ends at the
    pair 133 feasible / 132 infeasible, which a bisection's certificate would call least; the search
    then solves every horizon below it down to the rigid-body bound (121) and returns 125, proved."""
    from twomass.design import chain as dc

    feasible = {125} | set(range(133, 10_000))
    asked = []

    def oracle(problem, T, N, decision_only=False):
        asked.append(N)
        u = np.full(N, 0.5)
        return ("feasible", u, np.zeros((N + 1, 6))) if N in feasible else ("infeasible", None, None)

    monkeypatch.setattr(dc, "solve_chain", oracle)
    chain, design, _ = read_chain(THREE)
    problem = ChainProblem(chain, design["theta_f"], design["umax"])
    T = chain.rigid_body_time(design["theta_f"], design["umax"]) / 120.5  # the bound: 121 samples
    d = dc.min_time_chain(problem, T, relax=False)
    assert d.rigid_body_N == 121 and d.N == 125 and d.proved_least
    assert d.certificate() == ("N = 125 is feasible and every N from the rigid-body bound (121) to 124 is "
                               "infeasible: 125 samples is the least")
    assert {132, 133} <= set(asked) and set(range(121, 133)) <= set(asked)
    narrow = dc.min_time_chain(problem, T, window=3, relax=False)  # a window short of the bound says so
    assert not narrow.proved_least and "not solved" in narrow.certificate()


def test_the_relaxation_proves_every_horizon_below_its_least_one_infeasible(monkeypatch):
    """The same non-monotone horizons with a monotone relaxation feasible from 123: bisection on the
    relaxation finds 123, the real LP is solved from 123 up, 125 is the least, and no horizon below
    123 is solved with the real LP."""
    from twomass.design import chain as dc

    feasible, relaxed_from, asked = {125} | set(range(133, 10_000)), 123, []

    def oracle(problem, T, N, decision_only=False):
        relaxed = problem.eps == 0.0 and problem.substep == 0.0
        asked.append((N, relaxed))
        ok = N >= relaxed_from if relaxed else N in feasible
        return ("feasible", np.full(N, 0.5), np.zeros((N + 1, 6))) if ok else ("infeasible", None, None)

    monkeypatch.setattr(dc, "solve_chain", oracle)
    chain, design, _ = read_chain(THREE)
    problem = ChainProblem(chain, design["theta_f"], design["umax"])
    T = chain.rigid_body_time(design["theta_f"], design["umax"]) / 120.5
    d = dc.min_time_chain(problem, T)
    assert d.N == 125 and d.proved_least and d.relaxed_N == 123
    assert [N for N, relaxed in asked if not relaxed] == [123, 124, 125]
    assert {(122, True), (123, True)} <= set(asked)
    assert "every N below 123 is infeasible" in d.certificate() and "from 123 to 124" in d.certificate()
    viscous = ChainProblem(Chain(J=chain.J, k=chain.k, fc=0.02, fs=0.03, b=(1e-4, 0, 0)), 1.0, 0.5, robust=("k",))
    assert not dc.relaxation_is_monotone(viscous) and dc.relaxation_is_monotone(problem)


@pytest.mark.slow
def test_design_prints_a_certified_minimum_time_for_three_disks_robust_to_every_spring(cli, tmp_path):
    r = cli("design", "--params", THREE, "--robust", "k", "--json", "--out", tmp_path / "c.csv")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["n_disks"] == 3 and out["robust"] == ["k1", "k2"] and out["proved_least"]
    assert out["tf"] == pytest.approx(out["N"] * 2e-3) and out["check"]["final_error"] < 1e-12
    assert len((tmp_path / "c.csv").read_text().splitlines()) == out["N"] + 1
    assert json.loads((tmp_path / "c.chain.json").read_text())["N"] == out["N"]


def test_design_refuses_an_option_a_chain_design_does_not_apply(cli):
    for option in (["--max-spring-torque", "0.1"], ["--N", "100"], ["--allow-reversal"]):
        r = cli("design", "--params", THREE, *option)
        assert r.returncode == 2 and "not applied to a chain" in r.stderr, (option, r.stderr)
    r = cli("design", "--params", THREE, "--robust-order", "2")
    assert r.returncode == 2 and "--robust-order goes with --robust" in r.stderr, r.stderr


def test_design_robust_order_2_on_a_chain_says_so_and_records_it(cli, tmp_path):
    out = tmp_path / "r2.csv"
    r = cli("design", "--params", THREE, "--T", "0.005", "--robust", "k", "--robust-order", "2", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "robust to k1, k2 (second order too) design for three_disk" in r.stdout
    record = json.loads(out.with_suffix(".chain.json").read_text())
    assert record["robust_order"] == 2 and record["N"] == 190 and record["proved_least"]


def test_robust_names_are_checked_against_the_chain():
    chain, design, _ = read_chain(THREE)
    assert ChainProblem(chain, 1.0, 0.5, robust=("k",)).robust == ("k1", "k2")
    with pytest.raises(ValueError, match="k1 … k2 and J1 … J3"):
        ChainProblem(chain, 1.0, 0.5, robust=("k3",))


def test_the_search_is_the_same_with_one_and_two_threads():
    """The least horizon, its proof and every LP's decision (the interior point's last iterations
    move with round-off in the LP's data, which the BLAS threads change)."""
    code = ("from twomass.plant.chain import read_chain; from twomass.design.chain import ChainProblem, "
            f"min_time_chain; c, d, _ = read_chain(r'{THREE}'); r = min_time_chain(ChainProblem(c, 1.0, 0.5, "
            "robust=('k',)), 10e-3); print(r.N, r.proved_least, r.certificate(), "
            "[(t.N, t.relaxed, t.status) for t in r.trials])")
    outs = []
    for threads in ("1", "2"):
        env = {"OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": threads, "MKL_NUM_THREADS": threads,
               "PATH": "/usr/bin:/bin"}
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
        assert r.returncode == 0, r.stderr
        outs.append(r.stdout.strip())
    assert outs[0] == outs[1]


@pytest.mark.slow
@pytest.mark.parametrize(("path", "robust"), [(THREE, ("k",)), (FOUR, ("J4",))])
def test_robust_order_2_agrees_with_an_independent_lp_and_is_the_two_mass_order_2(path, robust):
    """Order 2 zeroes the second derivatives' stretches too: the least horizon is the independent
    LP's (its second derivatives by finite differences of complex steps), the answer is proved
    least, and it costs more samples than order 1. Below the order-1 horizon the reference need
    not look: every order-2 design meets the order-1 rows."""
    chain, design, _ = read_chain(path)
    T = 10e-3 if path == FOUR else 5e-3
    first = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"], robust=robust), T)
    second = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"], robust=robust, robust_order=2), T)
    assert second.proved_least, second.certificate()
    assert second.N > first.N
    reference = _reference_least(chain, design["theta_f"], design["umax"], T, second.problem.robust, order=2,
                                 start=first.N)
    assert second.N == reference
    assert second.check()["final_error"] < 1e-12 and second.to_json()["robust_order"] == 2


def test_robust_order_2_on_two_disks_is_the_two_mass_tools():
    p = preset("table1")
    two = min_time(DesignProblem(p, theta_f=1.0, umax=3.8e-3, robust=("k",), robust_order=2), T=5e-3)
    chain = min_time_chain(ChainProblem(Chain.from_parameters(p), 1.0, 3.8e-3, robust=("k",), robust_order=2), 5e-3)
    assert chain.N == two.N == 163 and chain.proved_least


def test_the_residual_of_an_order_2_design_grows_as_the_cube_of_the_stiffness_error():
    """Every spring softer by e: the final stretches of the linear chain (written out here) grow as
    e² for the order-1 design and e³ for order 2 (halving e from 1 % divides them by 4 and by 8)."""
    chain, design, _ = read_chain(THREE)
    T, fc = 5e-3, chain.fc[0]

    def stretch(u, e):
        A, B = (m.real for m in _matrices(chain.J, [v * (1 - e) for v in chain.k], chain.c))
        Phi, Gam = (m.real for m in _zoh(A, B, T))
        x = np.zeros(6)
        for v in u:
            x = Phi @ x + Gam * (v - fc)
        return np.linalg.norm([x[0] - x[1], x[1] - x[2], (x[3] - x[4]) * 0.05, (x[4] - x[5]) * 0.05])

    at_2_percent = []
    for order, ratio in ((1, 4.0), (2, 8.0)):
        d = min_time_chain(ChainProblem(chain, design["theta_f"], design["umax"], robust=("k",), robust_order=order), T)
        r = stretch(d.u, 0.01) / stretch(d.u, 0.005)
        assert r == pytest.approx(ratio, rel=0.05), (order, r)
        at_2_percent.append(stretch(d.u, 0.02))
    assert at_2_percent[1] < 0.1 * at_2_percent[0]


@pytest.mark.parametrize("damped", [False, True])
def test_the_two_mass_search_returns_the_least_horizon_the_chain_search_proves(damped):
    """The two-mass search certifies "N feasible, N − 1 infeasible"; the chain search on the same
    plant proves every shorter horizon infeasible (undamped: by the relaxation) or scans down to the
    rigid-body bound (b1 on a robust design, said so). They agree on the light plant (not Table I);
    ``benchmarks/bench_two_mass_least.py`` checks 24 cases."""
    p = Parameters(J1=3.1e-4, J2=1.6e-4, k=0.035, fc=1.2e-3, fs=2.0e-3, c=3e-5 if damped else 0.0,
                   b1=2e-5 if damped else 0.0)
    two = min_time(DesignProblem(p, theta_f=2.5, umax=8e-3, robust=("k",)), T=5e-3)
    chain = min_time_chain(ChainProblem(Chain.from_parameters(p), 2.5, 8e-3, robust=("k",)), 5e-3)
    assert chain.N == two.N == (323 if damped else 325)
    if damped:
        assert not chain.proved_least and chain.scanned[0] == chain.rigid_body_N
        assert "with viscous friction b on a disk that bound is no proof" in chain.certificate()
    else:
        assert chain.proved_least and chain.relaxed_N is not None


def test_a_step_too_fine_is_refused_before_work_and_one_too_coarse_ends_at_the_ceiling(cli):
    r = cli("design", "--params", THREE, "--T", "1e-6")
    assert r.returncode == 2 and "the design needs at least 8.04e+05 samples" in r.stderr, r.stderr
    chain, design, _ = read_chain(THREE)
    d = min_time_chain(ChainProblem(chain, 1.0, design["umax"]), 0.5)  # ω1 cannot stay up through 0.5 s holds
    assert d.N is None and d.ceiling == 30 and max(t.N for t in d.trials) <= 30
    assert "no horizon up to the search's ceiling, 30 samples (15 s; the rigid-body bound is 0.8036 s)" in d.certificate()
