"""Topic level, sim (realtime) + 2 transceivers in separate processes: a Tx outside the Rx FOV
(placed through the reset service) yields no frames, one in view yields frames with the right
content; a corrupt frame is dropped and counted."""
import math
import os
import signal
import time

import pytest

from graph_helpers import stop_all
from ros_helpers import NodeProcess, reset_world, spin_until

pytestmark = pytest.mark.ros
QOS = 50


def _listen(node, topic, cls, store):
    return node.create_subscription(cls, topic, lambda m: store.append(m), QOS)


@pytest.fixture(scope="module")
def channel_graph(ros_context, tmp_path_factory):
    log = tmp_path_factory.mktemp("channel_logs")
    procs = {"sim": NodeProcess("owc_sim", "sim_node", log_dir=log,
                                params={"n_agents": 2, "mode": "realtime", "rate_hz": 20.0,
                                        "max_steps": 1000000})}
    for i in range(2):
        procs[f"tx{i}"] = NodeProcess("owc_hw", "transceiver_node", log_dir=log,
                                      namespace=f"/robot{i}",
                                      params={"n_slots": 2, "mode": "realtime"})
    yield procs
    bad = stop_all(procs)
    assert not bad, bad


def _reset(node, **kw):
    from owc_msgs.srv import ResetWorld

    reset_world(node, ResetWorld.Request(seed=-1, **kw))


def test_owc_frames_only_from_a_tx_in_view(channel_graph, ros_node):
    from owc_msgs.msg import Beacon, OwcFrame

    frames = []
    _listen(ros_node, "/robot0/owc/rx", OwcFrame, frames)
    pub = ros_node.create_publisher(Beacon, "/robot1/beacon", QOS)
    topo = [False, True, True, False]  # M = 2 agents + 2 landmarks
    lm = {"landmark_x": [0.9, -0.9], "landmark_y": [0.9, 0.9]}

    def beacon():
        b = Beacon(sender_id=1, x=0.5, y=0.0, view_direction=math.pi - 0.5, topology=topo)
        b.header.stamp = ros_node.get_clock().now().to_msg()
        pub.publish(b)
        return False

    # robot 0 at the origin looks along -x: robot 1 at +x is behind it (FOV 100 deg)
    _reset(ros_node, robot_x=[0.0, 0.5], robot_y=[0.0, 0.0],
           robot_view_direction=[math.pi - 0.01, math.pi], **lm)
    spin_until(ros_node, lambda: pub.get_subscription_count() > 0, timeout=20.0)
    t0 = time.monotonic()
    spin_until(ros_node, lambda: beacon() or time.monotonic() - t0 > 2.5, timeout=3.0, period=0.1)
    assert frames == [], "a Tx behind the receiver was heard"
    # turn robot 0 towards robot 1: in view, line of sight clear
    _reset(ros_node, robot_x=[0.0, 0.5], robot_y=[0.0, 0.0],
           robot_view_direction=[0.0, math.pi], **lm)
    assert spin_until(ros_node, lambda: beacon() or len(frames) >= 3, timeout=10.0, period=0.1), \
        channel_graph["tx0"].output()[-1500:]
    f = frames[-1]
    assert (f.receiver_id, f.sender_id, f.crc_ok) == (0, 1, True)
    assert f.x == pytest.approx(0.5) and f.y == pytest.approx(0.0, abs=1e-3)
    assert f.view_direction == pytest.approx(math.pi - 0.5, abs=1e-3)
    assert list(f.topology) == topo
    assert f.frames_ok >= 3 and f.crc_errors == 0


def test_corrupt_frame_is_dropped_and_counted(channel_graph, ros_node):
    from owc_hw.link import encode_beacon, frame_chips
    from owc_msgs.msg import OpticalSignal, OwcFrame

    frames = []
    _listen(ros_node, "/robot0/owc/rx", OwcFrame, frames)
    pub = ros_node.create_publisher(OpticalSignal, "/robot0/owc/light_in", QOS)
    assert spin_until(ros_node, lambda: pub.get_subscription_count() > 0, timeout=20.0)
    spin_until(ros_node, lambda: False, timeout=0.5)
    good = frame_chips(encode_beacon(1, 77, 0.1, 0.2, 0.3, [1, 0, 0, 1]))
    bad = good.copy()
    bad[len(bad) // 2] ^= 1                       # a payload chip flipped: CRC fails
    bad[len(bad) // 2 + 1] ^= 1                   # (its pair too, so Manchester still decodes)
    frames.clear()

    def send(chips, seq):
        m = OpticalSignal(robot_id=0, slot=1, chip_rate=16000.0, n_chips=len(chips),
                          chips=chips.tobytes())
        m.header.stamp = ros_node.get_clock().now().to_msg()
        pub.publish(m)

    send(bad, 0)
    spin_until(ros_node, lambda: False, timeout=1.0)
    assert frames == [], "a corrupt frame was published"
    send(good, 1)
    assert spin_until(ros_node, lambda: len(frames) >= 1, timeout=5.0)
    f = frames[0]
    assert f.seq == 77 and f.sender_id == 1
    assert f.crc_errors + f.decode_errors >= 1      # the dropped one is counted
    assert "dropped frames" in channel_graph["tx0"].output()


