"""The rig file: link settings, the controller's commands, conversions and limits (SI units).

:class:`twomass.rig.config.RigConfig` holds the defaults and the conversions; this is the one
declaration of what each setting may be, checked for a file and for a ``RigConfig`` built in Python.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from twomass.core.schema.base import Strict, count, quantity

__all__ = ["RigFields", "MAX_SETPOINT_VOLTS", "MAX_COMMAND_UNITS"]

#: Largest set-point voltage the runner will ever command, V (amplifier inputs are ±10 V).
MAX_SETPOINT_VOLTS = 10.0
#: Largest command argument the controller's integers hold (32-bit signed).
MAX_COMMAND_UNITS = 2**31 - 1

#: An upper-case mnemonic of the controller (``TQ``, ``POS2``).
Mnemonic = Annotated[str, Field(pattern=r"^[A-Z][A-Z0-9]{0,15}$")]


class RigFields(Strict):
    """Every setting of a rig (see :class:`twomass.rig.config.RigConfig` for their meaning)."""

    baud: count(ge=1, le=10_000_000, description="bit/s")
    node: count(ge=1, le=64)
    checksum: bool
    acknowledge: bool
    reply_delay: count(ge=0, le=10_000)
    timeout: quantity("s", gt=0, le=10.0)
    retries: count(ge=0, le=100)
    resync_budget: quantity("s", gt=0, le=60.0)
    torque_command: Mnemonic
    encoder1_command: Mnemonic
    encoder2_command: Mnemonic
    more_encoder_commands: Annotated[list[Mnemonic], Field(max_length=14)] = []
    home_command: Mnemonic
    volts_per_newton_metre: quantity("V/(N·m)", gt=0, le=1e6)
    units_per_volt: quantity("units/V", gt=0, le=1e6)
    counts_per_rev: count(ge=1, le=10**9)
    torque_limit: quantity("N·m", gt=0)
    angle_limit: quantity("rad", gt=0, le=1e4)
    velocity_limit: quantity("rad/s", gt=0, le=1e4)
    enable_wait: quantity("s", ge=0, le=10.0)
    time_factor: quantity("", gt=0, le=1e3)
    clock: Literal["auto", "lockstep", "wall"]
    max_late_periods: quantity("periods", gt=0, le=1e6)

    @model_validator(mode="after")
    def _torque_limit_within_the_drive(self):
        volts = self.torque_limit * self.volts_per_newton_metre
        if volts > MAX_SETPOINT_VOLTS:
            raise ValueError(
                f"torque_limit {self.torque_limit!r} N·m needs a {volts:.4g} V set-point at "
                f"{self.volts_per_newton_metre:.4g} V/(N·m); limit {MAX_SETPOINT_VOLTS:g} V (a stronger drive: "
                "give its volts_per_newton_metre in the rig file, --config RIG.toml)"
            )
        units = abs(round(volts * self.units_per_volt))
        if units > MAX_COMMAND_UNITS:
            raise ValueError(
                f"torque_limit {self.torque_limit!r} N·m is {units} command units at units_per_volt "
                f"{self.units_per_volt!r}; the controller's integers stop at {MAX_COMMAND_UNITS}"
            )
        return self
