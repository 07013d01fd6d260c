"""twomass: rest-to-rest input design for a two-mass torsional oscillator with friction.

Topic modules: :mod:`twomass.model` (plant), :mod:`twomass.lp` (design LP),
:mod:`twomass.search` (minimum-time search).
"""

from .lp import DesignProblem, reach, solve, verify
from .model import Parameters, preset, rigid_body_time
from .search import Design, min_time

__version__ = "0.1.0"

__all__ = [
    "Parameters",
    "preset",
    "rigid_body_time",
    "DesignProblem",
    "solve",
    "reach",
    "verify",
    "Design",
    "min_time",
    "__version__",
]
