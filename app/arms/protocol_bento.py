"""The brachIOplexus UDP packets, as the BLINC lab's Python tools exchange them.

State, brachIOplexus -> client (to the client's port, 30007 by default)::

    0xFF 0xFF LEN  { id  position:u16  velocity:u16  load:u16  temperature:u8  state:u8 } x n  checksum
                   LEN = 9 n

Command, client -> brachIOplexus (to its port, 30006 by default), one entry per
joint in id order::

    0xFF 0xFF LEN  { goal_position:u16  velocity:u16 } x n  checksum
                   LEN = 4 n

All u16 little-endian. ``checksum = (~sum(packet[2:-1])) & 0xFF``: the bitwise
complement of the low byte of the sum of every byte after the two header bytes.

Decoding raises :class:`PacketError` with a ``kind`` the receivers count:
``short``, ``header``, ``length``, ``checksum``, ``id``.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterable, Sequence
from typing import Literal, NamedTuple

__all__ = [
    "PacketError", "PacketErrorKind", "ServoState", "checksum",
    "encode_state", "decode_state", "encode_command", "decode_command",
    "STATE_BYTES_PER_SERVO", "COMMAND_BYTES_PER_JOINT",
]

HEADER = b"\xff\xff"
STATE_BYTES_PER_SERVO = 9
COMMAND_BYTES_PER_JOINT = 4
_STATE = struct.Struct("<BHHHBB")
_COMMAND = struct.Struct("<HH")

PacketErrorKind = Literal["short", "header", "length", "checksum", "id"]


class PacketError(ValueError):
    """A packet that must be dropped; ``kind`` says why."""

    def __init__(self, kind: PacketErrorKind, message: str) -> None:
        super().__init__(message)
        self.kind: PacketErrorKind = kind


class ServoState(NamedTuple):
    """One servo's entry in a state packet (raw register values)."""

    servo_id: int
    position: int
    velocity: int
    load: int
    temperature: int
    state: int


def checksum(packet: bytes | bytearray) -> int:
    """Checksum of a packet whose last byte is (the place of) the checksum."""
    return (~sum(packet[2:-1])) & 0xFF


def _frame(body: bytes) -> bytes:
    if len(body) > 255:
        raise ValueError(f"payload of {len(body)} bytes does not fit the 1-byte length field")
    packet = bytearray(HEADER)
    packet.append(len(body))
    packet += body
    packet.append(0)
    packet[-1] = checksum(packet)
    return bytes(packet)


def _unframe(packet: bytes, per_item: int) -> memoryview:
    """The payload of a well-formed packet; PacketError otherwise."""
    if len(packet) < 4:
        raise PacketError("short", f"{len(packet)} bytes is shorter than any packet")
    if packet[0] != 0xFF or packet[1] != 0xFF:
        raise PacketError("header", f"bad header {packet[:2].hex()}")
    n = packet[2]
    if len(packet) < n + 4:
        raise PacketError("short", f"LEN {n} but only {len(packet) - 4} payload bytes")
    if len(packet) > n + 4 or n == 0 or n % per_item:
        raise PacketError("length", f"LEN {n} for {len(packet)} bytes (want a positive multiple of {per_item})")
    if packet[-1] != checksum(packet):
        raise PacketError("checksum", f"checksum {packet[-1]:#04x}, expected {checksum(packet):#04x}")
    return memoryview(packet)[3:-1]


def encode_state(servos: Iterable[ServoState]) -> bytes:
    body = b"".join(_STATE.pack(*s) for s in servos)
    return _frame(body)


def decode_state(packet: bytes, known_ids: Collection[int] | None = None) -> list[ServoState]:
    """The servo entries of a state packet; PacketError if it must be dropped.

    ``known_ids``: an entry for any other id (or the same id twice) drops the
    packet (kind ``id``): a packet that does not describe this arm is not trusted.
    """
    body = _unframe(packet, STATE_BYTES_PER_SERVO)
    out = [ServoState(*s) for s in _STATE.iter_unpack(body)]
    ids = [s.servo_id for s in out]
    if len(set(ids)) != len(ids):
        raise PacketError("id", f"servo ids repeated in {ids}")
    if known_ids is not None:
        unknown = sorted(set(ids) - set(known_ids))
        if unknown:
            raise PacketError("id", f"unknown servo id(s) {unknown}")
    return out


def encode_command(goal_ticks: Sequence[int], speeds: Sequence[int]) -> bytes:
    """A command packet (entries in id order); ValueError for values outside u16."""
    if len(goal_ticks) != len(speeds):
        raise ValueError("one goal and one speed per joint")
    try:
        body = b"".join(_COMMAND.pack(int(g), int(v)) for g, v in zip(goal_ticks, speeds, strict=True))
    except struct.error as e:
        raise ValueError(f"command value out of range: {e}") from None
    return _frame(body)


def decode_command(packet: bytes, n_joints: int | None = None) -> list[tuple[int, int]]:
    """(goal, velocity) per joint of a command packet; PacketError if it must be dropped."""
    body = _unframe(packet, COMMAND_BYTES_PER_JOINT)
    out = [(g, v) for g, v in _COMMAND.iter_unpack(body)]
    if n_joints is not None and len(out) != n_joints:
        raise PacketError("length", f"{len(out)} joints in the command, expected {n_joints}")
    return out
