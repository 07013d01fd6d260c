"""Input shapers (ZV, ZVD, EI): the move an engineer in this field tries before an LP.

A rigid-body rest-to-rest move of the two inertias as one (``J1 + J2``, kg·m²) with the Coulomb
friction fed forward, at the torque limit: ``umax`` for ``t_acc`` s, then ``umin`` for ``t_dec``
s, so that the body comes to rest at ``theta_f``. Its net torque ``u - fc`` (N·m) is convolved with
the shaper's impulses, placed for the plant's flexible mode (``omega = sqrt(k (1/J1 + 1/J2))``,
rad/s; the plant is undamped, so the damped period is ``2 pi / omega``). The impulses are positive
and sum to one, so the shaped torque stays within ``umin .. umax``. Each sample of period ``T``
plays the shaped torque's mean over it (the impulse of the continuous profile, N·s, kept).

The closed forms (Singer & Seering 1990; Singhose, Seering & Singer 1994), with ``K = exp(-zeta
pi / sqrt(1 - zeta^2))`` and the half period ``Td/2``:

- ZV: amplitudes ``1/(1+K), K/(1+K)`` at ``0, Td/2``;
- ZVD: ``1, 2K, K^2`` over ``(1+K)^2`` at ``0, Td/2, Td``;
- EI (undamped, tolerance ``V``): ``(1+V)/4, (1-V)/2, (1+V)/4`` at ``0, Td/2, Td``.

The shaper assumes a linear plant. Friction is linear here only while inertia 1 slides forward,
so every shaped move is checked by the exact stick–slip simulation, as every design is. That
check gives its stops, whether it turns back, its final error and its residual vibration, so a
shaper that fails on a plant (Table I: the heavy load and fs = 3.7 fc make inertia 1 stick
between the impulses) is shown as failing, not hidden.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twomass.design.lp.problem import DesignProblem
from twomass.plant.model import natural_frequencies

__all__ = ["SHAPERS", "EI_TOLERANCE", "Shaper", "ShapedMove", "shaper", "convolve", "shaped_move", "played",
           "grid_refusal", "rigid_body_times", "sampled", "residual_factor"]

SHAPERS = ("zv", "zvd", "ei")
#: The EI shaper's residual tolerance at the design frequency (fraction of the unshaped vibration).
EI_TOLERANCE = 0.05
#: Flexible periods simulated after the move for its residual vibration.
SETTLE_PERIODS = 3


@dataclass(frozen=True)
class Shaper:
    """A shaper's impulses: ``times`` (s) and ``amplitudes`` (positive, summing to one)."""

    name: str
    times: tuple
    amplitudes: tuple

    @property
    def duration(self) -> float:
        """Time from the first impulse to the last, s: what shaping adds to the move."""
        return float(self.times[-1])


def shaper(name: str, omega: float, zeta: float = 0.0, tolerance: float = EI_TOLERANCE) -> Shaper:
    """The ``name`` shaper (``zv``, ``zvd`` or ``ei``) for a mode of natural frequency ``omega``
    (rad/s) and damping ratio ``zeta`` (EI: undamped only, ``tolerance`` its residual level)."""
    if name not in SHAPERS:
        raise ValueError(f"shaper must be one of {', '.join(SHAPERS)}, got {name!r}")
    if not (math.isfinite(omega) and omega > 0):
        raise ValueError(f"shaper: omega must be a positive frequency in rad/s, got {omega!r}")
    if not (0.0 <= zeta < 1.0):
        raise ValueError(f"shaper: zeta must be in [0, 1), got {zeta!r}")
    half = math.pi / (omega * math.sqrt(1.0 - zeta**2))  # half the damped period, s
    K = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    if name == "zv":
        return Shaper(name, (0.0, half), (1 / (1 + K), K / (1 + K)))
    if name == "zvd":
        s = (1 + K) ** 2
        return Shaper(name, (0.0, half, 2 * half), (1 / s, 2 * K / s, K**2 / s))
    if zeta != 0.0:
        raise ValueError("shaper: the EI closed form here is the undamped one (zeta = 0)")
    V = tolerance
    return Shaper(name, (0.0, half, 2 * half), ((1 + V) / 4, (1 - V) / 2, (1 + V) / 4))


