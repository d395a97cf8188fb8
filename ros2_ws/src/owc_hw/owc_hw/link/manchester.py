"""Manchester line code, IEEE 802.3 convention.

Each bit becomes two chips (half-bit light levels, 1 = LED on):

    bit 0 -> chips (1, 0)   high -> low
    bit 1 -> chips (0, 1)   low -> high

i.e. the second chip equals the bit. Bytes go MSB first. The firmware (firmware/optical.c) uses the
same convention, and tests/test_link_manchester.py pins it with vectors, because the other common
convention (G.E. Thomas) is exactly the inverse and would silently invert every byte.

Chips are numpy uint8 arrays of 0/1. A chip pair (0, 0) or (1, 1) is not a Manchester symbol: the
decoder raises ManchesterError naming the first bad pair, never guesses a bit.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

# Chips and their check are the optical channel's unit, shared with the sim twin: one definition
# in owc_common (re-exported here for frame.py and the link layer's callers).
from owc_common.optical_channel import Chips, as_chips


class ManchesterError(ValueError):
    """Chips that are not a valid Manchester sequence (odd length or an invalid chip pair)."""

    def __init__(self, message: str, chip_index: int | None = None) -> None:
        super().__init__(message)
        self.chip_index = chip_index


def bytes_to_bits(data: bytes | bytearray | memoryview) -> Chips:
    """Bits of `data`, MSB first, as a uint8 0/1 array of length 8 * len(data)."""
    return np.unpackbits(np.frombuffer(bytes(data), dtype=np.uint8))


def encode(data: bytes | bytearray | memoryview) -> Chips:
    """Manchester chips of `data`: 16 chips per byte, MSB first, IEEE 802.3 (0 = 10, 1 = 01)."""
    bits = bytes_to_bits(data)
    chips = np.empty(2 * bits.size, dtype=np.uint8)
    chips[0::2] = 1 - bits
    chips[1::2] = bits
    return chips


def decode_bits(chips: npt.ArrayLike) -> Chips:
    """Bits from Manchester chips; raises ManchesterError on odd length or an invalid pair."""
    arr = as_chips(chips)
    if arr.size % 2:
        raise ManchesterError(f"odd number of chips ({arr.size}); Manchester needs pairs")
    first, second = arr[0::2], arr[1::2]
    bad = np.flatnonzero(first == second)
    if bad.size:
        i = int(bad[0])
        raise ManchesterError(
            f"invalid Manchester chip pair ({first[i]}, {second[i]}) at chip {2 * i}",
            chip_index=2 * i,
        )
    return second.copy()


def decode(chips: npt.ArrayLike) -> bytes:
    """Bytes from Manchester chips (16 per byte); raises ManchesterError on any invalid input."""
    bits = decode_bits(chips)
    if bits.size % 8:
        raise ManchesterError(f"{bits.size} bits is not a whole number of bytes")
    return np.packbits(bits).tobytes()
