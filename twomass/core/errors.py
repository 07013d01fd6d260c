"""Every exception twomass raises on purpose, in one hierarchy.

``except TwomassError`` catches them all; each also derives from the built-in
exception that says what kind of problem it is, so ``except ValueError`` (bad
input of some kind) or ``except RuntimeError`` (the work could not be done)
keep working::

    TwomassError
    ├── SizeLimitError (ValueError)   an input would make the work too large
    ├── RunSetError (ValueError)      a run set on disk is missing, corrupt or would be overwritten
    ├── ProtocolError (ValueError)    a serial frame that does not parse, or a wrong reply
    ├── RunRefused (ValueError)       an experiment refused before the motor was enabled
    ├── SolverError (RuntimeError)    the LP solver stopped without deciding feasibility
    ├── InfeasibleDesign (RuntimeError)  no design exists for the problem
    └── RigError (RuntimeError)       the rig could not do what was asked (link, limits)
        └── HostOverrun               a sample went out later than the bound (host stall)
"""

from __future__ import annotations

__all__ = [
    "TwomassError",
    "SizeLimitError",
    "RunSetError",
    "DiskError",
    "ProtocolError",
    "RunRefused",
    "SolverError",
    "InfeasibleDesign",
    "RigError",
    "HostOverrun",
]


class TwomassError(Exception):
    """Base of every exception twomass raises on purpose."""


class SizeLimitError(TwomassError, ValueError):
    """An input would make the work larger than a limit (nothing was started)."""


class RunSetError(TwomassError, ValueError):
    """A run set or run file is missing, corrupt or inconsistent, or would be overwritten."""


class DiskError(RunSetError):
    """A write of a run failed (a full disk, a lost mount): the run ends, what reached the disk stays."""


class ProtocolError(TwomassError, ValueError):
    """A frame that does not parse, has a bad checksum, or is not the reply expected."""


class RunRefused(TwomassError, ValueError):
    """The experiment was refused before the motor was enabled."""


class SolverError(TwomassError, RuntimeError):
    """The LP solver stopped without deciding feasibility."""


class InfeasibleDesign(TwomassError, RuntimeError):
    """No design exists for the problem (its reason is the message)."""


class RigError(TwomassError, RuntimeError):
    """The rig could not do what was asked (link fault, refused command, limit)."""


class HostOverrun(RigError):
    """A sample went out later than the configured bound (the host stalled)."""
