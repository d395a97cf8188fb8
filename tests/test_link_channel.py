"""Optical channel model: OR of light, offsets, BER reproducibility, errors; end-to-end with frames."""
import numpy as np
import pytest

from owc_hw.link import FrameReceiver, apply_ber, combine, dark, frame_chips


def test_or_with_offsets_and_length():
    out = combine([[1, 0, 0, 1], [0, 1]], offsets=[0, 3], length=6)
    assert out.tolist() == [1, 0, 0, 1, 1, 0]
    assert combine([]).size == 0
    with pytest.raises(ValueError, match="2 offsets for 1 streams"):
        combine([[1]], offsets=[0, 1])


def test_ber_needs_rng_and_is_reproducible():
    c = dark(10_000)
    with pytest.raises(ValueError, match="Generator"):
        apply_ber(c, 0.1)
    with pytest.raises(ValueError, match="ber"):
        apply_ber(c, 1.5, np.random.default_rng(0))
    a = apply_ber(c, 0.01, np.random.default_rng(5))
    b = apply_ber(c, 0.01, np.random.default_rng(5))
    assert np.array_equal(a, b) and 50 < a.sum() < 150
    assert c.sum() == 0  # input untouched


def test_tdma_slots_separate_and_ber_drops_counted():
    rng = np.random.default_rng(0)
    a, b = frame_chips(b"A" * 15), frame_chips(b"B" * 15)
    slot = 400  # chips per slot: each transmitter alone in its slot
    line = combine([a, b], offsets=[0, slot], length=2 * slot)
    rx = FrameReceiver()
    assert rx.feed(line) == [b"A" * 15, b"B" * 15]
    rx = FrameReceiver()
    n = 200
    frames = np.concatenate([np.concatenate([a, dark(20)])] * n)
    got = rx.feed(apply_ber(frames, 1e-3, rng))
    s = rx.stats
    assert all(p == b"A" * 15 for p in got)
    assert s.frames_ok == len(got) and s.frames_ok + s.crc_errors + s.decode_errors <= n
    assert 0.5 * n < s.frames_ok < n  # ~352 chips/frame at BER 1e-3: ~70 % survive
