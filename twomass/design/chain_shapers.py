"""Input shapers for a chain of n disks: one shaper per vibration mode, convolved.

The rigid-body move of the whole chain (the sum of the inertias, N·m·s²) with its Coulomb friction
fed forward — the sum of every disk's ``fc`` (N·m) — runs at ``umax`` until the top speed, then at
zero torque, the friction alone braking, so that the body rests at ``theta_f``
(:func:`twomass.design.shapers.rigid_body_times`). Its net torque is convolved with one shaper per
mode (:func:`twomass.design.shapers.convolve`): each factor's impulses are placed for its mode's
natural frequency and damping ratio (:meth:`twomass.plant.chain.Chain.modes`), so the product
cancels every mode of the linear chain, as a ZVD per mode cancels it and its slope. Each sample of
``T`` s plays the shaped torque's mean over it.

Friction makes the chain linear only while every friction disk slides forward, so the move is
checked by the exact stick–slip simulation (:func:`twomass.plant.chain_simulate.simulate_chain`):
its stops, its reversals, every disk's final error and the last disk's residual vibration. A move
that sticks between impulses is shown as it is. Friction on a disk other than disk 1 is fed
forward and simulated, not refused: the shaper is not an LP design, and the simulation is its
verdict.

>>> from twomass.plant.chain import Chain
>>> chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.02, fs=0.03)
>>> move = chain_shaped_move(chain, theta_f=1.0, umax=0.5, T=2e-3, name="zv")
>>> len(move.shaper.times), move.mode_numbers
(4, (1, 2))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twomass.design.shapers import (
    EI_TOLERANCE,
    SETTLE_PERIODS,
    Shaper,
    convolve,
    residual_factor,
    rigid_body_times,
    sampled,
    shaper,
)
from twomass.plant.chain import Chain

__all__ = ["ChainShapedMove", "chain_shaped_move", "mode_shapers", "chain_grid_refusal"]


@dataclass
class ChainShapedMove:
    """A chain's shaped rigid-body move and what the exact stick–slip simulation makes of it.

    Attributes
    ----------
    chain : Chain
    theta_f : float
        Target of every disk, rad.
    umax : float
        Torque limit on disk 1, N·m (the move never goes below 0).
    T : float
        Sample period, s.
    name : str
        The shaper of every mode (``zv``, ``zvd`` or ``ei``).
    mode_numbers : tuple of int
        The modes shaped, 1-based from the slowest.
    omega, zeta : tuple of float
        Natural frequency (rad/s) and damping ratio of every mode of the chain.
    shaper : Shaper
        The convolved impulses (times s, amplitudes summing to one).
    u : numpy.ndarray
        Torque per sample, N·m.
    t_acc, t_dec : float
        The rigid-body move's time at ``umax`` and at zero torque, s.
    settle : float
        Time simulated after ``tf``, s (SETTLE_PERIODS periods of the slowest mode).
    measures : dict
        The exact simulation's verdict (:meth:`twomass.plant.chain_simulate.ChainTrajectory.measures`).
    """

    chain: Chain
    theta_f: float
    umax: float
    T: float
    name: str
    mode_numbers: tuple
    omega: tuple
    zeta: tuple
    shaper: Shaper
    u: np.ndarray
    t_acc: float
    t_dec: float
    settle: float
    measures: dict = field(default_factory=dict)
    trajectory: object = field(default=None, repr=False)

    feasible = True  # a shaped move always exists; whether it works is the simulation's verdict

    @property
    def kind(self) -> str:
        shaped = "every mode" if len(self.mode_numbers) == len(self.omega) else (
            "mode " + ", ".join(str(m) for m in self.mode_numbers))
        return f"input shaper {self.name.upper()} on {shaped}"

    @property
    def N(self) -> int:
        return len(self.u)

    @property
    def tf(self) -> float:
        """The shaped move's end on the sample grid, ``N T`` s."""
        return self.N * self.T

    @property
    def residual(self) -> float:
        """The last disk's peak-to-peak angle after ``tf``, rad (the exact simulation)."""
        return self.measures["residual_vibration"][f"theta{self.chain.n}_p2p"]

    @property
    def stops(self) -> int:
        """Stops of disk 1 before ``tf``."""
        return self.measures["sticks_before_tf"].get("disk1", 0)

    def to_json(self) -> dict:
        """Plain JSON types: the plant's modes, the shaper, the move and the exact simulation's verdict."""
        return {
            "kind": self.kind,
            "shaper": self.name,
            "n_disks": self.chain.n,
            "modes": [{"mode": i + 1, "omega": w, "hz": w / (2 * math.pi), "zeta": z, "shaped": i + 1 in self.mode_numbers}
                      for i, (w, z) in enumerate(zip(self.omega, self.zeta, strict=True))],
            "impulse_times": list(self.shaper.times),
            "impulse_amplitudes": list(self.shaper.amplitudes),
            "T": self.T,
            "N": self.N,
            "tf": self.tf,
            "t_acc": self.t_acc,
            "t_dec": self.t_dec,
            "theta_f": self.theta_f,
            "umax": self.umax,
            "settle": self.settle,
            "exact": {key: value for key, value in self.measures.items() if key != "events"},
            "u": [float(v) for v in self.u],
        }

    def plot(self, ax=None, path=None):
        """Every disk's angle, ω₁ and every spring's torque through the move and its settle
        (:func:`twomass.analysis.plots.plot_chain_trajectory`); returns its ``Plot``."""
        return self.trajectory.plot(theta_f=self.theta_f, ax=ax, path=path)


