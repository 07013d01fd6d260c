"""A virtual rig that speaks the MVP 2001 protocol on a pseudo-terminal.

The physics is the exact stick–slip plant (:class:`twomass.plant.stepper.Stepper`,
checked against :func:`twomass.plant.simulate.simulate`) with per-run friction
scatter (drawn anew at every ``HO``, seeded) and encoder quantisation.  Its
clock is one of two:

* ``lockstep`` (default): rig time advances by exactly one period at each
  sample the runner declares (``VS k``, idempotent: a resend after a lost
  reply steps nothing), so the same seed and profile give the same readings
  — byte for byte — on any machine under any load, faulty link or not;
* ``wall``: rig time is the wall clock (times ``time_factor``), replies are
  delayed by their byte time at the baud rate, and a watchdog zeroes the
  torque a few periods after the last set-point — a rehearsal of a real
  rig's timing.

``EN`` only works after ``AB``, and faults can be injected (:class:`Faults`):
dropped bytes, bad checksums, late, duplicated or cut-short replies, line
noise, a disconnect after N frames, a stuck encoder.
The driver under test opens ``port`` like any serial device.
"""

from __future__ import annotations

import collections
import math
import os
import pty
import select
import threading
import time
import tty
from dataclasses import dataclass

import numpy as np

from twomass.plant.experiments import Variation, draw_run, run_rng, true_plant
from twomass.plant.model import Parameters
from twomass.plant.simulate import Friction
from twomass.plant.stepper import Stepper
from twomass.rig.config import RigConfig
from twomass.rig.protocol import ProtocolError, frame_reply, int_to_hex32, parse_command

__all__ = ["Faults", "FAULT_KINDS", "VirtualRig", "CLOCKS", "DEFAULT_PERIOD"]

TICK = 1e-5  # physics advances in whole ticks of rig time, s (keeps the expm cache small)


#: What one injected fault does to a reply (see :class:`Faults`).
FAULT_KINDS = ("drop", "corrupt", "late", "duplicate", "garbage", "short")
_INT_FAULTS = ("disconnect_after", "stuck_encoder", "at_frame")
_STR_FAULTS = ("kind",)
_PROBABILITIES = ("drop_byte", "bad_checksum", "late_reply", "duplicate", "garbage", "short_reply")


@dataclass(frozen=True)
class Faults:
    """Faults to inject on the rig's replies (all off by default).

    Random faults strike each reply with their probability (drawn from the
    rig's own fault generator, seeded); a targeted fault (``kind`` at
    ``at_frame``) strikes exactly the reply to that command frame, which is
    how the property tests put every kind of fault at every position of a run.

    Parameters
    ----------
    drop_byte : float
        Probability that a reply loses one byte.
    bad_checksum : float
        Probability that a reply's checksum is wrong (with ``CK 1``).
    late_reply : float
        Probability that a reply comes ``late_by`` seconds (rig time) late.
    late_by : float
        Lateness of a late reply, s (0 .. 60).
    duplicate : float
        Probability that a reply is sent twice.
    garbage : float
        Probability that line noise (a few bytes that are no frame) comes before a reply.
    short_reply : float
        Probability that a reply loses its tail (the line drops mid-reply).
    disconnect_after : int or None
        Close the link after this many frames.
    stuck_encoder : int or None
        Encoder 2 stops counting after this many frames.
    at_frame : int or None
        The command frame (counted from 1) whose reply gets the targeted fault.
    kind : str or None
        The targeted fault, one of :data:`FAULT_KINDS` (``corrupt`` flips the
        checksum, so it strikes only with ``CK 1``).
    """

    drop_byte: float = 0.0
    bad_checksum: float = 0.0
    late_reply: float = 0.0
    late_by: float = 0.2
    duplicate: float = 0.0
    garbage: float = 0.0
    short_reply: float = 0.0
    disconnect_after: int | None = None
    stuck_encoder: int | None = None
    at_frame: int | None = None
    kind: str | None = None

    def __post_init__(self):
        for name in _PROBABILITIES:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= v <= 1.0):
                raise ValueError(f"fault {name} is a probability, 0 .. 1; got {v!r}")
        if not (isinstance(self.late_by, int | float) and 0.0 <= self.late_by <= 60.0):
            raise ValueError(f"fault late_by must be 0 .. 60 s, got {self.late_by!r}")
        for name in _INT_FAULTS:
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 10**9):
                raise ValueError(f"fault {name} must be a frame count, 0 .. 1e9, got {v!r}")
        if (self.kind is None) != (self.at_frame is None):
            raise ValueError("fault kind and at_frame go together (kind=late, at_frame=12)")
        if self.kind is not None and self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind must be one of {', '.join(FAULT_KINDS)}, got {self.kind!r}")

    @classmethod
    def parse(cls, items) -> Faults:
        """From ``["drop_byte=0.01", "disconnect_after=500", "kind=late", "at_frame=40"]``."""
        kw = {}
        fields = cls.__dataclass_fields__
        for item in items or ():
            name, _, value = item.partition("=")
            name = name.strip().replace("-", "_")
            if name not in fields or not value:
                raise ValueError(f"fault must be NAME=VALUE with NAME in {', '.join(fields)}, got {item!r}")
            if name in kw:
                raise ValueError(f"fault {name} given twice")
            try:
                kw[name] = (
                    value if name in _STR_FAULTS else int(value) if name in _INT_FAULTS else float(value)
                )
            except ValueError:
                raise ValueError(f"fault {name} must be a number, got {value!r}") from None
        return cls(**kw)

    def strikes(self, kind: str, frame: int, rng, probability: float) -> bool:
        """Whether fault ``kind`` strikes the reply to ``frame`` (targeted, or drawn)."""
        if self.kind is not None:
            return self.kind == kind and self.at_frame == frame
        return bool(probability) and rng.random() < probability


