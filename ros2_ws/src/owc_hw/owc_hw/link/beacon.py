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
clip, so a wrong unit (e.g. mm passed as m) fails loudly at the sender. Every bad field (a wrong
type too: sender_id 1.5, x "0.3") raises ValueError naming the field and its allowed range, never
a struct.error or TypeError from deep inside the packing.
"""
from __future__ import annotations

import math
import operator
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


def _uint(value: int, name: str, hi: int) -> int:
    """An integer field in 0..hi: ints and numpy integers; not bool, float (even 2.0) or str,
    which would mean the caller mixed up its fields.
    """
    try:
        v = operator.index(value)
    except TypeError:
        v = None
    if v is None or isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} must be an integer in 0..{hi}")
    if not 0 <= v <= hi:
        raise ValueError(f"{name} = {v} outside 0..{hi}")
    return v


def _real(value: float, name: str, allowed: str) -> float:
    """A real field: ints, floats, numpy scalars; not bool or str (float("0.3") would pass)."""
    v = None
    if not isinstance(value, (bool, str, bytes)):
        try:
            v = float(value)
        except (TypeError, ValueError):
            pass
    if v is None:
        raise ValueError(f"{name} = {value!r} must be a finite number ({allowed})")
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r} ({allowed})")
    return v


def _mm(value: float, name: str) -> int:
    value = _real(value, name, "m, within +-32.767")
    scaled = value * 1000.0  # a huge finite value overflows to inf here: refuse it, not round
    mm = round(scaled) if -32768.5 <= scaled < 32767.5 else None
    if mm is None or not -32768 <= mm <= 32767:
        raise ValueError(f"{name} = {value} m is outside the int16 mm range (+-32.767 m)")
    return mm


def _angle_units(angle: float) -> int:
    angle = _real(angle, "view_dir", "rad, any finite value; wrapped to [-pi, pi)")
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    units = round(wrapped / ANGLE_UNIT)
    return ((units + 32768) % 65536) - 32768  # +pi rounds to -pi: same direction


def encode_beacon(
    sender_id: int, seq: int, x: float, y: float, view_dir: float, topology: Sequence[int]
) -> bytes:
    """15-byte beacon payload; ValueError naming the field that is out of range."""
    sender_id = _uint(sender_id, "sender_id", 255)
    seq = _uint(seq, "seq", 0xFFFF)
    if isinstance(topology, (str, bytes)) or not hasattr(topology, "__iter__"):
        raise ValueError(f"topology = {topology!r} must be a sequence of 0/1 entries "
                         f"(at most {MAX_ENTITIES})")
    topo = list(topology)
    if len(topo) > MAX_ENTITIES:
        raise ValueError(f"topology has {len(topo)} entities; at most {MAX_ENTITIES}")
    bits = 0
    for m, v in enumerate(topo):
        if isinstance(v, (str, bytes)) or v not in (0, 1):  # True/False, numpy 0/1 are fine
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
