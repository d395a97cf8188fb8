"""Parameters of the toio node (one dataclass, validated at start) and the objects they build.

Kept apart from toio_node.py so they can be built and tested without ROS.
"""
from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import List, Optional

from owc_common.node_params import ParamError, check_choice, check_range

from .mat_frame import MatFrame, TOIO_UNITS_PER_METRE
from .toio_driver import DriverConfig
from .tuning import TuningConfig


@dataclass
class ToioNodeParams:
    robot_id: int = -1              # -1: K of the namespace /robotK
    cube_name: str = ""             # BLE name "toio-a9R" or its id "a9R"; "" = nearest cube
    backend: str = "ble"            # "ble" (toio.py over bleak) or "fake" (owc_hw.toio_fake)
    scan_timeout: float = 10.0      # s, BLE scan + connect; then retried every retry_s
    retry_s: float = 2.0            # s between connection attempts
    pose_rate_hz: float = 20.0      # pose publish rate
    frame_id: str = "world"
    # mat -> world (owc_hw.mat_frame): field's top-left corner on the mat, its size, the scale
    mat_origin_x: float = 45.0
    mat_origin_y: float = 45.0
    field_width_m: float = 0.90
    field_height_m: float = 0.60
    units_per_metre: float = TOIO_UNITS_PER_METRE
    world_scale: float = 1.0
    # safety / motion (owc_hw.toio_driver.DriverConfig)
    cmd_timeout: float = 0.5
    pose_timeout: float = 1.0
    write_timeout: float = 0.5
    move_timeout_s: int = 3
    max_speed: int = 80
    camera_offset: float = 0.0      # rad, camera direction minus body heading
    margin_m: float = 0.03
    estop_topic: str = "/estop"     # absolute: one e-stop for the whole rig
    # tuning mode (owc_hw.tuning): started by True on tuning/start
    tuning_step_deg: float = 20.0
    tuning_dwell_s: float = 0.5
    tuning_rx_topics: str = ""      # comma-separated other robots' owc/rx, e.g. /robot1/owc/rx
    # fake backend only: start pose on the mat, and seconds until it stops answering (0: never)
    fake_x: float = -1.0            # mat units; -1 = the field centre
    fake_y: float = -1.0
    fake_angle: float = 0.0
    fake_silent_after: float = 0.0

    def __post_init__(self) -> None:
        check_choice("backend", self.backend, ("ble", "fake"))
        for name in ("scan_timeout", "retry_s", "pose_rate_hz", "cmd_timeout", "pose_timeout",
                     "write_timeout", "tuning_dwell_s"):
            check_range(name, getattr(self, name), 0.0, low_open=True)
        check_range("move_timeout_s", self.move_timeout_s, 1, 255)
        check_range("max_speed", self.max_speed, 10, 255)
        check_range("tuning_step_deg", self.tuning_step_deg, 0.0, 180.0, low_open=True)
        check_range("fake_silent_after", self.fake_silent_after, 0.0)
        if not self.estop_topic:
            raise ParamError("parameter 'estop_topic' = '': allowed a topic name")
        try:
            self.frame()
        except ValueError as e:
            raise ParamError(f"mat frame parameters (mat_origin_*, field_*, units_per_metre, "
                             f"world_scale): {e}") from e

    @property
    def rx_topics(self) -> List[str]:
        return [t.strip() for t in self.tuning_rx_topics.split(",") if t.strip()]

    def frame(self) -> MatFrame:
        return MatFrame(self.mat_origin_x, self.mat_origin_y, self.field_width_m,
                        self.field_height_m, self.units_per_metre, self.world_scale)

    def driver_config(self) -> DriverConfig:
        return DriverConfig(cmd_timeout=self.cmd_timeout, pose_timeout=self.pose_timeout,
                            write_timeout=self.write_timeout,
                            connect_timeout=self.scan_timeout,
                            move_timeout_s=self.move_timeout_s, max_speed=self.max_speed,
                            camera_offset=self.camera_offset, margin_m=self.margin_m)

    def tuning_config(self) -> TuningConfig:
        return TuningConfig(step_deg=self.tuning_step_deg, dwell_s=self.tuning_dwell_s)

    def interface(self):
        """The GATT interface of the chosen backend (not yet connected)."""
        if self.backend == "fake":
            from .toio_fake import FakeCube

            cx, cy = self.frame().centre
            return FakeCube(cx if self.fake_x < 0 else self.fake_x,
                            cy if self.fake_y < 0 else self.fake_y, self.fake_angle)
        return BleInterface(self.cube_name, self.scan_timeout)


class BleInterface:
    """toio.py's BleCube, found by name on first connect; same methods as CubeInterface."""

    def __init__(self, name: str, timeout: float) -> None:
        self.name, self.timeout = name, timeout
        self.cube = None

    async def connect(self) -> bool:
        try:
            from toio.scanner import UniversalBleScanner
        except ImportError as e:
            raise ConnectionError(f"toio.py is not installed ({e}): pip install --no-deps "
                                  "toio-py==1.1.0 bleak (see docs/RIG.md)") from e
        if self.cube is None:
            scanner = UniversalBleScanner()
            cube_id = self.name.split("-")[-1] if self.name else None
            found = await (scanner.scan_with_id({cube_id}, timeout=self.timeout) if cube_id
                           else scanner.scan(1, timeout=self.timeout))
            if not found:
                raise ConnectionError(f"no toio cube {self.name or '(any)'} found in "
                                      f"{self.timeout} s of BLE scan")
            self.cube = found[0].interface
        return await self.cube.connect()

    def __getattr__(self, name: str):
        # write / read / register_notification_handler / disconnect / is_connect
        if self.__dict__.get("cube") is None:
            raise ConnectionError("toio cube not connected")
        return getattr(self.cube, name)


def schedule_silence(cube, after: Optional[float]) -> None:
    """Fake backend: make the cube stop answering `after` s from now (the failure test)."""
    if after:
        asyncio.get_running_loop().call_later(after, cube.go_silent)
