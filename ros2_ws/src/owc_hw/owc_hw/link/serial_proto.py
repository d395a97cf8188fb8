"""Host <-> Arduino protocol over USB serial (115200 8N1), version 2.

A packet before framing (docs/LINK.md has the table):

    offset size  field
    0      1     version byte VERSION_BYTE = 0xA0 | PROTOCOL_VERSION = 0xA2
    1      1     body length N, 0..MAX_BODY
    2      1     length check (-N) & 0xFF, so N + check = 0 (mod 256)
    3      1     type
    4      1     seq
    5      N     body (multi-byte fields little-endian)
    5+N    2     CRC-16/CCITT-FALSE over bytes 0..4+N, MSB first

On the wire it is COBS-encoded and ended by one 0x00, so a receiver that joins mid-stream, or sees
noise, resyncs at the next 0x00. The firmware (firmware/serial.c, main.c) implements the same.

Why the header looks like this (v1 had only type, seq, body, CRC): a CRC without a length accepts
a packet with a trailing 0x00 added or removed (CRC register 0 stays 0 over zero bytes), which
COBS produces from one lost or stray code byte. In v2 every successful COBS decode of E encoded
bytes (< 254 here) gives E - 1 bytes, so one byte dropped or added anywhere changes the decoded
length by one, and the length field no longer matches. Bytes near the front can shift the length
field itself; the check byte catches that (a shifted pair N', check' cannot both fit: that would
need 2N = +-1 mod 256), and the version byte 0xA2 is larger than any encoded packet, so losing
the first COBS code leaves a code that overruns. The tests try every single-byte deletion and
insertion and need the header alone to reject them, CRC aside. 0xA2 is also no v1 type
(0x01..0x05, 0x81..0x85), so a v1 packet is told apart and refused by name.

Types and bodies:
    host -> MCU
      PING 0x01       (empty)                             heartbeat; MCU answers ACK
      SET_SLOT 0x02   index u8, count u8, slot_ms u16     TDMA slot; epoch restarts now; ACK/NACK
      TX_BEACON 0x03  beacon payload, exactly BEACON_LEN  sent optically once per own slot; ACK/NACK
      GET_STATS 0x04  (empty)                             MCU answers STATS
      STOP_TX 0x05    (empty)                             forget the beacon; ACK
    MCU -> host
      ACK 0x81        acked type u8, acked seq u8
      NACK 0x82       acked type u8, acked seq u8, reason u8 (NackReason)
      RX_FRAME 0x83   t_ms u32, frames_ok u16, crc_errors u16, decode_errors u16, payload
      STATS 0x84      see McuStats
      BOOT 0x85       reset_flags u8 (MCUSR: 1 power-on, 2 external, 4 brown-out, 8 watchdog)

Every valid host packet feeds the MCU's dead-man: after DEADMAN_MS without one it stops Tx.
"""
from __future__ import annotations

import enum
import struct
import time
from dataclasses import dataclass, field
from typing import Protocol

from cobs import cobs as _cobs

from .beacon import BEACON_LEN, BEACON_VERSION
from .crc import crc16_bytes, crc16_ccitt_false

PROTOCOL_VERSION = 2
VERSION_BYTE = 0xA0 | PROTOCOL_VERSION
HEADER = 5                     # version, length, length check, type, seq
MAX_BODY = 80
MIN_PACKET = HEADER + 2
MAX_PACKET = HEADER + MAX_BODY + 2
MAX_ENCODED = MAX_PACKET + MAX_PACKET // 254 + 1
DEADMAN_MS = 2000


class PacketType(enum.IntEnum):
    PING = 0x01
    SET_SLOT = 0x02
    TX_BEACON = 0x03
    GET_STATS = 0x04
    STOP_TX = 0x05
    ACK = 0x81
    NACK = 0x82
    RX_FRAME = 0x83
    STATS = 0x84
    BOOT = 0x85


