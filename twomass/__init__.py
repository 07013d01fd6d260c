"""twomass: rest-to-rest input design for a two-mass torsional oscillator with friction.

Topic modules: :mod:`twomass.model` (plant), :mod:`twomass.lp` (design LP),
:mod:`twomass.search` (minimum-time search), :mod:`twomass.minimax` (robust over a range),
:mod:`twomass.simulate` (exact stick–slip), :mod:`twomass.rig` (the rig), :mod:`twomass.runs`
(run sets), :mod:`twomass.stats` and :mod:`twomass.plots`, :mod:`twomass.sweep` (Dask);
every exception is in :mod:`twomass.errors`.
"""

from .errors import *  # noqa: F403 - every exception, see twomass.errors
from .errors import __all__ as _error_names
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
    *_error_names,
]
