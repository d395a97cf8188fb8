"""Topic level: the node graph in separate processes over real DDS (LOCALHOST, own domain).

- the full 3-robot graph (lockstep): every node's topics with their types, episodes advancing;
  killing one robot's policy node leaves the others running and that robot stops
(test_graph_owc.py: FOV, line of sight and corrupt frames; test_graph_params.py: bad
parameters.)
"""
import math
import os
import signal
import time

import pytest

from graph_helpers import make_checkpoint, start_graph, stop_all
from ros_helpers import NodeProcess, spin_until

pytestmark = pytest.mark.ros
QOS = 50


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("ckpt") / "small")


@pytest.fixture(scope="module")
def graph(ros_context, checkpoint, tmp_path_factory):
    log = tmp_path_factory.mktemp("graph_logs")
    procs = start_graph(3, checkpoint, log, sim={"cmd_timeout_s": 1.5})
    yield procs
    bad = stop_all(procs)
    assert not bad, bad


def _listen(node, topic, cls, store, key=None):
    return node.create_subscription(cls, topic, lambda m: store.append(m), QOS)


def test_every_topic_and_type(graph, ros_node):
    from owc_msgs.msg import EpisodeStatus

    status = []
    _listen(ros_node, "/episode", EpisodeStatus, status)
    assert spin_until(ros_node, lambda: any(m.step >= 2 for m in status), timeout=90.0), \
        {k: p.output()[-800:] for k, p in graph.items() if not p.alive()} or graph["sim"].output()
    want = {"/episode": "owc_msgs/msg/EpisodeStatus"}
    for i in range(3):
        r = f"/robot{i}/"
        want.update({r + "camera/image": "sensor_msgs/msg/Image", r + "scan": "owc_msgs/msg/LineScan",
                     r + "pose": "owc_msgs/msg/RobotPose", r + "cmd": "owc_msgs/msg/MoveCommand",
                     r + "beacon": "owc_msgs/msg/Beacon", r + "owc/rx": "owc_msgs/msg/OwcFrame",
                     r + "owc/round": "std_msgs/msg/Header",
                     r + "owc/light_out": "owc_msgs/msg/OpticalSignal",
                     r + "owc/light_in": "owc_msgs/msg/OpticalSignal"})
    nodes = {("/", "sim")} | {(f"/robot{i}", n) for i in range(3)
                              for n in ("linescan", "transceiver", "policy")}

    def graph_complete():  # discovery of the graph's metadata is asynchronous: wait for it
        types = dict(ros_node.get_topic_names_and_types())
        names = {(ns, n) for n, ns in ros_node.get_node_names_and_namespaces()}
        return nodes <= names and all(types.get(t) == [ty] for t, ty in want.items())

    spin_until(ros_node, graph_complete, timeout=20.0)
    types = dict(ros_node.get_topic_names_and_types())
    for topic, type_name in want.items():
        assert types.get(topic) == [type_name], (topic, types.get(topic))
    names = {(ns, n) for n, ns in ros_node.get_node_names_and_namespaces()}
    assert nodes <= names, nodes - names
    # the lockstep is stepping, so every robot's scan -> policy -> beacon -> light -> round ->
    # cmd chain works


def test_killed_policy_stops_its_robot_others_go_on(graph, ros_node):
    from owc_msgs.msg import EpisodeStatus, RobotPose

    poses = {i: [] for i in range(3)}
    status = []
    for i in range(3):
        ros_node.create_subscription(RobotPose, f"/robot{i}/pose",
                                     lambda m, i=i: poses[i].append(m), QOS)
    _listen(ros_node, "/episode", EpisodeStatus, status)
    assert spin_until(ros_node, lambda: len(status) >= 3, timeout=30.0)
    victim = graph["policy1"]
    os.killpg(victim.proc.pid, signal.SIGKILL)       # no goodbye: the sim's timeout stops it
    victim.wait_exit(5.0)
    graph.pop("policy1")
    t_kill = time.monotonic()
    spin_until(ros_node, lambda: time.monotonic() - t_kill > 2.5, timeout=5.0)
    for p in poses.values():
        p.clear()
    status.clear()
    assert spin_until(ros_node, lambda: len(status) >= 12, timeout=40.0), graph["sim"].output()[-2000:]
    live = [s for s in status if s.step > 0]
    assert live, "episodes stopped advancing"
    # robot 1 no longer turns or drives by itself (contacts may still push it): its view
    # direction stays put within an episode; robots 0 and 2 keep turning
    step_of = {(m.header.stamp.sec, m.header.stamp.nanosec): m.step for m in status}

    def turns(i):
        n = 0
        for a, b in zip(poses[i], poses[i][1:]):
            if step_of.get((b.header.stamp.sec, b.header.stamp.nanosec), 0) > 0:
                n += abs(b.view_direction - a.view_direction) > 1e-4
        return n

    counts = {i: turns(i) for i in range(3)}
    assert counts[1] == 0, counts
    # the sim's log says whether a live robot was dropped as silent (a policy slower than
    # cmd_timeout_s on a loaded machine) or turned to the same direction on every step
    assert counts[0] > 0 and counts[2] > 0, (counts, graph["sim"].output()[-2000:])
    assert "silent" in graph["sim"].output()


