"""toio node as a real process over real DDS, fake cube backend (GATT bytes inside the node):
pose, a move, the 0.5 s watchdog, e-stop, tuning mode, a cube that goes silent, bad params."""
import math

import pytest

from ros_helpers import NodeProcess, spin_until

pytestmark = pytest.mark.ros

NS = "/robot3"


def _qos_latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Probe:
    def __init__(self, node, estop_topic):
        from owc_msgs.msg import MoveCommand, OwcFrame, RobotPose
        from std_msgs.msg import Bool, String

        self.node, self.poses, self.status, self.tuning = node, [], [], []
        node.create_subscription(RobotPose, f"{NS}/pose", self.poses.append, 50)
        node.create_subscription(String, f"{NS}/toio/status", lambda m: self.status.append(m.data),
                                 _qos_latched())
        node.create_subscription(String, f"{NS}/tuning/state",
                                 lambda m: self.tuning.append(m.data), _qos_latched())
        self.cmd = node.create_publisher(MoveCommand, f"{NS}/cmd", 10)
        self.estop = node.create_publisher(Bool, estop_topic, _qos_latched())
        self.tune = node.create_publisher(Bool, f"{NS}/tuning/start", 10)
        self.rx = node.create_publisher(OwcFrame, "/robot1/owc/rx", 10)
        self.MoveCommand, self.Bool, self.OwcFrame = MoveCommand, Bool, OwcFrame

    def spin(self, pred, timeout):
        return spin_until(self.node, pred, timeout)

    def last(self):
        return self.poses[-1]


def _stopped(proc):
    rc = proc.stop()
    assert rc == 0, proc.log_path.read_text()


def _start(tmp_path, **params):
    base = dict(backend="fake", estop_topic=f"/estop_{tmp_path.name[-12:]}",
                tuning_rx_topics="/robot1/owc/rx", tuning_dwell_s=0.3)
    base.update(params)
    return NodeProcess("owc_hw", "toio_node", namespace=NS, params=base, log_dir=tmp_path), base


def test_pose_move_watchdog_estop(ros_node, tmp_path):
    proc, params = _start(tmp_path, max_speed=40)
    probe = Probe(ros_node, params["estop_topic"])
    try:
        assert probe.spin(lambda: probe.poses and probe.last().valid, 20.0), proc.output()
        p0 = probe.last()
        assert (p0.robot_id, p0.x, p0.y) == (3, pytest.approx(0.0, abs=0.003),
                                             pytest.approx(0.0, abs=0.003))
        assert p0.header.frame_id == "world"
        assert probe.spin(lambda: "ok" in probe.status, 5.0), probe.status

        # one command, published once: the watchdog stops the cube 0.5 s later
        cmd = probe.MoveCommand(robot_id=3, theta=math.pi / 2, distance=0.25)
        cmd.header.stamp.sec = 7
        probe.cmd.publish(cmd)
        probe.spin(lambda: False, 1.5)
        p1 = probe.last()
        assert p1.view_direction == pytest.approx(math.pi / 2, abs=0.1)   # turned first
        assert 0.0 < p1.y < 0.2, p1                 # moved, stopped before reaching 0.25 m
        probe.spin(lambda: False, 0.5)
        assert probe.last().y == pytest.approx(p1.y, abs=0.005)           # still

        # re-published at 5 Hz: the same step is carried out to the end
        cmd.header.stamp.sec = 8
        cmd.theta, cmd.distance = -math.pi / 2, 0.15
        start_y = probe.last().y
        for _ in range(12):
            probe.cmd.publish(cmd)
            probe.spin(lambda: False, 0.2)
        assert probe.last().y == pytest.approx(start_y - 0.15, abs=0.03)

        # e-stop latches: a new command does nothing
        probe.estop.publish(probe.Bool(data=True))
        probe.spin(lambda: False, 0.3)
        cmd.header.stamp.sec, cmd.theta, cmd.distance = 9, 0.0, 0.2
        y_before, x_before = probe.last().y, probe.last().x
        for _ in range(5):
            probe.cmd.publish(cmd)
            probe.spin(lambda: False, 0.2)
        assert (probe.last().x, probe.last().y) == (pytest.approx(x_before, abs=0.005),
                                                    pytest.approx(y_before, abs=0.005))
    finally:
        _stopped(proc)


def test_tuning_mode_turns_20deg_until_rx_reports(ros_node, tmp_path):
    proc, params = _start(tmp_path)
    probe = Probe(ros_node, params["estop_topic"])
    try:
        assert probe.spin(lambda: probe.poses and probe.last().valid, 20.0), proc.output()
        probe.tune.publish(probe.Bool(data=True))
        assert probe.spin(lambda: any("step=3/18" in s for s in probe.tuning), 8.0), probe.tuning
        # the cube faces -60 deg in the world (20 deg steps, counter-clockwise from 0)
        probe.spin(lambda: False, 0.2)
        assert math.degrees(probe.last().view_direction) == pytest.approx(60.0, abs=6.0)
        probe.rx.publish(probe.OwcFrame(receiver_id=1, sender_id=3, crc_ok=True))
        assert probe.spin(lambda: probe.tuning and probe.tuning[-1].startswith("locked"), 5.0)
        held = probe.last().view_direction
        probe.spin(lambda: False, 1.0)
        assert probe.last().view_direction == pytest.approx(held, abs=0.02)  # stays put
    finally:
        _stopped(proc)


def test_silent_cube_reported_invalid_node_keeps_running(ros_node, tmp_path):
    # The fake cube falls silent 4 s after start: long enough for the probe's subscription to
    # match first on a loaded machine (with 1 s, a discovery slower than that saw no valid pose).
    proc, params = _start(tmp_path, fake_silent_after=4.0, pose_timeout=0.4)
    probe = Probe(ros_node, params["estop_topic"])
    try:
        assert probe.spin(lambda: probe.poses and probe.last().valid, 20.0), proc.output()
        assert probe.spin(lambda: any(s.startswith("silent") for s in probe.status), 8.0), \
            probe.status
        n = len(probe.poses)
        assert probe.spin(lambda: len(probe.poses) > n + 5, 3.0)      # still publishing
        assert not probe.last().valid
        assert proc.alive()
    finally:
        _stopped(proc)


@pytest.mark.parametrize("param,value", [("backend", "usb"), ("max_speed", 3),
                                         ("units_per_metre", 0.0)])
def test_bad_parameter_exits_with_its_name(tmp_path, ros_context, param, value):
    proc = NodeProcess("owc_hw", "toio_node", namespace=NS, log_dir=tmp_path,
                       params={"backend": "fake", param: value})
    assert proc.wait_exit(20) == 2, proc.output()
    assert param in proc.output()