def mode_shapers(chain: Chain, name: str, modes=None) -> tuple[tuple[int, ...], tuple[Shaper, ...]]:
    """The ``name`` shaper of each mode in ``modes`` (1-based, default every mode) of ``chain``.

    ZV and ZVD place their impulses for the mode's damping ratio. EI is the undamped closed form:
    on a damped mode it is used while its residual there (:func:`residual_factor`) stays within its
    tolerance, EI_TOLERANCE, and refused past it, naming the mode."""
    omega, zeta = chain.modes()
    numbers = tuple(range(1, len(omega) + 1)) if modes is None else tuple(sorted({int(m) for m in modes}))
    if not numbers or numbers[0] < 1 or numbers[-1] > len(omega):
        raise ValueError(f"modes {modes!r}: a chain of {chain.n} disks has modes 1 … {len(omega)}")
    shapers = []
    for m in numbers:
        w, z = float(omega[m - 1]), float(zeta[m - 1])
        sh = shaper(name, w, 0.0 if name == "ei" else z)
        if name == "ei" and residual_factor(sh, w, z) > EI_TOLERANCE * (1 + 1e-9):
            raise ValueError(
                f"the EI shaper here is the undamped closed form; on mode {m} (damping ratio {z:.3g}) it leaves "
                f"{100 * residual_factor(sh, w, z):.3g} % of the vibration, above its tolerance "
                f"{100 * EI_TOLERANCE:g} %; use zv or zvd, which place their impulses for the damping"
            )
        shapers.append(sh)
    return numbers, tuple(shapers)


def chain_grid_refusal(chain: Chain, T: float, name: str) -> str | None:
    """Why the ``name`` shaper of every mode cannot work at ``T`` s on ``chain``, or None: a mode's
    impulses closer than one sample land on the same or neighbouring samples and no longer cancel it."""
    omega, _ = chain.modes()
    for m, sh in zip(range(1, len(omega) + 1), mode_shapers(chain, name)[1], strict=True):
        gap = float(np.min(np.diff(sh.times)))
        if gap < T:
            return (
                f"the {name.upper()} shaper of mode {m} ({omega[m - 1] / (2 * math.pi):.3g} Hz) has impulses "
                f"{1e3 * gap:.3g} ms apart, less than the period T = {1e3 * T:.3g} ms: on this sample grid it "
                f"cannot cancel the mode; give a period of at most {gap:.3g} s"
            )
    return None


def chain_shaped_move(chain: Chain, theta_f: float, umax: float, T: float, name: str, modes=None) -> ChainShapedMove:
    """The ``name`` shaper (``zv``, ``zvd``, ``ei``) of every mode (or of ``modes``, 1-based) on the
    rigid-body move of ``chain`` over ``theta_f`` (rad) at torque limit ``umax`` (N·m), sampled at
    ``T`` s and checked by the exact stick–slip simulation over SETTLE_PERIODS periods of the slowest
    mode after the move."""
    from twomass.core import limits
    from twomass.plant.chain_simulate import simulate_chain

    T = limits.check_step(T)
    if not (math.isfinite(theta_f) and theta_f > 0):
        raise ValueError(f"theta_f = {theta_f!r} rad: a shaped move goes forward; give a positive target")
    numbers, shapers = mode_shapers(chain, name, modes)
    omega, zeta = chain.modes()
    sh = convolve(*shapers)
    fc = float(sum(chain.fc))  # every disk's Coulomb friction, fed forward
    t_acc, t_dec = rigid_body_times(float(sum(chain.J)), fc, umax, 0.0, theta_f)
    limits.check_design_horizon("theta_f, T", (theta_f, T), (t_acc + t_dec + sh.duration) / T,
                                f"the shaped move's {t_acc + t_dec + sh.duration:.4g} s over the step")
    u = sampled(fc, umax, 0.0, sh, t_acc, t_dec, T)
    settle = SETTLE_PERIODS * 2 * math.pi / float(omega[0])
    tr = simulate_chain(chain, u, T, t_end=len(u) * T + settle)
    return ChainShapedMove(
        chain, theta_f, umax, T, name, numbers, tuple(float(w) for w in omega), tuple(float(z) for z in zeta),
        sh, u, t_acc, t_dec, settle, tr.measures(theta_f, len(u) * T), tr,
    )
