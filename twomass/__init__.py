"""twomass: rest-to-rest input design for a two-mass torsional oscillator with friction.

Topic modules: :mod:`twomass.model` (plant), :mod:`twomass.lp` (design LP),
:mod:`twomass.search` (minimum-time search), :mod:`twomass.minimax` (robust over a range),
:mod:`twomass.simulate` (exact stick–slip), :mod:`twomass.rig` (the rig), :mod:`twomass.runs`
(run sets), :mod:`twomass.stats` and :mod:`twomass.plots`, :mod:`twomass.sweep` (Dask);
every exception is in :mod:`twomass.errors`; BLAS threads in :mod:`twomass.threads`.

The names below are loaded when first used (PEP 562), so ``import twomass`` and the
``twomass`` command's start-up load no numerical library until a command needs one.
"""

from .errors import *  # noqa: F403 - every exception, see twomass.errors
from .errors import __all__ as _error_names

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_LAZY = {
    "Parameters": "model",
    "preset": "model",
    "rigid_body_time": "model",
    "DesignProblem": "lp",
    "solve": "lp",
    "reach": "lp",
    "verify": "lp",
    "Design": "search",
    "min_time": "search",
}

__all__ = [*_LAZY, "__version__", *_error_names]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # once
        return value
    raise AttributeError(f"module 'twomass' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
