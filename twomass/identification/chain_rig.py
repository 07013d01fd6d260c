"""A chain identified on its rig: disk 1's break-away ramp, then torque pulses recorded as run
sets, every J and k (and disk 1's fc) from their equations of motion.

The experiments, each from rest after homing, torque zero on every exit:

1. **the break-away ramp** (:func:`twomass.rig.procedures.ramp_breakaway`): the torque rises over
   2 s to :data:`RAMP_TOP` times the prior's static friction until disk 1 moves three counts; the
   torque a sample before is ``fs₁`` (an upper bound by the detection's lag of a sample or two);
2. **torque pulses** at :data:`LEVELS` times the prior's static friction (at most the rig's torque
   limit), :data:`REPEAT` runs each, every
   one a run set of the rig (:func:`twomass.rig.runner.run_experiment`: one encoder per disk, a run
   never overwritten, the link's faults named in the run): a pulse long enough that the chain
   travels about :data:`TRAVEL` rad on the prior chain (the plant file's), then coasting until disk
   1 has stopped on that prior, with :data:`SETTLE` s more;
3. **the fit** (:func:`twomass.identification.chain_fit.identify_chain`): the equations of motion of
   every disk as least squares over every complete run, 95 % intervals over runs.

The prior chain (``--params CHAIN.toml``) gives the number of disks, where the friction is (disk 1
only: the fit refuses friction elsewhere), and the pulses' lengths, so that a pulse stays inside
the rig's angle and velocity limits (checked before the port is opened, :func:`plan_pulses`). ``c``,
``b`` and the other disks' friction are not identified: the identified file keeps the prior's, and
says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twomass.plant.chain import Chain

__all__ = ["Pulse", "plan_pulses", "ChainRigIdentification", "identify_chain_on_rig", "LEVELS", "REPEAT"]

#: Pulse torques, multiples of the prior's static friction on disk 1 (each at most the torque limit).
LEVELS = (1.5, 2.5, 4.0)
#: The ramp's top, a multiple of the prior's static friction (at most the torque limit).
RAMP_TOP = 4.0
#: Runs per pulse (the intervals are over runs: six runs in all).
REPEAT = 2
#: Travel of the chain's rigid body in one pulse on the prior, rad.
TRAVEL = 1.5
#: Logging after disk 1 stops on the prior, s.
SETTLE = 0.5
#: Share of the rig's angle and velocity limits a pulse may reach on the prior.
MARGIN = 0.5


@dataclass(frozen=True)
class Pulse:
    """One pulse experiment: ``torque`` (N·m, ``level`` times the prior's fs₁) for ``on`` s, then zero
    for ``coast`` s; on the prior chain the rigid body reaches ``peak_velocity`` (rad/s) and travels
    ``travel`` (rad)."""

    level: float
    torque: float
    on: float
    coast: float
    peak_velocity: float
    travel: float

    def profile(self, T: float) -> np.ndarray:
        """The pulse's torques at period ``T`` (s), N·m (the coast is the run's settle)."""
        return np.full(max(1, round(self.on / T)), self.torque)


def plan_pulses(chain: Chain, config, T: float, levels=LEVELS) -> list[Pulse]:
    """The pulses for ``chain`` on a rig of ``config``, at step ``T`` (s).

    Raises
    ------
    ValueError
        The prior chain has no Coulomb friction on disk 1 (a pulse would never stop), or friction
        on another disk, or a pulse that cannot break disk 1 away, or one that would pass
        :data:`MARGIN` of the rig's angle or velocity limit: each named.
    """
    others = [i + 1 for i in range(1, chain.n) if chain.fc[i] or chain.fs[i]]
    if others:
        raise ValueError(f"friction on disk {others[0]}: the chain's identification models friction on disk 1 only")
    fc, fs, inertia = chain.fc[0], chain.fs[0], float(sum(chain.J))
    if not fc > 0:
        raise ValueError("the prior chain has no Coulomb friction on disk 1 (fc): a pulse would coast without end; "
                         "give the plant file's fc (the ramp and the fit measure it)")
    pulses = []
    for level in levels:
        torque = min(level * max(fs, fc), config.torque_limit)
        if torque <= max(fs, fc) * 1.2:
            raise ValueError(f"a pulse of {torque:.4g} N·m (the rig's torque_limit) barely breaks disk 1 away "
                             f"(fs {fs:.4g} N·m on the prior): the rig file's torque_limit is too low for this plant")
        accel, decel = (torque - fc) / inertia, fc / inertia  # rad/s² of the rigid body
        on = math.sqrt(2 * TRAVEL / (accel * (1 + accel / decel)))
        peak = accel * on
        pulse = Pulse(level, torque, on, peak / decel + SETTLE, peak, TRAVEL)
        if peak > MARGIN * config.velocity_limit or TRAVEL > MARGIN * config.angle_limit:
            raise ValueError(f"a pulse of {torque:.4g} N·m reaches {peak:.3g} rad/s and {TRAVEL:g} rad on "
                             f"the prior: more than {MARGIN:g} of the rig's velocity_limit {config.velocity_limit:g} "
                             f"rad/s or angle_limit {config.angle_limit:g} rad")
        if round(on / T) < 10:
            raise ValueError(f"a pulse of {torque:.4g} N·m lasts {on * 1e3:.3g} ms on the prior: under ten samples of "
                             f"{T * 1e3:g} ms (a finer T in the plant file's [design] table)")
        pulses.append(pulse)
    return pulses


@dataclass(frozen=True)
class ChainRigIdentification:
    """What the rig's experiments say of the chain.

    Attributes
    ----------
    fit : ChainFit
        Every J (N·m·s²) and k (N·m/rad) with 95 % intervals, disk 1's fc (N·m).
    fs1 : float
        Disk 1's static friction from the ramp, N·m (an upper bound by a sample or two of torque).
    ramp_rate : float
        The ramp's torque per second, N·m/s.
    sets : tuple of str
        The pulses' run sets.
    prior : Chain
        The plant file's chain (disks, friction placement, c and b kept).
    """

    fit: object
    fs1: float
    ramp_rate: float
    sets: tuple
    prior: Chain

    def chain(self) -> Chain:
        """The identified chain: J, k, fc₁ and fs₁ learned; c, b and other disks' friction the prior's."""
        return self.fit.chain(self.prior, fs1=self.fs1)

    def to_json(self) -> dict:
        return {**self.fit.to_json(), "fs1": self.fs1, "fs1_method": "break-away ramp (an upper bound)",
                "ramp_rate": self.ramp_rate, "sets": list(self.sets), "n_disks": self.prior.n}

    def lines(self) -> list[str]:
        from twomass.core.quantity import fmt

        return [*self.fit.lines(), f"  fs₁ {fmt(self.fs1, 'N·m', 3)} (break-away ramp at {fmt(self.ramp_rate, 'N·m', 3)}/s:"
                " an upper bound by a sample or two)"]


def identify_chain_on_rig(rig, config, prior: Chain, out, T: float = 5e-3, levels=LEVELS, repeat: int = REPEAT,
                          progress=None) -> ChainRigIdentification:
    """Run the ramp and the pulses on ``rig`` (one encoder per disk), keep the pulses' run sets in
    the new folder ``out``, and fit.

    Parameters
    ----------
    rig : Rig
        With ``prior.n`` encoders.
    config : RigConfig
    prior : Chain
        The plant file's chain.
    out : path-like
        A new folder: one run set per pulse level (``pulse_0.5``, …).
    T : float
        Period of the experiments, s.
    """
    from twomass.identification.chain_fit import identify_chain
    from twomass.plant.chain_experiments import chain_params
    from twomass.rig.procedures import ramp_breakaway
    from twomass.rig.runner import run_experiment

    pulses = plan_pulses(prior, config, T, levels)
    out = Path(out)
    duration, top = 2.0, min(RAMP_TOP * max(prior.fs[0], prior.fc[0]), config.torque_limit)
    try:
        fs1, _ramp = ramp_breakaway(rig, config, T, duration=duration, top=top)
    except RuntimeError:
        raise RuntimeError(f"disk 1 did not move with torques up to {top:.4g} N·m ({RAMP_TOP:g} times the plant "
                           "file's fs, or the torque limit): the file's friction is far from the rig's, or the "
                           "drive gives no torque") from None
    sets = []
    for pulse in pulses:
        rs = run_experiment(rig, pulse.profile(T), T, out / f"pulse_{pulse.level:g}", config=config, repeat=repeat,
                            settle=pulse.coast, params=chain_params(prior), name=f"torque pulse {pulse.level:g}",
                            progress=progress, existing="refuse",
                            extra_meta={"n_disks": prior.n, "chain": prior.arrays(),
                                        "procedure": {"kind": "torque pulse", "level": pulse.level,
                                                      "torque": pulse.torque, "on": pulse.on, "coast": pulse.coast}})
        sets.append(rs)
    fit = identify_chain(sets)
    return ChainRigIdentification(fit, fs1, top / duration, tuple(str(rs.path) for rs in sets), prior)
