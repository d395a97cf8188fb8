"""toio byte codec against the toio spec's byte vectors, toio.py's own encoders, and fuzzing."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from owc_hw import toio_codec as codec
from owc_hw.mat_frame import MatFrame, wrap_angle


# -- the spec's examples (toio-spec ble_motor / ble_id) -------------------------------------
def test_move_to_spec_example_700_386_90deg():
    # 03 id=00 timeout=5 s type=0 max_speed=0x50 constant 00 X=700 Y=386 angle=90
    data = codec.encode_move_to(700, 386, 90, request_id=0, timeout_s=5,
                                move_type=codec.MoveType.ROTATE_WHILE_MOVING, max_speed=0x50)
    assert data == bytes.fromhex("03 00 05 00 50 00 00 bc 02 82 01 5a 00")
    back = codec.decode_move_to(data)
    assert (back["x"], back["y"], back["angle_deg"], back["rotation"]) == (700, 386, 90, 0)


def test_move_to_rotation_mode_in_top_three_bits():
    data = codec.encode_move_to(700, 386, 90, rotation=codec.RotationMode.RELATIVE_POSITIVE)
    assert data[11:13] == (90 | 3 << 13).to_bytes(2, "little")


def test_motor_spec_examples():
    # left forward 100, right backward 20; timed: 1000 ms = 0x64 x 10 ms
    assert codec.encode_motor(100, -20) == bytes.fromhex("01 01 01 64 02 02 14")
    assert codec.encode_motor_timed(100, -20, 1000) == bytes.fromhex("02 01 01 64 02 02 14 64")
    assert codec.encode_stop() == bytes.fromhex("01 01 01 00 02 01 00")
    assert codec.decode_motor_command(bytes.fromhex("02 01 01 64 02 02 14 64")) == dict(
        left=100, right=-20, duration_ms=1000)


def test_position_id_spec_example():
    payload = bytes.fromhex("01 c5 02 7f 01 32 01 c4 02 86 01 2c 01")
    assert codec.decode_id(payload) == codec.PositionId(709, 383, 306, 708, 390, 300)
    assert codec.encode_position_id(codec.decode_id(payload)) == payload


def test_missed_and_standard_ids():
    assert codec.decode_id(b"\x03") == codec.PositionMissed()
    assert codec.decode_id(b"\x04") == codec.StandardIdMissed()
    assert codec.decode_id(bytes.fromhex("02 00 00 38 00 00 00")) == codec.StandardId(
        0x380000, 0)


def test_move_responses():
    assert codec.decode_motor(bytes.fromhex("83 07 00")) == codec.MoveResponse(
        7, codec.MoveResult.DONE)
    resp = codec.decode_motor(bytes.fromhex("83 01 05"))
    assert resp.result is codec.MoveResult.OVERWRITTEN and not resp.ok
    assert codec.decode_motor(bytes.fromhex("83 01 63")).result == 0x63  # future code kept
    assert codec.decode_motor(bytes.fromhex("e0 10 10")) is None        # speed report


@pytest.mark.parametrize("payload", [b"", b"\x01\x00", b"\x02\x00", b"\x09", b"\x83\x00"])
def test_short_or_unknown_payloads_are_codec_errors(payload):
    with pytest.raises(codec.CodecError):
        codec.decode_motor(payload) if payload[:1] == b"\x83" else codec.decode_id(payload)


@pytest.mark.parametrize("kwargs", [dict(timeout_s=0), dict(max_speed=5), dict(x=70000),
                                    dict(angle_deg=9000), dict(speed_change=4)])
def test_move_to_rejects_out_of_range(kwargs):
    args = dict(x=10, y=10, angle_deg=0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        codec.encode_move_to(args.pop("x"), args.pop("y"), args.pop("angle_deg"), **args)


# -- toio.py's own encoders agree byte for byte ----------------------------------------------
def test_same_bytes_as_toio_py():
    motor = pytest.importorskip("toio.cube.api.motor",
                                reason="toio.py not installed (pip install --no-deps toio-py)")
    target = motor.MotorControlTarget(5, motor.MovementType.Linear,
                                      motor.Speed(0x50, motor.SpeedChangeType.Constant),
                                      motor.TargetPosition.from_int(700, 386, 90))
    assert bytes(target) == codec.encode_move_to(700, 386, 90, timeout_s=5, max_speed=0x50)
    assert bytes(motor.MotorControl(100, -20, 1000)) == codec.encode_motor_timed(100, -20, 1000)
    idinfo = pytest.importorskip("toio.cube.api.id_information")
    theirs = idinfo.PositionId(bytearray.fromhex("01 c5 02 7f 01 32 01 c4 02 86 01 2c 01"))
    ours = codec.decode_id(bytes.fromhex("01 c5 02 7f 01 32 01 c4 02 86 01 2c 01"))
    assert (theirs.center.point.x, theirs.center.point.y, theirs.center.angle) == (
        ours.x, ours.y, ours.angle)


# -- fuzz: decoders never raise anything but CodecError; encoders round-trip --------------------
@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=24))
def test_decoders_only_raise_codec_errors(payload):
    for decode in (codec.decode_id, codec.decode_motor, codec.decode_motor_command):
        try:
            decode(payload)
        except codec.CodecError:
            pass


u16 = st.integers(0, 0xFFFF)


@settings(max_examples=200, deadline=None)
@given(u16, u16, st.integers(0, 359), u16, u16, st.integers(0, 359))
def test_position_roundtrip(x, y, a, sx, sy, sa):
    pos = codec.PositionId(x, y, a, sx, sy, sa)
    assert codec.decode_id(codec.encode_position_id(pos)) == pos


@settings(max_examples=200, deadline=None)
@given(u16, u16, st.integers(0, 0x1FFF), st.integers(0, 255), st.integers(1, 255),
       st.sampled_from(list(codec.MoveType)), st.integers(10, 255),
       st.sampled_from(list(codec.RotationMode)))
def test_move_to_roundtrip(x, y, a, rid, timeout, mtype, speed, rot):
    data = codec.encode_move_to(x, y, a, request_id=rid, timeout_s=timeout, move_type=mtype,
                                max_speed=speed, rotation=rot)
    assert len(data) == 13
    back = codec.decode_move_to(data)
    assert (back["x"], back["y"], back["angle_deg"], back["request_id"], back["timeout_s"],
            back["move_type"], back["max_speed"], back["rotation"]) == (
        x, y, a, rid, timeout, mtype, speed, rot)


@settings(max_examples=200, deadline=None)
@given(st.integers(-255, 255), st.integers(-255, 255), st.integers(0, 255))
def test_motor_roundtrip(left, right, ticks):
    cmd = codec.decode_motor_command(codec.encode_motor_timed(left, right, ticks * 10))
    assert cmd == dict(left=left, right=right, duration_ms=ticks * 10)


# -- mat <-> world ------------------------------------------------------------------------
def test_mat_frame_axes_and_centre():
    f = MatFrame()
    cx, cy = f.centre
    assert f.mat_to_world(cx, cy, 0) == pytest.approx((0.0, 0.0, 0.0))
    # +x on the mat is +x in the world; +y on the mat (down the print) is -y in the world
    x, y, _ = f.mat_to_world(cx + f.units_per_metre * 0.1, cy + f.units_per_metre * 0.2, 0)
    assert (x, y) == pytest.approx((0.1, -0.2))
    # mat angles are clockwise: 90 deg on the mat faces world -y
    assert f.mat_to_world(cx, cy, 90)[2] == pytest.approx(-math.pi / 2)
    assert f.world_half_extent == pytest.approx((0.45, 0.30))
    assert f.fits_sim_field(1.0) and not MatFrame(world_scale=3.0).fits_sim_field(1.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.45, 0.45), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi - 1e-6),
       st.floats(0.5, 3.0))
def test_mat_frame_roundtrip(x, y, h, scale):
    f = MatFrame(world_scale=scale)
    back = f.mat_to_world(*f.world_to_mat(x * scale, y * scale, h))
    assert back[:2] == pytest.approx((x * scale, y * scale), abs=1e-9)
    assert abs(wrap_angle(back[2] - h)) < 1e-9


def test_mat_frame_rejects_bad_config():
    with pytest.raises(ValueError, match="units_per_metre"):
        MatFrame(units_per_metre=0.0)
    with pytest.raises(ValueError, match="u16"):
        MatFrame(origin_x=65000.0)
