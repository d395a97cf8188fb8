"""Policy node, one per robot: ``scan`` + ``pose`` + ``/episode`` + ``owc/rx`` (+ ``owc/round``)
-> ``beacon`` and ``cmd``. Observation assembly, actor and f/g search are owc_policy.agent (the
core's ObservationBuilder and the checkpoint's ``Policy.act``); this file converts messages.

lockstep: per tick, beacon once scan/pose/status are in; act once the round is complete.
realtime: beacon and act on every scan, with the frames heard within ``frame_max_age_s``.
Every input is checked (owc_common.validate: sizes and camera FOV of the checkpoint, finite,
known senders); a bad one is dropped and counted on ``diagnostics`` (a scan of another FOV or
width: ``scan.fov`` / ``scan.width``, the warning naming both values), and a beacon or command
that is not finite is never sent. ``cmd`` offers a liveliness lease, so the sim stops the
robot at once if this process dies. On shutdown it publishes ``cmd`` with ``stop`` so that its
robot stops at once.
"""
from __future__ import annotations

import math
import time

import torch
from owc_msgs.msg import Beacon, EpisodeStatus, LineScan, MoveCommand, OwcFrame, RobotPose
from rclpy.node import Node
from std_msgs.msg import Header

from owc_common import validate as v
from owc_common.node_io import Guard
from owc_common.node_params import declare, robot_index, run_node
from owc_common.qos import CMD_OFFERED_LEASE_S, graph_qos, lease_qos

from .agent import Lockstep, PolicyParams, RobotAgent, load


class PolicyNode(Node):
    """One robot's policy: scan, pose, episode and frames in; beacon and cmd out."""

    def __init__(self) -> None:
        super().__init__("policy")
        p = self.p = declare(self, PolicyParams)
        torch.set_num_threads(p.threads)
        self.robot = robot_index(self, p.robot_id)
        cfg, spec, policy = load(p.checkpoint)
        self.agent = RobotAgent(policy, cfg, spec, self.robot)
        self.spec = spec
        self.fov = math.radians(cfg.fov_deg)  # LineScan.fov must be the checkpoint's (rad)
        self.sync = Lockstep()
        self.latest = {}          # realtime: sender -> (receive time, message tuple)
        self.guard = Guard(self)
        self.pub_cmd = self.create_publisher(MoveCommand, "cmd",
                                             lease_qos(CMD_OFFERED_LEASE_S))
        self.pub_beacon = self.create_publisher(Beacon, "beacon", graph_qos())
        self.guard.subscribe(LineScan, "scan", self.on_scan)
        self.guard.subscribe(RobotPose, "pose", self.on_pose)
        self.guard.subscribe(EpisodeStatus, "/episode", self.on_status)
        self.guard.subscribe(OwcFrame, "owc/rx", self.on_frame)
        self.guard.subscribe(Header, "owc/round", self.on_round)
        self.get_logger().info(f"robot {self.robot}: {cfg.algo} {cfg.method} "
                               f"({p.checkpoint}), {p.mode}")

    def on_scan(self, m) -> None:
        got = self.guard.take("scan", v.check_scan, m, self.robot, self.spec.scan_width,
                              self.fov)
        if got is not None:
            k, scan = got
            t = self.sync.at(k)
            t.stamp, t.scan = m.header.stamp, scan
            self.advance(k, fresh_scan=True)

    def on_pose(self, m) -> None:
        pose = self.guard.take("pose", v.check_pose, m, self.robot)
        if pose is not None:
            k = v.stamp_ns("header.stamp", m.header.stamp)
            self.sync.at(k).pose = pose
            self.advance(k)

    def on_status(self, m) -> None:
        got = self.guard.take("/episode", v.check_status, m)
        if got is not None:
            k, step, done = got
            self.sync.at(k).status = (step, done)
            self.advance(k)

    def on_frame(self, m) -> None:
        got = self.guard.take("owc/rx", v.check_frame, m, self.robot,
                              self.spec.n_agents, self.spec.n_entities)
        if got is None:
            return
        k, sender, msg = got
        if self.p.mode == "realtime":
            self.latest[sender] = (time.monotonic(), msg)
            return
        self.sync.at(k).frames[sender] = msg
        self.advance(k)

    def on_round(self, m) -> None:
        got = self.guard.take("owc/round", v.check_round, m, self.spec.n_agents)
        if got is not None:
            k, count = got
            self.sync.at(k).round_count = count
            self.advance(k)

    def advance(self, k: int, fresh_scan: bool = False) -> None:
        t = self.sync.ticks.get(k)
        if not self.sync.ready_beacon(k) or getattr(t, "stamp", None) is None:
            return
        if t.beacon is None:
            t.beacon = (*t.pose, self.agent.topology(t.scan))
            self.send_beacon(t)
        elif fresh_scan:              # the sim resent a stalled tick: resend ours
            self.send_beacon(t)
            if t.command is not None:
                self.send_cmd(t)
        if self.p.mode == "realtime" and t.command is None:
            now = time.monotonic()
            self.sync.at(k).frames = {j: msg for j, (ts, msg) in self.latest.items()
                                      if now - ts <= self.p.frame_max_age_s}
            self.sync.at(k).round_count = 0
        if self.sync.ready_act(k):
            x, y, vd, _ = t.beacon
            t.command = self.agent.act(t.scan, (x, y), vd, self.sync.messages(k),
                                       first=t.status[0] == 0)
            self.send_cmd(t)

    def send_beacon(self, t) -> None:
        x, y, vd, topo = t.beacon
        b = Beacon(sender_id=self.robot, x=float(x), y=float(y),
                   view_direction=float(vd), topology=topo)
        b.header.stamp, b.header.frame_id = t.stamp, "world"
        self.pub_beacon.publish(b)

    def send_cmd(self, t) -> None:
        theta, s = t.command
        if not v.all_finite(theta, s):   # e.g. a checkpoint with NaN weights
            return self.guard.drop("out/cmd", "theta/distance",
                                   f"the policy gave ({theta}, {s}): not sent")
        c = MoveCommand(robot_id=self.robot, theta=theta, distance=s, stop=False)
        c.header.stamp, c.header.frame_id = t.stamp, "world"
        self.pub_cmd.publish(c)

    def close(self) -> None:
        """Ctrl-C: tell the robot to stop (stamp of the newest tick seen)."""
        if not self.sync.ticks:
            return
        t = self.sync.ticks[max(self.sync.ticks)]
        c = MoveCommand(robot_id=self.robot, stop=True)
        if getattr(t, "stamp", None) is not None:
            c.header.stamp = t.stamp
        self.pub_cmd.publish(c)
        time.sleep(0.1)


def main() -> None:
    run_node(PolicyNode, "policy_node")


if __name__ == "__main__":
    main()
