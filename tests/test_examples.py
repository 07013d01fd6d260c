"""The documented example files load, and say every key the loaders know."""

import dataclasses
import tomllib
from pathlib import Path

from twomass.plant.model import DESIGN_KEYS, Parameters, design_table
from twomass.rig.config import RigConfig

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"


def test_the_plant_example_loads_with_every_key():
    f = EXAMPLES / "plant.toml"
    p = Parameters.from_toml(f)
    assert p.J1 == 2e-4 and p.fs == 1.6e-3
    assert {fld.name for fld in dataclasses.fields(Parameters)} <= set(tomllib.loads(f.read_text()))
    assert set(design_table(f)) == set(DESIGN_KEYS)


def test_the_rig_example_is_the_default_configuration_with_every_key():
    f = EXAMPLES / "rig.toml"
    assert RigConfig.from_toml(f) == RigConfig()
    assert set(tomllib.loads(f.read_text())) == {fld.name for fld in dataclasses.fields(RigConfig)}
