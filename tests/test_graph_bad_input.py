"""Topic level, the bad inputs of issue 10 one by one (each failed before the input checks):

- sim: one NaN ``cmd`` moved every robot to x = -1, robots told s = 0 included;
- policy: exited 1 on an OwcFrame from sender 99, a LineScan whose width disagrees with its
  data, an ``owc/round`` frame_id "abc"; forwarded NaN / inf of a pose or scan into its
  beacon and cmd;
- transceiver: exited 1 on ``light_in`` chips outside {0, 1}.

Each node now drops the message, counts it on ``diagnostics`` under the field's name, stays up
and publishes nothing non-finite. (tests/test_graph_fuzz.py: random inputs on every topic.)
"""
import math

import numpy as np
import pytest

from fuzz_helpers import DiagWatch, nonfinite, stamp, wait_diag, wait_matched
from graph_helpers import make_checkpoint
from ros_helpers import NodeProcess, spin_until

pytestmark = pytest.mark.ros
QOS = 50


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("ckpt_bad") / "small")


# -- sim ---------------------------------------------------------------------------------------
def test_sim_nan_cmd_is_dropped_and_moves_nobody(ros_context, tmp_path):
    from owc_msgs.msg import EpisodeStatus, MoveCommand, RobotPose

    node = ros_context.create_node("bad_sim")
    sim = NodeProcess("owc_sim", "sim_node", log_dir=tmp_path, namespace="/bad_sim",
                      params={"n_agents": 3, "max_steps": 1000})
    try:
        poses = {i: {} for i in range(3)}
        status = []
        for i in range(3):
            node.create_subscription(
                RobotPose, f"/bad_sim/robot{i}/pose",
                lambda m, i=i: poses[i].__setitem__(m.header.stamp.sec * 10**9
                                                    + m.header.stamp.nanosec, m), QOS)
        node.create_subscription(EpisodeStatus, "/bad_sim/episode", status.append, QOS)
        diag = DiagWatch(node, "/bad_sim/diagnostics")
        cmd = [node.create_publisher(MoveCommand, f"/bad_sim/robot{i}/cmd", QOS)
               for i in range(3)]
        assert wait_matched(node, cmd), sim.output()[-2000:]
        assert spin_until(node, lambda: status, timeout=20.0), sim.output()[-2000:]

        def command_all(st, theta0, s0):
            for i, pub in enumerate(cmd):
                m = MoveCommand(robot_id=i, theta=theta0 if i == 0 else 0.0,
                                distance=s0 if i == 0 else 0.0)
                m.header.stamp = st.header.stamp
                pub.publish(m)

        first = status[-1]
        command_all(first, 0.0, 0.0)             # one valid tick: every robot has commanded
        assert spin_until(node, lambda: status[-1].step == first.step + 1, timeout=10.0)
        st = status[-1]
        key = st.header.stamp.sec * 10**9 + st.header.stamp.nanosec
        assert spin_until(node, lambda: all(key in poses[i] for i in range(3)), timeout=5.0)
        before = {i: (poses[i][key].x, poses[i][key].y) for i in range(3)}
        command_all(st, math.nan, 0.1)           # robot 0: theta NaN; robots 1, 2: s = 0
        spin_until(node, lambda: False, timeout=0.5)
        m = MoveCommand(robot_id=0, theta=0.0, distance=0.0)   # then a valid one for robot 0
        m.header.stamp = st.header.stamp
        cmd[0].publish(m)
        assert spin_until(node, lambda: status[-1].step == st.step + 1, timeout=10.0), \
            sim.output()[-2000:]
        nxt = status[-1]
        k2 = nxt.header.stamp.sec * 10**9 + nxt.header.stamp.nanosec
        assert spin_until(node, lambda: all(k2 in poses[i] for i in range(3)), timeout=5.0)
        for i in range(3):
            p = poses[i][k2]
            assert not nonfinite(p), (i, p)
            assert (p.x, p.y) == pytest.approx(before[i], abs=1e-6), (i, before[i], p)
        assert wait_diag(node, diag, "sim", "robot0/cmd.theta") >= 1, diag.counts
        assert sim.alive()
    finally:
        rc = sim.stop()
        node.destroy_node()
    assert rc == 0, sim.output()[-2000:]


