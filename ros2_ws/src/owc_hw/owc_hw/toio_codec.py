"""toio Core Cube BLE payloads as bytes: motor commands out, ID and motor notifications in.

Pure (no BLE, no toio.py): the toio driver writes these bytes through any CubeInterface, and
the tests pin them to the byte vectors of the toio spec. Little-endian throughout.

Motor characteristic (10B20102-...):
  0x01 motor control          01 01 dir speed 02 dir speed              (runs until replaced)
  0x02 timed motor control    01 01 dir speed 02 dir speed duration     (10 ms units, self-stops)
  0x03 move to target         03 id timeout type max_speed change 00 X Y angle
  0x83 response to 0x03       83 id code
ID characteristic (10B20101-...):
  0x01 position ID            01 cx cy cangle sx sy sangle  (u16 each)
  0x02 standard ID            02 value(u32) angle(u16)
  0x03 position ID missed     03 (cube lifted or off the mat)
  0x04 standard ID missed     04
"""
from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from typing import Optional, Union

MOTOR_UUID = "10b20102-5b3b-4571-9508-cf3efcd7bbae"
ID_UUID = "10b20101-5b3b-4571-9508-cf3efcd7bbae"
CONFIG_UUID = "10b201ff-5b3b-4571-9508-cf3efcd7bbae"

MAX_SPEED = 115          # the spec's top motor speed parameter; larger values saturate
MIN_TARGET_SPEED = 10    # 0x03 max_speed below 10 is "bad parameters"
ARRIVAL_UNITS = 15       # 0x03 counts as arrived within 15 mat units ...
ARRIVAL_DEG = 4          # ... and 4 degrees


class CodecError(ValueError):
    """A payload that is not a well-formed toio message (wrong length or type byte)."""


class MoveType(enum.IntEnum):
    ROTATE_WHILE_MOVING = 0
    ROTATE_WHILE_MOVING_NO_REVERSE = 1
    ROTATE_THEN_MOVE = 2          # the paper's action: turn to theta, then go straight


class RotationMode(enum.IntEnum):
    """Top 3 bits of the 0x03 angle field: how the final angle is reached."""

    ABSOLUTE_SHORTEST = 0
    ABSOLUTE_POSITIVE = 1
    ABSOLUTE_NEGATIVE = 2
    RELATIVE_POSITIVE = 3
    RELATIVE_NEGATIVE = 4
    NO_ROTATION = 5
    SAME_AS_WRITING = 6


class MoveResult(enum.IntEnum):
    DONE = 0
    TIMEOUT = 1
    ID_MISSED = 2
    BAD_PARAMETERS = 3
    INVALID_STATE = 4
    OVERWRITTEN = 5
    NOT_SUPPORTED = 6


def _speed(value: int) -> tuple:
    """Signed speed -> (direction byte, magnitude byte); 1 = forward, 2 = backward."""
    if not isinstance(value, int):
        raise TypeError(f"motor speed must be an int, got {type(value).__name__}")
    if not -255 <= value <= 255:
        raise ValueError(f"motor speed {value} outside [-255, 255]")
    return (1, value) if value >= 0 else (2, -value)


def encode_motor(left: int, right: int) -> bytes:
    """0x01: run both motors until another command (use only to stop: it never expires)."""
    return bytes((0x01, 0x01, *_speed(left), 0x02, *_speed(right)))


