"""Line-scan node, one per robot: ``camera/image`` (sensor_msgs/Image) -> ``scan`` (LineScan).

Takes the configured row (owc_hw.linescan_core), then the Sim2Real CNN when ``sim2real_model``
is set. ``LineScan.fov`` is ``fov_deg``; given ``checkpoint``, that is the checkpoint's FOV, and
a ``fov_deg`` set that disagrees (the rig's camera) is refused at start (owc_common.world).
``LineScan.view_direction`` is the latest ``pose``'s (0 before the first pose: nothing
non-finite leaves a node); the header is the image's, so the stamp names the state the scan
shows. Images and poses are checked (owc_common.validate); a bad one is dropped and counted on
``diagnostics``, and so is a scan the Sim2Real model makes non-finite.
"""
from __future__ import annotations

import math

import numpy as np
from owc_msgs.msg import LineScan, RobotPose
from rclpy.node import Node
from sensor_msgs.msg import Image

from owc_common import validate as v
from owc_common.node_io import Guard
from owc_common.node_params import declare, robot_index, run_node
from owc_common.qos import graph_qos

from .linescan_core import LineScanParams, LineScanner


class LineScanNode(Node):
    """One robot's camera row -> LineScan (fov from its parameter or its checkpoint's world)."""

    def __init__(self) -> None:
        super().__init__("linescan")
        self.p = declare(self, LineScanParams, world=True)
        self.robot = robot_index(self, self.p.robot_id)
        self.scanner = LineScanner(self.p)
        self.view_dir = 0.0
        self.guard = Guard(self)
        self.pub = self.create_publisher(LineScan, "scan", graph_qos())
        self.guard.subscribe(Image, "camera/image", self.on_image)
        self.guard.subscribe(RobotPose, "pose", self.on_pose)
        self.get_logger().info(f"robot {self.robot}: row {self.p.row}, fov {self.p.fov_deg:g} "
                               f"deg, sim2real {self.p.sim2real_model or 'none'}")

    def on_pose(self, m) -> None:
        vd = self.guard.take("pose", v.check_view_direction, m, self.robot)
        if vd is not None:
            self.view_dir = vd

    def on_image(self, m) -> None:
        if self.guard.take("camera/image", v.check_image, m, self.p.row) is None:
            return
        try:
            scan = self.scanner.scan(bytes(m.data), m.height, m.width, m.step, m.encoding)
        except ValueError as e:        # what image_codec refuses beyond the checks
            return self.guard.drop("camera/image", "data", str(e))
        if not np.isfinite(scan).all():
            return self.guard.drop("out/scan", "rgb", "Sim2Real gave a non-finite scan")
        out = LineScan(robot_id=self.robot, fov=math.radians(self.p.fov_deg),
                       view_direction=float(self.view_dir), width=m.width,
                       rgb=scan.reshape(-1).tolist(),
                       sim2real_applied=self.scanner.sim2real is not None)
        out.header = m.header
        self.pub.publish(out)


def main() -> None:
    run_node(LineScanNode, "linescan_node")


if __name__ == "__main__":
    main()
