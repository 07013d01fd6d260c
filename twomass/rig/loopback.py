"""An in-memory serial line to a virtual rig: the driver's frames go to the rig's handler as they are
written, and its replies come back on the next read, without a pseudo-terminal, a thread or a
system call.

:class:`Loopback` has what :class:`twomass.rig.mvp.MvpRig` uses of a pyserial ``Serial`` (``write``,
``read``, ``in_waiting``, ``timeout``, ``reset_input_buffer``, ``open``, ``close``, ``is_open``) and is
injected as its ``transport``. Every frame is served by the same :meth:`VirtualRig.serve_frame` the
pseudo-terminal serves through, so the same commands give the same replies, byte for byte, and the
same runs (a test holds a run set made both ways to the same numbers). It serves the lockstep clock
without injected faults only: a late or damaged reply needs a line with time on it, the
pseudo-terminal's.

>>> from twomass import preset
>>> from twomass.rig.mvp import MvpRig
>>> from twomass.rig.virtual_rig import VirtualRig
>>> vr = VirtualRig(preset("table1"))
>>> rig = MvpRig("loopback", vr.cfg, transport=Loopback(vr))
>>> rig.read_angles()
(0.0, 0.0)
>>> vr.stop()
"""

from __future__ import annotations

from twomass.rig.virtual_rig import Faults, VirtualRig

__all__ = ["Loopback"]


class Loopback:
    """The line to ``rig`` (a :class:`VirtualRig` of the lockstep clock, not started, without faults).

    Raises
    ------
    ValueError
        A wall-clock rig or one with faults (they need the pseudo-terminal's timing), naming which.
    """

    def __init__(self, rig: VirtualRig):
        if not rig.lockstep:
            raise ValueError("the in-memory line serves the lockstep clock only; a wall-clock rig needs the "
                             "pseudo-terminal (VirtualRig.start())")
        if rig.faults != Faults():
            raise ValueError("the in-memory line carries no faults; a rig with faults needs the pseudo-terminal "
                             "(VirtualRig.start())")
        self.rig = rig
        self.timeout = None  # what the driver sets before each read; nothing here waits
        self.is_open = True
        self._pending = b""  # written bytes not yet ending in a frame's \r
        self._replies = bytearray()

    def write(self, data: bytes) -> int:
        """Hand every whole frame in ``data`` to the rig; its replies wait to be read."""
        self._check_open()
        self._pending += bytes(data)
        while b"\r" in self._pending:
            raw, self._pending = self._pending.split(b"\r", 1)
            if not raw.strip():
                continue  # a resync
            served = self.rig.serve_frame(raw + b"\r")
            if served is None:  # the rig unplugged itself: no faults here, so never
                raise OSError("the virtual rig closed the line")
            self._replies += served[0]
        return len(data)

    @property
    def in_waiting(self) -> int:
        """Reply bytes not yet read."""
        self._check_open()
        return len(self._replies)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` reply bytes (fewer, or none, is a timeout to the driver: nothing else will come)."""
        self._check_open()
        out = bytes(self._replies[:size])
        del self._replies[:size]
        return out

    def reset_input_buffer(self) -> None:
        self._replies.clear()

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False
        self._pending, self._replies = b"", bytearray()

    def _check_open(self) -> None:
        if not self.is_open:
            raise OSError("the in-memory line to the virtual rig is closed")
