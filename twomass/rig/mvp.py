"""MicroMo MVP 2001 driver over pyserial (ASCII protocol of ../shared/RIG.md).

Exclusive port access, explicit timeouts (a short read is an error, never a
silent zero), bounded retries with the resync ``\\r``, and a reconnect that
redoes the link set-up.  The torque set-point and second-encoder commands are
settings of :class:`~twomass.rig.config.RigConfig`.

**A reply belongs to its request.**  The protocol has no sequence numbers,
so the driver only takes a reply for its query's answer when nothing else can
be: the reply is exactly one frame of the expected form (node, digit count,
checksum) with no byte waiting behind it, and the link was in step when the
query went out.  After any timeout, damaged or stray reply the link is
*proved* back in step before anything is asked again (``MvpRig._resync``);
when that proof fails within ``resync_budget`` the exchange fails (the run
ends incomplete, the fault named) rather than trust what comes next.
Resending is safe: every command the runner repeats is idempotent (a
set-point, ``HO`` before ``EN``, the lockstep sample ``VS k``), and the
status word is read twice and must agree.
"""

from __future__ import annotations

import time

from twomass.core.schema.rig import MAX_COMMAND_UNITS
from twomass.rig.config import RigConfig
from twomass.rig.interface import Rig, RigError, RigStatus
from twomass.rig.protocol import ProtocolError, frame_command, frame_reply, hex_to_int, parse_reply

__all__ = ["MvpRig", "LinkOutOfStep", "KNOWN_QUERY", "COUNT_DIGITS", "STATUS_DIGITS"]

#: The query whose answer never changes (firmware version): asked after every resync.
KNOWN_QUERY = "FV"
#: Hex digits of an encoder count (32-bit two's complement) and of the status word.
COUNT_DIGITS, STATUS_DIGITS = 8, 4


class LinkOutOfStep(RigError):
    """The link could not be proved back in step after a fault: no later reply can be trusted."""


