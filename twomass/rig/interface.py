"""What the experiment runner needs from a rig, and nothing more."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

from twomass.core.errors import RigError

__all__ = ["Rig", "RigError", "RigStatus", "STATUS_BITS"]

#: MVP 2001 status word bits (../shared/RIG.md).
STATUS_BITS = {
    0: "in_motion",
    1: "in_position",
    2: "velocity_mode",
    4: "trajectory_complete",
    7: "following_error",
    8: "motor_power_off",
    9: "soft_limit",
    11: "emergency_stop",
    13: "limit_plus",
    15: "limit_minus",
}


@dataclass(frozen=True)
class RigStatus:
    """Decoded status word."""

    word: int
    flags: dict = field(default_factory=dict)

    @classmethod
    def decode(cls, word: int) -> RigStatus:
        return cls(word, {name: bool(word >> bit & 1) for bit, name in STATUS_BITS.items()})

    @property
    def enabled(self) -> bool:
        return not self.flags.get("motor_power_off", True)

    def __str__(self) -> str:
        on = [n for n, v in self.flags.items() if v]
        return f"0x{self.word:04X} ({', '.join(on) or 'no flags'})"


class Rig(abc.ABC):
    """A torque-driven rig with one encoder per disk (two for the paper's plant).  All quantities
    in SI units (N·m, rad)."""

    @abc.abstractmethod
    def enable(self) -> None:
        """Power the motor (after whatever the controller needs first)."""

    @abc.abstractmethod
    def disable(self) -> None:
        """Zero the torque and power the motor off."""

    @abc.abstractmethod
    def set_torque(self, torque: float) -> None:
        """Command the motor torque, N·m."""

    #: Encoders read every sample, one per disk (2: the two-mass plant).
    disks: int = 2

    @abc.abstractmethod
    def read_angles(self) -> tuple[float, ...]:
        """Angles of every disk, disk 1 first (:attr:`disks` of them), rad (since the last :meth:`home`)."""

    @abc.abstractmethod
    def home(self) -> None:
        """Zero both angle counters at the present position."""

    @abc.abstractmethod
    def status(self) -> RigStatus:
        """Controller status."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the link (the motor must already be at zero torque)."""

    def virtual_clock(self, period: float) -> float | None:
        """Declare the sample period (s) to a virtual rig; the period it steps per sample.

        Returns the period (s) a lockstep virtual rig advances per torque
        set-point, ``0.0`` for a virtual rig on the wall clock, or None when
        the rig has no virtual clock (real hardware: the default).
        """
        return None

    def begin_sample(self, k: int) -> None:
        """Lockstep only: tell the rig that sample ``k`` of the run starts (its clock steps to
        ``k`` periods).  Must be idempotent: sent again for the same ``k``, nothing moves.
        Real rigs, and the wall clock: nothing to do (the default)."""
        return None

    def declare_run(self, index: int) -> None:
        """A virtual rig: the next ``home`` starts run ``index`` of its set, whose random draws
        (friction, warp phase, plant scatter) are run ``index``'s (common random numbers).
        Real rigs: nothing to do (the default)."""
        return None

    def virtual_draw(self) -> dict | None:
        """A virtual rig: what it drew for the latest run (``{"seed": [s, i], "friction": {...}}``);
        None on a real rig (the default), whose friction nobody knows."""
        return None

    def virtual_identity(self) -> dict | None:
        """A virtual rig: its seed, model and true plant and variation; None on a real rig."""
        return None

    def bytes_per_sample(self) -> int:
        """Bytes on the link for one sample (set torque + read both angles); 0 if unknown."""
        return 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:
            self.set_torque(0.0)
            self.disable()
        except Exception:  # noqa: BLE001 - the link may be the thing that failed
            pass
        self.close()
        return False
