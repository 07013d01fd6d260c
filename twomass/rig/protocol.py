"""MVP 2001 ASCII framing (../shared/RIG.md), shared by the driver and the virtual rig.

* command frame: ``"<node> <CMD>[ <arg>]"`` then, with ``CK 1``, ``"#HL"``, then ``"\\r"``;
* query reply: ``"\\r\\n<node:04X> <hex>"`` (+ ``"#HL"``) ``"\\r\\n"``; set commands answer
  ``"\\r\\nOk"`` (+ ``"#HL"``) ``"\\r\\n"`` with ``OK 1`` and nothing otherwise;
* checksum: low byte of the sum of the ASCII codes before ``#``, sent as two
  characters, high nibble + 0x30 and low nibble + 0x30.
"""

from __future__ import annotations

from twomass.core.errors import ProtocolError

__all__ = [
    "checksum",
    "frame_command",
    "frame_reply",
    "parse_command",
    "parse_reply",
    "ProtocolError",
    "hex_to_int",
]


def checksum(text: str) -> str:
    s = sum(text.encode("ascii")) & 0xFF
    return chr((s >> 4) + 0x30) + chr((s & 0x0F) + 0x30)


def frame_command(node: int, cmd: str, arg=None, ck: bool = False) -> bytes:
    text = f"{node} {cmd}" + ("" if arg is None else f" {arg}")
    if ck:
        text += "#" + checksum(text)
    return (text + "\r").encode("ascii")


def _split_ck(text: str, ck: bool) -> str:
    if not ck:
        return text
    if len(text) < 3 or text[-3] != "#":
        raise ProtocolError(f"missing checksum in {text!r}")
    body, got = text[:-3], text[-2:]
    if checksum(body) != got:
        raise ProtocolError(f"bad checksum in {text!r}: expected {checksum(body)}")
    return body


def parse_command(raw: bytes, ck: bool = False) -> tuple[int, str, str | None]:
    """``b"1 POS\\r"`` -> ``(1, "POS", None)``."""
    text = raw.decode("ascii", errors="replace").strip("\r\n ")
    body = _split_ck(text, ck)
    parts = body.split()
    if len(parts) < 2 or not parts[0].isdigit():
        raise ProtocolError(f"malformed command {text!r}")
    return int(parts[0]), parts[1].upper(), (parts[2] if len(parts) > 2 else None)


def frame_reply(node: int, payload: str, ck: bool = False) -> bytes:
    """A query reply: ``payload`` is the hex value, or ``"Ok"`` for an acknowledgement."""
    text = payload if payload == "Ok" else f"{node:04X} {payload}"
    if ck:
        text += "#" + checksum(text)
    return ("\r\n" + text + "\r\n").encode("ascii")


def parse_reply(raw: bytes, node: int, ck: bool = False, expect=None) -> str:
    """Payload of a reply (hex digits, or ``"Ok"``); ProtocolError if anything is off.

    Parameters
    ----------
    raw : bytes
        One reply, ``"\\r\\n<node:04X> <hex>\\r\\n"`` or ``"\\r\\nOk\\r\\n"`` (``#HL`` before the
        terminator with ``CK 1``).
    node : int
        The node that must have answered.
    ck : bool
        Checksums on.
    expect : {None, "Ok", int}
        ``"Ok"``: an acknowledgement and nothing else; an int: a value of exactly
        that many hex digits (``POS``: 8, ``ST``: 4), never an ``Ok``; None: either.
        Exact lengths are what keep a reply that lost a byte, or the late answer
        to another query, from being taken as a good value.
    """
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError(f"non-ASCII reply {raw!r}") from None
    if not (text.startswith("\r\n") and text.endswith("\r\n")) or text.count("\r\n") != 2:
        raise ProtocolError(f"short or run-together reply {raw!r} (framing)")
    body = _split_ck(text[2:-2], ck)
    if body == "Ok":
        if expect not in (None, "Ok"):
            raise ProtocolError(f"got Ok where a value of {expect} hex digits was expected")
        return body
    if expect == "Ok":
        raise ProtocolError(f"expected Ok, got {text!r}")
    parts = body.split(" ")
    if len(parts) != 2 or len(parts[0]) != 4 or not parts[1]:
        raise ProtocolError(f"malformed reply {text!r}")
    if not all(c in "0123456789ABCDEF" for c in parts[0] + parts[1]):
        raise ProtocolError(f"non-hex reply {text!r}")
    if isinstance(expect, int) and len(parts[1]) != expect:
        raise ProtocolError(f"reply {text!r} has {len(parts[1])} hex digits, expected {expect}")
    got = int(parts[0], 16)
    if got != node:
        raise ProtocolError(f"reply from node {got}, expected {node}")
    return parts[1]


def hex_to_int(payload: str) -> int:
    """Hex to integer: 8 digits are 32-bit two's complement, 4 digits unsigned (status)."""
    v = int(payload, 16)
    if len(payload) == 8 and v >= 1 << 31:
        v -= 1 << 32
    return v


def int_to_hex32(v: int) -> str:
    return f"{v & 0xFFFFFFFF:08X}"