def convolve(*shapers: Shaper) -> Shaper:
    """One shaper whose impulse train is the convolution of the given ones' (one per mode of a
    chain): every sum of one impulse time from each, amplitudes multiplied, coincident times merged.
    Each factor cancels its own mode, so the product cancels every one; amplitudes stay positive and
    sum to one, and the duration is the sum of the durations."""
    if not shapers:
        raise ValueError("convolve: give at least one shaper")
    times, amplitudes = np.zeros(1), np.ones(1)
    for sh in shapers:
        times = (times[:, None] + np.asarray(sh.times)[None, :]).ravel()
        amplitudes = (amplitudes[:, None] * np.asarray(sh.amplitudes)[None, :]).ravel()
    order = np.argsort(times, kind="stable")
    times, amplitudes = times[order], amplitudes[order]
    merged_t, merged_a = [float(times[0])], [float(amplitudes[0])]
    for t, a in zip(times[1:], amplitudes[1:], strict=True):
        if t - merged_t[-1] <= 1e-12 * max(1.0, t):
            merged_a[-1] += float(a)
        else:
            merged_t.append(float(t))
            merged_a.append(float(a))
    return Shaper(shapers[0].name if len({sh.name for sh in shapers}) == 1 else "×".join(sh.name for sh in shapers),
                  tuple(merged_t), tuple(merged_a))


def residual_factor(sh: Shaper, omega: float, zeta: float = 0.0) -> float:
    """The vibration a mode of natural frequency ``omega`` (rad/s) and damping ratio ``zeta`` keeps
    after the impulses of ``sh``, as a fraction of one unit impulse's (Singer & Seering's V): 0 for a
    mode the shaper cancels."""
    wd = omega * math.sqrt(1.0 - zeta**2)
    t, a = np.asarray(sh.times), np.asarray(sh.amplitudes)
    return float(abs(np.sum(a * np.exp(zeta * omega * (t - t[-1])) * np.exp(1j * wd * t))))


@dataclass
class ShapedMove:
    """A shaped rigid-body move and what the exact stick–slip simulation makes of it.

    Attributes
    ----------
    problem : DesignProblem
        The plant, move and torque limits it was built for.
    shaper : Shaper
    T : float
        Sample period, s.
    u : numpy.ndarray
        Torque per sample, N·m.
    t_acc, t_dec : float
        The rigid-body move's acceleration (``umax``) and deceleration (``umin``) times, s.
    tf : float
        Its duration, ``N T`` s (the shaped move's end on the sample grid).
    final_error : float
        theta1 at rest after the move less theta_f, rad (exact simulation).
    residual : float
        theta2 peak to peak over the SETTLE_PERIODS flexible periods after ``tf``, rad.
    omega1_min : float
        Smallest omega1 during the move, rad/s (negative: inertia 1 turned back).
    stops : int
        Stops of inertia 1 before ``tf``.
    """

    problem: DesignProblem
    shaper: Shaper
    T: float
    u: np.ndarray
    t_acc: float
    t_dec: float
    tf: float
    final_error: float = math.nan
    residual: float = math.nan
    omega1_min: float = math.nan
    stops: int = -1

    #: a shaped move always exists (whether it works is the simulation's verdict); the fields
    #: the command's reporting shares with the other design kinds
    feasible = True
    status = ""

    @property
    def kind(self) -> str:
        return f"input shaper {self.shaper.name.upper()}"

    @property
    def N(self) -> int:
        return len(self.u)

    def to_json(self) -> dict:
        """Plain JSON types: the shaper, the move and the exact simulation's verdict."""
        return {
            "kind": self.kind,
            "shaper": self.shaper.name,
            "impulse_times": list(self.shaper.times),
            "impulse_amplitudes": list(self.shaper.amplitudes),
            "T": self.T,
            "N": self.N,
            "tf": self.tf,
            "t_acc": self.t_acc,
            "t_dec": self.t_dec,
            "final_error": self.final_error,
            "final_error_pct": 100 * self.final_error / self.problem.theta_f,
            "residual_vibration": self.residual,
            "omega1_min": self.omega1_min,
            "stops": self.stops,
            "u": [float(v) for v in self.u],
        }


def rigid_body_move(problem: DesignProblem) -> tuple[float, float]:
    """``(t_acc, t_dec)``, s: the fastest rest-to-rest move of ``J1 + J2`` over theta_f with the
    friction fed forward, ``umax`` then ``umin`` (the rigid-body bound,
    :func:`twomass.plant.model.rigid_body_time`)."""
    p = problem.params
    return rigid_body_times(p.J, p.fc, problem.umax, problem.umin, problem.theta_f)


