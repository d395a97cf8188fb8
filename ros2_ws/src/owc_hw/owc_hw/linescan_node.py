"""Line-scan node, one per robot: ``camera/image`` (sensor_msgs/Image) -> ``scan`` (LineScan).

Takes the configured row (owc_hw.linescan_core), then the Sim2Real CNN when ``sim2real_model``
is set. ``LineScan.view_direction`` is the latest ``pose``'s (NaN before the first pose); the
header is the image's, so the stamp names the state the scan shows.
"""
from __future__ import annotations

import math

from owc_sim.node_params import declare, robot_index, run_node

from .linescan_core import LineScanner, LineScanParams


def make_node():
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from owc_msgs.msg import LineScan, RobotPose
    from sensor_msgs.msg import Image

    class LineScanNode(Node):
        def __init__(self) -> None:
            super().__init__("linescan")
            self.p = declare(self, LineScanParams)
            self.robot = robot_index(self, self.p.robot_id)
            self.scanner = LineScanner(self.p)
            self.view_dir = math.nan
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
            self.pub = self.create_publisher(LineScan, "scan", qos)
            self.create_subscription(Image, "camera/image", self.on_image, qos)
            self.create_subscription(RobotPose, "pose", self.on_pose, qos)
            self.LineScan = LineScan
            self.get_logger().info(f"robot {self.robot}: row {self.p.row}, sim2real "
                                   f"{self.p.sim2real_model or 'none'}")

        def on_pose(self, m) -> None:
            self.view_dir = m.view_direction

        def on_image(self, m) -> None:
            try:
                scan = self.scanner.scan(bytes(m.data), m.height, m.width, m.step, m.encoding)
            except ValueError as e:
                self.get_logger().warn(f"image dropped: {e}", throttle_duration_sec=5.0)
                return
            out = self.LineScan(robot_id=self.robot, fov=math.radians(self.p.fov_deg),
                                view_direction=float(self.view_dir), width=m.width,
                                rgb=scan.reshape(-1).tolist(),
                                sim2real_applied=self.scanner.sim2real is not None)
            out.header = m.header
            self.pub.publish(out)

    return LineScanNode()


def main() -> None:
    run_node(make_node, "linescan_node")


if __name__ == "__main__":
    main()
