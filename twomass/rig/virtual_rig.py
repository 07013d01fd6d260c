"""A virtual rig that speaks the MVP 2001 protocol on a pseudo-terminal.

The physics is the exact stick–slip simulation (:mod:`twomass.simulate`) with
per-run friction scatter (drawn anew at every ``HO``, seeded) and encoder
quantisation, advanced in real time — or ``time_factor`` times faster.  Link
behaviour: replies are delayed by their byte time at the configured baud
rate (scaled by the same factor), ``EN`` only works after ``AB``, a watchdog
zeroes the torque when set-points stop, and faults can be injected: dropped
bytes, bad checksums, late replies, a disconnect after N frames, a stuck
encoder.  The driver under test opens ``port`` like any serial device.
"""

from __future__ import annotations

import math
import os
import pty
import select
import threading
import time
import tty
from dataclasses import dataclass

import numpy as np

from ..model import Parameters
from ..simulate import Friction, _flows, simulate
from ..virtual import Variation, draw_friction
from .config import RigConfig
from .protocol import ProtocolError, frame_reply, int_to_hex32, parse_command

__all__ = ["Faults", "VirtualRig"]

TICK = 1e-5  # physics advances in whole ticks of rig time, s (keeps the expm cache small)


@dataclass(frozen=True)
class Faults:
    """Faults to inject (all off by default).

    Parameters
    ----------
    drop_byte : float
        Probability that a reply loses one byte.
    bad_checksum : float
        Probability that a reply's checksum is wrong (with ``CK 1``).
    late_reply : float
        Probability that a reply comes ``late_by`` seconds (rig time) late.
    late_by : float
        Lateness of a late reply, s.
    disconnect_after : int or None
        Close the link after this many frames.
    stuck_encoder : int or None
        Encoder 2 stops counting after this many frames.
    """

    drop_byte: float = 0.0
    bad_checksum: float = 0.0
    late_reply: float = 0.0
    late_by: float = 0.2
    disconnect_after: int | None = None
    stuck_encoder: int | None = None

    @classmethod
    def parse(cls, items) -> Faults:
        """From ``["drop_byte=0.01", "disconnect_after=500", ...]``."""
        kw = {}
        fields = cls.__dataclass_fields__
        for item in items or ():
            name, _, value = item.partition("=")
            name = name.strip().replace("-", "_")
            if name not in fields or not value:
                raise ValueError(f"fault must be NAME=VALUE with NAME in {', '.join(fields)}, got {item!r}")
            kw[name] = int(value) if name in ("disconnect_after", "stuck_encoder") else float(value)
        return cls(**kw)


