"""Beacon payload codec: vectors, ranges, errors, round trip, fuzzing."""
import math

import pytest
from hypothesis import given, strategies as st

from owc_hw.link import BEACON_LEN, Beacon, decode_beacon, encode_beacon
from owc_hw.link.beacon import ANGLE_UNIT


def test_vector():
    b = encode_beacon(3, 0x1234, 0.45, -0.3, math.pi / 2, [1, 0, 1, 1, 0, 0])
    assert b.hex() == "0103" "3412" "c201" "d4fe" "0040" "06" "0d000000"
    assert len(b) == BEACON_LEN == 15
    d = decode_beacon(b)
    assert d == Beacon(3, 0x1234, 0.45, -0.3, math.pi / 2, (1, 0, 1, 1, 0, 0))


def test_angle_wraps_and_pi_is_minus_pi():
    assert decode_beacon(encode_beacon(0, 0, 0, 0, math.pi, [])).view_dir == pytest.approx(-math.pi)
    assert decode_beacon(encode_beacon(0, 0, 0, 0, 3 * math.pi / 2, [])).view_dir == \
        pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("kwargs, match", [
    (dict(sender_id=256), "sender_id"), (dict(seq=-1), "seq"), (dict(x=40.0), "x = 40"),
    (dict(y=float("nan")), "y must be finite"), (dict(view_dir=float("inf")), "view_dir"),
    (dict(topology=[0] * 33), "at most 32"), (dict(topology=[0, 2]), r"topology\[1\]"),
    # wrong types: these raised struct.error / TypeError before, not a ValueError naming the field
    (dict(sender_id=1.5), r"sender_id = 1.5 must be an integer in 0..255"),
    (dict(sender_id=2.0), r"sender_id = 2.0 must be an integer in 0..255"),
    (dict(sender_id=True), r"sender_id = True must be an integer"),
    (dict(sender_id="3"), r"sender_id = '3' must be an integer in 0..255"),
    (dict(seq=None), r"seq = None must be an integer in 0..65535"),
    (dict(seq=70000), r"seq = 70000 outside 0..65535"),
    (dict(x="0.3"), r"x = '0.3' must be a finite number \(m, within \+-32.767\)"),
    (dict(y=None), r"y = None must be a finite number"),
    (dict(view_dir=[0.1]), r"view_dir = \[0.1\] must be a finite number \(rad"),
    (dict(topology=5), r"topology = 5 must be a sequence of 0/1 entries"),
    (dict(topology="101"), r"topology = '101' must be a sequence"),
    (dict(topology=[1, "1"]), r"topology\[1\] = '1'; entries must be 0 or 1"),
    (dict(topology=[None]), r"topology\[0\] = None"),
])
def test_encode_errors_name_the_field(kwargs, match):
    args = dict(sender_id=1, seq=1, x=0.0, y=0.0, view_dir=0.0, topology=[1])
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        encode_beacon(**args)


def test_decode_errors():
    good = encode_beacon(1, 2, 0.1, 0.2, 0.3, [1, 1])
    with pytest.raises(ValueError, match="14 bytes; expected 15"):
        decode_beacon(good[:-1])
    with pytest.raises(ValueError, match="version 9"):
        decode_beacon(b"\x09" + good[1:])
    with pytest.raises(ValueError, match="33 entities"):
        decode_beacon(good[:10] + b"\x21" + good[11:])
    with pytest.raises(ValueError, match="beyond entity count 2"):
        decode_beacon(good[:11] + b"\x07\x00\x00\x00")


def test_numpy_fields_are_accepted():
    import numpy as np
    b = encode_beacon(np.uint8(3), np.int64(0x1234), np.float32(0.45), np.float64(-0.3),
                      np.float32(math.pi / 2), np.array([1, 0, 1, 1, 0, 0], dtype=np.uint8))
    assert b == encode_beacon(3, 0x1234, 0.45, -0.3, math.pi / 2, [1, 0, 1, 1, 0, 0])


@given(st.one_of(st.none(), st.booleans(), st.text(max_size=3), st.floats(), st.integers(),
                 st.lists(st.integers(-2, 3), max_size=3)))
def test_any_bad_field_is_a_value_error(value):
    for field in ("sender_id", "seq", "x", "y", "view_dir", "topology"):
        args = dict(sender_id=1, seq=1, x=0.0, y=0.0, view_dir=0.0, topology=[1])
        args[field] = value
        try:
            encode_beacon(**args)
        except ValueError as e:
            assert field in str(e)


@given(st.integers(0, 255), st.integers(0, 65535), st.floats(-32.7, 32.7), st.floats(-32.7, 32.7),
       st.floats(-10, 10), st.lists(st.integers(0, 1), max_size=32))
def test_round_trip(sid, seq, x, y, ang, topo):
    d = decode_beacon(encode_beacon(sid, seq, x, y, ang, topo))
    assert (d.sender_id, d.seq, d.topology) == (sid, seq, tuple(topo))
    assert abs(d.x - x) <= 0.0005 + 1e-9 and abs(d.y - y) <= 0.0005 + 1e-9
    err = (d.view_dir - ang + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) <= ANGLE_UNIT
    assert d.encode() == encode_beacon(sid, seq, x, y, ang, topo)


@given(st.binary(max_size=40))
def test_fuzz_decode_only_value_error(data):
    try:
        d = decode_beacon(data)
    except ValueError:
        return
    assert d.encode() == data


def test_huge_finite_position_is_a_value_error():  # found by hypothesis: 1.8e305 m overflowed
    for field in ("x", "y"):
        args = dict(sender_id=1, seq=1, x=0.0, y=0.0, view_dir=0.0, topology=[1])
        args[field] = 1.797693134862316e+305
        with pytest.raises(ValueError, match=field):
            encode_beacon(**args)