def encode_motor_timed(left: int, right: int, duration_ms: int) -> bytes:
    """0x02: run both motors for duration_ms (10 ms units, 10..2550 ms), then the cube stops."""
    if not 0 <= duration_ms <= 2550:
        raise ValueError(f"duration {duration_ms} ms outside [0, 2550] (one byte of 10 ms)")
    return bytes((0x02, 0x01, *_speed(left), 0x02, *_speed(right), duration_ms // 10))


def encode_stop() -> bytes:
    """Both motors at 0: also overrides (and so cancels) a running 0x03 move."""
    return encode_motor(0, 0)


def encode_move_to(x: int, y: int, angle_deg: int, *, request_id: int = 0, timeout_s: int = 5,
                   move_type: MoveType = MoveType.ROTATE_THEN_MOVE, max_speed: int = 80,
                   speed_change: int = 0,
                   rotation: RotationMode = RotationMode.ABSOLUTE_SHORTEST) -> bytes:
    """0x03 move to (x, y) mat units, ending at angle_deg (0..8191, low 13 bits).

    timeout_s 1..255 bounds how long the cube tries before it stops itself (0 would mean the
    cube's default of 10 s, which we never send: every command must expire soon).
    """
    for name, value, low, high in (("x", x, 0, 0xFFFF), ("y", y, 0, 0xFFFF),
                                   ("angle_deg", angle_deg, 0, 0x1FFF),
                                   ("request_id", request_id, 0, 255),
                                   ("timeout_s", timeout_s, 1, 255),
                                   ("max_speed", max_speed, MIN_TARGET_SPEED, 255),
                                   ("speed_change", speed_change, 0, 3)):
        if not low <= int(value) <= high:
            raise ValueError(f"move_to {name}={value} outside [{low}, {high}]")
    angle_field = (int(angle_deg) & 0x1FFF) | (int(rotation) << 13)
    return struct.pack("<BBBBBBBHHH", 0x03, request_id, timeout_s, int(move_type), max_speed,
                       speed_change, 0x00, int(x), int(y), angle_field)


@dataclass(frozen=True)
class PositionId:
    """Cube centre and sensor position on the mat: mat units, degrees (clockwise, 0..359)."""

    x: int
    y: int
    angle: int
    sensor_x: int
    sensor_y: int
    sensor_angle: int


@dataclass(frozen=True)
class PositionMissed:
    """The cube lost the mat (lifted, or driven off the printed area)."""


@dataclass(frozen=True)
class StandardId:
    value: int
    angle: int


@dataclass(frozen=True)
class StandardIdMissed:
    pass


@dataclass(frozen=True)
class MoveResponse:
    request_id: int
    result: Union[MoveResult, int]   # an int where the cube sent a code newer than this table

    @property
    def ok(self) -> bool:
        return self.result == MoveResult.DONE


IdMessage = Union[PositionId, PositionMissed, StandardId, StandardIdMissed]

_POSITION = struct.Struct("<BHHHHHH")
_STANDARD = struct.Struct("<BIH")


def _need(payload: bytes, size: int, what: str) -> None:
    if len(payload) < size:
        raise CodecError(f"{what}: {len(payload)} bytes, need {size}: {bytes(payload).hex(' ')}")


def decode_id(payload: Union[bytes, bytearray]) -> IdMessage:
    """An ID characteristic notification -> PositionId / PositionMissed / StandardId(...)."""
    payload = bytes(payload)
    _need(payload, 1, "ID notification")
    kind = payload[0]
    if kind == 0x01:
        _need(payload, _POSITION.size, "position ID")
        _, *fields = _POSITION.unpack_from(payload)
        return PositionId(*fields)
    if kind == 0x02:
        _need(payload, _STANDARD.size, "standard ID")
        _, value, angle = _STANDARD.unpack_from(payload)
        return StandardId(value, angle)
    if kind == 0x03:
        return PositionMissed()
    if kind == 0x04:
        return StandardIdMissed()
    raise CodecError(f"ID notification: unknown type 0x{kind:02x}")


def decode_motor(payload: Union[bytes, bytearray]) -> Optional[MoveResponse]:
    """A motor characteristic notification -> MoveResponse for 0x83 / 0x84; None for others
    (e.g. 0xe0 motor speed reports, which the driver does not use).
    """
    payload = bytes(payload)
    _need(payload, 1, "motor notification")
    if payload[0] not in (0x83, 0x84):
        return None
    _need(payload, 3, "move response")
    code = payload[2]
    result = MoveResult(code) if code in MoveResult._value2member_map_ else code
    return MoveResponse(request_id=payload[1], result=result)


def encode_position_id(pos: PositionId) -> bytes:
    """Inverse of decode_id for 0x01 (the fake cube and the tests send these)."""
    return _POSITION.pack(0x01, pos.x, pos.y, pos.angle, pos.sensor_x, pos.sensor_y,
                          pos.sensor_angle)


def encode_move_response(request_id: int, result: int) -> bytes:
    return bytes((0x83, request_id & 0xFF, result & 0xFF))


def decode_move_to(payload: Union[bytes, bytearray]) -> dict:
    """Parse a 0x03 command (the fake cube executes what the driver wrote)."""
    payload = bytes(payload)
    _need(payload, 13, "move_to command")
    (_, request_id, timeout_s, move_type, max_speed, speed_change, _, x, y,
     angle_field) = struct.unpack_from("<BBBBBBBHHH", payload)
    return {"request_id": request_id, "timeout_s": timeout_s, "move_type": move_type,
            "max_speed": max_speed, "speed_change": speed_change, "x": x, "y": y,
            "angle_deg": angle_field & 0x1FFF, "rotation": angle_field >> 13}


def decode_motor_command(payload: Union[bytes, bytearray]) -> dict:
    """Parse 0x01 / 0x02 (signed speeds; duration_ms None for 0x01)."""
    payload = bytes(payload)
    _need(payload, 7, "motor command")
    kind = payload[0]
    if kind not in (0x01, 0x02) or payload[1] != 0x01 or payload[4] != 0x02:
        raise CodecError(f"not a motor command: {payload.hex(' ')}")

    def signed(direction: int, speed: int) -> int:
        if direction not in (1, 2):
            raise CodecError(f"motor direction {direction} is neither 1 nor 2")
        return speed if direction == 1 else -speed

    out = {"left": signed(payload[2], payload[3]), "right": signed(payload[5], payload[6]),
           "duration_ms": None}
    if kind == 0x02:
        _need(payload, 8, "timed motor command")
        out["duration_ms"] = payload[7] * 10
    return out
