"""Feedback beside the feedforward profile: a tracking law in the host's sample loop.

At every sample ``k`` of period ``T`` (s) the motor torque is the profile's ``u*(k)`` plus a
correction from the measured state against the design's predicted trajectory ``x*(k)`` (the exact
model with nominal friction; after the move, rest at the target):

    u(k) = clip(u*(k) + d(k), -umax, umax),    d(k + 1) = -K [e^(k), d(k), q(k)]

- ``e^`` estimates the tracking error ``x - x*`` (rad, rad/s) from both encoders by a steady-state
  Kalman observer on the sliding model, whose measurement noise is the encoders' quantisation
  (a count ``q`` gives variance ``q²/12``) and whose process noise is the friction's scatter
  (a torque of :data:`FRICTION_SCATTER` ``fc``).
- ``d`` is the correction being applied: computed at ``k - 1`` and applied during sample ``k``
  (the one-sample computation delay is part of the model the gains are designed on).
- ``q`` (rad·s) integrates theta1's error as the encoder reads it (not the estimate, which the
  sliding model leads astray while inertia 1 is stuck): the integral action that breaks static
  friction near the target. It is held while the torque is clipped (anti-windup), and the correction is the one
  applied (``d = u - u*``).
- ``K`` is the LQR gain (python-control ``dlqr``) of that augmented model, from weights on the
  angle errors, velocity errors, the integral and the torque, each relative to a natural scale.

After ``tf + settle`` the law is off: the motor gets zero torque and friction holds inertia 1.
The law's stability on the nominal plant, at k ±30 %, and with one extra sample of delay, and its
gain, phase and delay margins (loop broken at the plant input; on the nominal plant and at k
±30 %), are :func:`assess`'s; a law that is unstable on any of them, or whose margins are below
:data:`MIN_GAIN_MARGIN` and :data:`MIN_PHASE_MARGIN`, is refused by :func:`check`.

The model is linear only while inertia 1 slides forward; whether the law holds on the plant with
friction is what :func:`twomass.design.closed_loop.play` (the exact stick–slip stepper, one sample
at a time, the encoders quantised) measures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twomass.plant.model import Parameters, natural_frequencies, state_space, zoh

__all__ = [
    "Weights",
    "FeedbackLaw",
    "design_law",
    "pid_law",
    "tune_pid",
    "observer_gain",
    "loop_gain",
    "assess",
    "check",
    "plant_differences",
    "MIN_GAIN_MARGIN",
    "MIN_PHASE_MARGIN",
    "K_RANGE",
]

#: The friction's run-to-run scatter the observer expects, as a fraction of fc (torque noise).
FRICTION_SCATTER = 0.1
#: A law must keep at least this gain margin (ratio) and phase margin (degrees), on the plant and at k ±K_RANGE.
MIN_GAIN_MARGIN = 2.0
MIN_PHASE_MARGIN = 30.0
#: ... and be stable with the stiffness off by this relative amount either way.
K_RANGE = 0.3
#: Encoder counts per revolution the rig's encoders have (RIG.md), for the observer's noise.
COUNTS_PER_REV = 8192


@dataclass(frozen=True)
class Weights:
    """LQR weights, each on its quantity over its natural scale (dimensionless).

    The defaults were chosen on a grid of 24 around them (``benchmarks/bench_feedback.py``
    measures them): on Table I at 5 ms and on the light plant at 4 ms they keep gain margins of 2.6
    and 3.9, phase margins of 49 and 38 degrees, stability with 2 and 4 extra samples of delay, and
    the final errors of 25 runs within 0.7 % and 0.15 % of theta_f at k and k ±10 %.

    Attributes
    ----------
    angle : float
        On theta1 and theta2 errors over ``angle_scale`` (rad).
    velocity : float
        On omega1 and omega2 errors over ``angle_scale / period`` (rad/s, ``period`` the flexible mode's).
    integral : float
        On the integral of theta1's error over ``angle_scale * period`` (rad·s).
    torque : float
        On the correction over ``umax`` (N·m).
    angle_scale : float
        rad (default 0.01: errors of 1 % of a radian).
    observer : float
        The observer's process noise relative to :data:`FRICTION_SCATTER` ``fc`` (larger: a faster
        observer that trusts the encoders more).
    """

    angle: float = 0.3
    velocity: float = 0.1
    integral: float = 0.3
    torque: float = 1.0
    angle_scale: float = 0.01
    observer: float = 1.0

    def __post_init__(self):
        for name in ("angle", "velocity", "integral", "torque", "angle_scale", "observer"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ValueError(f"weight {name} must be a non-negative number, got {v!r}")
        if self.torque <= 0 or self.angle_scale <= 0 or self.observer <= 0:
            raise ValueError(f"weights torque and angle_scale must be positive, got {self.torque!r}, {self.angle_scale!r}")

    @classmethod
    def parse(cls, text: str) -> Weights:
        """``"angle=1,torque=0.5"`` -> Weights (the others at their defaults)."""
        out = {}
        names = {f for f in cls.__dataclass_fields__}
        for item in str(text).split(","):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in names:
                raise ValueError(f"weights must be NAME=VALUE[,...] with NAME in {', '.join(sorted(names))}, got {item!r}")
            try:
                out[key] = float(value)
            except ValueError:
                raise ValueError(f"weight {key}: {value!r} is not a number") from None
        return cls(**out)


@dataclass(frozen=True)
class FeedbackLaw:
    """A designed tracking law (:func:`design_law`); numbers in SI units.

    Attributes
    ----------
    T : float
        Sample period, s.
    umax : float
        The motor's torque range is ``-umax .. umax``, N·m.
    K : ndarray, shape (6,)
        Gains on ``[e_theta1, e_theta2 (rad), e_omega1, e_omega2 (rad/s), d (N·m), q (rad·s)]``,
        N·m per unit.
    L : ndarray, shape (4, 2)
        Observer gain, per rad of each encoder's innovation.
    settle : float
        After the move the law holds the target this long, s, then is off (zero torque).
    plant : Parameters
        The plant the law was designed on.
    weights : Weights
    source : str
        Where the plant came from.
    pid : tuple of float, optional
        ``(kp, ki, kd)`` for a PID law (:func:`pid_law`): N·m/rad on theta1's error, N·m/(rad·s) on
        its integral, N·m·s/rad on omega1's estimated error; then ``K`` is ``[kp, 0, kd, 0, 0, ki]``
        and only the observer weight applies. None for the LQR law.
    """

    T: float
    umax: float
    K: np.ndarray
    L: np.ndarray
    settle: float
    plant: Parameters
    weights: Weights = field(default_factory=Weights)
    source: str = "given in Python"
    pid: tuple | None = None

    def to_toml(self) -> str:
        """The law as TOML: ``[law]`` (T, umax, settle, K, L), ``[weights]`` and ``[plant]``."""
        def arr(a):
            return "[" + ", ".join(repr(float(v)) for v in np.ravel(a)) + "]"

        w = self.weights
        lines = [
            "# A feedback law designed by twomass feedback: u = clip(u* + d, -umax, umax) (SI units)",
            "[law]",
            f"T = {self.T!r}          # s",
            f"umax = {self.umax!r}    # N·m, the motor's range is -umax .. umax",
            f"settle = {self.settle!r}  # s held after the move, then off",
            f"K = {arr(self.K)}  # on e_theta1, e_theta2 (rad), e_omega1, e_omega2 (rad/s), d (N·m), q (rad·s)",
            f"L = {arr(self.L)}  # observer gain, 4 x 2 by rows",
            f'source = "{self.source}"',
            *([f"pid = {arr(self.pid)}  # kp N·m/rad, ki N·m/(rad·s), kd N·m·s/rad: K is these gains"]
              if self.pid is not None else []),
            "",
            "[weights]",
            *(f"{name} = {getattr(w, name)!r}" for name in
              (("observer",) if self.pid is not None else w.__dataclass_fields__)),
            "",
            "[plant]",
            *(f"{k} = {v!r}" for k, v in self.plant.as_dict().items() if isinstance(v, int | float)),
        ]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_toml(cls, path) -> FeedbackLaw:
        """Read a law written by :meth:`to_toml` (:class:`twomass.core.schema.law.LawFile`): every
        key checked, unknown ones refused."""
        from twomass.core.schema.base import read_toml

        return cls._from_tables(read_toml(path, "feedback law"), f"feedback law {path}")

    @classmethod
    def from_record(cls, record: dict) -> FeedbackLaw:
        """The law a run set recorded (:func:`twomass.design.closed_loop.law_record`), checked as a
        file is."""
        if not isinstance(record, dict):
            raise ValueError(f"the run set's feedback record must be a table, got {type(record).__name__}")
        law = {k: record[k] for k in ("T", "umax", "settle", "K", "L", "source", "pid") if k in record and record[k] is not None}
        if isinstance(law.get("L"), list) and all(isinstance(row, list) for row in law["L"]):
            law["L"] = [v for row in law["L"] for v in row]  # recorded 4 x 2, filed by rows
        data = {"law": law, "plant": record.get("plant", {}), "weights": record.get("weights", {})}
        return cls._from_tables(data, "the run set's feedback record")

    @classmethod
    def _from_tables(cls, data: dict, where: str) -> FeedbackLaw:
        """The law from its ``[law]``, ``[plant]`` and ``[weights]`` tables, checked against the schema."""
        from twomass.core.schema.base import SchemaError, validate
        from twomass.core.schema.law import LawFile

        checked = validate(LawFile, data, where)
        law, K = checked.law, np.array(checked.law.K, dtype=float)
        plant = Parameters(**checked.plant.model_dump(exclude={"name"}))
        pid = None
        if law.pid is not None:
            pid = _pid_gains(law.pid, f"{where}: [law] pid")
            if not np.array_equal(K, _pid_K(*pid)):
                raise SchemaError(f"{where}: K {K.tolist()} is not the PID's [kp, 0, kd, 0, 0, ki] for pid {list(pid)}")
        try:
            weights = Weights(**checked.weights.given())
        except ValueError as exc:
            raise SchemaError(f"{where}: [weights]: {exc}") from None
        return cls(float(law.T), float(law.umax), K, np.array(law.L, dtype=float).reshape(4, 2),
                   float(law.settle), plant, weights, law.source or where, pid)


# -- the model the gains are designed on ----------------------------------------------------------
def _period(params: Parameters) -> float:
    return 2 * math.pi / float(natural_frequencies(params)[1])


def augmented(params: Parameters, T: float):
    """``(A, B)`` of ``z = [e (4), d, q]`` over one sample: ``e' = Ad e + Bd d``, ``d' = v``,
    ``q' = q + T e_theta1``; ``v`` the new correction (N·m)."""
    Ad, Bd = zoh(*state_space(params), T)
    A = np.zeros((6, 6))
    A[:4, :4] = Ad
    A[:4, 4] = Bd[:, 0]
    A[5, 0] = T
    A[5, 5] = 1.0
    B = np.zeros((6, 1))
    B[4, 0] = 1.0
    return A, B


