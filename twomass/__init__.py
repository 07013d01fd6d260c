"""twomass: rest-to-rest input design for a two-mass torsional oscillator with friction.

One folder per layer, each importing only from the ones below it (``ARCHITECTURE.md``):

=========================  ==========================================================
:mod:`twomass.core`        errors, input limits, BLAS threads, progress, pulse structure
:mod:`twomass.storage`     run sets on disk (CSV + JSON, never overwritten)
:mod:`twomass.plant`       the plant: parameters, exact stick–slip simulation, virtual runs
:mod:`twomass.design`      paper §II: the LP, minimum time, robust and minimax designs,
                           continuous refinement, reversal MILP, a design's intent
:mod:`twomass.rig`         paper §III: the rig's serial driver, virtual rig, experiment runner
:mod:`twomass.analysis`    statistics of run sets, robustness curves, every figure
:mod:`twomass.identification`  the plant fitted to rig experiments and to recorded runs; the loop
:mod:`twomass.scale`       design maps and Monte Carlo on Dask
:mod:`twomass.lab`         notebook set-up and widgets
:mod:`twomass.cli`         the ``twomass`` command, one module per command
=========================  ==========================================================

The names below are loaded when first used (PEP 562), so ``import twomass`` and the
``twomass`` command's start-up load no numerical library until a command needs one.
"""

from twomass.core.errors import *  # noqa: F403 - every exception, see twomass.core.errors
from twomass.core.errors import __all__ as _error_names
from twomass.core.lazy import lazy_attributes

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_LAZY = {
    "Parameters": "plant.model",
    "preset": "plant.model",
    "rigid_body_time": "plant.model",
    "DesignProblem": "design.lp",
    "solve": "design.lp",
    "reach": "design.lp",
    "verify": "design.lp",
    "Design": "design.search",
    "min_time": "design.search",
    "open_rig": "rig",
}

__all__ = [*_LAZY, "__version__", *_error_names]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
