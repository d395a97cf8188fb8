"""Manchester (IEEE 802.3: 0 = high->low, 1 = low->high) and CRC vectors, plus fuzzing."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from owc_hw.link import ManchesterError, crc8_smbus, crc16_bytes, crc16_ccitt_false, decode, encode


def chips(s: str) -> list[int]:
    return [int(c) for c in s.replace(" ", "")]


@pytest.mark.parametrize("data, expected", [
    (b"\x00", "10 10 10 10 10 10 10 10"),
    (b"\xff", "01 01 01 01 01 01 01 01"),
    (b"\x01", "10 10 10 10 10 10 10 01"),   # MSB first: the set bit is last
    (b"\xa5", "01 10 01 10 10 01 10 01"),
    (b"\xd3\x91", "0101 1001 1010 0101 0110 1001 1010 1001"),  # the frame's sync word
])
def test_vectors(data, expected):
    got = encode(data)
    assert got.dtype == np.uint8
    assert got.tolist() == chips(expected)
    assert decode(got) == data


def test_invalid_pair_names_position():
    c = encode(b"\x12\x34")
    c[6] = c[7]
    with pytest.raises(ManchesterError, match="chip 6"):
        decode(c)


@pytest.mark.parametrize("bad", [[1, 0, 1], [0, 2], [[1, 0]], [0.5, 0.5]])
def test_bad_shapes_and_values(bad):
    with pytest.raises(ValueError):
        decode(np.asarray(bad))


def test_crc_check_values():
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc16_bytes(b"123456789") == b"\x29\xb1"
    assert crc16_ccitt_false(b"123456789" + b"\x29\xb1") == 0  # residue of MSB-first append
    assert crc16_ccitt_false(b"") == 0xFFFF
    assert crc8_smbus(b"123456789") == 0xF4
    # running CRC equals one-shot CRC
    assert crc16_ccitt_false(b"6789", crc16_ccitt_false(b"12345")) == 0x29B1


@given(st.binary(max_size=64))
def test_round_trip(data):
    assert decode(encode(data)) == data


@settings(max_examples=300)
@given(st.lists(st.integers(0, 1), max_size=200))
def test_fuzz_decode_only_documented_errors(c):
    try:
        out = decode(np.asarray(c, dtype=np.uint8))
    except ManchesterError:
        return
    assert encode(out).tolist() == c


@given(st.binary(max_size=100))
def test_crc16_matches_independent_implementation(data):
    # crc16_ccitt_false is binascii.crc_hqx now: check it against the textbook bitwise form
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    assert crc16_ccitt_false(data) == crc