def rigid_body_times(J: float, fc: float, umax: float, umin: float, theta_f: float) -> tuple[float, float]:
    """``(t_acc, t_dec)``, s: the fastest rest-to-rest move of a rigid body of inertia ``J``
    (N·m·s²) over ``theta_f`` (rad) with its Coulomb friction ``fc`` (N·m) fed forward, ``umax``
    then ``umin`` (N·m)."""
    acc, dec = (umax - fc) / J, (fc - umin) / J  # rad/s²
    if acc <= 0 or dec <= 0:
        raise ValueError(
            f"shaped move: no rigid-body move, umax - fc = {umax - fc:g} N·m and "
            f"fc - umin = {fc - umin:g} N·m must both be positive"
        )
    v = math.sqrt(2.0 * abs(theta_f) / (1.0 / acc + 1.0 / dec))  # top speed, rad/s
    return v / acc, v / dec


def sampled(fc: float, umax: float, umin: float, sh: Shaper, t_acc: float, t_dec: float, T: float) -> np.ndarray:
    """The shaped torque's mean over each sample of ``T`` s, N·m: ``fc + sum_i A_i b(t - t_i)`` with
    ``b`` the rigid-body move's net torque (``umax - fc`` for ``t_acc`` s, then ``umin - fc`` for
    ``t_dec`` s), integrated exactly (it is piecewise constant)."""
    end = t_acc + t_dec + sh.duration
    N = max(1, math.ceil(end / T - 1e-9))
    edges = np.arange(N + 1) * T
    net = np.zeros(N)
    for t0, a in zip(sh.times, sh.amplitudes, strict=True):
        for start, stop, level in ((0.0, t_acc, umax - fc), (t_acc, t_acc + t_dec, umin - fc)):
            lo, hi = t0 + start, t0 + stop
            overlap = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
            net += a * level * overlap / T
    return np.clip(fc + net, umin, umax)  # the impulses sum to one: only round-off is clipped


def shaped_move(problem: DesignProblem, T: float, name: str) -> ShapedMove:
    """The ``name`` shaper's rigid-body move for ``problem`` at sample period ``T`` (s), checked by
    the exact stick–slip simulation (:func:`twomass.plant.simulate.simulate`)."""
    from twomass.core import limits
    from twomass.design.search.certificate import exact_stops

    T = limits.check_step(T)
    omega = float(natural_frequencies(problem.params)[1])
    sh = shaper(name, omega)
    t_acc, t_dec = rigid_body_move(problem)
    u = sampled(problem.params.fc, problem.umax, problem.umin, sh, t_acc, t_dec, T)
    move = ShapedMove(problem, sh, T, u, t_acc, t_dec, len(u) * T)
    move.final_error, move.residual = played(problem.params, u, T, problem.theta_f)
    move.omega1_min, move.stops = exact_stops(problem, T, u)
    return move


def grid_refusal(params, T: float, name: str) -> str | None:
    """Why the ``name`` shaper cannot work at sample period ``T`` (s) on ``params``, or None: its
    impulses closer than one sample land on the same or neighbouring samples and no longer cancel
    the mode."""
    omega = float(natural_frequencies(params)[1])
    times = shaper(name, omega).times
    gap = float(np.min(np.diff(times))) if len(times) > 1 else math.inf
    if gap < T:
        return (
            f"the {name.upper()} shaper's impulses are {1e3 * gap:.3g} ms apart (the mode is "
            f"{omega / (2 * math.pi):.3g} Hz), less than the period T = {1e3 * T:.3g} ms: on this sample grid it "
            f"cannot cancel the mode; give --T of at most {gap:.3g} s, or design with the LP (no --shaper)"
        )
    return None


def played(params, u, T: float, theta_f: float) -> tuple[float, float]:
    """``(final_error, residual)``, rad, of the profile ``u`` (N·m per sample of ``T`` s) on the
    plant ``params`` by the exact stick–slip simulation: theta1 at rest less ``theta_f``, and
    theta2 peak to peak over the SETTLE_PERIODS flexible periods after the profile ends."""
    from twomass.plant.simulate import simulate

    tf = len(u) * T
    settle = SETTLE_PERIODS * 2 * math.pi / float(natural_frequencies(params)[1])
    x = simulate(params, u, T, t_end=tf + settle).at(np.linspace(tf, tf + settle, 2001))
    return float(x[-1, 0] - theta_f), float(np.ptp(x[:, 1]))
