"""Drive one toio Core Cube safely: pose from ID notifications, moves as self-expiring 0x03
commands, a command watchdog, an e-stop, and a cube that stops answering.

Pure asyncio, no ROS. The cube is reached through a *GATT interface*: any object with the
methods of toio.py's `CubeInterface` (connect, disconnect, write(uuid, data, response),
register_notification_handler(uuid, handler), is_connect). toio.py's `BleCube` is one (the rig);
`owc_hw.toio_fake.FakeCube` is another (tests, demos). Bytes come from `owc_hw.toio_codec`.

Safety rules (shared RIG-FACTS.md, atinfinity/toio_ros2, ros2_controllers):
- every motion is a 0x03 move with a timeout of a few seconds, so the cube stops by itself if
  this process dies;
- a command is honoured for `cmd_timeout` (0.5 s) after the last `cmd` message that carried it;
  a repeat of the same command (same key) only extends that deadline, so a publisher keeps a
  step alive by re-publishing it and the cube stops within 0.5 s once it goes quiet;
- e-stop latches: stop now, ignore commands until released;
- no ID notification for `pose_timeout` s -> pose invalid and status "silent"; a BLE write that
  does not finish in `write_timeout` s is abandoned and reported; the loop keeps running.
"""
from __future__ import annotations

import asyncio
import enum
import math
import time
import uuid
from dataclasses import dataclass, replace
from typing import Callable, Hashable, Optional

from . import toio_codec as codec
from .mat_frame import MatFrame, wrap_angle

MOTOR = uuid.UUID(codec.MOTOR_UUID)
ID = uuid.UUID(codec.ID_UUID)


class Status(str, enum.Enum):
    CONNECTING = "connecting"
    OK = "ok"
    MAT_LOST = "mat_lost"        # the cube reports position ID missed
    SILENT = "silent"            # no notification for pose_timeout
    LINK_ERROR = "link_error"    # a write failed or timed out


