"""The plant file: the two-mass plant's parameters, its ``[design]`` move and what identification learned.

A plant file is TOML with the fields at the top level (SI units) and two optional tables::

    name = "my rig"                    # metadata: name, description, source, rms_residual_counts, ci95_*
    J1 = 1.35e-5                       # N·m·s², the driven disk (the motor's torque and the friction act here)
    J2 = 7.13e-5                       # N·m·s², the load disk
    k = 1.0e-2                         # N·m/rad
    fc = 4.32e-4                       # N·m, Coulomb friction on disk 1
    fs = 1.58e-3                       # N·m, static friction on disk 1 (at least fc)
    c = 0.0                            # N·m·s/rad, optional, the spring's damping
    b1 = 0.0                           # N·m·s/rad, optional, viscous friction on disk 1

    [design]                           # optional: the move, so the commands need no options
    theta_f = 1.0                      # rad
    umax = 3.8e-3                      # N·m
    T = 1.0e-3                         # s, the design's step
    hardware_period = 5.0e-3           # s, the rig's period

    [identified]                       # written by twomass identify --from-runs
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from twomass.core.schema.base import Strict, count, quantity, text

__all__ = ["PLANT_UNITS", "PlantFields", "DesignTable", "Spread", "IdentifiedTable", "PlantFile"]

#: Units of each plant field (messages, saved TOML).
PLANT_UNITS = {
    "J1": "N·m·s²",
    "J2": "N·m·s²",
    "k": "N·m/rad",
    "fc": "N·m",
    "fs": "N·m",
    "c": "N·m·s/rad",
    "b1": "N·m·s/rad",
}


class PlantFields(Strict):
    """The physical parameters (the one declaration :class:`twomass.plant.model.Parameters` checks against)."""

    J1: quantity("N·m·s²", gt=0, description="inertia of the driven disk")
    J2: quantity("N·m·s²", gt=0, description="inertia of the load disk")
    k: quantity("N·m/rad", gt=0, description="torsional stiffness")
    fc: quantity("N·m", ge=0, description="Coulomb (sliding) friction on disk 1")
    fs: quantity("N·m", ge=0, description="static (break-away) friction on disk 1, at least fc")
    c: quantity("N·m·s/rad", ge=0, description="viscous damping of the spring") = 0.0
    b1: quantity("N·m·s/rad", ge=0, description="viscous friction on disk 1") = 0.0

    @model_validator(mode="after")
    def _static_at_least_coulomb(self):
        if self.fs < self.fc:
            raise ValueError(f"fs must be at least fc: fs = {self.fs!r} N·m < fc = {self.fc!r} N·m")
        return self


class DesignTable(Strict):
    """``[design]``: the move the file's plant is designed for (each key optional)."""

    theta_f: quantity("rad", description="target angle") = None
    umax: quantity("N·m", gt=0, description="torque limit") = None
    umin: quantity("N·m", description="lower torque limit") = None
    T: quantity("s", gt=0, description="the design's step") = None
    hardware_period: quantity("s", gt=0, description="the rig's sample period") = None

    def given(self) -> dict[str, float]:
        """The keys the file sets, as floats."""
        return {k: float(v) for k, v in self.model_dump().items() if v is not None}


class Spread(Strict):
    """``[identified.spread.X]``: the per-run estimates of one parameter."""

    mean: quantity("", gt=0)
    std: quantity("", ge=0)
    n: count(ge=2, description="runs (a std needs two)")
    min: quantity("") = None
    max: quantity("") = None


_SPREAD_NAMES = Literal["J1", "J2", "k", "fc", "fs"]


class IdentifiedTable(Strict):
    """``[identified]``: what ``identify --from-runs`` learned (its intervals, spread and replays)."""

    runs_used: count(ge=0) = None
    fs_identified: bool = None
    fs_bound: list[quantity("N·m")] = Field(default=None, min_length=2, max_length=2)
    read_delay: list[quantity("s", ge=0)] = Field(default=None, min_length=2, max_length=2)
    sources: list[text()] = None
    ci95: dict[text(max_length=40), quantity("", ge=0)] = None
    spread: dict[_SPREAD_NAMES, Spread] = Field(default_factory=dict)
    left_out: dict[text(), text()] = None
    replay: dict[text(max_length=80), text() | quantity("")] = None


class PlantFile(PlantFields):
    """A plant file: the fields, metadata, ``[design]`` and ``[identified]``."""

    name: text(max_length=200) = None
    description: text() = None
    source: text() = None
    rms_residual_counts: text(max_length=40) | quantity("counts", ge=0) = None
    ci95: dict[text(max_length=40), text(max_length=40) | quantity("", ge=0)] = Field(default_factory=dict)
    design: DesignTable = Field(default_factory=DesignTable)
    identified: IdentifiedTable = Field(default_factory=IdentifiedTable)

    @model_validator(mode="before")
    @classmethod
    def _gather_ci95(cls, data):
        """Top-level ``ci95_X`` keys (older identification files) into ``ci95``."""
        if isinstance(data, dict) and any(isinstance(k, str) and k.startswith("ci95_") for k in data):
            data = dict(data)
            data["ci95"] = {k[5:]: data.pop(k) for k in list(data) if isinstance(k, str) and k.startswith("ci95_")}
        return data

    @model_validator(mode="after")
    def _spread_of_this_plant(self):
        """Each spread's mean within x10 of the plant's own value: not another plant's spread."""
        for name, s in self.identified.spread.items():
            value = getattr(self, name)
            if value > 0 and not 0.1 <= s.mean / value <= 10:
                raise ValueError(
                    f"[identified.spread.{name}] mean {s.mean!r} is not within x10 of the plant's "
                    f"{name} = {value!r} {PLANT_UNITS[name]}: a spread of another plant"
                )
        return self

    def fields(self) -> dict[str, float]:
        """The physical parameters only."""
        return {name: float(getattr(self, name)) for name in PLANT_UNITS}