#: Clock modes of the virtual rig.
CLOCKS = ("lockstep", "wall")

#: Bytes of JSON per ``VD``/``VI`` reply (as 64 hex digits): a short reply, retried like any other.
CHUNK = 32


def json_chunk(data: dict, arg) -> str:
    """Chunk ``arg`` (0, 1, ...) of ``data``'s compact JSON, as :data:`CHUNK` bytes in hex.

    The text is padded with NUL bytes (never in JSON) to a whole number of chunks, at least one
    NUL: the chunk that holds a NUL is the last. A chunk beyond the end is all NULs.
    """
    import json

    text = json.dumps(data, separators=(",", ":"), sort_keys=True).encode()
    text += b"\0" * (CHUNK - len(text) % CHUNK)
    try:
        n = int(arg)
    except (TypeError, ValueError):
        n = 0
    part = text[n * CHUNK : (n + 1) * CHUNK] if n >= 0 else b""
    return (part + b"\0" * (CHUNK - len(part))).hex().upper()


#: Period a lockstep rig steps per sample until the runner declares its own, s.
DEFAULT_PERIOD = 5e-3


def _served_chain(params, variation: Variation):
    """The chain a virtual rig serves (None: the two-mass plant, a two-disk chain with friction on
    disk 1 alone included); a chain with what its physics does not model is refused."""
    from twomass.plant.chain import Chain

    if not isinstance(params, Chain):
        return None
    if params.n == 2 and not (params.fc[1] or params.fs[1] or params.b[1]):
        return None
    unmodelled = [name for name in ("warp", "jitter", "saturation", "k_offset", "J1_offset", "J2_offset",
                                    "k_spread", "J1_spread", "J2_spread") if getattr(variation, name)]
    if unmodelled:
        raise ValueError(f"a virtual chain of {params.n} disks does not model {unmodelled[0]} "
                         f"(= {getattr(variation, unmodelled[0])!r}); give a variation without it")
    return params


