"""The transceiver node with link:=serial against simulated MCUs (real firmware in simavr, real
node processes, real DDS): a beacon crosses only while the optical gate Tx -> Rx is open, with
the right content; the latency host -> host through the MCUs is printed; a port that cannot be
opened stops the node with a message naming ``serial_port``."""
from __future__ import annotations

import math
import statistics
import time

import pytest

from graph_helpers import stop_all
from ros_helpers import NodeProcess, spin_until
from test_hw_fw_gates import built, needs_tools  # noqa: F401 - fixture

from owc_hw.mcu_bridge import Harness, gates_mask, robot_links

pytestmark = [pytest.mark.ros, needs_tools]
QOS = 50
TOPO = [True, False, True, True]


@pytest.fixture(scope="module")
def hw_pair(built, ros_context, tmp_path_factory):  # noqa: F811
    tmp = tmp_path_factory.mktemp("hw_pair")
    harness = Harness(robot_links(tmp, 2), gates=0)
    procs = {f"tx{i}": NodeProcess("owc_hw", "transceiver_node", log_dir=tmp,
                                   namespace=f"/robot{i}",
                                   params={"link": "serial", "serial_port": str(harness.links[i]),
                                           "n_slots": 2, "slot_ms": 200.0, "mode": "realtime"})
             for i in range(2)}
    yield harness, procs
    bad = stop_all(procs)
    harness.close()
    assert not bad, bad


class Beacons:
    """Publishes /robotK/beacon at 5 Hz, a new x each time (to time each one's arrival)."""

    def __init__(self, node, robots=(0, 1)):
        from owc_msgs.msg import Beacon

        self.Beacon, self.node = Beacon, node
        self.pubs = {k: node.create_publisher(Beacon, f"/robot{k}/beacon", QOS) for k in robots}
        self.k, self.sent, self.next = 0, {}, 0.0

    def tick(self) -> bool:
        if time.monotonic() >= self.next:
            self.k += 1
            for r, pub in self.pubs.items():
                x = round(0.001 * self.k + 0.2 * r, 3)
                b = self.Beacon(sender_id=r, x=x, y=-0.25, view_direction=1.0 - r,
                                topology=TOPO)
                b.header.stamp = self.node.get_clock().now().to_msg()
                pub.publish(b)
                self.sent[(r, x)] = time.monotonic()
            self.next = time.monotonic() + 0.2
        return False


def test_beacon_crosses_only_while_gate_open(hw_pair, ros_node):
    from owc_msgs.msg import OwcFrame

    harness, procs = hw_pair
    rx = {0: [], 1: []}
    for k in rx:
        ros_node.create_subscription(OwcFrame, f"/robot{k}/owc/rx",
                                     lambda m, k=k: rx[k].append((time.monotonic(), m)), QOS)
    bea = Beacons(ros_node)
    assert spin_until(ros_node, lambda: all(p.get_subscription_count() for p in bea.pubs.values()),
                      timeout=30.0), procs["tx0"].output()[-1500:]
    spin_until(ros_node, bea.tick, timeout=2.0, period=0.02)        # all gates closed
    assert rx == {0: [], 1: []}, "a frame crossed a closed gate"

    harness.set_gates(gates_mask([[0, 0], [1, 0]]))                 # 1 sees 0, not back
    ok = spin_until(ros_node, lambda: bea.tick() or len(rx[1]) >= 6, timeout=20.0, period=0.02)
    assert ok, procs["tx1"].output()[-2000:]
    assert rx[0] == [], "robot 0 heard robot 1 through a closed gate"
    _, f = rx[1][-1]
    assert (f.receiver_id, f.sender_id, f.crc_ok) == (1, 0, True)
    assert f.y == pytest.approx(-0.25, abs=1e-3) and f.view_direction == pytest.approx(1.0, abs=1e-3)
    assert list(f.topology) == TOPO and f.crc_errors == 0 and f.frames_ok >= 6
    lat = sorted(t - bea.sent[(0, round(m.x, 3))] for t, m in rx[1]
                 if (0, round(m.x, 3)) in bea.sent)
    lat = [t for t in lat if t > 0]
    assert lat
    print(f"\nbeacon -> owc/rx through 2 simulated MCUs (slot 200 ms x 2, 88 ms on air): "
          f"median {statistics.median(lat) * 1000:.0f} ms, max {max(lat) * 1000:.0f} ms, "
          f"n={len(lat)}; harness {harness.stats()}")

    harness.set_gates(0)
    spin_until(ros_node, bea.tick, timeout=0.6, period=0.02)        # a frame on air at the close
    rx[1].clear()
    sim0 = harness.stats()["sim_s"]
    spin_until(ros_node, lambda: bea.tick() or harness.stats()["sim_s"] > sim0 + 1.5,
               timeout=15.0, period=0.05)
    assert rx == {0: [], 1: []}, "frames crossed after the gate closed"
    for p in procs.values():
        assert p.alive(), p.output()[-1500:]


def test_bad_serial_port_stops_the_node(ros_context, tmp_path):
    node = NodeProcess("owc_hw", "transceiver_node", log_dir=tmp_path, namespace="/robot0",
                       params={"link": "serial", "serial_port": "/dev/owc_no_such_port",
                               "slot_ms": 200.0})
    rc = node.wait_exit(30)
    out = node.output()
    node.stop()
    assert rc == 2, out
    assert "'serial_port' = '/dev/owc_no_such_port'" in out, out
