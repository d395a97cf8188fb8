"""The beacon each robot broadcasts over OWC (paper, Sec. III-C): who, where, looking where, and
what it sees (self topology S_j).

Payload, 15 bytes, multi-byte fields little-endian:

    offset size type   field
    0      1    u8     version = BEACON_VERSION (1)
    1      1    u8     sender id (robot index, 0..255)
    2      2    u16    sequence number (wraps at 65536)
    4      2    i16    position x in mm   (range +-32.767 m; the paper's field is 0.9 m x 0.6 m)
    6      2    i16    position y in mm
    8      2    i16    view direction in units of pi/32768 rad, angle wrapped to [-pi, pi)
    10     1    u8     M, number of entities in the topology, 0..32
    11     4    u32    S_j as a bit field: bit m (LSB = entity 0) = entity m is in view;
                       bits >= M must be 0

Positions are rounded to the nearest mm and out-of-range values raise ValueError rather than
clip, so a wrong unit (e.g. mm passed as m) fails loudly at the sender.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

BEACON_VERSION = 1
MAX_ENTITIES = 32
_FMT = struct.Struct("<BBHhhhBI")
BEACON_LEN = _FMT.size  # 15
ANGLE_UNIT = math.pi / 32768.0  # rad per LSB of the view direction


@dataclass(frozen=True)
class Beacon:
    sender_id: int
    seq: int
    x: float          # m
    y: float          # m
    view_dir: float   # rad in [-pi, pi)
    topology: tuple[int, ...]  # S_j, M entries of 0/1

    def encode(self) -> bytes:
        return encode_beacon(self.sender_id, self.seq, self.x, self.y, self.view_dir, self.topology)


def _mm(value: float, name: str) -> int:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    mm = round(value * 1000.0)
    if not -32768 <= mm <= 32767:
        raise ValueError(f"{name} = {value} m is outside the int16 mm range (+-32.767 m)")
    return mm


def _angle_units(angle: float) -> int:
    if not math.isfinite(angle):
        raise ValueError(f"view_dir must be finite, got {angle}")
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    units = round(wrapped / ANGLE_UNIT)
    return ((units + 32768) % 65536) - 32768  # +pi rounds to -pi: same direction


def encode_beacon(
    sender_id: int, seq: int, x: float, y: float, view_dir: float, topology: Sequence[int]
) -> bytes:
    """15-byte beacon payload; ValueError naming the field that is out of range."""
    if not 0 <= sender_id <= 255:
        raise ValueError(f"sender_id {sender_id} outside 0..255")
    if not 0 <= seq <= 0xFFFF:
        raise ValueError(f"seq {seq} outside 0..65535")
    topo = list(topology)
    if len(topo) > MAX_ENTITIES:
        raise ValueError(f"topology has {len(topo)} entities; at most {MAX_ENTITIES}")
    bits = 0
    for m, v in enumerate(topo):
        if v not in (0, 1):  # also accepts True/False and numpy 0/1
            raise ValueError(f"topology[{m}] = {v!r}; entries must be 0 or 1")
        bits |= int(v) << m
    return _FMT.pack(
        BEACON_VERSION, sender_id, seq, _mm(x, "x"), _mm(y, "y"), _angle_units(view_dir),
        len(topo), bits,
    )


def decode_beacon(data: bytes | bytearray | memoryview) -> Beacon:
    """Beacon from a payload; ValueError on a bad length, version, entity count or stray bits."""
    data = bytes(data)
    if len(data) != BEACON_LEN:
        raise ValueError(f"beacon payload is {len(data)} bytes; expected {BEACON_LEN}")
    version, sender, seq, xmm, ymm, ang, m, bits = _FMT.unpack(data)
    if version != BEACON_VERSION:
        raise ValueError(f"beacon version {version}; this decoder reads version {BEACON_VERSION}")
    if m > MAX_ENTITIES:
        raise ValueError(f"beacon claims {m} entities; at most {MAX_ENTITIES}")
    if bits >> m:
        raise ValueError(f"topology bits set beyond entity count {m}: 0x{bits:08x}")
    topo = tuple((bits >> k) & 1 for k in range(m))
    return Beacon(sender, seq, xmm / 1000.0, ymm / 1000.0, ang * ANGLE_UNIT, topo)
