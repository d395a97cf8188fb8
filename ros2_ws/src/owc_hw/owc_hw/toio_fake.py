"""A fake toio Core Cube at the GATT-bytes level: a stand-in for toio.py's `BleCube`.

It has the methods of toio.py's `CubeInterface`, so both `ToioDriver` and toio.py's own
`ToioCoreCube(interface=FakeCube())` drive it. It parses the motor bytes it is sent, moves a
point on the mat (crude kinematics: the point of it is the protocol, not the physics), answers
0x03 moves with 0x83 responses, notifies 0x01 position IDs, and answers the protocol version
handshake on the configuration characteristic. Failure modes for tests:
  lift()        -> 0x03 "position ID missed" notifications
  go_silent()   -> no notifications, and every write hangs (a cube out of range / crashed)
"""
from __future__ import annotations

import asyncio
import math
import uuid
from typing import Callable, Dict, List, Optional, Tuple

from . import toio_codec as codec

MOTOR = uuid.UUID(codec.MOTOR_UUID)
ID = uuid.UUID(codec.ID_UUID)
CONFIG = uuid.UUID(codec.CONFIG_UUID)

UNITS_PER_S_PER_SPEED = 4.3   # roughly: speed 80 ~ 340 mat units/s (~0.47 m/s)
DEG_PER_S_PER_SPEED = 4.5     # roughly: speed 80 ~ 360 deg/s turning on the spot