# -- policy ------------------------------------------------------------------------------------
class PolicyRig:
    """A policy node alone under /robot0; the test plays sim, line scan and transceiver."""

    W, M = 64, 6   # small checkpoint: simple_spread, 3 agents + 3 landmarks

    def __init__(self, node, proc):
        from owc_msgs.msg import (Beacon, EpisodeStatus, LineScan, MoveCommand, OwcFrame,
                                  RobotPose)
        from std_msgs.msg import Header

        self.node, self.proc, self.out = node, proc, []
        self.pub = {"scan": node.create_publisher(LineScan, "/robot0/scan", QOS),
                    "pose": node.create_publisher(RobotPose, "/robot0/pose", QOS),
                    "status": node.create_publisher(EpisodeStatus, "/episode", QOS),
                    "rx": node.create_publisher(OwcFrame, "/robot0/owc/rx", QOS),
                    "round": node.create_publisher(Header, "/robot0/owc/round", QOS)}
        node.create_subscription(Beacon, "/robot0/beacon", self.out.append, QOS)
        node.create_subscription(MoveCommand, "/robot0/cmd", self.out.append, QOS)
        self.diag = DiagWatch(node, "/robot0/diagnostics")
        self.types = dict(LineScan=LineScan, RobotPose=RobotPose, EpisodeStatus=EpisodeStatus,
                          OwcFrame=OwcFrame, Header=Header)
        assert wait_matched(node, self.pub.values()), proc.output()[-2000:]

    def tick(self, k, x=0.1, rgb=None, width=None, step=1):
        t = self.types
        rgb = np.zeros(self.W * 3, np.float32) if rgb is None else rgb
        scan = t["LineScan"](robot_id=0, fov=math.radians(100.0), view_direction=0.0,
                             width=self.W if width is None else width, rgb=list(map(float, rgb)))
        pose = t["RobotPose"](robot_id=0, x=x, y=0.2, heading=0.0, view_direction=0.0,
                              valid=True)
        status = t["EpisodeStatus"](task="simple_spread", step=step, max_steps=20)
        for m in (scan, pose, status):
            m.header.stamp = stamp(k)
        self.pub["scan"].publish(scan)
        self.pub["pose"].publish(pose)
        self.pub["status"].publish(status)

    def frame(self, k, sender):
        f = self.types["OwcFrame"](receiver_id=0, sender_id=sender, x=0.3, y=0.1,
                                   view_direction=0.5, topology=[False] * self.M, crc_ok=True)
        f.state_stamp = stamp(k)
        self.pub["rx"].publish(f)

    def round(self, k, text):
        self.pub["round"].publish(self.types["Header"](stamp=stamp(k), frame_id=text))

    def settle(self, s=1.0):
        spin_until(self.node, lambda: False, timeout=s)

    def cmds(self):
        return [m for m in self.out if type(m).__name__ == "MoveCommand"]

    def check(self):
        assert self.proc.alive(), self.proc.output()[-3000:]
        bad = [(type(m).__name__, nonfinite(m)) for m in self.out if nonfinite(m)]
        assert not bad, bad


@pytest.fixture(scope="module")
def policy(ros_context, checkpoint, tmp_path_factory):
    node = ros_context.create_node("bad_policy")
    proc = NodeProcess("owc_policy", "policy_node", namespace="/robot0",
                       log_dir=tmp_path_factory.mktemp("bad_policy"),
                       params={"checkpoint": str(checkpoint)})
    rig = PolicyRig(node, proc)
    rig.tick(1, step=0)                         # a valid tick acts: the rig works
    rig.round(1, "0")
    assert spin_until(node, lambda: rig.cmds(), timeout=30.0), proc.output()[-3000:]
    yield rig
    rc = proc.stop()
    node.destroy_node()
    assert rc == 0, proc.output()[-3000:]


