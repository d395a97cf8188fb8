"""Optical frame: layout, receiver state machine, counters, resync, clock recovery, fuzzing."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from owc_hw.link import (
    MAX_PAYLOAD, FrameReceiver, SampleReceiver, combine, dark, encode, frame_bytes, frame_chips,
    frame_duration_s, upsample,
)
from owc_hw.link.frame import SYNC_CHIPS


def test_frame_layout():
    fb = frame_bytes(b"\x01\x02\x03")
    assert fb[:4] == b"\x00\x00\xd3\x91"
    assert fb[4] == 3 and fb[5:8] == b"\x01\x02\x03"
    assert len(frame_chips(b"x" * 15)) == 16 * (7 + 15)
    assert frame_duration_s(15, 2000.0) == pytest.approx(0.088)


def test_pinned_frame_vector():
    # Pinned so the firmware and the host can never drift apart silently.
    assert frame_bytes(b"\x01\x02\x03").hex() == "0000d391030102037e2d"


@pytest.mark.parametrize("n", [0, MAX_PAYLOAD + 1])
def test_payload_length_checked(n):
    with pytest.raises(ValueError, match="payload length"):
        frame_bytes(b"a" * n)


def test_sync_found_only_at_its_position():
    c = "".join(map(str, encode(b"\x00\x00\xd3\x91").tolist()))
    pattern = format(SYNC_CHIPS, "032b")
    assert [i for i in range(len(c) - 31) if c[i:i + 32] == pattern] == [32]


def test_stream_with_noise_counts_and_resyncs():
    rng = np.random.default_rng(1)
    good = [bytes([i]) * (i + 1) for i in range(5)]
    bad_crc = frame_chips(b"hello").copy()
    bad_crc[16 * 6 + 1] ^= 1  # flip the second chip of a payload bit: still valid Manchester
    bad_crc[16 * 6] ^= 1
    trunc = frame_chips(b"truncated")[:200]
    parts = [rng.integers(0, 2, 300, dtype=np.uint8), frame_chips(good[0]), dark(50),
             bad_crc, frame_chips(good[1]), trunc, dark(40), frame_chips(good[2]),
             rng.integers(0, 2, 123, dtype=np.uint8), frame_chips(good[3]), frame_chips(good[4])]
    stream = np.concatenate(parts)
    rx = FrameReceiver()
    got = []
    for chunk in np.array_split(stream, 17):  # arbitrary chunking
        got += rx.feed(chunk)
    assert got == good
    assert rx.stats.frames_ok == 5
    assert rx.stats.crc_errors == 1
    assert rx.stats.decode_errors >= 1  # the truncated frame (plus whatever the noise synced on)


def test_bad_length_byte_is_decode_error():
    fb = bytearray(frame_bytes(b"abc"))
    fb[4] = MAX_PAYLOAD + 1
    rx = FrameReceiver()
    assert rx.feed(encode(bytes(fb))) == []
    assert rx.stats.decode_errors == 1


def test_collision_is_dropped_not_corrupted():
    a, b = frame_chips(b"robot A beacon"), frame_chips(b"robot B beacon")
    rx = FrameReceiver()
    assert rx.feed(combine([a, b], offsets=[0, 3])) == []
    assert rx.stats.frames_ok == 0


@pytest.mark.parametrize("spc", [4, 5, 8])
def test_sample_receiver_with_clock_drift(spc):
    # Transmitter clock 3 % slow: stretch samples by resampling; the DPLL re-locks on edges.
    chips = np.concatenate([dark(10), frame_chips(b"drift test"), dark(10)])
    fine = upsample(chips, 100)
    idx = (np.arange(int(len(fine) / 100 * spc * 1.03)) * 100 / (spc * 1.03)).astype(int)
    rx = SampleReceiver(spc)
    assert rx.feed(fine[idx[idx < len(fine)]]) == [b"drift test"]


@given(payloads=st.lists(st.binary(min_size=1, max_size=MAX_PAYLOAD), max_size=4),
       cuts=st.lists(st.integers(0, 3000), max_size=5))
def test_round_trip_any_chunking(payloads, cuts):
    stream = np.concatenate([dark(3)] + [frame_chips(p) for p in payloads])
    rx = FrameReceiver()
    got = []
    for chunk in np.split(stream, sorted(c % (len(stream) + 1) for c in cuts)):
        got += rx.feed(chunk)
    assert got == payloads
    assert rx.stats.crc_errors == rx.stats.decode_errors == 0


@settings(max_examples=200)
@given(st.lists(st.integers(0, 1), max_size=2000))
def test_fuzz_receiver_never_raises(chips):
    rx = FrameReceiver()
    for p in rx.feed(np.asarray(chips, dtype=np.uint8)):
        assert 1 <= len(p) <= MAX_PAYLOAD
    s = rx.stats
    assert s.chips == len(chips) and min(s.frames_ok, s.crc_errors, s.decode_errors) >= 0


@settings(max_examples=100)
@given(st.binary(min_size=1, max_size=MAX_PAYLOAD), st.integers(0, 10_000))
def test_single_chip_flip_never_passes_as_other_payload(payload, where):
    c = frame_chips(payload).copy()
    c[where % len(c)] ^= 1
    rx = FrameReceiver()
    got = rx.feed(np.concatenate([c, dark(40)]))
    assert got in ([], [payload])  # a flip in the preamble is harmless; otherwise dropped
