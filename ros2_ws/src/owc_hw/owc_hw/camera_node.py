"""Camera driver node, one per robot: frames of a camera (or a recording) on `camera/image`.

  camera/image   sensor_msgs/Image, rgb8, at rate_hz

The source (owc_hw.camera_source) is a V4L2 device index or path, a video file / image
sequence, or "picamera2" on a Raspberry Pi. A source that cannot give a frame stops the node
at start (exit 2, the message names the source); the end of a file with loop:=false ends it
cleanly (exit 0); a device that drops frames later is reported and retried. A frame that is
not [H, W, 3] uint8 is dropped and counted on ``diagnostics`` (the node has no input topics).
"""
from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import Image

from owc_common import validate as v
from owc_common.node_io import Guard, steady_clock
from owc_common.node_params import Finished, ParamError, declare, run_node

from .camera_source import CameraError, CameraNodeParams, open_source


class CameraNode(Node):
    """Frames of one camera source on camera/image at rate_hz."""

    def __init__(self) -> None:
        super().__init__("camera")
        self.p = declare(self, CameraNodeParams)
        try:
            self.source = open_source(self.p.config())
        except CameraError as e:
            raise ParamError(f"parameter 'source' = {self.p.source!r}: {e}") from e
        self.pub = self.create_publisher(Image, "camera/image", 10)
        self.guard = Guard(self)
        self.count = 0
        self.create_timer(1.0 / self.p.rate_hz, self.tick, clock=steady_clock())
        self.get_logger().info(f"camera {self.p.source!r} at {self.p.rate_hz} Hz")

    def tick(self) -> None:
        try:
            frame = self.source.read()
        except CameraError as e:
            if not self.source_is_device():
                self.get_logger().info(f"{e}: done")
                raise Finished(str(e)) from e
            self.get_logger().warn(str(e), throttle_duration_sec=5.0)
            return
        frame = self.guard.take("source", v.check_rgb_frame, frame)
        if frame is None:
            return
        h, w, _ = frame.shape
        msg = Image(height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3,
                    data=frame.tobytes())
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.p.frame_id
        self.pub.publish(msg)
        self.count += 1

    def source_is_device(self) -> bool:
        s = self.p.source
        return s.isdigit() or s.startswith("/dev/") or s.startswith("picamera2")

    def close(self) -> None:
        self.source.close()


def main() -> None:
    run_node(CameraNode, "camera_node")


if __name__ == "__main__":
    main()