class FakeCube:
    def __init__(self, x: float = 250.0, y: float = 250.0, angle: float = 0.0,
                 notify_period: float = 0.05, time_scale: float = 1.0) -> None:
        self.x, self.y, self.angle = x, y, angle     # mat units, degrees clockwise
        self.notify_period = notify_period
        self.time_scale = time_scale
        self.writes: List[Tuple[uuid.UUID, bytes]] = []   # every write, in order
        self.notified: List[Tuple[uuid.UUID, bytes]] = []
        self.on_mat, self.silent, self.connected = True, False, False
        self._handlers: Dict[uuid.UUID, Callable] = {}
        self._config = bytearray()
        self._wheels: Tuple[int, int] = (0, 0)
        self._wheels_until = math.inf
        self._target: Optional[dict] = None
        self._target_deadline = 0.0
        self._task: Optional[asyncio.Task] = None
        self._hang = asyncio.Event()

    # -- CubeInterface ---------------------------------------------------------------------
    async def __aenter__(self):
        await self.connect()
        return self

    async def __aexit__(self, exc_type, exc, tb):
        await self.disconnect()

    async def connect(self) -> bool:
        self.connected = True
        self._task = asyncio.get_running_loop().create_task(self._physics())
        return True

    async def disconnect(self) -> bool:
        self.connected = False
        if self._task is not None:
            self._task.cancel()
        return True

    def is_connect(self) -> bool:
        return self.connected

    async def read(self, char_uuid: uuid.UUID) -> bytearray:
        if char_uuid == CONFIG:
            return bytearray(self._config)
        if char_uuid == ID:
            return bytearray(self._id_payload())
        return bytearray()

    async def write(self, char_uuid: uuid.UUID, data, response: bool = False) -> None:
        if self.silent:
            await self._hang.wait()  # never set: the write hangs like a dead BLE link
        data = bytes(data)
        self.writes.append((char_uuid, data))
        if char_uuid == CONFIG and data[:1] == b"\x01":
            self._config = bytearray(b"\x81\x00" + b"2.4.0")
        elif char_uuid == MOTOR:
            self._motor(data)

    async def register_notification_handler(self, char_uuid: uuid.UUID, handler) -> bool:
        self._handlers[char_uuid] = handler
        return True

    async def unregister_notification_handler(self, char_uuid: uuid.UUID) -> bool:
        self._handlers.pop(char_uuid, None)
        return True

    # -- test controls ---------------------------------------------------------------------
    def lift(self) -> None:
        self.on_mat = False
        self._stop_all(codec.MoveResult.ID_MISSED)

    def place(self, x: float, y: float, angle: float) -> None:
        self.x, self.y, self.angle, self.on_mat = x, y, angle, True

    def go_silent(self) -> None:
        self.silent = True

    @property
    def running(self) -> bool:
        return self._wheels != (0, 0) or self._target is not None

    # -- internals -------------------------------------------------------------------------
    def _now(self) -> float:
        return asyncio.get_running_loop().time()

    def _motor(self, data: bytes) -> None:
        kind = data[0]
        if kind in (0x01, 0x02):
            cmd = codec.decode_motor_command(data)
            self._stop_all(codec.MoveResult.OVERWRITTEN)
            self._wheels = (cmd["left"], cmd["right"])
            self._wheels_until = (math.inf if cmd["duration_ms"] is None or cmd["duration_ms"] == 0
                                  else self._now() + cmd["duration_ms"] / 1000.0 / self.time_scale)
        elif kind == 0x03:
            cmd = codec.decode_move_to(data)
            self._stop_all(codec.MoveResult.OVERWRITTEN)
            self._target = cmd
            timeout = cmd["timeout_s"] or 10
            self._target_deadline = self._now() + timeout / self.time_scale

    def _stop_all(self, result: codec.MoveResult) -> None:
        self._wheels = (0, 0)
        if self._target is not None:
            self._notify(MOTOR, codec.encode_move_response(self._target["request_id"], result))
            self._target = None

    def _notify(self, char: uuid.UUID, payload: bytes) -> None:
        if self.silent:
            return
        self.notified.append((char, payload))
        handler = self._handlers.get(char)
        if handler is not None:
            result = handler(None, bytearray(payload))
            if asyncio.iscoroutine(result):
                asyncio.get_running_loop().create_task(result)

    def _id_payload(self) -> bytes:
        if not self.on_mat:
            return b"\x03"
        a = int(round(self.angle)) % 360
        pos = codec.PositionId(int(round(self.x)), int(round(self.y)), a,
                               int(round(self.x)), int(round(self.y)), a)
        return codec.encode_position_id(pos)

    async def _physics(self) -> None:
        last = self._now()
        while True:
            await asyncio.sleep(self.notify_period)
            now = self._now()
            dt, last = (now - last) * self.time_scale, now
            if self.on_mat:
                self._step(dt, now)
            self._notify(ID, self._id_payload())

    def _step(self, dt: float, now: float) -> None:
        if self._target is not None:
            if now > self._target_deadline:
                self._stop_all(codec.MoveResult.TIMEOUT)
            else:
                self._step_target(dt)
        elif self._wheels != (0, 0):
            if now > self._wheels_until:
                self._wheels = (0, 0)
                return
            left, right = self._wheels
            v = 0.5 * (left + right) * UNITS_PER_S_PER_SPEED
            w = (left - right) * DEG_PER_S_PER_SPEED * 0.5  # clockwise when left > right
            self.angle = (self.angle + w * dt) % 360.0
            self.x += v * dt * math.cos(math.radians(self.angle))
            self.y += v * dt * math.sin(math.radians(self.angle))

    def _turn_towards(self, goal: float, dt: float, speed: int) -> bool:
        err = (goal - self.angle + 180.0) % 360.0 - 180.0
        step = DEG_PER_S_PER_SPEED * speed * dt
        if abs(err) <= max(step, codec.ARRIVAL_DEG):
            self.angle = goal % 360.0
            return True
        self.angle = (self.angle + math.copysign(step, err)) % 360.0
        return False

    def _step_target(self, dt: float) -> None:
        t = self._target
        dx, dy = t["x"] - self.x, t["y"] - self.y
        dist = math.hypot(dx, dy)
        if dist > codec.ARRIVAL_UNITS:
            # rotate-then-move: face the target, then drive straight at it
            if not self._turn_towards(math.degrees(math.atan2(dy, dx)), dt, t["max_speed"]):
                return
            step = min(dist, UNITS_PER_S_PER_SPEED * t["max_speed"] * dt)
            self.x += dx / dist * step
            self.y += dy / dist * step
            return
        if self._turn_towards(float(t["angle_deg"]), dt, t["max_speed"]):
            self._target = None
            self._notify(MOTOR, codec.encode_move_response(t["request_id"], codec.MoveResult.DONE))
