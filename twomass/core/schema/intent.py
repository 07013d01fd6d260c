"""A profile's record of intent (``PROFILE.json`` beside ``PROFILE.csv``), and its copy in a run set.

::

    {"format": "twomass-intent/1", "theta_f": 1.0, "umax": 0.0038, "umin": 0.0, "T": 0.001,
     "params": {"J1": ..., "J2": ..., "k": ..., "fc": ..., "fs": ..., "c": 0.0, "b1": 0.0},
     "plant_source": "preset table1", "kind": "nominal", "software_version": "0.1.0"}
"""

from __future__ import annotations

from typing import Literal

from twomass.core.schema.base import Strict, quantity, text
from twomass.core.schema.plant import PlantFields

__all__ = ["FORMAT", "IntentRecord"]

#: The sidecar's ``format`` key: a JSON file without it is not read as an intent.
FORMAT = "twomass-intent/1"


class IntentRecord(Strict):
    """What a profile was designed for (SI units)."""

    format: Literal["twomass-intent/1"]
    theta_f: quantity("rad", description="target angle")
    umax: quantity("N·m", gt=0, description="torque limit")
    umin: quantity("N·m", description="lower torque limit")
    T: quantity("s", gt=0, description="the profile's step")
    params: PlantFields
    plant_source: text(max_length=2000)
    kind: text(max_length=2000)
    software_version: text(max_length=100) = ""
