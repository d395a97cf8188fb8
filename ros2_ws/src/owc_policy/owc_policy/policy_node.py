"""Policy node, one per robot: ``scan`` + ``pose`` + ``/episode`` + ``owc/rx`` (+ ``owc/round``)
-> ``beacon`` and ``cmd``. Observation assembly, actor and f/g search are owc_policy.agent (the
core's ObservationBuilder and the checkpoint's ``Policy.act``); this file converts messages.

lockstep: per tick, beacon once scan/pose/status are in; act once the round is complete.
realtime: beacon and act on every scan, with the frames heard within ``frame_max_age_s``.
On shutdown it publishes ``cmd`` with ``stop`` so that its robot stops at once.
"""
from __future__ import annotations

import time

import numpy as np

from owc_sim.node_params import declare, robot_index, run_node

from .agent import Lockstep, PolicyParams, RobotAgent, load


def make_node():
    import torch
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from owc_msgs.msg import Beacon, EpisodeStatus, LineScan, MoveCommand, OwcFrame, RobotPose
    from std_msgs.msg import Header

    class PolicyNode(Node):
        def __init__(self) -> None:
            super().__init__("policy")
            p = self.p = declare(self, PolicyParams)
            torch.set_num_threads(p.threads)
            self.robot = robot_index(self, p.robot_id)
            cfg, spec, policy = load(p.checkpoint)
            self.agent = RobotAgent(policy, cfg, spec, self.robot)
            self.sync = Lockstep()
            self.latest = {}          # realtime: sender -> (receive time, message tuple)
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
            self.pub_cmd = self.create_publisher(MoveCommand, "cmd", qos)
            self.pub_beacon = self.create_publisher(Beacon, "beacon", qos)
            self.create_subscription(LineScan, "scan", self.on_scan, qos)
            self.create_subscription(RobotPose, "pose", self.on_pose, qos)
            self.create_subscription(EpisodeStatus, "/episode", self.on_status, qos)
            self.create_subscription(OwcFrame, "owc/rx", self.on_frame, qos)
            self.create_subscription(Header, "owc/round", self.on_round, qos)
            self.Beacon, self.MoveCommand = Beacon, MoveCommand
            self.get_logger().info(f"robot {self.robot}: {cfg.algo} {cfg.method} "
                                   f"({p.checkpoint}), {p.mode}")

        @staticmethod
        def key(stamp):
            return stamp.sec * 1_000_000_000 + stamp.nanosec

        def on_scan(self, m) -> None:
            k = self.key(m.header.stamp)
            t = self.sync.at(k)
            t.stamp = m.header.stamp
            t.scan = np.asarray(m.rgb, np.float32).reshape(m.width, 3)
            self.advance(k, fresh_scan=True)

        def on_pose(self, m) -> None:
            t = self.sync.at(self.key(m.header.stamp))
            t.pose = (m.x, m.y, m.view_direction)
            self.advance(self.key(m.header.stamp))

        def on_status(self, m) -> None:
            t = self.sync.at(self.key(m.header.stamp))
            t.status = (m.step, m.done)
            self.advance(self.key(m.header.stamp))

        def on_frame(self, m) -> None:
            msg = ((m.x, m.y), m.view_direction, np.asarray(m.topology, np.float32))
            if self.p.mode == "realtime":
                self.latest[m.sender_id] = (time.monotonic(), msg)
                return
            self.sync.at(self.key(m.state_stamp)).frames[m.sender_id] = msg
            self.advance(self.key(m.state_stamp))

        def on_round(self, m) -> None:
            self.sync.at(self.key(m.stamp)).round_count = int(m.frame_id or 0)
            self.advance(self.key(m.stamp))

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
            b = self.Beacon(sender_id=self.robot, x=float(x), y=float(y),
                            view_direction=float(vd), topology=topo)
            b.header.stamp, b.header.frame_id = t.stamp, "world"
            self.pub_beacon.publish(b)

        def send_cmd(self, t) -> None:
            theta, s = t.command
            c = self.MoveCommand(robot_id=self.robot, theta=theta, distance=s, stop=False)
            c.header.stamp, c.header.frame_id = t.stamp, "world"
            self.pub_cmd.publish(c)

        def close(self) -> None:
            """Ctrl-C: tell the robot to stop (stamp of the newest tick seen)."""
            if not self.sync.ticks:
                return
            t = self.sync.ticks[max(self.sync.ticks)]
            c = self.MoveCommand(robot_id=self.robot, stop=True)
            if getattr(t, "stamp", None) is not None:
                c.header.stamp = t.stamp
            self.pub_cmd.publish(c)
            time.sleep(0.1)

    return PolicyNode()


def main() -> None:
    run_node(make_node, "policy_node")


if __name__ == "__main__":
    main()
