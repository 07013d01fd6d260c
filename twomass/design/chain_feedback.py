"""The tracking law of :mod:`twomass.design.feedback` for a chain of n disks, and its closed loop.

The same law as the two-mass plant's, with the state of dimension 2n and one encoder per disk: at
every sample ``k`` the torque is ``clip(u*(k) + d(k), −umax, umax)``, ``d(k + 1) = −K [e^(k), d(k),
q(k)]``, where ``e^`` estimates ``x − x*`` (2n: every disk's angle and velocity error) by a
steady-state Kalman observer on the n encoders (measurement noise the quantisation, process noise
the friction's scatter on disk 1), ``d`` is the correction applied (one sample of computation delay
in the model) and ``q`` integrates disk 1's reading's error. ``K`` is the LQR gain of that model
(python-control ``dlqr``) with the two-mass :class:`~twomass.design.feedback.Weights`: every angle
error over ``angle_scale``, every velocity error over ``angle_scale / period`` (``period`` the
slowest vibration mode's), the integral, the torque. For two disks every gain, observer gain and
margin is the two-mass law's (a test holds it).

:func:`assess_chain` gives the closed-loop poles on the nominal chain, with every spring ±30 % and
with one extra sample of delay, and the gain and phase margins (loop broken at the plant input);
:func:`check_chain` refuses a law below the two-mass law's minimums. :func:`play_chain` plays a
profile with the law on a chain with friction (the exact stepper, the encoders in whole counts), and
:func:`chain_closed_loop_experiments` stores such runs on the same friction draws as the open-loop
virtual runs (:func:`twomass.plant.chain_experiments.chain_experiments`), so both compare run by run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from twomass.design.feedback import FRICTION_SCATTER, K_RANGE, MIN_GAIN_MARGIN, MIN_PHASE_MARGIN, Weights
from twomass.plant.chain import Chain
from twomass.plant.model import zoh

__all__ = ["ChainLaw", "design_chain_law", "assess_chain", "check_chain", "play_chain", "chain_reference",
           "ChainTracker", "chain_closed_loop_experiments", "read_chain_law"]

#: Readings of disk 1 in a row that did not change after which its velocity estimate is zero (as the
#: two-mass tracker's: :data:`twomass.design.closed_loop.STUCK_READINGS`).
STUCK_READINGS = 3


def _zoh(chain: Chain, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The chain's sliding model over one sample (:func:`twomass.plant.model.zoh`)."""
    return zoh(*chain.matrices(), T)


def _encoders(n: int) -> np.ndarray:
    """``C``: every disk's angle, ``n × 2n``."""
    return np.eye(n, 2 * n)


@dataclass(frozen=True)
class ChainLaw:
    """A designed tracking law for a chain (:func:`design_chain_law`); SI units.

    Attributes
    ----------
    T : float
        Sample period, s.
    umax : float
        The motor's torque range is ``−umax .. umax``, N·m.
    K : ndarray, shape (2n + 2,)
        Gains on ``[e_theta1 … e_thetan (rad), e_omega1 … e_omegan (rad/s), d (N·m), q (rad·s)]``.
    L : ndarray, shape (2n, n)
        Observer gain, per rad of each encoder's innovation.
    settle : float
        Hold after the move, s, then off (zero torque).
    chain : Chain
        The plant the law was designed on.
    weights : Weights
    source : str
    """

    T: float
    umax: float
    K: np.ndarray
    L: np.ndarray
    settle: float
    chain: Chain
    weights: Weights = field(default_factory=Weights)
    source: str = "given in Python"

    @property
    def n(self) -> int:
        return self.chain.n

    def to_toml(self) -> str:
        """The law as TOML: ``[law]`` (``n_disks``, T, umax, settle, K, L by rows), ``[weights]``, ``[plant]``."""
        def arr(values):
            return "[" + ", ".join(repr(float(v)) for v in np.ravel(values)) + "]"

        lines = ["# A chain feedback law designed by twomass feedback: u = clip(u* + d, -umax, umax) (SI units)",
                 "[law]", f"n_disks = {self.n}", f"T = {self.T!r}", f"umax = {self.umax!r}",
                 f"settle = {self.settle!r}",
                 f"K = {arr(self.K)}  # on every angle error (rad), every velocity error (rad/s), d (N·m), q (rad·s)",
                 f"L = {arr(self.L)}  # observer gain, {2 * self.n} x {self.n} by rows", f'source = "{self.source}"',
                 "", "[weights]", *(f"{k} = {v!r}" for k, v in asdict(self.weights).items()), "", "[plant]"]
        lines += [f"{key} = {arr(values)}" for key, values in self.chain.arrays().items()]
        return "\n".join(lines) + "\n"

    def record(self) -> dict:
        """What a run set records of the law (plain JSON types)."""
        return {"n_disks": self.n, "T": self.T, "umax": self.umax, "settle": self.settle, "K": self.K.tolist(),
                "L": self.L.tolist(), "weights": asdict(self.weights), "source": self.source,
                "plant": self.chain.arrays()}