@dataclass(frozen=True)
class DriverConfig:
    cmd_timeout: float = 0.5       # s a command is honoured after its last message
    pose_timeout: float = 1.0      # s without notification -> pose invalid
    write_timeout: float = 0.5     # s for one GATT write
    connect_timeout: float = 10.0  # s for connect (BLE scan + connect + version handshake)
    move_timeout_s: int = 3        # s, the cube's own expiry of a 0x03 move (1..255)
    max_speed: int = 80            # 0x03 max speed parameter (10..115)
    camera_offset: float = 0.0     # rad, camera / receiver direction minus body heading
    margin_m: float = 0.03         # m, targets are kept this far inside the field
    period: float = 0.05           # s, watchdog tick

    def __post_init__(self) -> None:
        for name in ("cmd_timeout", "pose_timeout", "write_timeout", "connect_timeout",
                     "period"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DriverConfig.{name} must be > 0")
        if not 1 <= self.move_timeout_s <= 255:
            raise ValueError("DriverConfig.move_timeout_s must be in 1..255 s")
        if not codec.MIN_TARGET_SPEED <= self.max_speed <= 255:
            raise ValueError("DriverConfig.max_speed must be in 10..255")


@dataclass(frozen=True)
class Pose:
    """World-frame pose (m, m, rad); valid False when the cube lost the mat or went silent."""

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    view_direction: float = 0.0
    valid: bool = False
    stamp: float = 0.0             # driver clock (s) of the notification


class ToioDriver:
    def __init__(self, interface, frame: MatFrame, cfg: DriverConfig = DriverConfig(),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.iface, self.frame, self.cfg, self.clock = interface, frame, cfg, clock
        self.pose = Pose()
        self.status = Status.CONNECTING
        self.last_error = ""
        self.write_errors = 0
        self.last_move_result: Optional[codec.MoveResponse] = None
        self.estop = False
        self.moving = False           # a 0x03 of ours may be running on the cube
        self._last_notify = -math.inf
        self._cmd_key: Optional[Hashable] = None
        self._cmd_deadline = -math.inf
        self._request_id = 0
        self.on_update: Optional[Callable[[], None]] = None  # called after pose/status change

    # -- connection -------------------------------------------------------------------------
    async def start(self) -> None:
        """Connect and subscribe; raises TimeoutError / ConnectionError with a clear message."""
        try:
            ok = await asyncio.wait_for(self.iface.connect(), self.cfg.connect_timeout)
        except asyncio.TimeoutError:
            raise TimeoutError(f"toio: no connection within {self.cfg.connect_timeout} s") from None
        if ok is False:
            raise ConnectionError("toio: the cube refused the connection")
        await self.iface.register_notification_handler(ID, self._on_id)
        await self.iface.register_notification_handler(MOTOR, self._on_motor)
        self._last_notify = self.clock()
        await self._write(codec.encode_stop())  # a fresh driver starts from standstill

    async def close(self) -> None:
        """Stop the cube (best effort) and disconnect."""
        await self._write(codec.encode_stop())
        try:
            await asyncio.wait_for(self.iface.disconnect(), self.cfg.write_timeout)
        except Exception:  # noqa: BLE001 - shutting down anyway; nothing else to do
            pass

    # -- notifications (called on the event loop by the interface) --------------------------
    def _on_id(self, _char, payload: bytearray) -> None:
        now = self.clock()
        self._last_notify = now
        try:
            msg = codec.decode_id(payload)
        except codec.CodecError as err:
            self._set(self.status, f"bad ID notification: {err}")
            return
        if isinstance(msg, codec.PositionId):
            x, y, heading = self.frame.mat_to_world(msg.x, msg.y, msg.angle)
            self.pose = Pose(x, y, heading, wrap_angle(heading + self.cfg.camera_offset),
                             True, now)
            if self.status in (Status.CONNECTING, Status.MAT_LOST, Status.SILENT):
                self._set(Status.OK, "")
        elif isinstance(msg, codec.PositionMissed):
            self.pose = replace(self.pose, valid=False, stamp=now)
            self.moving = False  # the cube stops its 0x03 itself when the ID is missed
            self._set(Status.MAT_LOST, "position ID missed: cube lifted or off the mat")
        self._updated()

    def _on_motor(self, _char, payload: bytearray) -> None:
        self._last_notify = self.clock()
        try:
            resp = codec.decode_motor(payload)
        except codec.CodecError:
            return
        if resp is not None and resp.request_id == self._request_id:
            self.last_move_result = resp
            self.moving = False

    # -- commands (call on the event loop) --------------------------------------------------
    def command(self, theta: float, distance: float, key: Hashable = None,
                stop: bool = False) -> Optional[bytes]:
        """Accept a move (theta rad world, distance m); returns the 0x03 bytes to send, if any.

        The same key again only refreshes the watchdog: the target planned from the first
        message stands, so a re-published command never stretches the move.
        """
        now = self.clock()
        if stop or self.estop:
            self._cmd_key, self._cmd_deadline = None, -math.inf
            return codec.encode_stop()
        if key is not None and key == self._cmd_key:
            self._cmd_deadline = now + self.cfg.cmd_timeout
            return None
        if not self.pose.valid:
            self._set(self.status, "command ignored: no valid mat position")
            return None
        self._cmd_key, self._cmd_deadline = key, now + self.cfg.cmd_timeout
        return self.plan(theta, distance)

    def plan(self, theta: float, distance: float) -> bytes:
        """0x03 bytes for: turn the view to theta, then go `distance` m along it."""
        p = self.pose
        tx, ty = self.frame.clamp_world(p.x + distance * math.cos(theta),
                                        p.y + distance * math.sin(theta), self.cfg.margin_m)
        heading = wrap_angle(theta - self.cfg.camera_offset)
        mx, my, mdeg = self.frame.world_to_mat(tx, ty, heading)
        self._request_id = (self._request_id + 1) % 256
        self.moving = True
        return codec.encode_move_to(round(mx), round(my), round(mdeg) % 360,
                                    request_id=self._request_id,
                                    timeout_s=self.cfg.move_timeout_s,
                                    move_type=codec.MoveType.ROTATE_THEN_MOVE,
                                    max_speed=self.cfg.max_speed)

    async def send_command(self, theta: float, distance: float, key: Hashable = None,
                           stop: bool = False) -> None:
        data = self.command(theta, distance, key, stop)
        if data is not None:
            await self._write(data)
            if data == codec.encode_stop():
                self.moving = False

    async def set_estop(self, active: bool) -> None:
        self.estop = bool(active)
        if self.estop:
            await self.send_command(0.0, 0.0, stop=True)

    async def write_raw(self, data: bytes) -> bool:
        """A motor payload of another planner (the tuning mode); marks a move in progress."""
        if self.estop:
            return False
        self.moving = data[:1] == b"\x03"
        return await self._write(data)

    # -- watchdog ---------------------------------------------------------------------------
    async def tick(self) -> None:
        """One watchdog step: command deadline, pose freshness."""
        now = self.clock()
        if self.moving and now > self._cmd_deadline:
            self._cmd_key = None
            if await self._write(codec.encode_stop()):
                self.moving = False
        if now - self._last_notify > self.cfg.pose_timeout:
            if self.pose.valid or self.status is not Status.SILENT:
                self.pose = replace(self.pose, valid=False)
                self._set(Status.SILENT, f"no notification from the cube for "
                                         f"{now - self._last_notify:.1f} s")
                self._updated()

    def keep_alive(self, seconds: float) -> None:
        """Let a planner other than `command` (the tuning mode) hold the watchdog open."""
        self._cmd_deadline = max(self._cmd_deadline, self.clock() + seconds)

    async def run(self, stop_event: asyncio.Event) -> None:
        while not stop_event.is_set():
            await self.tick()
            try:
                await asyncio.wait_for(stop_event.wait(), self.cfg.period)
            except asyncio.TimeoutError:
                pass

    # -- internals --------------------------------------------------------------------------
    async def _write(self, data: bytes) -> bool:
        try:
            await asyncio.wait_for(self.iface.write(MOTOR, data, False), self.cfg.write_timeout)
            if self.status is Status.LINK_ERROR:
                self._set(Status.OK if self.pose.valid else Status.SILENT, "")
            return True
        except (asyncio.TimeoutError, TimeoutError):
            err = f"write 0x{data[0]:02x} timed out after {self.cfg.write_timeout} s"
        except Exception as exc:  # noqa: BLE001 - a BLE stack raises many types; report any
            err = f"write 0x{data[0]:02x} failed: {type(exc).__name__}: {exc}"
        self.write_errors += 1
        self._set(Status.LINK_ERROR, err)
        self._updated()
        return False

    def _set(self, status: Status, message: str) -> None:
        self.status, self.last_error = status, message

    def _updated(self) -> None:
        if self.on_update is not None:
            self.on_update()
