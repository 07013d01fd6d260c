"""The record of intent: what a profile was designed for, travelling with it.

A profile CSV (``t`` in s, ``u`` in N·m) says nothing of the move it makes.
Its sidecar, the JSON file of the same stem (``nominal.csv`` →
``nominal.json``), does: the plant of the design model and where it came
from, the target angle, the torque limits, the step and the design kind.
``twomass design --out`` writes it; ``twomass simulate`` and ``twomass rig
run`` read it, and copy it into the run set's metadata (``runset.json``,
key ``intent``); ``twomass analyze`` takes the target angle from there and
refuses sets whose intents disagree.  Nothing here has a Table I default:
what is not recorded must be given.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from twomass.core.schema.intent import FORMAT

__all__ = ["FORMAT", "Intent", "check_profile_path", "sidecar", "disagreements"]

#: Fields compared between run sets (``analyze``) and between a set and a new profile (``rig run``).
COMPARED = ("theta_f", "umax", "umin", "T", "params")


@dataclass(frozen=True)
class Intent:
    """What a profile was designed for.

    Attributes
    ----------
    theta_f : float
        Target angle of the move, rad.
    umax, umin : float
        Torque limits of the design, N·m.
    T : float
        Step of the profile, s.
    params : dict
        The design model's plant (``Parameters.as_dict()``, SI units).
    plant_source : str
        Where the plant came from: ``"preset table1"``, ``"file plant.toml"``,
        with ``" + overrides J1, k"`` when options changed it.
    kind : str
        The design: ``nominal``, ``robust to k``, ``minimax ...``, ``friction band ...``,
        ``reversal allowed``.
    software_version : str
        twomass version that designed it.
    """

    theta_f: float
    umax: float
    umin: float
    T: float
    params: dict
    plant_source: str
    kind: str
    software_version: str = ""

    def __post_init__(self) -> None:
        from twomass.core.schema.base import validate
        from twomass.core.schema.intent import IntentRecord

        checked = validate(IntentRecord, self.to_dict(), "intent")  # the one declaration of its rules
        for name in ("theta_f", "umax", "umin", "T"):
            object.__setattr__(self, name, float(getattr(checked, name)))

    @classmethod
    def of(cls, problem, T: float, plant_source: str, kind: str) -> Intent:
        """The intent of a design of ``problem`` (:class:`twomass.design.lp.DesignProblem`) at step ``T`` (s)."""
        from twomass import __version__

        return cls(
            theta_f=problem.theta_f,
            umax=problem.umax,
            umin=problem.umin,
            T=float(T),
            params=problem.params.as_dict(),
            plant_source=plant_source,
            kind=kind,
            software_version=__version__,
        )

    def to_dict(self) -> dict:
        return {"format": FORMAT, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, data: dict, where: str = "intent") -> Intent:
        """Build from :meth:`to_dict`'s form (:class:`twomass.core.schema.intent.IntentRecord`);
        refuses another format and unknown, missing or bad keys, naming them."""
        from twomass.core.schema.base import SchemaError, validate
        from twomass.core.schema.intent import IntentRecord

        if not isinstance(data, dict) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise SchemaError(f"{where}: not a twomass intent (format {got!r}, expected {FORMAT!r})")
        checked = validate(IntentRecord, data, where)
        return cls(**{**checked.model_dump(exclude={"format", "params"}), "params": checked.params.model_dump()})

    def save(self, profile) -> Path:
        """Write the sidecar of ``profile`` (a CSV path); returns its path."""
        path = check_profile_path(profile)
        path.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return path

    @classmethod
    def load(cls, profile) -> Intent | None:
        """The intent of ``profile`` from its sidecar; None when it has none."""
        path = sidecar(profile)
        if not path.exists():
            return None
        from twomass.core.schema.base import read_json

        return cls.from_dict(read_json(path, "intent"), where=f"intent {path}")

    def line(self) -> str:
        """One line for outputs: what this was computed for (torques in mN·m, as everywhere)."""
        from twomass.core.quantity import fmt

        return (
            f"θf {self.theta_f:g} rad, Umax {fmt(self.umax, 'N·m')}, T {self.T:g} s, "
            f"plant {self.plant_source}, {self.kind}"
        )


def sidecar(profile) -> Path:
    """The intent file beside a profile: same stem, ``.json``."""
    return Path(profile).with_suffix(".json")


def check_profile_path(profile) -> Path:
    """The sidecar of ``profile``; ``ValueError`` when they would be the same file (a ``.json`` profile)."""
    path = sidecar(profile)
    if path == Path(profile):
        raise ValueError(f"profile {profile}: a profile file must not end in .json (its intent goes there)")
    return path


def disagreements(a: dict, b: dict, fields=COMPARED) -> list[str]:
    """Fields of two intents (as dicts) that differ, each as ``"name: a vs b"``."""
    out = []
    for name in fields:
        x, y = a.get(name), b.get(name)
        if isinstance(x, float) and isinstance(y, float):
            same = math.isclose(x, y, rel_tol=1e-12, abs_tol=0.0)
        else:
            same = x == y
        if not same:
            out.append(f"{name}: {x!r} vs {y!r}")
    return out
