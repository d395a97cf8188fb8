"""Topic-level: two nodes in separate processes exchange every owc_msgs type over real DDS."""
import math
from pathlib import Path

import pytest

from ros_helpers import NodeProcess, call_idempotent, spin_until

pytestmark = pytest.mark.ros


def _samples():
    from builtin_interfaces.msg import Time
    from owc_msgs import msg

    scan = msg.LineScan(robot_id=2, fov=math.radians(100), view_direction=-1.25, width=4,
                        rgb=[0.0, 0.2, 0.4, 0.6, 0.8, 1.0] * 2, sim2real_applied=True)
    scan.header.frame_id = "robot2/camera"
    scan.header.stamp = Time(sec=12, nanosec=500)
    beacon = msg.Beacon(sender_id=1, x=0.25, y=-0.5, view_direction=3.0,
                        topology=[True, False, True, False, False, True])
    frame = msg.OwcFrame(receiver_id=0, sender_id=1, seq=65535, state_stamp=Time(sec=3, nanosec=7),
                         x=0.25, y=-0.5, view_direction=3.0, topology=[False, True, True],
                         crc_ok=True, frames_ok=10, crc_errors=2, decode_errors=1)
    light = msg.OpticalSignal(robot_id=1, slot=2, chip_rate=4000.0, n_chips=6,
                              chips=[1, 0, 0, 1, 1, 0])
    pose = msg.RobotPose(robot_id=1, x=0.45, y=0.3, heading=0.5, view_direction=-0.5, valid=False)
    cmd = msg.MoveCommand(robot_id=1, theta=-3.1, distance=0.2, stop=True)
    status = msg.EpisodeStatus(task="simple_spread", episode=4, step=20, max_steps=20, done=True,
                               reward=[-1.5, -1.5, -1.5], covered_fraction=2 / 3, success=False,
                               landmark_x=[0.1, 0.2, 0.3], landmark_y=[-0.1, -0.2, -0.3])
    return {"LineScan": scan, "Beacon": beacon, "OwcFrame": frame, "OpticalSignal": light,
            "RobotPose": pose, "MoveCommand": cmd, "EpisodeStatus": status}


def test_every_owc_msgs_type_crosses_processes(ros_node, tmp_path):
    from owc_msgs.srv import ResetWorld
    from rclpy.serialization import serialize_message

    samples = _samples()
    received = {}
    pubs = {}
    for name, sample in samples.items():
        pubs[name] = ros_node.create_publisher(type(sample), f"in/{name}", 10)
        ros_node.create_subscription(type(sample), f"out/{name}",
                                     lambda m, n=name: received.setdefault(n, m), 10)
    echo = NodeProcess.script(Path(__file__).parent / "nodes" / "msg_echo.py", log_dir=tmp_path)
    try:
        client = ros_node.create_client(ResetWorld, "reset_world")
        assert client.wait_for_service(timeout_sec=15.0), echo.output()

        def publish_missing() -> bool:
            for name, pub in pubs.items():
                if name not in received:
                    pub.publish(samples[name])
            return len(received) == len(samples)

        assert spin_until(ros_node, publish_missing, timeout=15.0, period=0.1), (
            f"missing {set(samples) - set(received)}\n{echo.output()}")
        for name, sample in samples.items():
            # byte-equal CDR: every field, arrays included, came through intact
            assert serialize_message(received[name]) == serialize_message(sample), name
        assert list(received["OpticalSignal"].chips) == [1, 0, 0, 1, 1, 0]
        assert received["OwcFrame"].seq == 65535 and received["RobotPose"].valid is False

        request = ResetWorld.Request(seed=41, robot_x=[0.1, 0.2], robot_y=[0.3, 0.4],
                                     robot_view_direction=[0.0, 1.0])
        response = call_idempotent(ros_node, client, request, timeout=10.0)
        assert response is not None, echo.output()
        assert response.success and response.episode == 42
        assert response.message == "2 robots, seed 41"
    finally:
        assert echo.stop() == 0, echo.output()
