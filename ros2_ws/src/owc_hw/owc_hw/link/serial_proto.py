"""Host <-> Arduino protocol over USB serial (115200 8N1).

A packet before framing: type u8, seq u8, body (0..MAX_BODY bytes), CRC-16/CCITT-FALSE over
type+seq+body (MSB first). On the wire it is COBS-encoded and ended by one 0x00, so a receiver
that joins mid-stream, or sees noise, resyncs at the next 0x00. Multi-byte body fields are
little-endian. The firmware (firmware/serial.c, main.c) implements the same.

Types and bodies:
    host -> MCU
      PING 0x01       (empty)                             heartbeat; MCU answers ACK
      SET_SLOT 0x02   index u8, count u8, slot_ms u16     TDMA slot; epoch restarts now; ACK/NACK
      TX_BEACON 0x03  payload 1..64 bytes                 sent optically once per own slot; ACK/NACK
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

from .crc import crc16_bytes, crc16_ccitt_false

MAX_BODY = 80
MAX_PACKET = 2 + MAX_BODY + 2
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


def cobs_encode(data: bytes | bytearray | memoryview) -> bytes:
    """COBS encoding of `data` (no 0x00 inside; the caller appends the 0x00 delimiter).

    Minimal form: a full 254-byte block at the very end gets no empty block after it.
    """
    data = bytes(data)
    out = bytearray([0])
    code_at, code = 0, 1
    for i, b in enumerate(data):
        if b:
            out.append(b)
            code += 1
        if not b or (code == 0xFF and i + 1 < len(data)):
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes | bytearray | memoryview) -> bytes:
    """Inverse of cobs_encode (without the delimiter); CobsError on a zero or overrun code."""
    data = bytes(data)
    out = bytearray()
    i = 0
    while i < len(data):
        code = data[i]
        if code == 0:
            raise CobsError(f"zero byte inside COBS data at offset {i}")
        end = i + code
        if end > len(data):
            raise CobsError(f"COBS code {code} at offset {i} runs past the end ({len(data)} bytes)")
        block = data[i + 1 : end]
        if 0 in block:
            raise CobsError(f"zero byte inside COBS block at offset {i}")
        out += block
        i = end
        if code != 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


@dataclass(frozen=True)
class Packet:
    type: int   # a PacketType value (kept int so unknown types can be reported)
    seq: int
    body: bytes


def encode_packet(ptype: int, seq: int, body: bytes = b"") -> bytes:
    """One framed packet: COBS(type, seq, body, CRC) + 0x00. ValueError on bad field ranges."""
    if not 0 <= ptype <= 255 or not 0 <= seq <= 255:
        raise ValueError(f"type {ptype} and seq {seq} must be 0..255")
    if len(body) > MAX_BODY:
        raise ValueError(f"body of {len(body)} bytes exceeds MAX_BODY={MAX_BODY}")
    raw = bytes([ptype, seq]) + bytes(body)
    return cobs_encode(raw + crc16_bytes(raw)) + b"\x00"


@dataclass
class DecoderStats:
    packets_ok: int = 0
    crc_errors: int = 0
    cobs_errors: int = 0
    length_errors: int = 0   # shorter than type+seq+CRC
    overflows: int = 0       # more than MAX_ENCODED bytes without a delimiter
    bytes_dropped: int = 0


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
            raw = cobs_decode(enc)
        except CobsError:
            self.stats.cobs_errors += 1
            self.stats.bytes_dropped += len(enc)
            return None
        if len(raw) < 4:
            self.stats.length_errors += 1
            self.stats.bytes_dropped += len(enc)
            return None
        if crc16_ccitt_false(raw) != 0:
            self.stats.crc_errors += 1
            self.stats.bytes_dropped += len(enc)
            return None
        self.stats.packets_ok += 1
        return Packet(raw[0], raw[1], raw[2:-2])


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
    return RxFrame(*_RX_HDR.unpack_from(pkt.body), payload=pkt.body[_RX_HDR.size :])


@dataclass(frozen=True)
class McuStats:
    t_ms: int
    frames_ok: int
    crc_errors: int
    decode_errors: int
    tx_frames: int
    tx_skipped: int      # own slots where the frame would not fit the slot
    serial_ok: int
    serial_errors: int   # COBS/CRC/length errors on the MCU's serial input
    deadman_trips: int
    tx_armed: bool       # a beacon is held and will be sent in the own slot
    reset_flags: int
    slot_index: int
    slot_count: int
    slot_ms: int


_STATS = struct.Struct("<IHHHHHHHHBBBBH")


def parse_stats(pkt: Packet) -> McuStats:
    if pkt.type != PacketType.STATS or len(pkt.body) != _STATS.size:
        raise ValueError(f"not a STATS packet: type 0x{pkt.type:02x}, {len(pkt.body)} body bytes "
                         f"(expected {_STATS.size})")
    f = list(_STATS.unpack(pkt.body))
    f[9] = bool(f[9] & 1)
    return McuStats(*f)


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
        if not 1 <= len(payload) <= 64:
            raise ValueError(f"beacon payload of {len(payload)} bytes outside 1..64")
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
                    others += pkts[i + 1 :]  # keep what came after it
                    return pkt, others
                others.append(pkt)
        return None, others