def read_chain_law(path) -> ChainLaw:
    """A chain law file (:meth:`ChainLaw.to_toml`), every key checked
    (:class:`twomass.core.schema.chain_law.ChainLawFile`)."""
    from twomass.core.schema.base import read_toml, validate
    from twomass.core.schema.chain_law import ChainLawFile

    checked = validate(ChainLawFile, read_toml(path, "feedback law"), f"feedback law {path}")
    law, n = checked.law, checked.law.n_disks
    chain = Chain.from_record(checked.plant)
    return ChainLaw(float(law.T), float(law.umax), np.array(law.K, dtype=float),
                    np.array(law.L, dtype=float).reshape(2 * n, n), float(law.settle), chain,
                    Weights(**checked.weights.given()), law.source or str(path))


# -- design -----------------------------------------------------------------------------------------
def chain_augmented(chain: Chain, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``z = [e (2n), d, q]`` over one sample: ``e' = Ad e + Bd d``, ``d' = v``,
    ``q' = q + T e_theta1``; ``v`` the new correction (N·m)."""
    n = chain.n
    Ad, Bd = _zoh(chain, T)
    A = np.zeros((2 * n + 2, 2 * n + 2))
    A[: 2 * n, : 2 * n], A[: 2 * n, 2 * n] = Ad, Bd[:, 0]
    A[-1, 0], A[-1, -1] = T, 1.0
    B = np.zeros((2 * n + 2, 1))
    B[2 * n, 0] = 1.0
    return A, B


def design_chain_law(chain: Chain, T: float, umax: float, weights: Weights | None = None, *, settle: float = 1.0,
                     counts_per_rev: int = 8192, source: str = "given in Python") -> ChainLaw:
    """The LQR tracking law for ``chain`` at period ``T`` (s) with torque range ``±umax`` (N·m)."""
    import control

    from twomass.core import limits

    T = limits.check_step(T)
    if not (isinstance(umax, int | float) and math.isfinite(umax) and umax > chain.fs[0]):
        raise ValueError(f"umax = {umax!r} N·m must be above disk 1's static friction fs = {chain.fs[0]!r} N·m")
    if not (isinstance(settle, int | float) and math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle must be a non-negative duration (s), got {settle!r}")
    w, n = weights or Weights(), chain.n
    period = 2 * math.pi / float(chain.natural_frequencies().min())
    a, v = w.angle_scale, w.angle_scale / period
    Q = np.diag([w.angle / a**2] * n + [w.velocity / v**2] * n + [0.0, w.integral / (a * period) ** 2])
    R = np.array([[w.torque / umax**2]])
    A, B = chain_augmented(chain, T)
    try:
        K, _, _ = control.dlqr(A, B, Q, R)
    except (control.ControlArgument, ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"no feedback law for these weights ({w}): {exc}") from None
    return ChainLaw(T, float(umax), np.asarray(K, dtype=float)[0], _observer(chain, T, umax, w.observer, counts_per_rev),
                    float(settle), chain, w, source)


def _observer(chain: Chain, T: float, umax: float, observer: float, counts_per_rev: int) -> np.ndarray:
    """The current estimator's gain (2n × n): a steady-state Kalman filter on every encoder."""
    import control

    Ad, Bd = _zoh(chain, T)
    C = _encoders(chain.n)
    quant = (2 * math.pi / counts_per_rev) ** 2 / 12 if counts_per_rev else 1e-12
    noise = (observer * FRICTION_SCATTER * max(chain.fc[0], 1e-3 * umax)) ** 2
    RN = quant * np.eye(chain.n)
    try:
        _, P, _ = control.dlqe(Ad, Bd, C, np.array([[noise]]), RN)
    except (control.ControlArgument, ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"no observer for observer weight {observer!r}: {exc}") from None
    return np.asarray(P @ C.T @ np.linalg.inv(C @ P @ C.T + RN), dtype=float)


# -- assessment -------------------------------------------------------------------------------------
def _controller_arrays(law: ChainLaw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The law as a discrete map from the encoders (n, rad) to the correction d (N·m), states
    ``[p (2n), d, q]`` (``p`` the observer's prediction), as :mod:`twomass.design.feedback`'s."""
    n = law.n
    Ad, Bd = _zoh(law.chain, law.T)
    C, L, K = _encoders(n), law.L, law.K
    IL = np.eye(2 * n) - L @ C
    m = 2 * n + 2
    Ac, Bc = np.zeros((m, m)), np.zeros((m, n))
    Ke, kd, kq = K[: 2 * n], K[2 * n], K[2 * n + 1]
    Ac[: 2 * n, : 2 * n], Ac[: 2 * n, 2 * n], Bc[: 2 * n] = Ad @ IL, Bd[:, 0], Ad @ L
    Ac[2 * n, : 2 * n], Ac[2 * n, 2 * n], Ac[2 * n, -1], Bc[2 * n] = -Ke @ IL, -kd, -kq, -Ke @ L
    Ac[-1, -1], Bc[-1, 0] = 1.0, law.T
    Cc = np.zeros((1, m))
    Cc[0, 2 * n] = 1.0
    return Ac, Bc, Cc


def _loop_matrix(law: ChainLaw, chain: Chain, gain: float = 1.0, delay: int = 0) -> np.ndarray:
    """The closed loop's matrix: plant ``chain`` (sliding), ``delay`` extra samples on the torque."""
    n = chain.n
    Ad, Bd = _zoh(chain, law.T)
    Ac, Bc, Cc = _controller_arrays(law)
    C, p, m = _encoders(n), 2 * n, Ac.shape[0]
    size = p + m + delay
    A = np.zeros((size, size))
    A[:p, :p] = Ad
    A[p : p + m, :p], A[p : p + m, p : p + m] = Bc @ C, Ac
    if delay == 0:
        A[:p, p : p + m] = gain * Bd @ Cc
        return A
    A[:p, p + m + delay - 1] = Bd[:, 0]  # the torque leaves the delay line's last stage
    A[p + m, p : p + m] = gain * Cc[0]
    for j in range(1, delay):
        A[p + m + j, p + m + j - 1] = 1.0
    return A


def _radius(law: ChainLaw, chain: Chain, gain: float = 1.0, delay: int = 0) -> float:
    return float(np.abs(np.linalg.eigvals(_loop_matrix(law, chain, gain, delay))).max())


def _gain_margin(law: ChainLaw, chain: Chain) -> float:
    """The factor on the correction at which the loop on ``chain`` turns unstable (inf: none to 100)."""
    if _radius(law, chain, 100.0) < 1:
        return math.inf
    lo, hi = 1.0, 100.0
    for _ in range(24):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if _radius(law, chain, mid) < 1 else (lo, mid)
    return hi


def _phase_margin(law: ChainLaw, chain: Chain) -> tuple[float, float]:
    """``(phase margin (degrees), crossover (rad/s))`` of ``G = −C P`` broken at the plant input."""
    n = chain.n
    Ad, Bd = _zoh(chain, law.T)
    Ac, Bc, Cc = _controller_arrays(law)
    w = np.geomspace(1e-2, math.pi / law.T, 20000)
    z = np.exp(1j * w * law.T)
    C = _encoders(n)
    I_p, I_c = np.eye(2 * n), np.eye(Ac.shape[0])
    h = np.array([-(Cc @ np.linalg.solve(zk * I_c - Ac, Bc) @ C @ np.linalg.solve(zk * I_p - Ad, Bd))[0, 0]
                  for zk in z])
    cross = np.nonzero(np.diff(np.sign(np.abs(h) - 1.0)))[0]
    if cross.size == 0:
        return math.inf, math.nan
    pm = 180.0 - np.degrees(np.abs(np.angle(h[cross])))
    i = int(np.argmin(pm))
    return float(pm[i]), float(w[cross[i]])


def _springs(chain: Chain, factor: float) -> Chain:
    return Chain(J=chain.J, k=tuple(v * factor for v in chain.k), fc=chain.fc, fs=chain.fs, c=chain.c, b=chain.b)


def assess_chain(law: ChainLaw) -> dict:
    """The law's closed-loop poles (``spectral_radius`` per case: ``nominal``, every spring −30 %
    and +30 %, ``delay+1``), ``stable``, and on the nominal chain ``gain_margin`` (ratio) and
    ``phase_margin`` (degrees) at ``crossover`` (rad/s)."""
    cases = {"nominal": (law.chain, 0), f"k-{100 * K_RANGE:g}%": (_springs(law.chain, 1 - K_RANGE), 0),
             f"k+{100 * K_RANGE:g}%": (_springs(law.chain, 1 + K_RANGE), 0), "delay+1": (law.chain, 1)}
    radius = {name: _radius(law, chain, 1.0, delay) for name, (chain, delay) in cases.items()}
    pm, wc = _phase_margin(law, law.chain)
    return {"spectral_radius": radius, "stable": all(r < 1 for r in radius.values()),
            "gain_margin": _gain_margin(law, law.chain), "phase_margin": pm, "crossover": wc}


def check_chain(law: ChainLaw) -> dict:
    """:func:`assess_chain`, or ValueError naming what is unstable or below the two-mass law's minimum margins."""
    a = assess_chain(law)
    bad = [f"{name}: spectral radius {r:.4f} >= 1" for name, r in a["spectral_radius"].items() if r >= 1]
    if math.isfinite(a["gain_margin"]) and a["gain_margin"] < MIN_GAIN_MARGIN:
        bad.append(f"gain margin {a['gain_margin']:.3g} < {MIN_GAIN_MARGIN:g}")
    if a["phase_margin"] < MIN_PHASE_MARGIN:
        bad.append(f"phase margin {a['phase_margin']:.3g} deg < {MIN_PHASE_MARGIN:g} deg")
    if bad:
        raise ValueError("feedback law refused: " + "; ".join(bad))
    return a


# -- the closed loop --------------------------------------------------------------------------------
def chain_reference(chain: Chain, u, T: float, theta_f: float, samples: int) -> np.ndarray:
    """``x*`` at samples ``0 … samples − 1``: the exact simulation with the chain's nominal friction
    during the move, rest at ``theta_f`` after it."""
    from twomass.plant.chain_simulate import simulate_chain

    n, N = chain.n, len(u)
    rest = np.r_[np.full(n, theta_f), np.zeros(n)]
    x = np.tile(rest, (samples, 1))
    t, states = simulate_chain(chain, u, T).resample(T)
    x[: min(N + 1, samples)] = states[: min(N + 1, samples)]
    x[N:] = rest
    return x


class ChainTracker:
    """The law's sample loop (the two-mass :class:`~twomass.design.closed_loop.Tracker` for n
    encoders): :meth:`torque` gives sample ``k``'s torque (N·m), :meth:`observe` takes that sample's
    n readings (rad) and computes the next correction."""

    def __init__(self, law: ChainLaw, u_star, x_star):
        self.law, self.x_star = law, np.asarray(x_star, dtype=float)
        self.samples, self.N = len(self.x_star), len(u_star)
        self.u_ff = np.zeros(self.samples)
        self.u_ff[: self.N] = u_star
        self.off = self.N + math.ceil(law.settle / law.T - 1e-9)
        if self.samples < self.off:
            raise ValueError(f"x_star has {self.samples} samples; the profile and the law's hold need {self.off}")
        self._Ad, self._Bd = _zoh(law.chain, law.T)
        self._p = np.zeros(2 * law.n)
        self._d = self._q = self._applied = self._u = 0.0
        self._last, self._same = math.nan, 0

    @property
    def limit(self) -> float:
        """Torque clamp, N·m (the law's range)."""
        return self.law.umax

    @property
    def disks(self) -> int:
        """Encoders the tracker reads every sample."""
        return self.law.n

    def torque(self, k: int) -> float:
        if k >= self.off:
            self._u = self._applied = 0.0
        else:
            self._u = float(np.clip(self.u_ff[k] + self._d, -self.law.umax, self.law.umax))
            self._applied = self._u - self.u_ff[k]
        return self._u

    def observe(self, k: int, *angles: float) -> None:
        if len(angles) != self.law.n or not all(math.isfinite(a) for a in angles):
            raise ValueError(f"reading at sample {k} must be {self.law.n} finite angles, got {angles!r}")
        law, n, xs = self.law, self.law.n, self.x_star[min(k, self.samples - 1)]
        e = self._p + law.L @ (np.asarray(angles) - xs[:n] - self._p[:n])
        self._same = self._same + 1 if angles[0] == self._last else 0
        self._last = angles[0]
        if self._same >= STUCK_READINGS:  # disk 1 held by static friction
            e[n] = -xs[n]
        v = -(law.K[: 2 * n] @ e + law.K[2 * n] * self._applied + law.K[2 * n + 1] * self._q)
        if k < self.off and abs(self._u) < law.umax:  # anti-windup
            self._q += law.T * (angles[0] - xs[0])
        self._p = self._Ad @ e + self._Bd[:, 0] * self._applied
        self._d = v


def play_chain(law: ChainLaw, chain: Chain, u_star, theta_f: float, *, fc=None, fs=None, counts_per_rev: int = 8192,
               after: float = 1.0, x_star=None) -> dict:
    """Profile plus law on ``chain`` with friction ``fc``, ``fs`` per disk (N·m; default the
    chain's), the exact stepper one sample at a time, every encoder in whole counts; logged ``after``
    s past the profile (at least the hold). Returns ``t`` (s), ``x`` (true states), ``y`` (readings,
    rad), ``u`` and ``u_star`` (N·m) per sample."""
    from twomass.plant.chain_simulate import ChainStepper
    from twomass.plant.experiments import quantize

    T, N, n = law.T, len(u_star), chain.n
    samples = N + max(1, math.ceil(max(after, law.settle) / T))
    xs = chain_reference(law.chain, u_star, T, theta_f, samples) if x_star is None else np.asarray(x_star)[:samples]
    tracker, stepper = ChainTracker(law, u_star, xs), ChainStepper(chain)
    x = np.zeros(2 * n)
    X, Y, U = np.zeros((samples, 2 * n)), np.zeros((samples, n)), np.zeros(samples)
    for k in range(samples):
        Y[k], X[k] = quantize(x[:n], counts_per_rev), x
        U[k] = tracker.torque(k)
        tracker.observe(k, *(float(v) for v in Y[k]))
        x = stepper.advance(x, U[k], T, fc, fs)
    return {"t": np.arange(samples) * T, "x": X, "y": Y, "u": U, "u_star": tracker.u_ff}


def chain_closed_loop_experiments(law: ChainLaw, chain: Chain, u, *, theta_f: float, runs: int, seed: int, out,
                                  variation=None, design: dict | None = None, progress: bool = False):
    """The profile with the law, ``runs`` times on the virtual chain: run ``i`` meets the friction of
    run ``i`` of :func:`~twomass.plant.chain_experiments.chain_experiments` with the same seed and
    variation. The run set logs at the law's period every encoder's reading, the torque applied
    (``u``) and the profile's part (``u_profile``); its metadata records the law (``feedback``)."""
    from twomass.plant.chain_experiments import ChainVariation, chain_params, draw_chain_friction
    from twomass.plant.experiments import new_run_indices, run_rng
    from twomass.storage.runs import RunWriter, create_runset, load, writer_lock

    variation = variation or ChainVariation()
    T, n, out = law.T, chain.n, Path(out)
    samples = len(u) + max(1, math.ceil(max(variation.settle, law.settle) / T))
    xs = chain_reference(law.chain, u, T, theta_f, samples)
    meta = {"n_disks": n, "chain": chain.arrays(),
            "variation": asdict(variation), "seed": seed, "theta_f": theta_f, "tf_design": len(u) * T,
            "log_period": T, "runs_planned": runs, "feedback": law.record(), **({"design": design} if design else {})}
    create_runset(out, source="virtual", profile_t=np.arange(len(u)) * T, profile_u=np.asarray(u, dtype=float),
                  T=T, params=chain_params(chain), extra=meta, existing="append")
    thetas = [f"theta{i}" for i in range(1, n + 1)]
    with writer_lock(out):
        for i in new_run_indices(out, runs, progress, out.name):
            fc, fs, drawn = draw_chain_friction(chain, variation, run_rng(seed, i))
            r = play_chain(law, chain, u, theta_f, fc=fc, fs=fs, counts_per_rev=variation.counts_per_rev,
                           after=variation.settle, x_star=xs)
            cols = ("t", *thetas, "u", "u_profile", *(f"{c}_true" for c in thetas), *(f"omega{j}" for j in range(1, n + 1)))
            with RunWriter(out, i, cols, meta={"seed": [seed, i], "friction": drawn}) as w:
                w.extend(np.column_stack([r["t"], r["y"], r["u"], r["u_star"], r["x"]]))
                w.finish({"feedback_share": float(np.abs(r["u"] - r["u_star"]).sum() / max(np.abs(r["u"]).sum(), 1e-300))})
    return load(out)
