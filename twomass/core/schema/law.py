"""A feedback law file (``twomass feedback --out LAW.toml``): ``[law]``, ``[weights]`` and ``[plant]``.

::

    [law]
    T = 0.005          # s, the period the gains are for
    umax = 0.0038      # N·m, the motor's range is -umax .. umax
    settle = 1.0       # s held after the move, then off (at most MAX_WAIT)
    K = [...]          # 6 gains on e_theta1, e_theta2 (rad), e_omega1, e_omega2 (rad/s), d (N·m), q (rad·s)
    L = [...]          # 8 observer gains, 4 x 2 by rows
    source = "..."
    pid = [kp, ki, kd] # a PID law only

    [weights]          # the LQR weights it was designed with (a PID law: observer only)
    [plant]            # the plant it was designed on (plant-file fields)
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from twomass.core.limits import MAX_WAIT
from twomass.core.schema.base import Strict, quantity, text
from twomass.core.schema.plant import PlantFields

__all__ = ["LawTable", "WeightsTable", "LawPlant", "LawFile"]

Gain = Annotated[float, Field(allow_inf_nan=False)]


class LawTable(Strict):
    """``[law]``: the gains and the period, torque range and hold they are for."""

    T: quantity("s", gt=0, le=1.0, description="the period the gains are for")
    umax: quantity("N·m", gt=0, description="the motor's range is -umax .. umax")
    settle: quantity("s", ge=0, le=MAX_WAIT, description="held after the move, then off")
    K: list[Gain] = Field(min_length=6, max_length=6)
    L: list[Gain] = Field(min_length=8, max_length=8)
    source: text() = None
    pid: list[quantity("", ge=0)] = Field(default=None, min_length=3, max_length=3)


class WeightsTable(Strict):
    """``[weights]``: each on its quantity over its natural scale (dimensionless)."""

    angle: quantity("", ge=0) = None
    velocity: quantity("", ge=0) = None
    integral: quantity("", ge=0) = None
    torque: quantity("", gt=0) = None
    angle_scale: quantity("rad", gt=0) = None
    observer: quantity("", gt=0) = None

    def given(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.model_dump().items() if v is not None}


class LawPlant(PlantFields):
    """``[plant]``: the plant the law was designed on."""

    name: text(max_length=200) = None


class LawFile(Strict):
    """A law file: its three tables."""

    law: LawTable
    weights: WeightsTable = Field(default_factory=WeightsTable)
    plant: LawPlant

    @model_validator(mode="after")
    def _range_breaks_friction_loose(self):
        """A torque range that cannot break static friction loose moves nothing."""
        if self.law.umax <= self.plant.fs:
            raise ValueError(
                f"[law] umax = {self.law.umax!r} N·m is not above the plant's static friction fs = "
                f"{self.plant.fs!r} N·m: the law could never break disk 1 loose"
            )
        if self.law.pid is not None and set(self.weights.given()) - {"observer"}:
            raise ValueError(
                f"a PID law takes only the observer weight, got {sorted(self.weights.given())}"
            )
        return self
