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

_KIND_WORDS = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}

#: Largest set-point voltage the runner will ever command, V (amplifier inputs are +-10 V).
MAX_SETPOINT_VOLTS = 10.0

#: Largest command argument the controller's integers hold (32-bit signed).
MAX_COMMAND_UNITS = 2**31 - 1

#: Physical upper bounds of the settings (a value past them is a typo, not a rig).
_UPPER_BOUNDS = (
    ("baud", 10_000_000, "bit/s"),
    ("counts_per_rev", 10**9, "counts"),
    ("angle_limit", 1e4, "rad"),
    ("velocity_limit", 1e4, "rad/s"),
    ("units_per_volt", 1e6, "units/V"),
    ("volts_per_newton_metre", 1e6, "V/(N·m)"),
    ("time_factor", 1e3, ""),
    ("max_late_periods", 1e6, "periods"),
    ("reply_delay", 10_000, ""),
)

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
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float | int) and not isinstance(v, bool) and not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v!r}")
        if not 1 <= self.node <= 64:
            raise ValueError(f"node must be 1..64, got {self.node!r}")
        for name in ("baud", "counts_per_rev"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in (
            "timeout",
            "resync_budget",
            "volts_per_newton_metre",
            "units_per_volt",
            "torque_limit",
            "angle_limit",
            "velocity_limit",
            "time_factor",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.clock not in CLOCK_MODES:
            raise ValueError(f"clock must be one of {', '.join(CLOCK_MODES)}, got {self.clock!r}")
        if not self.max_late_periods > 0:
            raise ValueError(f"max_late_periods must be positive, got {self.max_late_periods!r}")
        if not 0 <= self.retries <= 100:
            raise ValueError(f"retries must be 0..100, got {self.retries!r}")
        for name, top in (("enable_wait", 10.0), ("timeout", 10.0), ("resync_budget", 60.0)):
            if not 0 <= getattr(self, name) <= top:
                raise ValueError(f"{name} must be 0..{top:g} s, got {getattr(self, name)!r}")
        if not 0 <= self.reply_delay:
            raise ValueError(f"reply_delay must be 0 or more, got {self.reply_delay!r}")
        for name, top, unit in _UPPER_BOUNDS:
            if getattr(self, name) > top:
                raise ValueError(f"{name} must be at most {top:g} {unit}, got {getattr(self, name)!r}")
        volts = self.torque_limit * self.volts_per_newton_metre
        if volts > MAX_SETPOINT_VOLTS:
            raise ValueError(
                f"torque_limit {self.torque_limit!r} N·m needs a {volts:.4g} V set-point at "
                f"{self.volts_per_newton_metre:.4g} V/(N·m); limit {MAX_SETPOINT_VOLTS:g} V"
            )
        units = abs(self.torque_to_units(self.torque_limit))
        if units > MAX_COMMAND_UNITS:
            raise ValueError(
                f"torque_limit {self.torque_limit!r} N·m is {units} command units at units_per_volt "
                f"{self.units_per_volt!r}; the controller's integers stop at {MAX_COMMAND_UNITS}"
            )
        for name in ("torque_command", "encoder1_command", "encoder2_command", "home_command"):
            v = getattr(self, name)
            if not (isinstance(v, str) and v.isalnum() and v.isupper()):
                raise ValueError(f"{name} must be an upper-case mnemonic, got {v!r}")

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
        return dataclasses.asdict(self)

    @classmethod
    def from_toml(cls, path) -> RigConfig:
        from twomass.plant.model import read_toml

        data = read_toml(path, "rig config")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = set(data) - set(fields)
        if unknown:
            raise ValueError(f"rig config {path}: unknown setting(s) {', '.join(sorted(unknown))}")
        for key, value in data.items():  # typed: "no" is no bool, 2.5 no count, true no number
            kind = type(getattr(cls(), key))
            ok = (
                isinstance(value, bool)
                if kind is bool
                else (isinstance(value, int) and not isinstance(value, bool))
                if kind is int
                else (isinstance(value, int | float) and not isinstance(value, bool))
                if kind is float
                else isinstance(value, str)
            )
            if not ok:
                raise ValueError(f"rig config {path}: {key} must be {_KIND_WORDS[kind]}, got {value!r}")
        return cls(**data)

    def to_toml(self, path=None) -> str:
        lines = ["# twomass rig configuration; commands marked * : check against your controller's manual"]
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                text = "true" if v else "false"
            elif isinstance(v, str):
                text = f'"{v}"'
            else:
                text = repr(v)
            star = (
                "  # *"
                if f.name in ("torque_command", "encoder2_command", "home_command", "units_per_volt")
                else ""
            )
            lines.append(f"{f.name} = {text}{star}")
        text = "\n".join(lines) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text
