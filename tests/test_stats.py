import numpy as np
import pytest

from twomass import DesignProblem, min_time
from twomass.analysis.plots import paper_figures
from twomass.analysis.robustness import robustness_curve
from twomass.analysis.stats import align, box, box_over_time, compare, extremes, spring_torque_envelope
from twomass.plant.experiments import virtual_experiments
from twomass.storage.runs import RunWriter, create_runset, load


def test_box_hand_computed_with_outliers():
    v = [1, 2, 3, 4, 5, 6, 7, 8, 9, 100]
    b = box(v)
    # numpy's linear quartiles: q1 = 3.25, median 5.5, q3 = 7.75; IQR 4.5; fences -3.5 and 14.5
    assert (b.q1, b.median, b.q3) == (3.25, 5.5, 7.75)
    assert b.low == 1 and b.high == 9  # whiskers: extremes of the non-outliers
    assert b.outliers.tolist() == [100] and b.maximum == 100 and b.minimum == 1
    assert b.mean == pytest.approx(14.5) and b.n == 10


def test_box_agrees_with_numpy_and_ignores_nan():
    rng = np.random.default_rng(0)
    v = rng.normal(size=101)
    b = box(np.append(v, np.nan))
    q1, q2, q3 = np.percentile(v, [25, 50, 75])
    assert (b.q1, b.median, b.q3) == pytest.approx((q1, q2, q3))
    iqr = q3 - q1
    inside = v[(v >= q1 - 1.5 * iqr) & (v <= q3 + 1.5 * iqr)]
    assert b.low == inside.min() and b.high == inside.max() and b.n == 101
    assert box([]).n == 0


def _set(tmp_path, name, runs):
    path = create_runset(
        tmp_path / name,
        source="rig",
        profile_t=[0.0, 0.1],
        profile_u=[1e-3, 0.0],
        T=0.1,
        params={"k": 0.01},
        extra={"theta_f": 1.0},
    )
    for i, (t, th1) in enumerate(runs):
        with RunWriter(path, i) as w:
            w.extend(np.column_stack([t, th1, th1, np.zeros_like(t)]))
            w.finish()
    return load(path)


def test_unequal_runs_are_aligned_not_truncated(tmp_path):
    rs = _set(
        tmp_path,
        "u",
        [
            (np.array([0, 0.1, 0.2, 0.3]), np.array([0, 1, 2, 3.0])),
            (np.array([0, 0.15, 0.3, 0.45, 0.6]), np.array([0, 1.5, 3, 4.5, 6.0])),
        ],
    )
    t, v = align(rs, "theta1")
    assert t[-1] == pytest.approx(0.6) and v.shape == (2, 7)
    assert np.isnan(v[0, -1]) and v[1, -1] == 6.0  # the shorter run ends, the longer one counts
    assert v[1, 1] == pytest.approx(1.0)  # interpolated onto the common base
    evo = box_over_time(rs, "theta1")
    assert evo.n.tolist() == [2, 2, 2, 2, 1, 1, 1]


@pytest.fixture(scope="module")
def runsets(table1, tmp_path_factory):
    out = tmp_path_factory.mktemp("sets")
    sets = {}
    for name, robust in (("nominal", ()), ("robust", ("k",))):
        d = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=robust), T=1e-3)
        sets[name] = virtual_experiments(
            table1, d.u, d.T, theta_f=1.0, runs=25, seed=4, out=out / name, name=name
        )
    return sets


def test_extremes_and_comparison(runsets):
    ex = extremes(runsets["nominal"])
    errs = {r.index: r.theta1[-100:].mean() for r in runsets["nominal"].runs}
    assert ex["largest"] == max(errs, key=errs.get) and ex["smallest"] == min(errs, key=errs.get)
    table = compare(runsets["nominal"], runsets["robust"])
    df = table.to_frame()
    row = df[df.quantity.str.startswith("residual vibration")].iloc[0]
    assert row.robust < row.nominal  # the robust design vibrates less after tf
    pulses = df[df.quantity == "saturated pulses in the profile"].iloc[0]
    assert pulses.robust > pulses.nominal
    assert "| quantity |" in table.to_markdown()


def test_spring_torque_envelope(runsets):
    st = spring_torque_envelope(runsets["nominal"])
    assert np.all(st.maximum >= st.mean - 1e-15) and st.tf == pytest.approx(0.721)


def test_paper_figures_written(runsets, tmp_path):
    paths = paper_figures(runsets["nominal"], runsets["robust"], tmp_path)
    names = {p.name for p in paths}
    assert {"fig2_profiles.png", "fig5_boxes_nominal.png", "fig8_spring_robust.png"} <= names
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_robustness_curve(table1):
    # a velocity floor of 0.03 rad/s: at the default 1e-3 a 10 % stiffness error stops inertia 1 in
    # the creep segments of either design, and the robust one loses its edge (measured at -10 %:
    # 1.32 against 1.26 mN·m); the floor costs no time here (tf 0.725 s and 0.770 s either way)
    dn = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, eps=0.03), T=5e-3)
    dr = min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",), eps=0.03), T=5e-3)
    assert (dn.tf, dr.tf) == (
        min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3), T=5e-3).tf,
        min_time(DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",)), T=5e-3).tf,
    )
    curve = robustness_curve(
        table1, {"nominal": (dn.u, dn.T), "robust": (dr.u, dr.T)}, errors=[-0.1, -0.05, 0.0, 0.05, 0.1]
    )
    n, r = curve.vibration["nominal"], curve.vibration["robust"]
    assert r[0] < n[0] and r[-1] < n[-1]  # at +-10 % stiffness error the robust design vibrates less
    assert len(curve.plot().lines) == 2


def test_error_spread_matches_the_per_run_errors(runsets):
    from twomass.analysis.stats import error_spread, per_run

    df = error_spread(runsets)
    assert list(df.design) == ["nominal", "robust"] and (df.runs == 25).all()
    for name, rs in runsets.items():
        e = np.array([m["error1_pct"] for m in per_run(rs)])  # independent of the table's code path
        row = df[df.design == name].iloc[0]
        assert (
            row["min"] == e.min()
            and row["max"] == e.max()
            and row["range"] == pytest.approx(e.max() - e.min())
        )
        q1, q3 = np.quantile(e, [0.25, 0.75])
        assert row["iqr"] == pytest.approx(q3 - q1) and row["std"] == pytest.approx(np.std(e, ddof=1))
        assert row["tf"] == pytest.approx(rs.tf)
