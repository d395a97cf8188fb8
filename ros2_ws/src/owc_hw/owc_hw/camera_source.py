"""Camera frames as RGB uint8 arrays from OpenCV or picamera2, pure (no ROS).

A source is named by one string:
  "0", "1", ...        a V4L2 device index (USB camera)
  "/dev/video0"        a V4L2 device path
  "run.avi", "f_%03d.png"   a video file or image sequence (replays a recording; loops if asked)
  "picamera2", "picamera2:1"  a CSI camera through libcamera (Raspberry Pi); OpenCV's V4L2 path
                       does not open those (shared RIG-FACTS.md)
`open_source` fails at once with CameraError naming the source when it cannot deliver a frame,
so a node with a bad source stops at start instead of publishing nothing.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Optional, Protocol

import numpy as np

from owc_common.node_params import ParamError, check_range


class CameraError(RuntimeError):
    """The source cannot be opened or stopped delivering frames."""


class FrameSource(Protocol):
    def read(self) -> np.ndarray: ...     # [H, W, 3] uint8 RGB; raises CameraError
    def close(self) -> None: ...


@dataclass(frozen=True)
class CameraConfig:
    source: str = "0"
    width: int = 0          # 0: the source's own size; else resize (or request, for devices)
    height: int = 0
    loop: bool = True       # video files: start again at the end instead of stopping

    def __post_init__(self) -> None:
        if not self.source:
            raise ValueError("CameraConfig.source is empty: give a device index, a path or "
                             "'picamera2'")
        if self.width < 0 or self.height < 0 or (self.width == 0) != (self.height == 0):
            raise ValueError(f"CameraConfig width/height = {self.width}x{self.height}: both 0 "
                             "(native) or both > 0")


def _resize(frame: np.ndarray, width: int, height: int) -> np.ndarray:
    if width and (frame.shape[1], frame.shape[0]) != (width, height):
        import cv2

        frame = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(frame)


class OpenCvSource:
    def __init__(self, cfg: CameraConfig) -> None:
        import cv2

        self.cfg, self.cv2 = cfg, cv2
        self.is_device = cfg.source.isdigit() or cfg.source.startswith("/dev/video")
        if not self.is_device and "%" not in cfg.source and not os.path.isfile(cfg.source):
            raise CameraError(f"camera source {cfg.source!r}: no such file or device")
        target = int(cfg.source) if cfg.source.isdigit() else cfg.source
        self.cap = (cv2.VideoCapture(target, cv2.CAP_V4L2) if self.is_device
                    else cv2.VideoCapture(target))
        if not self.cap.isOpened():
            raise CameraError(f"camera source {cfg.source!r}: OpenCV could not open it")
        if self.is_device and cfg.width:
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, cfg.width)
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cfg.height)
        self.frames = 0

    def read(self) -> np.ndarray:
        ok, bgr = self.cap.read()
        if not ok and not self.is_device and self.cfg.loop and self.frames > 0:
            self.cap.set(self.cv2.CAP_PROP_POS_FRAMES, 0)   # end of the recording: replay
            ok, bgr = self.cap.read()
        if not ok or bgr is None:
            what = "device gave no frame" if self.is_device else "end of file or unreadable"
            raise CameraError(f"camera source {self.cfg.source!r}: {what} after "
                              f"{self.frames} frames")
        self.frames += 1
        if bgr.ndim == 2:
            bgr = self.cv2.cvtColor(bgr, self.cv2.COLOR_GRAY2BGR)
        return _resize(self.cv2.cvtColor(bgr, self.cv2.COLOR_BGR2RGB), self.cfg.width,
                       self.cfg.height)

    def close(self) -> None:
        self.cap.release()


class PiCameraSource:
    """picamera2 (apt python3-picamera2 on Raspberry Pi OS); imported only when asked for."""

    def __init__(self, cfg: CameraConfig, index: int) -> None:
        try:
            from picamera2 import Picamera2
        except ImportError as e:
            raise CameraError(f"camera source {cfg.source!r}: picamera2 is not installed "
                              f"({e}); on a Raspberry Pi: apt-get install python3-picamera2")
        self.cfg = cfg
        try:
            self.cam = Picamera2(index)
            size = (cfg.width, cfg.height) if cfg.width else None
            # "RGB888" in libcamera's naming is B,G,R in memory; BGR888 gives R,G,B arrays
            main = {"format": "BGR888", **({"size": size} if size else {})}
            self.cam.configure(self.cam.create_video_configuration(main=main))
            self.cam.start()
        except Exception as e:  # noqa: BLE001 - libcamera raises assorted types
            raise CameraError(f"camera source {cfg.source!r}: picamera2 failed: {e}") from e

    def read(self) -> np.ndarray:
        frame = self.cam.capture_array("main")
        return _resize(np.asarray(frame)[..., :3], self.cfg.width, self.cfg.height)

    def close(self) -> None:
        self.cam.stop()
        self.cam.close()


def open_source(cfg: CameraConfig) -> FrameSource:
    """Open and check the source: one frame is read now, so failures surface at start."""
    m = re.fullmatch(r"picamera2(?::(\d+))?", cfg.source)
    source: FrameSource = (PiCameraSource(cfg, int(m.group(1) or 0)) if m
                           else OpenCvSource(cfg))
    first: Optional[np.ndarray] = source.read()
    if first.ndim != 3 or first.shape[2] != 3 or first.dtype != np.uint8:
        source.close()
        raise CameraError(f"camera source {cfg.source!r}: frames of shape {first.shape} "
                          f"{first.dtype}, expected [H, W, 3] uint8")
    return _Primed(source, first)


class _Primed:
    """Hands out the frame read by open_source first, so no frame of a file is skipped."""

    def __init__(self, inner: FrameSource, first: np.ndarray) -> None:
        self.inner, self.first = inner, first

    def read(self) -> np.ndarray:
        if self.first is not None:
            frame, self.first = self.first, None
            return frame
        return self.inner.read()

    def close(self) -> None:
        self.inner.close()


@dataclass
class CameraNodeParams:
    source: str = "0"          # device index, /dev/videoN, a file, or picamera2[:N]
    rate_hz: float = 10.0      # publish rate; a file is replayed at this rate, not its own
    width: int = 0             # 0 = native size; else frames are resized to width x height
    height: int = 0
    loop: bool = True          # replay a file from the start at its end
    frame_id: str = "camera"

    def __post_init__(self) -> None:
        check_range("rate_hz", self.rate_hz, 0.0, 1000.0, low_open=True)
        check_range("width", self.width, 0)
        check_range("height", self.height, 0)
        try:
            self.config()
        except ValueError as e:
            raise ParamError(f"parameter 'source'/'width'/'height': {e}") from e

    def config(self) -> CameraConfig:
        return CameraConfig(self.source, self.width, self.height, self.loop)
