"""The optical channel within one TDMA slot, pure (numpy only, no ROS): how light from several
transmitters adds up at a receiver and how chip errors are drawn.

One model for both sides of the graph: the link layer (``owc_hw.link``, re-exported there for
its tests and the transceiver) and the sim twin's channel (``owc_sim.twin.OpticalChannel``,
which decides from the simulator's geometry *who* reaches a receiver and calls ``combine`` for
*what* it sees). Both used to carry their own copy of the OR / BER arithmetic; one copy here
keeps a frame that decodes on the bench decoding in the twin, chip for chip.

Light adds: a receiver that sees several LEDs on at once sees light, so chips of transmitters
in view combine by logical OR (a collision then usually fails the receiver's Manchester or CRC
check and is counted there, not here). An optional bit-error rate flips chips independently,
drawn from a numpy Generator the caller passes in, so runs are reproducible.

Chips are numpy uint8 arrays of 0/1 (half-bit light levels, 1 = LED on; see
``owc_hw.link.manchester`` for how bytes become chips).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

Chips = npt.NDArray[np.uint8]


def as_chips(chips: npt.ArrayLike) -> Chips:
    """Validate and convert to a uint8 0/1 array; raises ValueError on other values or shapes."""
    arr = np.asarray(chips)
    if arr.ndim != 1:
        raise ValueError(f"chips must be a 1-D array, got shape {arr.shape}")
    if arr.size and (arr.dtype.kind not in "biu" or arr.min() < 0 or arr.max() > 1):
        raise ValueError("chips must be integers 0 or 1")
    return arr.astype(np.uint8, copy=False)


def combine(
    streams: Sequence[npt.ArrayLike],
    offsets: Sequence[int] | None = None,
    length: int | None = None,
    ber: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Chips:
    """OR the chip streams of the transmitters in view, each starting at its offset (chips).

    The result is `length` chips long (default: up to the end of the latest stream); the line is
    dark (0) where no stream is. Then `apply_ber` with `ber` and `rng`.
    """
    arrs = [as_chips(s) for s in streams]
    offs = [0] * len(arrs) if offsets is None else [int(o) for o in offsets]
    if len(offs) != len(arrs):
        raise ValueError(f"{len(offs)} offsets for {len(arrs)} streams")
    if any(o < 0 for o in offs):
        raise ValueError(f"offsets must be >= 0, got {offs}")
    end = max((o + a.size for o, a in zip(offs, arrs)), default=0)
    n = end if length is None else int(length)
    out = np.zeros(n, dtype=np.uint8)
    for o, a in zip(offs, arrs):
        seg = a[: max(0, n - o)]
        out[o:o + seg.size] |= seg
    return apply_ber(out, ber, rng)


def apply_ber(chips: npt.ArrayLike, ber: float, rng: np.random.Generator | None = None) -> Chips:
    """Flip each chip with probability `ber`; needs `rng` when ber > 0. Returns a new array.

    Exactly one ``rng.random(len(chips))`` draw when ber > 0 and none at ber = 0, so a seeded
    channel gives the same errors whichever caller (twin or link test) asks for them.
    """
    arr = as_chips(chips).copy()
    if not 0.0 <= ber <= 1.0:
        raise ValueError(f"ber must be in [0, 1], got {ber}")
    if ber == 0.0:
        return arr
    if rng is None:
        raise ValueError("ber > 0 needs a numpy Generator (rng) so the run is reproducible")
    arr ^= (rng.random(arr.size) < ber).astype(np.uint8)
    return arr


def upsample(chips: npt.ArrayLike, samples_per_chip: int) -> Chips:
    """Each chip repeated `samples_per_chip` times: light levels as a sampling receiver sees
    them.
    """
    if samples_per_chip < 1:
        raise ValueError(f"samples_per_chip must be >= 1, got {samples_per_chip}")
    return np.repeat(as_chips(chips), samples_per_chip)


def dark(n: int) -> Chips:
    """`n` chips of dark line (no transmitter on)."""
    return np.zeros(int(n), dtype=np.uint8)