class NackReason(enum.IntEnum):
    BAD_LENGTH = 1
    BAD_VALUE = 2
    UNKNOWN_TYPE = 3


class CobsError(ValueError):
    """Bytes that are not a valid COBS encoding."""


class PacketError(ValueError):
    """A delimited frame that is not a valid v2 packet; ``kind`` says which check refused it:
    "cobs", "version" (another protocol version, or no version byte), "length", "crc";
    ``version`` is the other protocol version when one was recognised (1 for a v1 packet).
    """

    def __init__(self, kind: str, message: str, version: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.version = version


def cobs_encode(data: bytes | bytearray | memoryview) -> bytes:
    """COBS encoding of `data` (no 0x00 inside; the caller appends the 0x00 delimiter).

    The `cobs` package; minimal form: a full 254-byte block at the very end gets no empty block.
    """
    return _cobs.encode(bytes(data))


def cobs_decode(data: bytes | bytearray | memoryview) -> bytes:
    """Inverse of cobs_encode (without the delimiter); CobsError on a zero or overrun code."""
    try:
        return _cobs.decode(bytes(data))
    except _cobs.DecodeError as e:
        raise CobsError(f"not COBS: {e}") from None


@dataclass(frozen=True)
class Packet:
    type: int   # a PacketType value (kept int so unknown types can be reported)
    seq: int
    body: bytes


def encode_packet(ptype: int, seq: int, body: bytes = b"") -> bytes:
    """One framed v2 packet: COBS(header, body, CRC) + 0x00. ValueError on bad field ranges."""
    if not 0 <= ptype <= 255 or not 0 <= seq <= 255:
        raise ValueError(f"type {ptype} and seq {seq} must be 0..255")
    if len(body) > MAX_BODY:
        raise ValueError(f"body of {len(body)} bytes exceeds MAX_BODY={MAX_BODY}")
    n = len(body)
    raw = bytes([VERSION_BYTE, n, -n & 0xFF, ptype, seq]) + bytes(body)
    return cobs_encode(raw + crc16_bytes(raw)) + b"\x00"


def _v1_type(raw: bytes) -> int | None:
    """The type of a well-formed protocol v1 packet (type, seq, body, CRC-16), else None."""
    if len(raw) >= 4 and raw[0] in _V1_TYPES and crc16_ccitt_false(raw) == 0:
        return raw[0]
    return None


_V1_TYPES = frozenset(int(t) for t in PacketType)


def decode_frame(enc: bytes | bytearray | memoryview) -> Packet:
    """One delimited frame (COBS bytes, without the 0x00) -> Packet; PacketError naming why not.

    Checked in this order, so a counter says what was wrong: COBS, version byte, length field
    against the bytes received (a dropped or added byte ends here), CRC.
    """
    try:
        raw = cobs_decode(enc)
    except CobsError as e:
        raise PacketError("cobs", str(e)) from None
    if not raw:
        raise PacketError("length", "empty packet")
    if raw[0] != VERSION_BYTE:
        if (t := _v1_type(raw)) is not None:
            raise PacketError("version", f"serial protocol v1 packet ({PacketType(t).name}) "
                              f"refused: this end speaks v{PROTOCOL_VERSION}; the other end runs "
                              "old software (reflash: make -C ros2_ws/src/owc_hw/firmware flash)",
                              version=1)
        if raw[0] >> 4 == VERSION_BYTE >> 4:
            raise PacketError("version", f"serial protocol v{raw[0] & 0x0F} packet refused: "
                              f"this end speaks v{PROTOCOL_VERSION}", version=raw[0] & 0x0F)
        raise PacketError("version", f"first byte 0x{raw[0]:02x} is not the protocol "
                          f"v{PROTOCOL_VERSION} version byte 0x{VERSION_BYTE:02x}")
    if len(raw) < MIN_PACKET:
        raise PacketError("length", f"{len(raw)} bytes, shorter than header + CRC ({MIN_PACKET})")
    n, check = raw[1], raw[2]
    if (n + check) & 0xFF or n > MAX_BODY:
        raise PacketError("length", f"length field {n} / check 0x{check:02x} invalid "
                          f"(need N <= {MAX_BODY} and N + check = 0 mod 256)")
    if len(raw) != MIN_PACKET + n:
        raise PacketError("length", f"length field says {n} body bytes, {len(raw) - MIN_PACKET} "
                          "arrived (a byte lost or added)")
    if crc16_ccitt_false(raw) != 0:   # CRC appended MSB first: the residue is 0
        raise PacketError("crc", "CRC-16 mismatch")
    return Packet(raw[3], raw[4], raw[HEADER:-2])


@dataclass
class DecoderStats:
    packets_ok: int = 0
    crc_errors: int = 0
    cobs_errors: int = 0
    length_errors: int = 0   # too short, or the length field disagrees with the bytes received
    version_errors: int = 0  # first byte is not VERSION_BYTE (includes v1_packets)
    v1_packets: int = 0      # of those: well-formed protocol v1 packets (old firmware/host)
    overflows: int = 0       # more than MAX_ENCODED bytes without a delimiter
    bytes_dropped: int = 0
    last_error: str = ""     # why the last dropped frame was refused


class PacketDecoder:
    """Incremental decoder: feed arbitrary chunks, get whole valid packets; never raises on data.

    Bad packets are dropped and counted; an over-long run is discarded up to the next 0x00.
    """

    def __init__(self, max_encoded: int = MAX_ENCODED) -> None:
        self.max_encoded = max_encoded
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._discarding = False

    def feed(self, data: bytes | bytearray | memoryview) -> list[Packet]:
        out: list[Packet] = []
        for b in bytes(data):
            if b != 0:
                if self._discarding:
                    self.stats.bytes_dropped += 1
                elif len(self._buf) >= self.max_encoded:
                    self.stats.overflows += 1
                    self.stats.bytes_dropped += len(self._buf) + 1
                    self.stats.last_error = f"over {self.max_encoded} bytes without a 0x00"
                    self._buf.clear()
                    self._discarding = True
                else:
                    self._buf.append(b)
                continue
            if self._discarding:
                self._discarding = False
            elif self._buf:
                pkt = self._finish(bytes(self._buf))
                if pkt is not None:
                    out.append(pkt)
            self._buf.clear()
        return out

    def _finish(self, enc: bytes) -> Packet | None:
        try:
            pkt = decode_frame(enc)
        except PacketError as e:
            s = self.stats
            counter = f"{e.kind}_errors"        # crc_errors, cobs_errors, length_ or version_
            setattr(s, counter, getattr(s, counter) + 1)
            s.v1_packets += e.version == 1
            s.bytes_dropped += len(enc)
            s.last_error = str(e)
            return None
        self.stats.packets_ok += 1
        return pkt


# ---- bodies -------------------------------------------------------------------------------

def set_slot_body(index: int, count: int, slot_ms: int) -> bytes:
    """SET_SLOT body; ValueError unless 0 <= index < count <= 255 and 1 <= slot_ms <= 65535."""
    if not 1 <= count <= 255 or not 0 <= index < count:
        raise ValueError(f"slot index {index} / count {count}: need 0 <= index < count <= 255")
    if not 1 <= slot_ms <= 0xFFFF:
        raise ValueError(f"slot_ms {slot_ms} outside 1..65535")
    return struct.pack("<BBH", index, count, slot_ms)


@dataclass(frozen=True)
class RxFrame:
    t_ms: int            # MCU clock when the frame ended
    frames_ok: int       # MCU's optical counters at that time (u16, wrap)
    crc_errors: int
    decode_errors: int
    payload: bytes


_RX_HDR = struct.Struct("<IHHH")


def parse_rx_frame(pkt: Packet) -> RxFrame:
    if pkt.type != PacketType.RX_FRAME or len(pkt.body) <= _RX_HDR.size:
        raise ValueError(f"not an RX_FRAME packet with a payload: type 0x{pkt.type:02x}, "
                         f"{len(pkt.body)} body bytes")
    return RxFrame(*_RX_HDR.unpack_from(pkt.body), payload=pkt.body[_RX_HDR.size:])


@dataclass(frozen=True)
class McuStats:
    t_ms: int
    frames_ok: int
    crc_errors: int
    decode_errors: int
    tx_frames: int
    tx_skipped: int      # own slots where the frame would not fit the slot
    serial_ok: int
    serial_errors: int   # COBS/version/length/CRC errors on the MCU's serial input
    deadman_trips: int
    tx_armed: bool       # a beacon is held and will be sent in the own slot
    reset_flags: int
    slot_index: int
    slot_count: int
    slot_ms: int
    version_errors: int  # of serial_errors: packets of another protocol version (v1)


_STATS = struct.Struct("<IHHHHHHHHBBBBHH")


def parse_stats(pkt: Packet) -> McuStats:
    if pkt.type != PacketType.STATS or len(pkt.body) != _STATS.size:
        raise ValueError(f"not a STATS packet: type 0x{pkt.type:02x}, {len(pkt.body)} body bytes "
                         f"(expected {_STATS.size})")
    f = list(_STATS.unpack(pkt.body))
    f[9] = bool(f[9] & 1)
    return McuStats(*f)


def check_beacon_payload(payload: bytes) -> None:
    """ValueError unless `payload` has the beacon's length and version (link/beacon.py)."""
    if len(payload) != BEACON_LEN:
        raise ValueError(f"beacon payload of {len(payload)} bytes; TX_BEACON takes exactly "
                         f"{BEACON_LEN} (a version-{BEACON_VERSION} beacon)")
    if payload[0] != BEACON_VERSION:
        raise ValueError(f"beacon payload version {payload[0]}; TX_BEACON takes version "
                         f"{BEACON_VERSION}")


class SerialLike(Protocol):
    def write(self, data: bytes) -> int | None: ...
    def read(self, size: int = 1) -> bytes: ...


@dataclass
class McuLink:
    """Host side of the MCU protocol over any pyserial-like port (real USB, pty, loop://)."""

    port: SerialLike
    decoder: PacketDecoder = field(default_factory=PacketDecoder)
    seq: int = 0
    _started: bool = False

    def send(self, ptype: int, body: bytes = b"") -> int:
        """Frame and write one packet; returns the sequence number it used."""
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFF
        # The first packet starts with a 0x00 too: it ends whatever partial bytes (line noise,
        # an earlier host) the MCU holds, so the first real packet is not glued to garbage.
        lead = b"" if self._started else b"\x00"
        self._started = True
        self.port.write(lead + encode_packet(ptype, seq, body))
        return seq

    def ping(self) -> int:
        return self.send(PacketType.PING)

    def set_slot(self, index: int, count: int, slot_ms: int) -> int:
        return self.send(PacketType.SET_SLOT, set_slot_body(index, count, slot_ms))

    def tx_beacon(self, payload: bytes) -> int:
        """TX_BEACON; ValueError unless `payload` is a beacon (as the firmware checks too)."""
        check_beacon_payload(payload)
        return self.send(PacketType.TX_BEACON, payload)

    def poll(self, max_bytes: int = 4096) -> list[Packet]:
        """Packets from the bytes available now (the port's read timeout bounds the wait)."""
        return self.decoder.feed(self.port.read(max_bytes))

    def wait_for(self, ptype: int, timeout_s: float) -> tuple[Packet | None, list[Packet]]:
        """Read until a packet of `ptype` arrives or `timeout_s` passes; also returns the others."""
        deadline = time.monotonic() + timeout_s
        others: list[Packet] = []
        while time.monotonic() < deadline:
            for i, pkt in enumerate(pkts := self.poll()):
                if pkt.type == ptype:
                    others += pkts[i + 1:]  # keep what came after it
                    return pkt, others
                others.append(pkt)
        return None, others
