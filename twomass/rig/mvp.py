"""MicroMo MVP 2001 driver over pyserial (ASCII protocol of ../shared/RIG.md).

Exclusive port access, explicit timeouts (a short read is an error, never a
silent zero), bounded retries with the resync ``\\r``, and a reconnect that
redoes the link set-up.  The torque set-point and second-encoder commands are
settings of :class:`~twomass.rig.config.RigConfig`.
"""

from __future__ import annotations

import time

from .config import RigConfig
from .interface import Rig, RigError, RigStatus
from .protocol import ProtocolError, frame_command, frame_reply, hex_to_int, parse_reply

__all__ = ["MvpRig", "KNOWN_QUERY", "COUNT_DIGITS", "STATUS_DIGITS"]

#: The query whose answer never changes (firmware version): asked after every resync.
KNOWN_QUERY = "FV"
#: Hex digits of an encoder count (32-bit two's complement) and of the status word.
COUNT_DIGITS, STATUS_DIGITS = 8, 4


def _is_pseudo_terminal(port: str) -> bool:
    """A pty (``/dev/pts/N``: the virtual rig), not a serial adapter."""
    return str(port).startswith("/dev/pts/")


class MvpRig(Rig):
    """A rig behind an MVP 2001 on a serial port.

    Parameters
    ----------
    port : str
        Serial device (``/dev/ttyUSB0``, or the virtual rig's pty).
    config : RigConfig
    """

    def __init__(self, port: str, config: RigConfig | None = None):
        self.port = port
        self.cfg = config or RigConfig()
        self.ser = None
        self.exchanges = 0
        self.retried = 0
        self.lockstep = False  # set by virtual_clock() when a lockstep virtual rig answers
        self._open()
        self.setup_link()

    # -- link -------------------------------------------------------------------
    def _open(self) -> None:
        import serial

        try:
            self.ser = serial.Serial(
                self.port,
                baudrate=self.cfg.baud,
                timeout=self.cfg.timeout,
                write_timeout=max(0.5, 10 * self.cfg.timeout),
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise RigError(f"cannot open {self.port}: {exc}") from None

    def _write(self, data: bytes) -> None:
        self.ser.write(data)

    def setup_link(self) -> None:
        """Resync and send the link settings (OK, CK, SD); learn the known answer (``FV``)."""
        self.ck = False  # frames before CK 1 carry no checksum
        self.ack = False
        self.known = None  # no probe until the known answer is learnt
        self._resync()
        self._send("OK", 1 if self.cfg.acknowledge else 0)
        self.ack = self.cfg.acknowledge
        if self.ack:
            self._read_reply("Ok")  # the Ok of "OK 1" itself
        self._send("CK", 1 if self.cfg.checksum else 0, expect="Ok" if self.ack else None)
        self.ck = self.cfg.checksum
        self._send("SD", self.cfg.reply_delay, expect="Ok" if self.ack else None)
        self.known = self._send(KNOWN_QUERY, expect="value")

    def _drain(self) -> None:
        """Send the resync ``\\r`` and drain the line until it has been quiet for a timeout."""
        self._write(b"\r")
        quiet_until = time.monotonic() + self.cfg.timeout
        deadline = time.monotonic() + 4 * self.cfg.timeout
        while time.monotonic() < min(quiet_until, deadline):
            time.sleep(self.cfg.timeout / 10)
            if self.ser.in_waiting:
                self.ser.reset_input_buffer()
                quiet_until = time.monotonic() + self.cfg.timeout
        self.ser.reset_input_buffer()

    def _in_step(self) -> bool:
        """Ask the query with a known answer; True only if exactly that answer comes back."""
        self._write(frame_command(self.cfg.node, KNOWN_QUERY, None, self.ck))
        try:
            return self._read_reply(None) == self.known
        except ProtocolError:
            return False

    def _resync(self) -> None:
        """Drain the line, then prove the link is back in step before any reply is trusted.

        The MVP protocol carries no sequence numbers, so a reply that comes
        later than the drain could be taken for the answer to the next query.
        After draining, the driver asks ``FV`` (firmware version: an answer it
        learnt at link set-up) until exactly that answer comes back; any late
        reply still on its way is read and discarded as a wrong answer.  Gives
        up after ``resync_budget`` seconds (the caller's retry then fails).
        """
        give_up = time.monotonic() + self.cfg.resync_budget
        while True:
            try:
                self._drain()
                if self.known is None or self._in_step():
                    return
            except Exception:  # noqa: BLE001 - the link itself failed: the retry will tell
                return
            if time.monotonic() > give_up:
                return

    def reconnect(self) -> None:
        """Close, reopen and set the link up again."""
        try:
            if self.ser is not None:
                self.ser.close()
        except Exception:  # noqa: BLE001
            pass
        self._open()
        self.setup_link()

    def _read_reply(self, expect) -> str:
        """Read one reply (``\\r\\n ... \\r\\n``) within the timeout and check it is what ``expect`` says."""
        raw = b""
        deadline = time.monotonic() + self.cfg.timeout
        while raw.count(b"\r\n") < 2 or not raw.endswith(b"\r\n"):
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProtocolError(f"timeout after {self.cfg.timeout} s: got {raw!r}")
            self.ser.timeout = left
            chunk = self.ser.read(max(1, self.ser.in_waiting))  # whole chunks, not byte by byte
            if not chunk:
                raise ProtocolError(f"timeout after {self.cfg.timeout} s: got {raw!r}")
            raw += chunk
        return parse_reply(raw, self.cfg.node, self.ck, expect=None if expect == "value" else expect)

    def _send(self, cmd: str, arg=None, expect=None, tries: int | None = None):
        """One exchange with retries (``tries`` in all; default retries + 1).

        ``expect``: None (no reply), ``"Ok"``, a number of hex digits, or
        ``"value"`` (any hex value).  A reply that is not exactly that is a
        protocol error: resync (which proves the link back in step) and retry.
        """
        import serial

        frame = frame_command(self.cfg.node, cmd, arg, self.ck)
        last = None
        tries = self.cfg.retries + 1 if tries is None else tries
        for attempt in range(tries):
            if attempt:
                self.retried += 1
            try:
                self._write(frame)
                self.exchanges += 1
                if expect is None:
                    return None
                payload = self._read_reply(expect)
                if expect == "value" and payload == "Ok":
                    raise ProtocolError(f"{cmd}: got Ok where a value was expected")
                return payload
            except ProtocolError as exc:
                last = exc
                self._resync()
            except (serial.SerialException, OSError) as exc:
                last = exc
                try:
                    self.reconnect()
                except RigError as exc2:
                    last = exc2
        raise RigError(f"{cmd}: no valid exchange after {tries} tries ({last})")

    def _set(self, cmd: str, arg=None) -> None:
        self._send(cmd, arg, expect="Ok" if self.ack else None)

    def _query(self, cmd: str, digits: int) -> str:
        return self._send(cmd, expect=digits)

    # -- Rig interface ------------------------------------------------------------
    def virtual_clock(self, period: float) -> float | None:
        """Ask a virtual rig for its clock (``VC``), declaring ``period`` (s).

        Sent only when the configuration asks for lockstep or the port is a
        pseudo-terminal (where a virtual rig lives); a real controller on a
        serial adapter is never sent the (non-MVP) query unless lockstep is
        asked for.  One try: no answer means no virtual clock (None).
        """
        if self.cfg.clock != "lockstep" and not _is_pseudo_terminal(self.port):
            return None
        try:
            payload = self._send("VC", int(round(period * 1e6)), expect=8, tries=1)
            us = hex_to_int(payload)
        except (RigError, ValueError):
            self._resync()
            return None
        self.lockstep = us > 0
        return us * 1e-6

    def enable(self) -> None:
        self._set("AB")  # EN fails unless AB came first
        self._set("EN")
        if not self.lockstep:  # a lockstep virtual rig is ready at once (no rig time passes)
            time.sleep(self.cfg.enable_wait / self.cfg.time_factor)
        st = self.status()
        if not st.enabled:
            raise RigError(f"enable failed: status {st}")

    def disable(self) -> None:
        self._set(self.cfg.torque_command, 0)
        self._set("DI")

    def set_torque(self, torque: float) -> None:
        if not abs(torque) <= self.cfg.torque_limit:
            raise RigError(
                f"torque {torque!r} N·m outside the rig's torque_limit {self.cfg.torque_limit} N·m"
            )
        self._set(self.cfg.torque_command, self.cfg.torque_to_units(torque))

    def read_angles(self) -> tuple[float, float]:
        c1 = hex_to_int(self._query(self.cfg.encoder1_command, COUNT_DIGITS))
        c2 = hex_to_int(self._query(self.cfg.encoder2_command, COUNT_DIGITS))
        return self.cfg.counts_to_rad(c1), self.cfg.counts_to_rad(c2)

    def home(self) -> None:
        self._set(self.cfg.home_command)

    def status(self) -> RigStatus:
        return RigStatus.decode(hex_to_int(self._query("ST", STATUS_DIGITS)))

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            finally:
                self.ser = None

    def bytes_per_sample(self) -> int:
        """Set the torque and read both encoders, with replies, as framed now."""
        cfg = self.cfg
        n = len(frame_command(cfg.node, cfg.torque_command, -9999, cfg.checksum))
        if cfg.acknowledge:
            n += len(frame_reply(cfg.node, "Ok", cfg.checksum))
        for cmd in (cfg.encoder1_command, cfg.encoder2_command):
            n += len(frame_command(cfg.node, cmd, None, cfg.checksum))
            n += len(frame_reply(cfg.node, "00000000", cfg.checksum))
        return n