def test_policy_frame_from_unknown_sender(policy):
    policy.tick(2)
    policy.frame(2, sender=99)                   # IndexError in ObservationBuilder before
    policy.round(2, "1")
    policy.settle()
    policy.check()
    assert wait_diag(policy.node, policy.diag, "policy", "owc/rx.sender_id") >= 1


def test_policy_scan_width_disagrees_with_data(policy):
    policy.tick(3, width=10)                     # 64 pixels of data, width 10: reshape error
    policy.settle()
    policy.check()
    assert wait_diag(policy.node, policy.diag, "policy", "scan.") >= 1


def test_policy_round_count_not_a_number(policy):
    policy.tick(4)
    policy.round(4, "abc")                       # int("abc") before
    policy.settle()
    policy.check()
    assert wait_diag(policy.node, policy.diag, "policy", "owc/round.frame_id") >= 1


@pytest.mark.parametrize("case", ["pose_nan", "pose_inf", "scan_nan", "scan_inf"])
def test_policy_never_forwards_nan_or_inf(policy, case):
    k = {"pose_nan": 5, "pose_inf": 6, "scan_nan": 7, "scan_inf": 8}[case]
    rgb = np.zeros(policy.W * 3, np.float32)
    if case.startswith("scan"):
        rgb[5] = math.nan if case == "scan_nan" else math.inf
    x = {"pose_nan": math.nan, "pose_inf": math.inf}.get(case, 0.1)
    n_out = len(policy.out)
    policy.tick(k, x=x, rgb=rgb)
    policy.round(k, "0")
    policy.settle()
    policy.check()                               # NaN / inf reached beacon and cmd before
    assert len(policy.out) == n_out, "a tick with a bad input was acted on"
    field = "pose.x" if case.startswith("pose") else "scan.rgb"
    assert wait_diag(policy.node, policy.diag, "policy", field) >= 1, policy.diag.counts
    policy.tick(k + 10)                          # and the next good tick is acted on
    policy.round(k + 10, "0")
    assert spin_until(policy.node, lambda: any(c.header.stamp == stamp(k + 10)
                                               for c in policy.cmds()), timeout=10.0)
    policy.check()


# -- transceiver -------------------------------------------------------------------------------
def test_transceiver_chips_outside_0_1(ros_context, tmp_path):
    from owc_msgs.msg import Beacon, OpticalSignal

    node = ros_context.create_node("bad_tx")
    proc = NodeProcess("owc_hw", "transceiver_node", namespace="/robot0", log_dir=tmp_path,
                       params={"n_slots": 3})
    try:
        light = node.create_publisher(OpticalSignal, "/robot0/owc/light_in", QOS)
        beacon = node.create_publisher(Beacon, "/robot0/beacon", QOS)
        out = []
        node.create_subscription(OpticalSignal, "/robot0/owc/light_out", out.append, QOS)
        diag = DiagWatch(node, "/robot0/diagnostics")
        assert wait_matched(node, [light, beacon]), proc.output()[-2000:]
        chips = bytes([0, 1, 2, 1, 0, 7] * 20)   # ValueError in link/manchester before
        m = OpticalSignal(robot_id=0, slot=2, chip_rate=16000.0, n_chips=len(chips), chips=chips)
        m.header.stamp = stamp(3)
        light.publish(m)
        spin_until(node, lambda: False, timeout=1.0)
        assert proc.alive(), proc.output()[-2000:]
        b = Beacon(sender_id=0, x=0.1, y=0.2, view_direction=0.3, topology=[True, False])
        b.header.stamp = stamp(4)
        beacon.publish(b)                        # still working
        assert spin_until(node, lambda: out, timeout=10.0), proc.output()[-2000:]
        assert wait_diag(node, diag, "transceiver", "owc/light_in.chips") >= 1, diag.counts
    finally:
        rc = proc.stop()
        node.destroy_node()
    assert rc == 0, proc.output()[-2000:]
