import math

import control
import numpy as np
import pytest
from scipy.linalg import expm

from twomass.plant import model
from twomass.plant.model import Parameters


def test_table1_preset_values(table1):
    assert table1.as_dict() == {
        "J1": 1.35e-5,
        "J2": 7.13e-5,
        "k": 1.00e-2,
        "fc": 4.32e-4,
        "fs": 1.58e-3,
        "c": 0.0,
        "b1": 0.0,
    }
    assert model.preset_design("table1")["umax"] == 3.8e-3
    assert "table1" in model.presets()


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("J1", 0.0, r"J1 = 0.0: must be positive \(N·m·s²\)"),
        ("J2", -1.0, "J2 = -1.0: must be positive"),
        ("k", float("nan"), "k = nan: must be a finite number"),
        ("fc", -1e-4, r"fc = -0.0001: must be non-negative \(N·m\)"),
        ("c", float("inf"), "c = inf: must be a finite number"),
        ("J1", "heavy", "J1 = 'heavy': must be a number"),
    ],
)
def test_bad_parameters_name_field_and_value(table1, field, value, words):
    with pytest.raises(ValueError, match=words):
        table1.replace(**{field: value})


def test_fs_below_fc_rejected(table1):
    with pytest.raises(ValueError, match=r"fs must be at least fc: fs = 0.0001"):
        table1.replace(fs=1e-4)


def test_unknown_field_rejected(table1):
    with pytest.raises(ValueError, match="unknown parameter field"):
        table1.replace(mass=1.0)


def test_toml_round_trip(tmp_path, table1):
    p = table1.replace(c=1e-5)
    path = tmp_path / "p.toml"
    p.to_toml(path, name="rig A")
    assert Parameters.from_toml(path) == p
    assert 'name = "rig A"' in path.read_text()


def test_toml_errors_are_value_errors(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        Parameters.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("J1 = = 3")
    with pytest.raises(ValueError, match="not valid TOML"):
        Parameters.from_toml(bad)
    bad.write_text("J1 = 1.0\n")
    with pytest.raises(ValueError, match="J2 is missing"):
        Parameters.from_toml(bad)


def test_natural_frequency_matches_eigenvalues(table1):
    A, _ = model.state_space(table1)
    w = np.sort(np.abs(np.linalg.eigvals(A).imag))[-1]
    assert model.natural_frequencies(table1)[1] == pytest.approx(w, rel=1e-12)


def test_zoh_matches_python_control(table1):
    T = 1e-3
    A, B = model.state_space(table1)
    Ad, Bd = model.zoh(A, B, T)
    sysd = control.c2d(control.ss(A, B, np.eye(4), 0), T, method="zoh")
    assert np.allclose(Ad, sysd.A, rtol=1e-12, atol=1e-15)
    assert np.allclose(Bd, sysd.B, rtol=1e-10, atol=1e-12)
    for bad in (0.0, -1e-3, float("nan"), float("inf")):  # the one step rule, limits.check_step
        with pytest.raises(ValueError, match=r"T must be a positive step in seconds, got"):
            model.zoh(A, B, bad)


def test_statespace_export(table1):
    sys = model.to_statespace(table1)
    assert isinstance(sys, control.StateSpace)
    assert sys.output_labels[-1] == "spring_torque"
    poles = np.sort(np.abs(sys.poles()))
    assert poles[-1] == pytest.approx(model.natural_frequencies(table1)[1])
    assert model.to_statespace(table1, dt=1e-3).dt == 1e-3


def test_condensed_matches_recursion(table1):
    T, N = 1e-3, 50
    Ad, Bd = model.zoh(*model.state_space(table1), T)
    c = model.condensed(Ad, Bd, N)
    rng = np.random.default_rng(0)
    un = rng.uniform(-1e-3, 3e-3, N)
    x = np.zeros((N + 1, 4))
    for j in range(N):
        x[j + 1] = Ad @ x[j] + Bd[:, 0] * un[j]
    assert np.allclose(c.Gamma @ un, x[-1], rtol=1e-12, atol=1e-15)
    assert np.allclose(c.V @ un, x[:N, 2], rtol=1e-12, atol=1e-15)
    assert np.allclose(c.Phi, np.linalg.matrix_power(Ad, N))


def test_rigid_body_bound_closed_form(table1):
    got = model.rigid_body_time(table1, 1.0, 3.8e-3)
    J = 1.35e-5 + 7.13e-5
    assert got == pytest.approx(math.sqrt(2 * J * (1 / (3.8e-3 - 4.32e-4) + 1 / 4.32e-4)))
    assert model.rigid_body_time(table1, 1.0, 3e-4) == math.inf  # umax below fc
    assert model.rigid_body_time(table1.replace(fc=0, fs=0), 1.0, 1e-3) == math.inf  # cannot stop


@pytest.mark.parametrize("p", ["k", "J1", "J2"])
def test_sensitivity_states_match_finite_differences(table1, p):
    """Augmented sensitivity states equal d x / d p of simulated trajectories."""
    T, N = 1e-3, 300
    rng = np.random.default_rng(1)
    u = rng.uniform(0, 3.8e-3, N) - table1.fc

    def run(A, B):
        Ad, Bd = model.zoh(A, B, T)
        x = np.zeros(A.shape[0])
        for uj in u:
            x = Ad @ x + Bd[:, 0] * uj
        return x

    xs = run(*model.sensitivity_system(table1, p))[4:]
    h = getattr(table1, p) * 1e-6
    fd = (
        run(*model.state_space(table1.replace(**{p: getattr(table1, p) + h})))
        - run(*model.state_space(table1.replace(**{p: getattr(table1, p) - h})))
    ) / (2 * h)
    assert np.allclose(xs, fd, rtol=1e-5, atol=1e-8 * np.abs(fd).max())


def test_sensitivity_several_parameters(table1):
    A, B = model.sensitivity_system(table1, ["k", "J2"])
    assert A.shape == (12, 12) and B.shape == (12, 1)
    Ak, _ = model.sensitivity_system(table1, "k")
    assert np.allclose(A[:8, :8], Ak)
    with pytest.raises(ValueError, match="robust parameter must be one of"):
        model.sensitivity_system(table1, "fc")
    with pytest.raises(ValueError, match="repeat"):
        model.sensitivity_system(table1, ["k", "k"])


def test_k_sensitivity_identity(table1):
    """Paper eq. 14: J1*theta1s + J2*theta2s = 0 for the k-sensitivity."""
    A, B = model.sensitivity_system(table1, "k")
    E = expm(A * 0.37)
    x0 = np.zeros(8)
    x0[:4] = [0.2, -0.1, 1.0, 0.5]
    x = E @ x0
    mom0 = table1.J1 * x0[4] + table1.J2 * x0[5]
    assert abs(table1.J1 * x[4] + table1.J2 * x[5] - mom0) < 1e-12