def design_law(
    params: Parameters, T: float, umax: float, weights: Weights | None = None, *, settle: float = 1.0,
    counts_per_rev: int = COUNTS_PER_REV, source: str = "given in Python",
) -> FeedbackLaw:
    """The LQR tracking law for ``params`` at period ``T`` (s) with torque range ``±umax`` (N·m).

    Parameters
    ----------
    weights : Weights, optional
        The LQR weights (default :class:`Weights` ()).
    settle : float
        Hold after the move, s, then off.
    counts_per_rev : int
        The encoders' resolution, for the observer's measurement noise.
    """
    import control

    from twomass.core import limits

    T = limits.check_step(T)
    if not (isinstance(umax, int | float) and math.isfinite(umax) and umax > 0):
        raise ValueError(f"umax must be a positive torque (N·m), got {umax!r}")
    if not (isinstance(settle, int | float) and math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle must be a non-negative duration (s), got {settle!r}")
    w = weights or Weights()
    try:
        period = _period(params)
        a, v = w.angle_scale, w.angle_scale / period
        Q = np.diag([w.angle / a**2, w.angle / a**2, w.velocity / v**2, w.velocity / v**2, 0.0,
                     w.integral / (a * period) ** 2])
        R = np.array([[w.torque / umax**2]])
    except (OverflowError, ZeroDivisionError) as exc:  # a plant or a torque far outside any rig's range
        raise ValueError(f"no feedback law for this plant and umax = {umax!r} N·m: its weights overflow ({exc})") from None
    if not (np.isfinite(Q).all() and np.isfinite(R).all() and R[0, 0] > 0):
        raise ValueError(f"no feedback law for this plant and umax = {umax!r} N·m: its weights are not finite")
    A, B = augmented(params, T)
    try:
        K, _, _ = control.dlqr(A, B, Q, R)
    except (control.ControlArgument, ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"no feedback law for these weights ({w}): {exc}") from None
    L = observer_gain(params, T, umax, w.observer, counts_per_rev)
    return FeedbackLaw(T, float(umax), np.asarray(K, dtype=float)[0], L, float(settle), params, w, source)


def observer_gain(params: Parameters, T: float, umax: float, observer: float = 1.0,
                  counts_per_rev: int = COUNTS_PER_REV) -> np.ndarray:
    """The current estimator's gain (4 x 2, per rad of each encoder's innovation): a steady-state
    Kalman filter on the sliding model at period ``T`` (s), measurement noise the quantisation of
    ``counts_per_rev`` counts a turn, process noise ``observer`` times :data:`FRICTION_SCATTER` fc
    (N·m; at least 1e-3 of ``umax``)."""
    import control

    Ad, Bd = zoh(*state_space(params), T)
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    quant = (2 * math.pi / counts_per_rev) ** 2 / 12 if counts_per_rev else 1e-12
    noise = (observer * FRICTION_SCATTER * max(params.fc, 1e-3 * umax)) ** 2
    RN = quant * np.eye(2)
    try:
        _, P, _ = control.dlqe(Ad, Bd, C, np.array([[noise]]), RN)  # P: the prediction's error covariance
    except (control.ControlArgument, ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"no observer for observer weight {observer!r}: {exc}") from None
    return np.asarray(P @ C.T @ np.linalg.inv(C @ P @ C.T + RN), dtype=float)  # with this sample's reading


def plant_differences(a: Parameters, b: Parameters, rel: float = 1e-9) -> list[str]:
    """The fields in which two plants differ (beyond ``rel``), each as ``"k 0.01 vs 0.02 N·m/rad"``."""
    from twomass.plant.model import UNITS

    out = []
    for name, x in a.as_dict().items():
        y = getattr(b, name)
        if not math.isclose(x, y, rel_tol=rel, abs_tol=0.0):
            out.append(f"{name} {x:.4g} vs {y:.4g} {UNITS[name]}")
    return out


def _pid_gains(value, what: str) -> tuple[float, float, float]:
    """``(kp, ki, kd)`` checked: three finite, non-negative numbers, kp or ki above zero."""
    if isinstance(value, str):
        value = value.split(",")
    try:
        gains = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be three numbers KP,KI,KD, got {value!r}") from None
    if len(gains) != 3 or not all(math.isfinite(g) and g >= 0 for g in gains):
        raise ValueError(f"{what} must be three finite non-negative numbers KP,KI,KD, got {value!r}")
    if gains[0] == 0 and gains[1] == 0:
        raise ValueError(f"{what}: kp and ki are both 0, so nothing holds the target ({value!r})")
    return gains


def _pid_K(kp: float, ki: float, kd: float) -> np.ndarray:
    """The PID as the law's gains on ``[e_theta1, e_theta2, e_omega1, e_omega2, d, q]``."""
    return np.array([kp, 0.0, kd, 0.0, 0.0, ki])


def pid_law(
    params: Parameters, T: float, umax: float, kp: float, ki: float, kd: float, *, settle: float = 1.0,
    observer: float = 1.0, counts_per_rev: int = COUNTS_PER_REV, source: str = "given in Python",
) -> FeedbackLaw:
    """A PID law on inertia 1 played like the LQR law (:class:`twomass.design.closed_loop.Tracker`):
    ``d = -(kp e_theta1 + kd e^_omega1 + ki q)``, with ``e^_omega1`` the observer's estimate
    (:func:`observer_gain`) and ``q`` the integral of theta1's reading against the reference.

    Parameters
    ----------
    kp : float
        N·m/rad.
    ki : float
        N·m/(rad·s).
    kd : float
        N·m·s/rad.

    Its margins are :func:`assess`'s as for any law; :func:`check` refuses one that fails them.
    Table I at 5 ms, for example: kp 0.002, ki 0.003, kd 0.001 keeps a gain margin of 2.4 and 47°
    of phase, slower than the LQR law (largest pole 0.995 against 0.980)."""
    from twomass.core import limits

    T = limits.check_step(T)
    if not (isinstance(umax, int | float) and math.isfinite(umax) and umax > 0):
        raise ValueError(f"umax must be a positive torque (N·m), got {umax!r}")
    if not (isinstance(settle, int | float) and math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle must be a non-negative duration (s), got {settle!r}")
    gains = _pid_gains((kp, ki, kd), "pid")
    L = observer_gain(params, T, umax, observer, counts_per_rev)
    return FeedbackLaw(T, float(umax), _pid_K(*gains), L, float(settle), params, Weights(observer=observer),
                       source, gains)


#: The grid :func:`tune_pid` searches: each gain at the LQR law's own scale times 2**-j, j = 0..7
#: (kd also 0).
PID_GRID = tuple(2.0**-j for j in range(8))
#: ... and how many of its stable candidates, fastest first, it checks before it gives up.
PID_CHECKS = 40


def tune_pid(
    params: Parameters, T: float, umax: float, *, settle: float = 1.0, observer: float = 1.0,
    counts_per_rev: int = COUNTS_PER_REV, source: str = "given in Python",
) -> FeedbackLaw:
    """The fastest PID on a grid that passes :func:`check` (its margins, at k ±30 % too).

    The grid is around the LQR law's own gains for the same plant (:func:`design_law`): kp at the
    sum of its two angle gains, kd at the sum of its two velocity gains, ki at its integral gain,
    each times :data:`PID_GRID`. The stable candidates are taken by their largest closed-loop pole,
    least first, and the first that passes :func:`check` is the answer; ValueError when none of the
    first :data:`PID_CHECKS` does. Table I at 5 ms: kp 2.8e-3, ki 6.1e-3, kd 7.4e-4, largest pole
    0.990 (the LQR's 0.980)."""
    import itertools

    lqr = design_law(params, T, umax, Weights(observer=observer), settle=settle, counts_per_rev=counts_per_rev)
    K = lqr.K
    scale = (abs(K[0] + K[1]), abs(K[5]), abs(K[2] + K[3]))  # kp, ki, kd
    stable = []
    for i, (a, b, c) in enumerate(itertools.product(PID_GRID, PID_GRID, (*PID_GRID, 0.0))):
        gains = (scale[0] * a, scale[1] * b, scale[2] * c)
        law = FeedbackLaw(lqr.T, lqr.umax, _pid_K(*gains), lqr.L, lqr.settle, params, Weights(observer=observer),
                          f"{source}; PID tuned on a grid around the LQR gains", gains)
        r = _radius(law, params)
        if r < 1:
            stable.append((r, i, law))
    stable.sort(key=lambda t: (t[0], t[1]))
    for _, _, law in stable[:PID_CHECKS]:
        try:
            check(law)
        except ValueError:
            continue
        return law
    raise ValueError(
        f"no PID on the grid keeps the margins ({len(stable)} of {len(PID_GRID) ** 2 * (len(PID_GRID) + 1)} stable, "
        f"the {min(len(stable), PID_CHECKS)} fastest checked): give --pid KP,KI,KD, or use the LQR law"
    )


# -- stability and margins --------------------------------------------------------------------------
def _controller(law: FeedbackLaw):
    """The law as a discrete state-space map from the encoders' errors (rad) to the correction d
    (N·m), on the design plant: states ``[e^ (4), d, q]`` (estimator in its current form)."""
    import control

    Ac, Bc, Cc = _controller_arrays(law)
    return control.ss(Ac, Bc, Cc, np.zeros((1, 2)), law.T)


def _controller_arrays(law: FeedbackLaw):
    """``(Ac, Bc, Cc)`` of :func:`_controller` (no feedthrough)."""
    Ad, Bd = zoh(*state_space(law.plant), law.T)
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    L, K = law.L, law.K
    # e^(k) = (I - L C)(Ad e^(k-1) + Bd d(k-1)) + L y(k); d(k) = -K [e^(k-1)..]: written with the
    # prediction p(k) = Ad e^(k-1) + Bd d(k-1) as the state
    n = 6
    Ac = np.zeros((n, n))
    Bc = np.zeros((n, 2))
    IL = np.eye(4) - L @ C
    # state s = [p (4), d, q]; e^ = IL p + L y
    Ke, kd, kq = K[:4], K[4], K[5]
    # d' = -(Ke e^ + kd d + kq q);  p' = Ad e^ + Bd d ;  q' = q + T e^_theta1
    Ac[:4, :4] = Ad @ IL
    Ac[:4, 4] = Bd[:, 0]
    Bc[:4] = Ad @ L
    Ac[4, :4] = -Ke @ IL
    Ac[4, 4] = -kd
    Ac[4, 5] = -kq
    Bc[4] = -Ke @ L
    Ac[5, 5] = 1.0  # q integrates the reading of theta1 (not the estimate)
    Bc[5, 0] = law.T
    Cc = np.zeros((1, n))
    Cc[0, 4] = 1.0
    return Ac, Bc, Cc


def _plant(params: Parameters, T: float, delay: int = 0):
    """The sliding plant from torque (N·m) to the encoders (rad) at period T, with ``delay`` extra samples."""
    import control

    Ad, Bd = zoh(*state_space(params), T)
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    P = control.ss(Ad, Bd, C, np.zeros((2, 1)), T)
    if delay:
        z = control.tf([1], [1] + [0] * delay, T)
        P = P * control.ss(z)
    return P


def _radius(law: FeedbackLaw, params: Parameters, delay: int = 0, gain: float = 1.0) -> float:
    """Largest closed-loop pole magnitude of the law (its correction times ``gain``) on the sliding
    plant ``params`` with ``delay`` extra samples (below 1: stable)."""
    if delay:
        import control

        loop = control.feedback(_plant(params, law.T, delay), _controller(law) * gain, sign=+1)  # u = +d
        return float(np.abs(np.linalg.eigvals(loop.A)).max())
    # without extra delay, the loop's matrix directly: x' = Ad x + Bd gain d, s' = Ac s + Bc C x
    Ad, Bd = zoh(*state_space(params), law.T)
    Ac, Bc, Cc = _controller_arrays(law)
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    A = np.block([[Ad, gain * Bd @ Cc], [Bc @ C, Ac]])
    return float(np.abs(np.linalg.eigvals(A)).max())


def _gain_margin(law: FeedbackLaw, params: Parameters | None = None) -> tuple[float, float]:
    """``(upper, lower)``: the factors on the correction at which the loop on ``params`` (default the
    law's plant) turns unstable, by bisection on the closed-loop poles (``upper`` inf: none up to
    100; ``lower`` 0: none down to 0.01)."""
    params = params or law.plant

    def stable(g):
        return _radius(law, params, 0, g) < 1

    out = []
    for lo, hi in ((1.0, 100.0), (1.0, 0.01)):
        if stable(hi):
            out.append(math.inf if hi > 1 else 0.0)
            continue
        for _ in range(24):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        out.append(hi)
    return out[0], out[1]


def loop_gain(law: FeedbackLaw, params: Parameters | None = None):
    """The loop broken at the plant input, ``G = -C P`` (negative-feedback sign), as a python-control
    discrete state-space system (torque N·m in, N·m out; period ``law.T``): the law ``C`` on the
    sliding plant ``P`` of ``params`` (default the law's own).

    For python-control's tools: ``control.bode_plot(loop_gain(law))``, ``control.nyquist_plot``.
    Its margins are :func:`assess`'s. ``control.stability_margins(G, method="frd")`` agrees with
    them (Table I's default law: gain 2.572 and phase 48.8° both ways); its default method finds
    crossovers by polynomial roots, which on this loop of order 10 gives spurious ones (gain 0.78,
    phase -2.8° at 15.6 rad/s, where ``abs(G)`` is 0.25; python-control issue #523)."""
    return -(_controller(law) * _plant(params or law.plant, law.T))


def _phase_margin(law: FeedbackLaw, params: Parameters | None = None) -> tuple[float, float, float]:
    """``(phase margin (degrees), crossover (rad/s), delay margin (s))``: at every frequency up to
    Nyquist where the loop gain ``G = -C P`` (broken at the plant input, negative-feedback sign)
    crosses 1, the distance of its phase from -180 degrees; the least of them, its frequency, and
    the least of each crossing's distance over its frequency (inf: no crossover)."""
    import control

    G = loop_gain(law, params)
    w = np.geomspace(1e-2, math.pi / law.T, 20000)
    resp = control.frequency_response(G, w)
    h = np.asarray(resp.complex).ravel()
    mag = np.abs(h)
    cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    if cross.size == 0:
        return math.inf, math.nan, math.inf
    pm = 180.0 - np.degrees(np.abs(np.angle(h[cross])))
    i = int(np.argmin(pm))
    return float(pm[i]), float(w[cross[i]]), float((np.radians(pm) / w[cross]).min())


def assess(law: FeedbackLaw) -> dict:
    """The law's stability and margins, from the closed-loop poles and the loop's frequency response.

    Returns a dict: ``spectral_radius`` (largest closed-loop pole magnitude per case: ``nominal``,
    ``k-30%``, ``k+30%``, ``delay+1`` (one extra sample); below 1 is stable), ``stable`` (all four),
    ``gain_margin`` and ``gain_margin_lower`` (factors on the correction that turn the nominal loop
    unstable, ratio), ``phase_margin`` (degrees) at ``crossover`` (rad/s), ``delay_margin`` (s:
    the least of each crossover's phase margin over its frequency), ``delay_samples`` (extra
    samples the nominal loop stands, up to 10) and ``margins_off`` (``gain_margin`` and
    ``phase_margin`` of the loop on the plants with k ``±K_RANGE``)."""
    cases = {
        "nominal": (law.plant, 0),
        f"k-{100 * K_RANGE:g}%": (law.plant.replace(k=law.plant.k * (1 - K_RANGE)), 0),
        f"k+{100 * K_RANGE:g}%": (law.plant.replace(k=law.plant.k * (1 + K_RANGE)), 0),
        "delay+1": (law.plant, 1),
    }
    radius = {name: _radius(law, p, delay) for name, (p, delay) in cases.items()}
    upper, lower = _gain_margin(law)
    pm, wc, delay = _phase_margin(law)
    samples = next((n - 1 for n in range(1, 11) if _radius(law, law.plant, n) >= 1), 10)
    off = {}
    for name in list(cases)[1:3]:  # the margins that remain with the stiffness off
        p = cases[name][0]
        off[name] = {"gain_margin": _gain_margin(law, p)[0], "phase_margin": _phase_margin(law, p)[0]}
    return {
        "spectral_radius": radius,
        "stable": all(r < 1 for r in radius.values()),
        "gain_margin": upper,
        "gain_margin_lower": lower,
        "phase_margin": pm,
        "crossover": wc,
        "delay_margin": delay,
        "delay_samples": samples,
        "margins_off": off,
    }


def check(law: FeedbackLaw) -> dict:
    """:func:`assess`, or ValueError naming the case and the figure when the law is unstable (on the
    plant, at k ±30 %, with one extra sample of delay) or its margins, on the plant or at k ±30 %,
    are below :data:`MIN_GAIN_MARGIN` and :data:`MIN_PHASE_MARGIN`."""
    a = assess(law)
    bad = [f"{name}: spectral radius {r:.4f} >= 1" for name, r in a["spectral_radius"].items() if r >= 1]
    if math.isfinite(a["gain_margin"]) and a["gain_margin"] < MIN_GAIN_MARGIN:
        bad.append(f"gain margin {a['gain_margin']:.3g} < {MIN_GAIN_MARGIN:g}")
    if a["phase_margin"] < MIN_PHASE_MARGIN:
        bad.append(f"phase margin {a['phase_margin']:.3g} deg < {MIN_PHASE_MARGIN:g} deg")
    for name, m in a["margins_off"].items():
        if math.isfinite(m["gain_margin"]) and m["gain_margin"] < MIN_GAIN_MARGIN:
            bad.append(f"{name}: gain margin {m['gain_margin']:.3g} < {MIN_GAIN_MARGIN:g}")
        if m["phase_margin"] < MIN_PHASE_MARGIN:
            bad.append(f"{name}: phase margin {m['phase_margin']:.3g} deg < {MIN_PHASE_MARGIN:g} deg")
    if bad:
        raise ValueError("feedback law refused: " + "; ".join(bad))
    return a
