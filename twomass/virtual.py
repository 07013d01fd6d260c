"""Deprecated name of :mod:`twomass.experiments` (virtual experiments), kept so old imports work.

It was easy to confuse with :mod:`twomass.rig.virtual_rig` (the virtual *rig*); import
``twomass.experiments`` instead.
"""

import warnings

from .experiments import *  # noqa: F403
from .experiments import __all__  # noqa: F401

warnings.warn(
    "twomass.virtual is now twomass.experiments (virtual experiments); import it from there",
    DeprecationWarning,
    stacklevel=2,
)
