"""The sim-twin graph with the hardware transceiver swapped in: sim node (realtime) + MCU bridge
(simavr harness, gates from the sim's /owc/links) + transceiver_node link:=serial per robot.
Frames are delivered only for the pairs in view, as placed through the reset service."""
from __future__ import annotations

import math
import time

import pytest

from graph_helpers import stop_all
from ros_helpers import NodeProcess, reset_world, spin_until
from test_hw_fw_gates import built, needs_tools  # noqa: F401 - fixture
from test_hw_transceiver_serial import Beacons

pytestmark = [pytest.mark.ros, needs_tools]
QOS = 50
LM = {"landmark_x": [0.9, -0.9], "landmark_y": [0.9, 0.9]}   # out of every line of sight


@pytest.fixture(scope="module")
def hw_graph(built, ros_context, tmp_path_factory):  # noqa: F811
    tmp = tmp_path_factory.mktemp("hw_graph")
    ports = tmp / "mcu"
    procs = {"sim": NodeProcess("owc_sim", "sim_node", log_dir=tmp,
                                params={"n_agents": 2, "mode": "realtime", "rate_hz": 5.0,
                                        "max_steps": 1000000}),
             "bridge": NodeProcess("owc_hw", "mcu_bridge_node", log_dir=tmp,
                                   params={"n_robots": 2, "links_dir": str(ports)})}
    deadline = time.monotonic() + 30
    while not all((ports / f"robot{i}").exists() for i in range(2)):
        assert procs["bridge"].alive() and time.monotonic() < deadline, procs["bridge"].output()
        time.sleep(0.1)
    for i in range(2):
        procs[f"tx{i}"] = NodeProcess("owc_hw", "transceiver_node", log_dir=tmp,
                                      namespace=f"/robot{i}",
                                      params={"link": "serial", "n_slots": 2, "slot_ms": 200.0,
                                              "serial_port": str(ports / f"robot{i}"),
                                              "mode": "realtime"})
    yield procs
    bad = stop_all(procs)
    assert not bad, bad


def _reset(node, dirs):
    from owc_msgs.srv import ResetWorld

    request = ResetWorld.Request(seed=-1, robot_x=[-0.3, 0.3], robot_y=[0.0, 0.0],
                                 robot_view_direction=dirs, **LM)
    # the first reset builds placements: resend slowly, so a slow answer is not taken for lost
    reset_world(node, request, wait_s=60.0, timeout=30.0, resend_every=10.0)


def test_graph_delivers_only_in_view_pairs(hw_graph, ros_node):
    from owc_msgs.msg import OwcFrame, OwcLinks
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    rx = {0: [], 1: []}
    for k in rx:
        ros_node.create_subscription(OwcFrame, f"/robot{k}/owc/rx",
                                     lambda m, k=k: rx[k].append(m), QOS)
    links = []
    ros_node.create_subscription(OwcLinks, "/owc/links", lambda m: links.append(list(m.heard)),
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    bea = Beacons(ros_node)
    assert spin_until(ros_node, lambda: all(p.get_subscription_count() for p in bea.pubs.values()),
                      timeout=60.0), hw_graph["tx0"].output()[-1500:]
    # the sim node is up (its first state published) before the first reset request
    assert spin_until(ros_node, lambda: bool(links), timeout=60.0), hw_graph["sim"].output()

    def phase(dirs, want_links, want_senders, n=3, timeout=20.0):
        _reset(ros_node, dirs)
        assert spin_until(ros_node, lambda: bea.tick() or (links and links[-1] == want_links),
                          timeout=10.0, period=0.02), links[-1:]
        spin_until(ros_node, bea.tick, timeout=0.6, period=0.02)   # frames of the old placement
        for v in rx.values():
            v.clear()
        hearing = [k for k, s in want_senders.items() if s]
        done = spin_until(ros_node, lambda: bea.tick() or all(len(rx[k]) >= n for k in hearing),
                          timeout=timeout if hearing else 3.0, period=0.02)
        if hearing:
            assert done, {k: len(v) for k, v in rx.items()}
        for k, senders in want_senders.items():
            assert sorted({f.sender_id for f in rx[k]}) == senders, (k, rx[k][:2])

    # robot 0 at (-0.3, 0) looks along +x at robot 1; robot 1 looks away: only 0 hears 1
    phase([0.0, 0.0], [1, 1, 0, 1], {0: [1], 1: []})
    f = rx[0][-1]
    assert (f.receiver_id, f.sender_id, f.crc_ok) == (0, 1, True)
    assert f.y == pytest.approx(-0.25, abs=1e-3) and f.view_direction == pytest.approx(0.0, abs=1e-3)
    # face to face: both directions
    phase([0.0, math.pi], [1, 1, 1, 1], {0: [1], 1: [0]})
    assert all(f.crc_errors == 0 for v in rx.values() for f in v)   # TDMA slots kept apart
    # back to back: nobody
    phase([math.pi, 0.0], [1, 0, 0, 1], {0: [], 1: []})
    for p in hw_graph.values():
        assert p.alive(), p.output()[-1500:]
