"""Line scan <-> camera image rows, pure numpy (no ROS).

The sim node renders each robot's line scan into an ``rgb8`` image of ``height`` rows, every row
the same scan, so the line-scan node takes a row exactly as it does from the rig's camera.
Palette colours are multiples of 51/255, so float -> uint8 -> float is exact:
``row_to_scan(scan_to_rows(s, h), r) == s`` bit for bit for palette scans.
"""
from __future__ import annotations

import numpy as np


def scan_to_rows(scan, height: int) -> np.ndarray:
    """scan [W, 3] RGB in [0, 1] -> uint8 image [height, W, 3] (every row the scan)."""
    s = np.asarray(scan, dtype=np.float32)
    if s.ndim != 2 or s.shape[1] != 3:
        raise ValueError(f"scan must be [W, 3], got shape {s.shape}")
    if height < 1:
        raise ValueError(f"height must be >= 1, got {height}")
    row = np.clip(np.rint(s * 255.0), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(np.broadcast_to(row, (height, *row.shape)))


def row_to_scan(image: np.ndarray, row: int) -> np.ndarray:
    """uint8 image [H, W, 3] (rgb8) -> scan [W, 3] float32 in [0, 1] of row ``row``
    (negative counts from the bottom, as Python indexing).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be [H, W, 3], got shape {img.shape}")
    if not -img.shape[0] <= row < img.shape[0]:
        raise ValueError(f"row {row} outside an image of {img.shape[0]} rows")
    return img[row].astype(np.float32) / np.float32(255.0)


def image_array(data: bytes, height: int, width: int, step: int, encoding: str) -> np.ndarray:
    """sensor_msgs/Image fields -> [H, W, 3] uint8 RGB (rgb8 or bgr8)."""
    if encoding not in ("rgb8", "bgr8"):
        raise ValueError(f"image encoding {encoding!r}: the line-scan node reads rgb8 or bgr8")
    if step < 3 * width or len(data) < step * height:
        raise ValueError(f"image data of {len(data)} bytes does not fit {height} x {width} "
                         f"rows of step {step}")
    buf = np.frombuffer(data, dtype=np.uint8)[:step * height].reshape(height, step)
    img = buf[:, :3 * width].reshape(height, width, 3)
    return img[..., ::-1] if encoding == "bgr8" else img