class VirtualRig:
    """Serve the MVP protocol on a pty until :meth:`stop`.

    Parameters
    ----------
    params : Parameters or Chain
        The plant; the variation's ``k/J1/J2`` offsets and spreads make the
        true one differ from it (:func:`twomass.plant.experiments.true_plant`).
        A :class:`~twomass.plant.chain.Chain` of more than two disks is served with one encoder
        per disk (queries ``config.encoder_commands(n)``: ``POS``, ``POS2``, ``POS3``, …), friction
        on any disk (:class:`~twomass.plant.chain_simulate.ChainStepper`) scattered per disk and run
        by the variation's ``fc_spread``/``fs_spread`` (:func:`~twomass.plant.chain_experiments.draw_chain_friction`);
        the warp, jitter, saturation and plant errors are not modelled for chains and are refused.
    config : RigConfig
        Link settings (baud, node) and conversions; ``time_factor`` speeds the
        wall clock (``clock="wall"`` only).
    variation : Variation, optional
        Run-to-run friction scatter (default :class:`~twomass.plant.experiments.Variation`).
    seed : int
        Seed of the friction draws.
    faults : Faults, optional
    watchdog : float, optional
        Wall clock: the torque drops to zero when no set-point came for this
        long, s of rig time (default three periods, as a drive's watchdog would).
    saturation : float, optional
        Amplifier limit, N·m.
    rest_on_home : bool
        ``HO`` also brings the structure to rest at the disk's index mark (angle 0) with the
        spring relaxed, as a homing routine would (Table I has no damping: left alone,
        inertia 2 would swing on for ever between runs). Every run then starts at the same
        disk angle, so the warp it meets is set by its drawn phase alone.
    clock : {"lockstep", "wall"}
        ``"lockstep"``: rig time advances by exactly one period at each sample
        the runner declares (``VS k``; the torque held since the last one acts
        for that period), and stands still otherwise, so the physics sees the profile as designed
        whatever the host's timing; replies go out at once.  ``"wall"``: rig
        time is the wall clock times ``time_factor``, replies take their byte
        time at the baud rate — a rehearsal of a real rig's timing.
    period : float, optional
        Lockstep only: the period stepped per sample, s.  None: 5 ms until
        the runner declares its own (``VC``); given: fixed, and a different
        declaration is answered with it (the runner then refuses the run).

    Notes
    -----
    Besides the MVP commands the virtual rig answers one query of its own,
    ``VC [period_us]`` ("virtual clock"): it adopts the declared period (in
    lockstep, unless fixed) and replies the period it steps per sample in
    microseconds, or 0 on the wall clock; and, in lockstep, ``VS k`` ("virtual
    sample"): step to sample ``k`` of the run and reply the sample it stands
    at.  Real controllers know neither; the driver sends ``VC`` only to
    pseudo-terminals or when asked for lockstep, and ``VS`` only to a rig
    that answered ``VC`` with a lockstep period.
    In lockstep there is no watchdog: with no set-point, no time passes.
    """

    def __init__(
        self,
        params: Parameters,
        config: RigConfig | None = None,
        variation: Variation | None = None,
        seed: int = 0,
        faults: Faults | None = None,
        watchdog: float | None = None,
        saturation: float | None = None,
        rest_on_home: bool = True,
        clock: str = "lockstep",
        period: float | None = None,
    ):
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        if period is not None and not (math.isfinite(period) and 1e-5 <= period <= 1.0):
            raise ValueError(f"period must be 1e-5 .. 1 s, got {period!r}")
        self.cfg = config or RigConfig()
        self.variation = variation or Variation()
        self.chain = _served_chain(params, self.variation)
        if self.chain is None and not isinstance(params, Parameters):
            params = params.to_parameters()  # two disks, friction on disk 1: the paper's plant
        self.params = params
        self.disks = self.chain.n if self.chain is not None else 2
        self.faults = faults or Faults()
        self.clock = clock
        self.fixed_period = period is not None
        self.period = DEFAULT_PERIOD if period is None else float(period)
        self.watchdog = 3 * self.period if watchdog is None else watchdog
        self.saturation = saturation
        self.rest_on_home = rest_on_home
        self.seed = int(seed)  # run i of a set draws from run_rng(seed, i): common random numbers
        self.declared_run = None  # the run index the runner declared (VR i) for the next HO
        self.undeclared = 0  # HOs that came without a VR: drawn from keys of their own
        self.fault_rng = np.random.default_rng([seed, 1])  # faults: a faulty link draws the same friction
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
        self.log = collections.deque(maxlen=10_000)  # the last commands, for debugging (bounded)
        # every run's draw (fc, fs in N·m, warp, phase in rad, k, J1, J2): what the driver never sees,
        # the truth a benchmark compares its estimates with
        self.drawn: list[dict] = []
        self.service_times: list[float] = []  # wall s from a frame's arrival to its reply being ready
        self.answers = collections.deque(maxlen=200_000)  # (encoder 1 or 2, counts) of every reading sent
        # physics state
        if self.chain is None:
            self.plant = true_plant(params, self.variation)  # the design model with its offsets
            self.stepper = Stepper(self.plant)
        else:
            from twomass.plant.chain_simulate import ChainStepper

            self.plant = self.chain
            self.stepper = ChainStepper(self.chain)
            self.run_friction = (self.chain.fc, self.chain.fs)
        self.t0 = time.monotonic()
        self.t_phys = 0.0
        self.x = np.zeros(2 * self.disks)
        self.u = 0.0
        self.last_setpoint = 0.0
        self.sample = 0  # lockstep: the sample of the run the physics stands at (VS)
        self.homed = False  # an HO came and no EN since: another HO is a resend
        self.home_offset = np.zeros(self.disks)
        self.friction = Friction.of(params) if self.chain is None else None
        self.stuck_value = None
        self.connected = True

    @property
    def lockstep(self) -> bool:
        return self.clock == "lockstep"

    # -- clock and physics ------------------------------------------------------
    def now(self) -> float:
        """Rig time, s."""
        if self.lockstep:
            return self.t_phys
        return (time.monotonic() - self.t0) * self.cfg.time_factor

    def _advance(self) -> None:
        """Wall clock: bring the physics up to now (the watchdog acting on the way)."""
        if self.lockstep:
            return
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
        self._step(steps * TICK)

    def _step(self, dt: float) -> None:
        """Advance the physics by ``dt`` s under the held torque (exact stick–slip step)."""
        u = self.u
        if self.saturation is not None:
            u = max(-self.saturation, min(self.saturation, u))
        if self.chain is None:
            self.x = self.stepper.advance(self.x, u, dt, self.friction)
        else:
            self.x = self.stepper.advance(self.x, u, dt, *self.run_friction)
        self.t_phys += dt

    def counts(self) -> tuple[int, ...]:
        """Every encoder's count, disk 1 first."""
        th = self.x[: self.disks] - self.home_offset
        q = self.cfg.rad_per_count
        return tuple(int(round(v / q)) for v in th)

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
            action = self._commands().get(cmd)
            return action(arg) if action is not None else None

    def _commands(self) -> dict:
        c = self.cfg
        table = {
            "ST": self._status,
            "FV": lambda arg: self._value("0001"),
            "AB": self._abort,
            "EN": self._enable,
            "DI": self._disable,
            "RN": self._reset,
            "OK": self._ok_mode,
            "CK": self._ck_mode,
            "SD": lambda arg: self._ok(),
            "VC": self._virtual_clock,
            "VS": self._virtual_sample,
            "VR": self._virtual_run,
            "VD": self._virtual_draw,
            "VI": self._virtual_identity,
            "POS": self._encoder1,
            c.encoder1_command: self._encoder1,
            c.encoder2_command: self._encoder2,
            **{cmd: self._encoder(i) for i, cmd in enumerate(c.encoder_commands(self.disks)[2:], start=3)},
            c.torque_command: self._torque,
            c.home_command: self._home,
        }
        return table

    def _encoder1(self, arg) -> bytes:
        c1 = self.counts()[0]
        self.answers.append((1, c1))
        return self._value(int_to_hex32(c1))

    def _encoder2(self, arg) -> bytes:
        c2 = self.counts()[1]
        if self.faults.stuck_encoder is not None and self.frames >= self.faults.stuck_encoder:
            if self.stuck_value is None:
                self.stuck_value = c2
            c2 = self.stuck_value
        self.answers.append((2, c2))
        return self._value(int_to_hex32(c2))

    def _encoder(self, disk: int):
        """The query handler of encoder ``disk`` (3, 4, …: a chain's)."""

        def reply(arg) -> bytes:
            count = self.counts()[disk - 1]
            self.answers.append((disk, count))
            return self._value(int_to_hex32(count))

        return reply

    def _status(self, arg) -> bytes:
        word = 0
        if abs(self.x[self.disks]) > 0:  # ω1
            word |= 1 << 0
        if not self.enabled:
            word |= 1 << 8
        if self.watchdog_trips:
            word |= 1 << 11
        return self._value(f"{word:04X}")

    def _torque(self, arg) -> bytes | None:
        """Hold a new set-point.  Idempotent: the same set-point again changes nothing (in
        lockstep only ``VS`` moves time on, so a resent set-point cannot step the physics)."""
        if self.enabled and arg is not None:
            try:
                self.u = self.cfg.units_to_torque(int(arg))
            except ValueError:
                return None
            self.last_setpoint = self.now()
        return self._ok()

    def _virtual_sample(self, arg) -> bytes:
        """``VS k``: bring the physics to sample ``k`` of this run; reply the sample it stands at.

        Lockstep only (the wall clock replies 0).  ``k`` one past the present
        sample steps one period under the held set-point; ``k`` equal to it
        (a resend after a lost reply) steps nothing; anything else is not
        obeyed, and the reply, which names the sample, tells the driver so.
        """
        if not self.lockstep:
            return self._value(int_to_hex32(0))
        try:
            k = int(arg)
        except (TypeError, ValueError):
            k = -1
        if k == self.sample + 1:
            self._step(self.period)
            self.sample = k
        return self._value(int_to_hex32(self.sample))

    def _abort(self, arg) -> bytes | None:
        self.aborted = True
        self.u = 0.0
        return self._ok()

    def _enable(self, arg) -> bytes | None:
        if self.aborted:
            self.enabled = True
            self.homed = False  # a run starts: the next HO is a new one
            self.enable_count += 1
            self.last_setpoint = self.now()
            self.watchdog_trips = 0
        return self._ok()

    def _disable(self, arg) -> bytes | None:
        self.enabled = False
        self.aborted = False
        self.u = 0.0
        return self._ok()

    def _home(self, arg) -> bytes | None:
        """Zero the counters (at rest, with ``rest_on_home``); a new run's friction and plant.

        Idempotent: an ``HO`` again before the motor was enabled (a resend
        after a lost ``Ok``) homes again but draws no new run.
        """
        if self.rest_on_home:  # the homing routine brings the disk to its index mark, at rest, the
            # spring relaxed: every run starts at the same disk angle, so the warp a run meets is its
            # drawn phase's alone (run i of two designs meets the same friction along its path)
            self.x = np.zeros(2 * self.disks)
        self.home_offset = self.x[: self.disks].copy()
        self.sample = 0
        if self.homed:
            return self._ok()
        self.homed = True
        self._draw_run()
        return self._ok()

    def _draw_run(self) -> None:
        """This run's friction and plant: from ``run_rng(seed, i)`` for the declared run ``i``
        (``VR i``), the same draws :func:`~twomass.plant.experiments.virtual_experiments` makes
        for its run ``i``; a run nobody declared draws from keys ``[seed, n, 1]`` of its own."""
        if self.declared_run is not None:
            key = [self.seed, self.declared_run]
            rng = run_rng(self.seed, self.declared_run)
        else:
            key = [self.seed, self.undeclared, 1]
            rng = np.random.default_rng(key)
            self.undeclared += 1
        self.declared_run = None
        if self.chain is not None:
            from twomass.plant.chain_experiments import ChainVariation, draw_chain_friction

            v = ChainVariation(self.variation.fc_spread, self.variation.fs_spread, self.variation.counts_per_rev)
            fc, fs, drawn = draw_chain_friction(self.chain, v, rng)
            self.run_friction = (fc, fs)
            self.drawn.append({"seed": key, "friction": drawn})
            return
        self.friction, plant, drawn = draw_run(self.params, self.variation, rng)
        if plant != self.plant:
            self.plant = plant  # this run's plant
            self.stepper = Stepper(plant)
        self.drawn.append({"seed": key, "friction": drawn})

    def _reset(self, arg) -> None:
        self.enabled = self.aborted = self.ck = self.ack = False
        self.u = 0.0
        return None

    def _ok_mode(self, arg) -> bytes | None:  # answered in the new mode: "OK 1" itself says Ok
        self.ack = arg == "1"
        return self._ok()

    def _ck_mode(self, arg) -> bytes | None:  # answered in the framing in force when it arrived
        reply = self._ok()
        self.ck = arg == "1"
        return reply

    def _virtual_clock(self, arg) -> bytes:
        """``VC [period_us]``: adopt a declared period (lockstep, unless fixed); reply the period in µs."""
        if not self.lockstep:
            return self._value(int_to_hex32(0))
        if arg is not None and not self.fixed_period:
            try:
                us = int(arg)
            except ValueError:
                return self._value(int_to_hex32(0))
            if 10 <= us <= 1_000_000:
                self.period = us * 1e-6
        self.sample = 0
        return self._value(int_to_hex32(int(round(self.period * 1e6))))

    def _virtual_run(self, arg) -> bytes:
        """``VR i``: the next ``HO`` starts run ``i`` of its set (its draws are run ``i``'s); reply ``i``."""
        try:
            index = int(arg)
        except (TypeError, ValueError):
            return self._value(int_to_hex32(-1))
        if not 0 <= index < 2**31:
            return self._value(int_to_hex32(-1))
        self.declared_run = index
        return self._value(int_to_hex32(index))

    def _virtual_draw(self, arg) -> bytes:
        """``VD n``: chunk ``n`` of the latest run's draws (:attr:`drawn`) as JSON (:func:`json_chunk`)."""
        return self._value(json_chunk(self.drawn[-1] if self.drawn else {}, arg))

    def _virtual_identity(self, arg) -> bytes:
        """``VI n``: chunk ``n`` of what this rig serves (:meth:`identity`) as JSON (:func:`json_chunk`)."""
        return self._value(json_chunk(self.identity(), arg))

    def identity(self) -> dict:
        """The virtual rig's seed, the plant it was given, its true plant and its variation."""
        from dataclasses import asdict

        if self.chain is not None:
            from twomass.plant.chain_experiments import chain_params

            plant = chain_params(self.chain)
            return {"seed": self.seed, "model_plant": plant, "true_plant": plant, "n_disks": self.disks,
                    "variation": asdict(self.variation), "clock": self.clock}
        return {
            "seed": self.seed,
            "model_plant": self.params.as_dict(),
            "true_plant": true_plant(self.params, self.variation).as_dict(),
            "variation": asdict(self.variation),
            "clock": self.clock,
        }

    def _value(self, payload: str) -> bytes:
        return frame_reply(self.cfg.node, payload, self.ck)

    def _ok(self) -> bytes | None:
        return frame_reply(self.cfg.node, "Ok", self.ck) if self.ack else None

    def _damage(self, reply: bytes) -> tuple[bytes, float]:
        """Apply injected faults to the reply to frame ``self.frames``; the bytes and a delay (rig s)."""
        f, rng, frame = self.faults, self.fault_rng, self.frames
        delay = 0.0
        if f.strikes("drop", frame, rng, f.drop_byte) and len(reply) > 2:
            i = int(rng.integers(0, len(reply)))
            reply = reply[:i] + reply[i + 1 :]
        if self.ck and f.strikes("corrupt", frame, rng, f.bad_checksum):
            reply = reply[:-3] + bytes([reply[-3] ^ 0x01]) + reply[-2:]
        if f.strikes("short", frame, rng, f.short_reply):
            reply = reply[: int(rng.integers(1, len(reply)))]
        if f.strikes("garbage", frame, rng, f.garbage):
            reply = bytes(rng.choice(list(b"\x00\xff#GZ~\n"), size=3).tolist()) + reply
        if f.strikes("duplicate", frame, rng, f.duplicate):
            reply = reply + reply
        if f.strikes("late", frame, rng, f.late_reply):
            delay = f.late_by
        return reply, delay

    # -- serving ------------------------------------------------------------------
    def serve_forever(self) -> None:
        buf = b""
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.01)
            if not r:  # idle: the physics (and the watchdog) move on; a command advances them itself
                with self._lock:
                    self._advance()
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
                served = self.serve_frame(raw + b"\r")
                if served is None:
                    return
                reply, delay = served
                if reply:
                    if delay > 0:
                        time.sleep(delay)
                    try:
                        os.write(self.master, reply)
                    except OSError:
                        return

    def serve_frame(self, raw: bytes) -> tuple[bytes, float] | None:
        """One command frame (its bytes up to ``\\r``) as the line serves it: ``(reply, delay)``, the
        reply's bytes (empty: none) after the faults, and the seconds it is held back (a late fault;
        on the wall clock also its bytes' time on the line); None when this frame unplugs the link
        (:attr:`Faults.disconnect_after`). The pseudo-terminal and the in-memory line
        (:class:`twomass.rig.loopback.Loopback`) both serve through it."""
        self.frames += 1
        if self.faults.disconnect_after is not None and self.frames > self.faults.disconnect_after:
            self._disconnect()
            return None
        t_in = time.perf_counter()
        reply = self.handle(raw)
        self.service_times.append(time.perf_counter() - t_in)
        if len(self.service_times) > 100_000:
            del self.service_times[:50_000]
        if not reply:
            return b"", 0.0
        reply, late = self._damage(reply)
        delay = late if self.lockstep else late / self.cfg.time_factor
        if not self.lockstep:  # the reply's bytes take their time on the line
            delay += len(reply) * 10 / (self.cfg.baud * self.cfg.time_factor)
        return reply, delay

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
