"""The plant file of a chain of n disks: arrays, one entry per disk or per spring.

::

    name = "ECP 205, three disks"
    J = [2.4e-3, 1.9e-3, 1.9e-3]       # N·m·s², disk 1 (the drive and its friction) to disk n
    k = [2.7, 2.6]                     # N·m/rad, spring i joins disk i and disk i+1
    c = [0.0, 0.0]                     # N·m·s/rad, optional, per spring
    b = [0.0, 0.0, 0.0]                # N·m·s/rad, optional, per disk
    fc = 1.0e-2                        # N·m: disk 1's; or one value per disk
    fs = 1.5e-2                        # N·m, at least fc on every disk

    [design]                           # as the two-mass file's
    theta_f = 1.0
    umax = 0.5
    T = 2.0e-3

A file gives either these arrays or the two-mass keys (``J1``, ``J2``, ``k``, …), not both.
"""

from __future__ import annotations

from pydantic import ConfigDict, Field, model_validator

from twomass.core.schema.base import Strict, count, quantity, text
from twomass.core.schema.plant import DesignTable

__all__ = ["CHAIN_UNITS", "ChainFile", "ChainDesignRecord", "TWO_MASS_KEYS", "is_chain", "per_disk"]

#: Units of each array.
CHAIN_UNITS = {"J": "N·m·s²", "k": "N·m/rad", "c": "N·m·s/rad", "b": "N·m·s/rad", "fc": "N·m", "fs": "N·m"}

#: The two-mass form's keys, refused beside the arrays.
TWO_MASS_KEYS = ("J1", "J2", "b1")


def is_chain(data) -> bool:
    """A plant file's table in the array form (``J`` a list)."""
    return isinstance(data, dict) and isinstance(data.get("J"), list)


class ChainFile(Strict):
    """A chain plant file: the arrays, metadata and the ``[design]`` move."""

    name: text(max_length=200) = None
    description: text() = None
    source: text() = None
    J: list[quantity("N·m·s²", gt=0, description="inertia of each disk")] = Field(min_length=2, max_length=64)
    k: list[quantity("N·m/rad", gt=0, description="stiffness of each spring")] = Field(min_length=1, max_length=63)
    c: list[quantity("N·m·s/rad", ge=0, description="damping of each spring")] = None
    b: list[quantity("N·m·s/rad", ge=0, description="viscous friction of each disk")] = None
    fc: quantity("N·m", ge=0, description="Coulomb friction on disk 1") | list[quantity("N·m", ge=0)] = 0.0
    fs: quantity("N·m", ge=0, description="static friction on disk 1") | list[quantity("N·m", ge=0)] = 0.0
    design: DesignTable = Field(default_factory=DesignTable)

    @model_validator(mode="before")
    @classmethod
    def _one_form(cls, data):
        if isinstance(data, dict):
            both = [key for key in TWO_MASS_KEYS if key in data]
            if both:
                raise ValueError(f"{both[0]} beside the array J: give the two-mass keys or the arrays, not both")
        return data

    @model_validator(mode="after")
    def _lengths(self):
        n = len(self.J)
        want = {"k": n - 1, "c": n - 1, "b": n, "fc": n, "fs": n}
        for key, size in want.items():
            value = getattr(self, key)
            if isinstance(value, list) and len(value) != size:
                what = "spring" if key in ("k", "c") else "disk"
                raise ValueError(f"{key} has {len(value)} values; {n} disks have {size} ({what} by {what})")
        fc, fs = per_disk(self.fc, n), per_disk(self.fs, n)
        for i, (a, b) in enumerate(zip(fc, fs, strict=True), start=1):
            if b < a:
                raise ValueError(f"fs of disk {i} ({b!r} N·m) is below its fc ({a!r} N·m)")
        return self

def per_disk(value, n: int) -> tuple:
    """A friction of the file per disk: a list as given, a number as disk 1's (the others 0)."""
    return tuple(value) if isinstance(value, list) else (float(value),) + (0.0,) * (n - 1)


class ChainDesignRecord(Strict):
    """``PROFILE.chain.json`` (``twomass design --out`` for a chain): what the profile was computed
    for, read back by ``simulate`` and ``rig run``. Its fixed keys strictly; the others (the
    certificate, the trials, the check) kept as written."""

    model_config = ConfigDict(extra="allow", strict=True, frozen=True, allow_inf_nan=False)

    n_disks: count(ge=2, le=64)
    T: quantity("s", gt=0, le=1.0, description="the profile's step")
    theta_f: quantity("rad", description="the move every disk makes")
    umax: quantity("N·m", gt=0, description="the torque limit the profile keeps")
    robust: list[text(max_length=16)] = Field(default_factory=list)
    tf: quantity("s", gt=0) = None
