"""``loop_args.json``: the options a ``twomass loop`` was started with, which ``--resume`` continues.

Written by the loop when it starts (file options as absolute paths, so a resume from another folder
reads the same files); every key is an option of ``twomass loop`` (``no_ablation`` is
``--no-ablation``), null where it was not given.
"""

from __future__ import annotations

from twomass.core.schema.base import Strict, count, quantity, text

__all__ = ["LoopArgs"]


class LoopArgs(Strict):
    """The options of a loop, as recorded (null: not given)."""

    port: text(max_length=4096) | None = None
    virtual: text(max_length=4096) | None = None
    preset: text(max_length=64) | None = None
    params: text(max_length=4096) | None = None
    J1: quantity("N·m·s²", gt=0) | None = None
    J2: quantity("N·m·s²", gt=0) | None = None
    k: quantity("N·m/rad", gt=0) | None = None
    fc: quantity("N·m", ge=0) | None = None
    fs: quantity("N·m", ge=0) | None = None
    theta: quantity("rad") | None = None
    umax: quantity("N·m", gt=0) | None = None
    T: quantity("s", gt=0) | None = None
    rounds: count(ge=1, le=100)
    repeat: count(ge=1, le=100)
    seed: count(ge=0, le=2**32 - 1) | None = None
    pause: quantity("s", ge=0, le=600.0) = 0.5
    config: text(max_length=4096) | None = None
    no_ablation: bool = False
    feedback: text(max_length=4096) | None = None
    allow_other_plant: bool = False
