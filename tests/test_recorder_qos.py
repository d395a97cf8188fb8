"""Recorder (issue 10): each topic is subscribed with the QoS its publishers offer, so a latched
(transient_local) message published before the recorder joined is in the MCAP file, and a best
effort publisher is recorded too; over real DDS between processes."""
import time

import pytest

from owc_bringup.mcap_record import subscription_qos
from ros_helpers import NodeProcess, spin_until

pytestmark = pytest.mark.ros


def test_subscription_qos_is_what_every_publisher_can_serve():
    assert subscription_qos([("reliable", "transient_local")]) == ("reliable", "transient_local")
    assert subscription_qos([("reliable", "transient_local"), ("reliable", "volatile")]) == \
        ("reliable", "volatile")
    assert subscription_qos([("best_effort", "volatile"), ("reliable", "volatile")]) == \
        ("best_effort", "volatile")
    with pytest.raises(ValueError, match="no publishers"):
        subscription_qos([])


def test_latched_and_best_effort_topics_are_recorded(ros_node, tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    latched = ros_node.create_publisher(
        String, "/test_rec/latched",
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    lossy = ros_node.create_publisher(
        String, "/test_rec/lossy", QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    latched.publish(String(data="links-before-recorder"))  # once, before the recorder exists
    path = tmp_path / "rec.mcap"
    rec = NodeProcess("owc_bringup", "recorder_node", log_dir=tmp_path, params={"path": str(path)})
    try:
        def subscribed():
            return all(ros_node.count_subscribers(t) > 0
                       for t in ("/test_rec/latched", "/test_rec/lossy"))
        assert spin_until(ros_node, subscribed, timeout=30.0), rec.output()[-2000:]
        for k in range(20):  # best effort after the match; a few may be lost, not all
            lossy.publish(String(data=f"lossy-{k}"))
            spin_until(ros_node, lambda: False, timeout=0.02)
        time.sleep(0.5)
    finally:
        assert rec.stop(timeout=10.0) == 0, rec.output()[-2000:]
    got = {}
    for m in read_ros2_messages(str(path)):  # /rosout etc. are recorded too
        if m.channel.topic.startswith("/test_rec/"):
            got.setdefault(m.channel.topic, []).append(m.ros_msg.data)
    assert got.get("/test_rec/latched") == ["links-before-recorder"], got.keys()
    assert len(got.get("/test_rec/lossy", [])) >= 10