def _echoes(want: int, what: str):
    """An ``accept`` for a reply that must name ``want`` back (``VS k``: "stands at sample",
    ``VR i``: "declared run"): what is wrong with it, or None."""

    def wrong(payload: str) -> str | None:
        got = hex_to_int(payload)
        return None if got == want else f"the rig {what} {got}, not {want}"

    return wrong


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
    disks : int
        Encoders read every sample, one per disk (``config.encoder_commands(disks)``; 2: the
        two-mass plant).
    transport : object, optional
        The line itself, in place of opening ``port``: anything with pyserial's ``write``, ``read``,
        ``in_waiting``, ``timeout``, ``reset_input_buffer`` and ``close`` (PyMeasure's pattern: a
        test or the in-memory virtual rig, :class:`twomass.rig.loopback.Loopback`, injects it).
        ``port`` then only names it.
    """

    def __init__(self, port: str, config: RigConfig | None = None, disks: int = 2, transport=None):
        if isinstance(disks, bool) or not isinstance(disks, int) or not 2 <= disks <= 16:
            raise ValueError(f"disks must be 2 … 16 encoders, got {disks!r}")
        self.port = port
        self.disks = disks
        self.cfg = config or RigConfig()
        self.transport = transport
        self.ser = None
        self.exchanges = 0
        self.retried = 0
        self.lockstep = False  # set by virtual_clock() when a lockstep virtual rig answers
        self.virtual = False  # set by virtual_clock() when a virtual rig (either clock) answers
        self._open()
        self.setup_link()

    # -- link -------------------------------------------------------------------
    def _open(self) -> None:
        if self.transport is not None:  # injected: reopened if closed (a reconnect), nothing else to open
            if not getattr(self.transport, "is_open", True):
                self.transport.open()
            self.ser = self.transport
            return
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
        """Resync and send the link settings (OK, CK, SD); learn the known answer (``FV``).

        ``OK`` and ``CK`` change how the controller frames its answers, and
        each answers in a framing of its own (``OK 1`` in the new one, ``CK``
        in the old one), so their ``Ok`` is not read: the line is drained
        after each, and ``SD`` and ``FV`` — asked in the new framing, with
        retries — prove the settings took.
        """
        self.ck = False  # frames before CK 1 carry no checksum
        self.ack = False
        self.known = None  # no probe until the known answer is learnt
        self._resync()  # nothing known to prove against yet: a drain
        self._send("OK", 1 if self.cfg.acknowledge else 0)
        self._drain()
        self.ack = self.cfg.acknowledge
        self._send("CK", 1 if self.cfg.checksum else 0)
        self._drain()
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

    def _waiting(self) -> int:
        """Bytes in the input buffer (0 when the port itself has failed: the next read or write says so)."""
        try:
            return self.ser.in_waiting
        except (OSError, TypeError, AttributeError, ValueError):
            return 0

    def _quiet(self, span: float) -> bool:
        """True if no byte arrives for ``span`` s."""
        until = time.monotonic() + span
        while time.monotonic() < until:
            if self._waiting():
                return False
            time.sleep(span / 10)
        return not self._waiting()

    def _in_step(self) -> bool:
        """Ask the query with a known answer; True only if that answer, and nothing after it, comes.

        Replies to earlier queries still on their way (a late answer) are read
        and passed over; the known answer must then be followed by a quiet
        line for one timeout, so that it cannot be the late answer to an
        earlier probe whose own answer is still to come.
        """
        self._write(frame_command(self.cfg.node, KNOWN_QUERY, None, self.ck))
        try:
            for _ in range(self.cfg.retries + 8):  # another query's late answer: read past it
                if self._read_reply(None, alone=False) == self.known:
                    return self._quiet(self.cfg.timeout)
        except ProtocolError:
            pass
        return False

    def _resync(self) -> bool:
        """Drain the line, then prove the link is back in step; False if that cannot be proved.

        The MVP protocol carries no sequence numbers, so a reply that comes
        later than the drain could be taken for the answer to the next query.
        After draining, the driver asks ``FV`` (firmware version: an answer it
        learnt at link set-up) until exactly that answer, and nothing behind
        it, comes back (:meth:`_in_step`).  Gives up after ``resync_budget``
        seconds: the link is then not in step, and the caller must not trust
        any reply (the exchange fails).
        """
        give_up = time.monotonic() + self.cfg.resync_budget
        while True:
            try:
                self._drain()
                if self.known is None or self._in_step():
                    return True
            except Exception:  # noqa: BLE001 - the link itself failed: not in step
                return False
            if time.monotonic() > give_up:
                return False

    def reconnect(self) -> None:
        """Close, reopen and set the link up again."""
        try:
            if self.ser is not None:
                self.ser.close()
        except Exception:  # noqa: BLE001
            pass
        self._open()
        self.setup_link()

    def _read_reply(self, expect, alone: bool = True) -> str:
        """Read one reply (``\\r\\n ... \\r\\n``) within the timeout and check it is what ``expect`` says.

        ``alone``: a byte already waiting behind the reply (a duplicate, line
        noise, another reply) makes it a protocol error — the reply read may
        not be this query's.
        """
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
        payload = parse_reply(raw, self.cfg.node, self.ck, expect=None if expect == "value" else expect)
        if alone and self._waiting():
            raise ProtocolError(f"bytes waiting behind the reply {raw!r}: it may not be this query's")
        return payload

    def _send(self, cmd: str, arg=None, expect=None, tries: int | None = None, accept=None):
        """One exchange with retries (``tries`` in all; default retries + 1).

        ``expect``: None (no reply), ``"Ok"``, a number of hex digits, or
        ``"value"`` (any hex value).  ``accept(payload)``, if given, names what
        is wrong with a well-formed answer (None: nothing).  A reply that is not
        exactly what is expected is a protocol error: resync (which proves the
        link back in step) and retry; a resync that cannot prove it ends the
        exchange at once (RigError), since no later reply could be trusted.
        """
        import serial

        frame = frame_command(self.cfg.node, cmd, arg, self.ck)
        last = None
        tries = self.cfg.retries + 1 if tries is None else tries
        for attempt in range(tries):
            if attempt:
                self.retried += 1
            try:
                if self._waiting():  # unasked-for bytes: prove the link in step first
                    raise ProtocolError(f"{self._waiting()} bytes came unasked")
                self._write(frame)
                self.exchanges += 1
                if expect is None:
                    return None
                payload = self._read_reply(expect)
                if expect == "value" and payload == "Ok":
                    raise ProtocolError(f"{cmd}: got Ok where a value was expected")
                wrong = accept(payload) if accept is not None else None
                if wrong:
                    raise ProtocolError(f"{cmd}: {wrong}")
                return payload
            except ProtocolError as exc:
                last = exc
                if not self._resync():
                    raise LinkOutOfStep(
                        f"{cmd}: link not proved back in step within resync_budget "
                        f"{self.cfg.resync_budget:g} s after {last}; no later reply can be trusted"
                    ) from None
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
        asked for.  Retried like any exchange (``VC`` is idempotent); no valid
        answer in all tries means no virtual clock (None), a link that cannot be
        proved in step is an error.
        """
        if self.cfg.clock != "lockstep" and self.transport is None and not _is_pseudo_terminal(self.port):
            return None
        try:
            us = hex_to_int(self._send("VC", int(round(period * 1e6)), expect=8))
        except LinkOutOfStep:
            raise
        except (RigError, ValueError):
            return None
        self.lockstep = us > 0
        self.virtual = True
        return us * 1e-6

    def begin_sample(self, k: int) -> None:
        """Lockstep virtual rig: step its clock to sample ``k`` (``VS k``; idempotent, so a resend
        after a lost reply steps nothing) and check the sample it names in reply."""
        if not self.lockstep:
            return
        self._send("VS", k, expect=COUNT_DIGITS, accept=_echoes(k, "stands at sample"))

    def declare_run(self, index: int) -> None:
        """A virtual rig: ``VR index`` (the next ``HO`` draws run ``index``'s friction); the reply
        must name it.  Nothing is sent to a rig that did not answer ``VC``."""
        if not self.virtual:
            return
        self._send("VR", int(index), expect=8, accept=_echoes(int(index), "declared run"))

    def virtual_draw(self) -> dict | None:
        """A virtual rig: its draws for the latest run (``VD``); None for a real rig."""
        return self._virtual_json("VD") if self.virtual else None

    def virtual_identity(self) -> dict | None:
        """A virtual rig: its seed, plants and variation (``VI``); None for a real rig."""
        return self._virtual_json("VI") if self.virtual else None

    def _virtual_json(self, cmd: str, max_chunks: int = 256) -> dict:
        """A JSON object read in chunks (``cmd 0``, ``cmd 1``, ... of 64 hex digits each, the last
        padded with NUL bytes): short replies, each retried like any other query."""
        import json

        text = b""
        for n in range(max_chunks):
            part = bytes.fromhex(self._send(cmd, n, expect=64))
            text += part.split(b"\0", 1)[0]
            if b"\0" in part:
                break
        else:
            raise RigError(f"{cmd}: no end of its JSON after {max_chunks} chunks")
        try:
            return json.loads(text)
        except ValueError:
            raise RigError(f"{cmd}: the rig's answer is not JSON ({text[:60]!r})") from None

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
        units = self.cfg.torque_to_units(torque)
        if abs(units) > MAX_COMMAND_UNITS:  # never send what the controller's integers cannot hold
            raise RigError(
                f"torque {torque!r} N·m is {units} command units; the controller holds {MAX_COMMAND_UNITS}"
            )
        self._set(self.cfg.torque_command, units)

    def read_angles(self) -> tuple[float, ...]:
        """Every encoder's angle, disk 1 first, rad (``disks`` readings)."""
        return tuple(self.cfg.counts_to_rad(hex_to_int(self._query(cmd, COUNT_DIGITS)))
                     for cmd in self.cfg.encoder_commands(self.disks))

    def home(self) -> None:
        self._set(self.cfg.home_command)

    def status(self) -> RigStatus:
        """The status word, read twice: the two readings must agree (a stale 4-digit answer
        to another query, such as ``FV``, cannot pass for it)."""
        for _ in range(self.cfg.retries + 1):
            first = self._query("ST", STATUS_DIGITS)
            if self._query("ST", STATUS_DIGITS) == first:
                return RigStatus.decode(hex_to_int(first))
            self.retried += 1
            if not self._resync():
                break
        raise RigError("ST: two readings of the status word in a row never agreed")

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            finally:
                self.ser = None

    def bytes_per_sample(self) -> int:
        """Set the torque and read every encoder, with replies, as framed now."""
        cfg = self.cfg
        n = len(frame_command(cfg.node, cfg.torque_command, -9999, cfg.checksum))
        if cfg.acknowledge:
            n += len(frame_reply(cfg.node, "Ok", cfg.checksum))
        for cmd in cfg.encoder_commands(self.disks):
            n += len(frame_command(cfg.node, cmd, None, cfg.checksum))
            n += len(frame_reply(cfg.node, "00000000", cfg.checksum))
        return n
