"""The rig: a small interface, the MVP 2001 serial driver, a virtual rig on a pseudo-terminal,
and the experiment runner.  Hardware specifics stay behind :class:`~twomass.rig.interface.Rig`;
the runner uses nothing else, so a lab with another controller writes one small adapter.
"""

from twomass.rig.config import RigConfig
from twomass.rig.interface import Rig, RigError, RigStatus
from twomass.rig.session import RigSession, open_rig

__all__ = ["Rig", "RigError", "RigStatus", "RigConfig", "RigSession", "open_rig"]
