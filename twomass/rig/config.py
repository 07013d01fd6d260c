"""Rig configuration: link settings, the undocumented commands, conversions, limits.

Everything here that public sources do not document for the MVP 2001 (the
torque set-point command, how the second encoder is read, the conversion to
command units) is a setting with a default the virtual rig understands.
**Check those against your controller's manual before a real run.**
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

__all__ = ["RigConfig", "CLOCK_MODES"]


#: Pacing modes of the runner (see :attr:`RigConfig.clock`).
CLOCK_MODES = ("auto", "lockstep", "wall")


@dataclass(frozen=True)
class RigConfig:
    """Settings of one rig (load and save as TOML).

    Parameters
    ----------
    baud : int
        Link speed, bit/s (8N1: 10 bits per byte).
    node : int
        MVP node address, 1..64.
    checksum : bool
        Use ``CK 1`` framing (checksum ``#HL`` on every frame, both ways);
        on by default, so a reply that lost or changed a byte is never taken
        for a value.
    acknowledge : bool
        Use ``OK 1`` (set commands answer ``Ok``).
    reply_delay : int
        ``SD`` reply delay setting sent at link set-up.
    timeout : float
        Read timeout for one reply, s; a short read is an error.
    retries : int
        Retries of a failed exchange (each after a resync ``\\r``).
    resync_budget : float
        How long one resync may keep draining and asking the known-answer
        query (``FV``) until the link is proved back in step, s.
    torque_command : str
        Mnemonic of the torque (voltage) set-point, argument in command units.
        *Check against your controller's manual* (default ``TQ``: virtual rig).
    encoder1_command, encoder2_command : str
        Queries returning the counts of each encoder (default ``POS`` and ``POS2``;
        ``POS2`` is the virtual rig's: a real MVP does not read a second encoder).
    more_encoder_commands : tuple of str
        A chain of more than two disks: the queries of encoders 3, 4, … in order (default none:
        ``POS3``, ``POS4``, …, the virtual rig's; :meth:`encoder_commands`).
    home_command : str
        Command that zeroes both counters (default ``HO``).
    volts_per_newton_metre : float
        Amplifier input per N·m (the paper: 0.60 V for 3.8e-3 N·m).
    units_per_volt : float
        Command units per volt of set-point (default 1000: millivolts).
    counts_per_rev : int
        Encoder counts per revolution (2048 cycles x 4).
    torque_limit : float
        Largest torque magnitude the runner will command, N·m.
    angle_limit : float
        Angle magnitude of either inertia that aborts a run, rad.
    velocity_limit : float
        Velocity magnitude of either inertia (from successive samples) that aborts, rad/s.
    enable_wait : float
        Wait after ``EN``, s (the MVP needs about 0.2 s).
    time_factor : float
        Virtual rigs on the wall clock only: their clock runs this many times
        faster than the wall.
    clock : {"auto", "lockstep", "wall"}
        How the runner paces samples.  ``"wall"``: on the wall clock, as a real
        rig needs.  ``"lockstep"``: as fast as the link answers, each set-point
        one period of rig time — only a virtual rig in lockstep
        (``twomass rig-sim --clock lockstep``) accepts it; anything else is
        refused.  ``"auto"``: ask a pseudo-terminal (a virtual rig) which clock
        it runs; any other port is a real rig on the wall clock.  ``"wall"``
        on a pseudo-terminal whose virtual rig is in lockstep is refused.
    max_late_periods : float
        Wall clock: a sample that goes out later than this many periods ends
        the run at once (torque zero, motor disabled, the run kept and marked
        incomplete with the lateness named).
    """

    baud: int = 460800
    node: int = 1
    checksum: bool = True
    acknowledge: bool = False
    reply_delay: int = 0
    timeout: float = 0.05
    retries: int = 3
    resync_budget: float = 2.0
    torque_command: str = "TQ"
    encoder1_command: str = "POS"
    encoder2_command: str = "POS2"
    more_encoder_commands: tuple = ()
    home_command: str = "HO"
    volts_per_newton_metre: float = 0.60 / 3.8e-3
    units_per_volt: float = 1000.0
    counts_per_rev: int = 8192
    torque_limit: float = 3.8e-3
    angle_limit: float = 10.0
    velocity_limit: float = 50.0
    enable_wait: float = 0.2
    time_factor: float = 1.0
    clock: str = "auto"
    max_late_periods: float = 2.0

    def __post_init__(self):
        from twomass.core.schema.base import validate
        from twomass.core.schema.rig import RigFields

        object.__setattr__(self, "more_encoder_commands", tuple(self.more_encoder_commands))
        validate(RigFields, self.as_dict(), "rig config")  # the one declaration of the settings' rules

    def encoder_commands(self, disks: int = 2) -> tuple[str, ...]:
        """The query of every disk's encoder, disk 1 first: ``encoder1_command``,
        ``encoder2_command``, then :attr:`more_encoder_commands` and, past them, ``POS3``, ``POS4``, …
        (the virtual rig's names)."""
        more = list(self.more_encoder_commands) + [f"POS{i}" for i in range(3 + len(self.more_encoder_commands),
                                                                          disks + 1)]
        return (self.encoder1_command, self.encoder2_command, *more[: max(disks - 2, 0)])

    # -- unit conversions, in one place --------------------------------------
    @property
    def rad_per_count(self) -> float:
        return 2 * math.pi / self.counts_per_rev

    def counts_to_rad(self, counts: int) -> float:
        return counts * self.rad_per_count

    def rad_to_counts(self, rad: float) -> int:
        return int(round(rad / self.rad_per_count))

    def torque_to_volts(self, torque: float) -> float:
        return torque * self.volts_per_newton_metre

    def volts_to_torque(self, volts: float) -> float:
        return volts / self.volts_per_newton_metre

    def torque_to_units(self, torque: float) -> int:
        return int(round(self.torque_to_volts(torque) * self.units_per_volt))

    def units_to_torque(self, units: int) -> float:
        return self.volts_to_torque(units / self.units_per_volt)

    # -- files ---------------------------------------------------------------
    def replace(self, **changes) -> RigConfig:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["more_encoder_commands"] = list(self.more_encoder_commands)
        return out

    @classmethod
    def from_toml(cls, path) -> RigConfig:
        """A rig file: the settings it gives over the defaults, each checked
        (:class:`twomass.core.schema.rig.RigFields`); unknown keys refused."""
        from twomass.core.schema.base import read_toml, validate
        from twomass.core.schema.rig import RigFields

        data = read_toml(path, "rig config")
        checked = validate(RigFields, {**cls().as_dict(), **data}, f"rig config {path}")
        return cls(**{name: getattr(checked, name) for name in data})

    def to_toml(self, path=None) -> str:
        lines = ["# twomass rig configuration; commands marked * : check against your controller's manual"]
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                text = "true" if v else "false"
            elif isinstance(v, tuple):
                text = "[" + ", ".join(f'"{c}"' for c in v) + "]"
            elif isinstance(v, str):
                text = f'"{v}"'
            else:
                text = repr(v)
            star = (
                "  # *"
                if f.name in ("torque_command", "encoder2_command", "more_encoder_commands", "home_command",
                              "units_per_volt")
                else ""
            )
            lines.append(f"{f.name} = {text}{star}")
        text = "\n".join(lines) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text
