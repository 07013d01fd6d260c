"""One call that gives a notebook or script its rig: the virtual one, or the real one on a port.

>>> from twomass import preset
>>> with open_rig(None, preset("table1"), seed=1) as bench:   # doctest: +SKIP
...     run_experiment(bench.rig, u, T, "data/runs/x", config=bench.config)

With ``port=None`` a :class:`~twomass.rig.virtual_rig.VirtualRig` in lockstep
is served to the real driver over an in-memory line (:mod:`twomass.rig.loopback`;
a wall-clock one on a pseudo-terminal); with a port the driver opens that, with
the rig configuration from ``config_file`` if it exists.  Either way the
experiment code that follows is the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from twomass.plant.model import Parameters
from twomass.rig.config import RigConfig
from twomass.rig.mvp import MvpRig
from twomass.rig.virtual_rig import VirtualRig

__all__ = ["RigSession", "open_rig", "check_port", "chain_rig_config"]


@dataclass
class RigSession:
    """A driver on a port, and the virtual rig behind it when there is one.

    Attributes
    ----------
    rig : MvpRig
        The serial driver (the same for the virtual and a real rig).
    config : RigConfig
    port : str
    virtual : VirtualRig or None
    """

    rig: MvpRig
    config: RigConfig
    port: str
    virtual: VirtualRig | None = None

    def describe(self) -> str:
        if self.virtual is not None:
            return (
                f"virtual rig on {self.port} ({self.virtual.clock} clock): "
                "the same driver and runner as for hardware"
            )
        return f"real rig on {self.port}; rig settings: {self.config}"

    def close(self) -> None:
        """Zero the torque, disable, release the port and stop the virtual rig."""
        try:
            self.rig.__exit__(None, None, None)
        finally:
            if self.virtual is not None:
                self.virtual.stop()

    def __enter__(self) -> RigSession:
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def open_rig(
    port: str | None,
    params: Parameters,
    *,
    seed: int = 0,
    variation=None,
    config: RigConfig | None = None,
    config_file: str | Path | None = None,
    clock: str = "lockstep",
    umax: float | None = None,
) -> RigSession:
    """Open the rig a notebook names: the virtual rig when ``port`` is None, else ``port``.

    Parameters
    ----------
    port : str or None
        Serial device of a real rig; None starts a virtual rig.
    params : Parameters or Chain
        True plant of the virtual rig; a chain of more than two disks is read with one encoder per
        disk (also on a real rig).
    seed : int
        Seed of the virtual rig's friction draws.
    variation : Variation, optional
        Friction scatter of the virtual rig (default 10 % and a 5 % warp).
    config : RigConfig, optional
        Rig settings; default from ``config_file`` when it exists, else defaults.
    config_file : path-like, optional
        TOML rig configuration of a real rig (e.g. ``data/rig.toml``).
    clock : {"lockstep", "wall"}
        Clock of the virtual rig.
    umax : float, optional
        The design's torque limit, N·m: the drive's ``torque_limit`` unless the rig file sets it
        (default: the configuration's own, Table I's 3.8 mN·m).
    """
    if config is None:
        if config_file is not None and Path(config_file).exists():
            config = RigConfig.from_toml(config_file)
            from twomass.plant.model import read_toml

            if umax is not None and "torque_limit" not in read_toml(config_file, "rig config"):
                config = config.replace(torque_limit=umax)
        else:
            config = RigConfig() if umax is None else RigConfig(torque_limit=umax)
    disks = params.n if getattr(params, "n", 2) > 2 else 2  # a chain: one encoder per disk
    if port is None:
        return _virtual_session(params, config, seed, variation, clock, disks)
    return RigSession(MvpRig(port, config, disks=disks), config, port)


#: What :attr:`RigSession.port` says of the in-memory line to a virtual rig.
IN_MEMORY = "an in-memory line"


def _virtual_session(params, config: RigConfig, seed: int, variation, clock: str, disks: int) -> RigSession:
    """The virtual rig behind the serial driver: on the lockstep clock over an in-memory line
    (:class:`twomass.rig.loopback.Loopback`: the same frames, replies and runs as over a
    pseudo-terminal, about 3× faster), on the wall clock over a pseudo-terminal served by a thread."""
    from twomass.rig.loopback import Loopback

    virtual = VirtualRig(params, config, seed=seed, variation=variation, clock=clock)
    try:
        if virtual.lockstep:
            rig = MvpRig(IN_MEMORY, config, disks=disks, transport=Loopback(virtual))
            return RigSession(rig, config, IN_MEMORY, virtual)
        virtual.start()
        return RigSession(MvpRig(virtual.port, config, disks=disks), config, virtual.port, virtual)
    except BaseException:
        virtual.stop()
        raise


#: The virtual chain rig's drive when no rig file is given: Umax at this set-point, V.
VIRTUAL_CHAIN_VOLTS = 9.0


def chain_rig_config(port: str | None, config_file, umax: float) -> RigConfig:
    """The rig configuration a chain's pages use: the rig file when it exists (its
    ``torque_limit`` the design's Umax unless the file sets it); on the virtual rig without one, a
    drive that reaches Umax (N·m) at :data:`VIRTUAL_CHAIN_VOLTS` and 16 000 counts a turn at
    921 600 baud. A real port without a rig file is refused: its drive's scale is never guessed."""
    from twomass.plant.model import read_toml

    if config_file is not None and Path(config_file).exists():
        config = RigConfig.from_toml(config_file)
        if "torque_limit" not in read_toml(config_file, "rig config"):
            config = config.replace(torque_limit=umax)
        return config
    if port is not None:
        raise ValueError(f"a real rig on {port} needs its rig file ({config_file}): the drive's volts_per_newton_metre, "
                         "counts_per_rev and encoder commands are never guessed")
    return RigConfig(baud=921600, volts_per_newton_metre=VIRTUAL_CHAIN_VOLTS / umax, counts_per_rev=16000,
                     torque_limit=umax)


def check_port(port: str, config_file: str | Path | None = None) -> None:
    """Open ``port`` and set up the link as a run would (no motor command), then close it:
    :class:`~twomass.rig.interface.RigError` naming the port when no rig answers there."""
    config = RigConfig.from_toml(config_file) if config_file is not None else RigConfig()
    MvpRig(port, config).close()
