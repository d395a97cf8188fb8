"""Camera image -> line scan, pure (no ROS): take the configured row, then the Sim2Real CNN
when a model is configured (the rig; the sim twin renders sim colours and needs none).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from owc_common.image_codec import image_array, row_to_scan
from owc_common.node_params import ParamError, check_range
from owc_common.world import CameraFov

Sim2Real = Callable[[np.ndarray], np.ndarray]  # scan [W, 3] real -> [W, 3] sim-like


@dataclass
class LineScanParams(CameraFov):
    # fov_deg (owc_common.world.CameraFov): written into LineScan.fov
    robot_id: int = -1            # -1: K of the namespace /robotK
    row: int = -1                 # image row that holds the scan; -1 = the middle row
    sim2real_model: str = ""      # Sim2Real model file; "" = none (sim twin)
    # the policy's checkpoint: fov_deg from its world (it must agree when set too); "" = fov_deg
    # as given
    checkpoint: str = ""

    def __post_init__(self) -> None:
        check_range("fov_deg", self.fov_deg, 0.0, 360.0, low_open=True)
        check_range("row", self.row, -1)
        if self.sim2real_model and not Path(self.sim2real_model).is_file():
            raise ParamError(f"parameter 'sim2real_model' = {self.sim2real_model!r}: no such "
                             "file; allowed a Sim2Real model file or '' (none)")


def load_sim2real(path: str) -> Optional[Sim2Real]:
    """The Sim2Real mapping of a model file (owc_hw.sim2real), or None for ''."""
    if not path:
        return None
    try:
        from owc_hw import sim2real
    except ImportError as e:
        raise ParamError(f"parameter 'sim2real_model' = {path!r}: owc_hw.sim2real is not "
                         f"available ({e}); allowed '' until it is") from e
    loader = getattr(sim2real, "load_model", None) or getattr(sim2real, "load", None)
    if loader is None:
        raise ParamError("parameter 'sim2real_model': owc_hw.sim2real has no load_model()")
    try:
        return loader(path)
    except ValueError as e:  # Sim2RealFormatError: garbage, damaged, other version
        raise ParamError(f"parameter 'sim2real_model' = {path!r}: {e}; allowed a Sim2Real "
                         "model file written by owc_hw.sim2real train, or '' (none)") from e


class LineScanner:
    def __init__(self, params: LineScanParams) -> None:
        self.p = params
        self.sim2real = load_sim2real(params.sim2real_model)

    def scan(self, data: bytes, height: int, width: int, step: int, encoding: str) -> np.ndarray:
        """Image fields -> scan [W, 3] float32 in [0, 1] (sim-like after Sim2Real)."""
        img = image_array(data, height, width, step, encoding)
        row = height // 2 if self.p.row < 0 else self.p.row
        scan = row_to_scan(img, row)
        if self.sim2real is not None:
            scan = np.clip(np.asarray(self.sim2real(scan), np.float32).reshape(width, 3), 0, 1)
        return scan
