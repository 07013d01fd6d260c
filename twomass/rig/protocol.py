"""MVP 2001 ASCII framing (../shared/RIG.md), shared by the driver and the virtual rig.

* command frame: ``"<node> <CMD>[ <arg>]"`` then, with ``CK 1``, ``"#HL"``, then ``"\\r"``;
* query reply: ``"\\r\\n<node:04X> <hex>"`` (+ ``"#HL"``) ``"\\r\\n"``; set commands answer
  ``"\\r\\nOk"`` (+ ``"#HL"``) ``"\\r\\n"`` with ``OK 1`` and nothing otherwise;
* checksum: low byte of the sum of the ASCII codes before ``#``, sent as two
  characters, high nibble + 0x30 and low nibble + 0x30.
"""

from __future__ import annotations

__all__ = [
    "checksum",
    "frame_command",
    "frame_reply",
    "parse_command",
    "parse_reply",
    "ProtocolError",
    "hex_to_int",
]


class ProtocolError(ValueError):
    """A frame that does not parse or whose checksum is wrong."""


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


def parse_reply(raw: bytes, node: int, ck: bool = False) -> str:
    """Payload of a reply (hex digits, or ``"Ok"``); ProtocolError if anything is off."""
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError(f"non-ASCII reply {raw!r}") from None
    if not text.endswith("\r\n"):
        raise ProtocolError(f"short reply {raw!r} (no terminator)")
    body = _split_ck(text.strip("\r\n"), ck)
    if body == "Ok":
        return body
    parts = body.split()
    if len(parts) != 2:
        raise ProtocolError(f"malformed reply {text!r}")
    try:
        got = int(parts[0], 16)
        int(parts[1], 16)
    except ValueError:
        raise ProtocolError(f"non-hex reply {text!r}") from None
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