class VirtualRig:
    """Serve the MVP protocol on a pty until :meth:`stop`.

    Parameters
    ----------
    params : Parameters
        True plant.
    config : RigConfig
        Link settings (baud, node) and conversions; ``time_factor`` speeds the clock.
    variation : Variation, optional
        Run-to-run friction scatter (default :class:`~twomass.virtual.Variation`).
    seed : int
        Seed of the friction draws.
    faults : Faults, optional
    watchdog : float
        Torque drops to zero when no set-point came for this long, s (rig time).
    saturation : float, optional
        Amplifier limit, N·m.
    rest_on_home : bool
        ``HO`` also brings the structure to rest with the spring relaxed, as an
        operator or a homing routine would (Table I has no damping: left alone,
        inertia 2 would swing on for ever between runs).
    """

    def __init__(
        self,
        params: Parameters,
        config: RigConfig | None = None,
        variation: Variation | None = None,
        seed: int = 0,
        faults: Faults | None = None,
        watchdog: float = 0.05,
        saturation: float | None = None,
        rest_on_home: bool = True,
    ):
        self.params = params
        self.cfg = config or RigConfig()
        self.variation = variation or Variation()
        self.faults = faults or Faults()
        self.watchdog = watchdog
        self.saturation = saturation
        self.rest_on_home = rest_on_home
        self.rng = np.random.default_rng(seed)
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        # protocol state
        self.ck = False
        self.ack = False
        self.aborted = False
        self.enabled = False
        self.frames = 0
        self.enable_count = 0
        self.watchdog_trips = 0
        self.log: list[str] = []
        # physics state
        self.t0 = time.monotonic()
        self.t_phys = 0.0
        self.x = np.zeros(4)
        self.u = 0.0
        self.last_setpoint = 0.0
        self.home_offset = np.zeros(2)
        self.friction = Friction.of(params)
        self.stuck_value = None
        self.connected = True

    # -- clock and physics ------------------------------------------------------
    def now(self) -> float:
        """Rig time, s."""
        return (time.monotonic() - self.t0) * self.cfg.time_factor

    def _advance(self) -> None:
        now = self.now()
        if self.enabled and now - self.last_setpoint > self.watchdog and self.u != 0.0:
            self._advance_to(self.last_setpoint + self.watchdog)
            self.u = 0.0
            self.watchdog_trips += 1
        self._advance_to(now)

    def _advance_to(self, t: float) -> None:
        steps = math.floor((t - self.t_phys) / TICK)
        if steps <= 0:
            return
        dt = steps * TICK
        u = self.u
        if self.saturation is not None:
            u = max(-self.saturation, min(self.saturation, u))
        x = self._quick(u, dt)
        if x is None:  # something may happen inside dt: the full event-resolving simulation
            x = simulate(self.params, [u], dt, x0=self.x, friction=self.friction).x[-1]
        self.x = np.array(x, dtype=float)
        self.t_phys += dt

    def _quick(self, u: float, dt: float):
        """One exact step when clearly nothing happens inside it (else None)."""
        p, x = self.params, self.x
        fc, fs = self.friction.at(x[0])
        flows = _flows(p)
        if x[2] == 0.0:
            E = flows.stuck(dt)
            y = E @ x
            for z in (x, y, 0.5 * (x + y)):
                if abs(u - p.k * (z[0] - z[1]) + p.c * z[3]) >= 0.98 * fs:
                    return None
            return y
        s = 1.0 if x[2] > 0 else -1.0
        Phi, gam = flows.slide(dt)
        w = u - s * fc
        y = Phi @ x + gam * w
        a0 = (w - p.k * (x[0] - x[1]) - p.c * (x[2] - x[3]) - p.b1 * x[2]) / p.J1
        a1 = (w - p.k * (y[0] - y[1]) - p.c * (y[2] - y[3]) - p.b1 * y[2]) / p.J1
        # far from zero velocity over the whole step (a generous bound on the dip)
        margin = min(s * x[2], s * y[2]) - dt * max(abs(a0), abs(a1))
        return y if margin > 0 else None

    def counts(self) -> tuple[int, int]:
        th = self.x[:2] - self.home_offset
        q = self.cfg.rad_per_count
        return int(round(th[0] / q)), int(round(th[1] / q))

    # -- protocol ---------------------------------------------------------------
    def handle(self, raw: bytes) -> bytes | None:
        """Reply to one command frame (None: no reply)."""
        try:
            node, cmd, arg = parse_command(raw, self.ck)
        except ProtocolError:
            return None  # a real controller ignores what it cannot parse
        if node != self.cfg.node:
            return None
        self.log.append(cmd)
        with self._lock:
            self._advance()
            if cmd in ("POS", self.cfg.encoder1_command):
                return self._value(int_to_hex32(self.counts()[0]))
            if cmd == self.cfg.encoder2_command:
                c2 = self.counts()[1]
                if self.faults.stuck_encoder is not None and self.frames >= self.faults.stuck_encoder:
                    if self.stuck_value is None:
                        self.stuck_value = c2
                    c2 = self.stuck_value
                return self._value(int_to_hex32(c2))
            if cmd == "ST":
                word = 0
                if abs(self.x[2]) > 0:
                    word |= 1 << 0
                if not self.enabled:
                    word |= 1 << 8
                if self.watchdog_trips:
                    word |= 1 << 11
                return self._value(f"{word:04X}")
            if cmd == "FV":
                return self._value("0001")
            if cmd == self.cfg.torque_command:
                if self.enabled and arg is not None:
                    try:
                        self.u = self.cfg.units_to_torque(int(arg))
                    except ValueError:
                        return None
                    self.last_setpoint = self.now()
                return self._ok()
            if cmd == "AB":
                self.aborted = True
                self.u = 0.0
                return self._ok()
            if cmd == "EN":
                if self.aborted:
                    self.enabled = True
                    self.enable_count += 1
                    self.last_setpoint = self.now()
                    self.watchdog_trips = 0
                return self._ok()
            if cmd == "DI":
                self.enabled = False
                self.aborted = False
                self.u = 0.0
                return self._ok()
            if cmd == self.cfg.home_command:
                if self.rest_on_home:  # the homing routine leaves the structure at rest
                    self.x = np.array([self.x[0], self.x[0], 0.0, 0.0])
                self.home_offset = self.x[:2].copy()
                self.friction = draw_friction(self.params, self.variation, self.rng)
                return self._ok()
            if cmd == "RN":
                self.enabled = self.aborted = self.ck = self.ack = False
                self.u = 0.0
                return None
            if cmd == "OK":  # answered in the new mode: "OK 1" itself says Ok
                self.ack = arg == "1"
                return self._ok()
            if cmd == "CK":  # answered in the framing in force when it arrived
                reply = self._ok()
                self.ck = arg == "1"
                return reply
            if cmd == "SD":
                return self._ok()
        return None

    def _value(self, payload: str) -> bytes:
        return frame_reply(self.cfg.node, payload, self.ck)

    def _ok(self) -> bytes | None:
        return frame_reply(self.cfg.node, "Ok", self.ck) if self.ack else None

    def _damage(self, reply: bytes) -> tuple[bytes, float]:
        """Apply injected faults; returns the bytes and an extra delay (rig s)."""
        f = self.faults
        delay = 0.0
        if f.drop_byte and self.rng.random() < f.drop_byte and len(reply) > 2:
            i = int(self.rng.integers(0, len(reply)))
            reply = reply[:i] + reply[i + 1 :]
        if f.bad_checksum and self.ck and self.rng.random() < f.bad_checksum:
            reply = reply[:-3] + bytes([reply[-3] ^ 0x01]) + reply[-2:]
        if f.late_reply and self.rng.random() < f.late_reply:
            delay = f.late_by
        return reply, delay

    # -- serving ------------------------------------------------------------------
    def serve_forever(self) -> None:
        buf = b""
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.01)
            with self._lock:
                self._advance()
            if not r:
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:
                break
            buf += data
            while b"\r" in buf:
                raw, buf = buf.split(b"\r", 1)
                if not raw.strip():
                    continue  # a resync
                self.frames += 1
                if self.faults.disconnect_after is not None and self.frames > self.faults.disconnect_after:
                    self._disconnect()
                    return
                reply = self.handle(raw + b"\r")
                if reply:
                    reply, late = self._damage(reply)
                    byte_time = len(reply) * 10 / (self.cfg.baud * self.cfg.time_factor)
                    time.sleep(byte_time + late / self.cfg.time_factor)
                    try:
                        os.write(self.master, reply)
                    except OSError:
                        return

    def _disconnect(self) -> None:
        """Emulate an unplugged adapter: the link goes, the watchdog stops the motor."""
        with self._lock:
            self.connected = False
            self.u = 0.0
            self.enabled = False
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master = self.slave = -1

    def start(self) -> VirtualRig:
        self._thread = threading.Thread(target=self.serve_forever, name="virtual-rig", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        if self.connected:
            self._disconnect()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False
