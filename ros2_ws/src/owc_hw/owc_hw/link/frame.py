"""The optical (OWC) frame and an incremental receiver that finds frames in a chip stream.

Frame, byte by byte (every byte Manchester-coded MSB first, see manchester.py; 16 chips a byte):

    offset  size  field
    0       2     preamble 0x00 0x00: 32 chips 1010... (a square wave at the chip rate, for the
                  receiver's clock recovery and the phototransistor's threshold to settle)
    2       2     sync word 0xD3 0x91 (the CC1101 default; good autocorrelation), marks byte 0
    4       1     length L of the payload, 1..MAX_PAYLOAD
    5       L     payload (a beacon: see beacon.py)
    5+L     2     CRC-16/CCITT-FALSE over length + payload, MSB first

The line is dark (chip 0) between frames. The receiver hunts for the 32 sync chips bit-exactly,
then reads chip pairs; an invalid pair (e.g. the dark line after a truncated frame), a bad length
or a bad CRC drops the frame, counts it, and returns to hunting, so garbage costs at most the
frames it overlaps. The firmware (firmware/optical.c) builds and parses the same format.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .crc import crc16_bytes, crc16_ccitt_false
from .manchester import Chips, as_chips, encode

PREAMBLE = b"\x00\x00"
SYNC = b"\xd3\x91"
MAX_PAYLOAD = 64
HEADER_LEN = len(PREAMBLE) + len(SYNC) + 1
OVERHEAD = HEADER_LEN + 2  # preamble + sync + length + CRC
CHIPS_PER_BYTE = 16
SYNC_CHIPS = int("".join(str(c) for c in encode(SYNC)), 2)  # 32-bit pattern the hunt compares
_MASK32 = 0xFFFFFFFF


def frame_bytes(payload: bytes | bytearray | memoryview) -> bytes:
    """The whole frame for `payload` (before Manchester); ValueError if the length is out of
    range.
    """
    payload = bytes(payload)
    if not 1 <= len(payload) <= MAX_PAYLOAD:
        raise ValueError(f"payload length {len(payload)} outside 1..{MAX_PAYLOAD}")
    body = bytes([len(payload)]) + payload
    return PREAMBLE + SYNC + body + crc16_bytes(body)


def frame_chips(payload: bytes | bytearray | memoryview) -> Chips:
    """Manchester chips of the frame for `payload`, ready for the optical channel."""
    return encode(frame_bytes(payload))


def frame_duration_s(payload_len: int, bit_rate: float) -> float:
    """Seconds on air for a payload of `payload_len` bytes at `bit_rate` bit/s (2 chips a bit)."""
    return 8 * (OVERHEAD + payload_len) / bit_rate


@dataclass
class ReceiverStats:
    frames_ok: int = 0
    crc_errors: int = 0
    decode_errors: int = 0  # invalid Manchester pair or a length byte outside 1..MAX_PAYLOAD
    chips: int = 0


class FrameReceiver:
    """Incremental frame finder: feed chips in any chunking, get the payloads of good frames.

    Never raises on chip content (only on chips that are not 0/1 integers); every dropped frame
    is counted in `stats`.
    """

    _HUNT, _LEN, _DATA = 0, 1, 2

    def __init__(self, max_payload: int = MAX_PAYLOAD) -> None:
        self.max_payload = max_payload
        self.stats = ReceiverStats()
        self._reset()

    def _reset(self) -> None:
        self._state = self._HUNT
        self._shift = 0          # last 32 chips while hunting
        self._half: int | None = None  # first chip of the pair being read
        self._byte = 0
        self._nbits = 0
        self._buf = bytearray()  # length byte + payload + CRC
        self._need = 0

    def feed(self, chips: npt.ArrayLike) -> list[bytes]:
        """Consume chips (0/1); return the payloads of frames completed with a good CRC."""
        out: list[bytes] = []
        arr = as_chips(chips)
        self.stats.chips += arr.size
        for chip in arr.tolist():
            if self._state == self._HUNT:
                self._shift = ((self._shift << 1) | chip) & _MASK32
                if self._shift == SYNC_CHIPS:
                    self._state, self._half, self._nbits, self._byte = self._LEN, None, 0, 0
                    self._buf = bytearray()
                continue
            payload = self._chip(chip)
            if payload is not None:
                out.append(payload)
        return out

    def _chip(self, chip: int) -> bytes | None:
        if self._half is None:
            self._half = chip
            return None
        first, self._half = self._half, None
        if first == chip:  # (0,0) or (1,1): not a symbol; a truncated or corrupt frame
            self.stats.decode_errors += 1
            self._reset()
            return None
        self._byte = (self._byte << 1) | chip
        self._nbits += 1
        if self._nbits < 8:
            return None
        byte, self._byte, self._nbits = self._byte, 0, 0
        return self._got_byte(byte)

    def _got_byte(self, byte: int) -> bytes | None:
        self._buf.append(byte)
        if self._state == self._LEN:
            if not 1 <= byte <= self.max_payload:
                self.stats.decode_errors += 1
                self._reset()
                return None
            self._state, self._need = self._DATA, 1 + byte + 2
            return None
        if len(self._buf) < self._need:
            return None
        buf = bytes(self._buf)
        self._reset()
        if crc16_ccitt_false(buf) != 0:  # CRC appended MSB first: the residue is 0
            self.stats.crc_errors += 1
            return None
        self.stats.frames_ok += 1
        return buf[1:-2]


class SampleReceiver:
    """Oversampled light levels -> chips -> frames, with the firmware's clock recovery.

    The firmware samples the phototransistor `samples_per_chip` times a chip from its own clock.
    Every level change restarts the sample counter (Manchester has an edge at least every two
    chips), and a chip is taken in the middle of each chip period. This tolerates clock drift
    and the transmitter's phase; the sim twin can use it on upsampled, jittered light.
    """

    def __init__(self, samples_per_chip: int = 4, max_payload: int = MAX_PAYLOAD) -> None:
        if samples_per_chip < 3:
            raise ValueError(f"samples_per_chip must be >= 3, got {samples_per_chip}")
        self.spc = samples_per_chip
        self.frames = FrameReceiver(max_payload)
        self._last = 0
        self._count = 0

    @property
    def stats(self) -> ReceiverStats:
        return self.frames.stats

    def feed(self, samples: npt.ArrayLike) -> list[bytes]:
        """Consume light samples (0/1); return the payloads of good frames completed."""
        chips = []
        half = self.spc // 2
        for s in as_chips(samples).tolist():
            if s != self._last:
                self._last, self._count = s, 0
            else:
                self._count += 1
            if self._count % self.spc == half:
                chips.append(s)
        return self.frames.feed(np.asarray(chips, dtype=np.uint8))
