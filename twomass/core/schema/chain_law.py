"""A chain's feedback law file (``twomass feedback --params CHAIN.toml --out LAW.toml``).

::

    [law]
    n_disks = 3
    T = 0.002          # s, the period the gains are for
    umax = 0.5         # N·m, the motor's range is -umax .. umax
    settle = 1.0       # s held after the move, then off
    K = [...]          # 2n + 2 gains: every angle error, every velocity error, d, q
    L = [...]          # 2n x n observer gains, by rows
    source = "..."

    [weights]          # the LQR weights it was designed with
    [plant]            # the chain it was designed on (the chain plant file's arrays)
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from twomass.core.limits import MAX_WAIT
from twomass.core.schema.base import Strict, count, quantity, text
from twomass.core.schema.chain import ChainFile
from twomass.core.schema.law import WeightsTable

__all__ = ["ChainLawTable", "ChainLawFile"]

Gain = Annotated[float, Field(allow_inf_nan=False)]


class ChainLawTable(Strict):
    """``[law]``: the chain's length, the gains and the period, torque range and hold they are for."""

    n_disks: count(ge=2, le=64)
    T: quantity("s", gt=0, le=1.0, description="the period the gains are for")
    umax: quantity("N·m", gt=0, description="the motor's range is -umax .. umax")
    settle: quantity("s", ge=0, le=MAX_WAIT, description="held after the move, then off")
    K: list[Gain] = Field(min_length=6, max_length=130)
    L: list[Gain] = Field(min_length=8, max_length=8192)
    source: text() = None


class ChainLawFile(Strict):
    """A chain law file: its three tables, the gains' sizes those of the chain's length."""

    law: ChainLawTable
    weights: WeightsTable = Field(default_factory=WeightsTable)
    plant: ChainFile

    @model_validator(mode="after")
    def _sizes(self):
        n = self.law.n_disks
        if len(self.plant.J) != n:
            raise ValueError(f"[law] n_disks = {n}, but [plant] J has {len(self.plant.J)} disks")
        if len(self.law.K) != 2 * n + 2:
            raise ValueError(f"[law] K has {len(self.law.K)} gains; {n} disks have {2 * n + 2}")
        if len(self.law.L) != 2 * n * n:
            raise ValueError(f"[law] L has {len(self.law.L)} gains; {n} disks have {2 * n * n} ({2 * n} x {n})")
        fs1 = self.plant.fs if not isinstance(self.plant.fs, list) else self.plant.fs[0]
        if self.law.umax <= fs1:
            raise ValueError(f"[law] umax = {self.law.umax!r} N·m is not above disk 1's fs = {fs1!r} N·m")
        return self
