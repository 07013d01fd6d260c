"""A run set's metadata: ``runset.json`` (what was run) and ``run_NNN.json`` (one run).

The keys every set and run has are checked strictly; the commands that write a set add their own
metadata beside them (the port, the rig's configuration, the design's ``intent``, a feedback law),
which is kept as written. A recorded ``intent`` is checked as a profile's intent is.
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import ConfigDict, Field, model_validator

from twomass.core.schema.base import Strict, count, quantity, text
from twomass.core.schema.intent import IntentRecord

__all__ = ["ProfileRecord", "RunsetRecord", "RunRecord"]

Sha256 = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]


def _json_value(value, depth: int = 0) -> bool:
    """A value JSON can hold, numbers finite (NaN and Infinity are not JSON), nested at most 20 deep."""
    if depth > 20:
        return False
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _json_value(v, depth + 1) for k, v in value.items())
    if isinstance(value, list):
        return all(_json_value(v, depth + 1) for v in value)
    return value is None or isinstance(value, bool | int | str)


class _Open(Strict):
    """Fixed keys strictly; the writer's own keys kept, as long as they are JSON (finite numbers)."""

    model_config = ConfigDict(extra="allow", strict=True, frozen=True, allow_inf_nan=False)

    @model_validator(mode="after")
    def _extras_are_json(self):
        for key, value in (self.model_extra or {}).items():
            if not _json_value(value):
                raise ValueError(f"{key} = {value!r:.60}: must be a JSON value with finite numbers")
        return self


class ProfileRecord(Strict):
    """``profile``: the profile the set's runs played (``profile.csv`` inside the set)."""

    file: text(max_length=200) = "profile.csv"
    sha256: Sha256
    T: quantity("s", gt=0, description="the profile's period")
    samples: count(ge=1)


class RunsetRecord(_Open):
    """``runset.json``: the set's fixed keys, strictly; the writer's own metadata kept beside them."""

    format: text(max_length=40)
    name: text()
    source: text()
    created: text(max_length=40)
    software_version: text(max_length=100)
    profile: ProfileRecord
    params: dict[text(max_length=40), quantity("")]  # the plant's numbers as the writer gave them (or {})
    intent: IntentRecord = None


class RunRecord(_Open):
    """``run_NNN.json``: one run's fixed keys, strictly; what its writer recorded kept beside them."""

    index: count(ge=0, le=10**6)
    complete: bool
    samples: count(ge=0)
    started: text(max_length=40)
    sha256: Sha256 = None
    recording: bool = None
    columns: list[text(max_length=40)] = None
    reason: text() = None
