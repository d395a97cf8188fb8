"""Sim node: one env of the core world as the robots' bodies, cameras and the light between them.

Publishes per robot ``robotK/pose``, ``robotK/camera/image`` (rgb8, every row the line scan),
``robotK/owc/light_in``; subscribes ``robotK/cmd`` and ``robotK/owc/light_out``; publishes
``episode`` and ``owc/links`` (owc_msgs/OwcLinks, latched, stamped: heard[rx, tx] of the
published state, which the firmware-in-the-loop bridge turns into optical gates); serves
``reset_world``; publishes ``/clock`` (the tick's stamp: nodes run with use_sim_time:=true
follow the sim) and ``diagnostics`` (drop counters, stopped robots). Modes (docs/GRAPH.md):
lockstep steps once every active robot has commanded the current tick and delivers each
tick's optical round once every active transmitter has sent; realtime steps at ``rate_hz`` on
the latest commands and passes light on as it comes. A robot stops on its ``stop``, when its
policy's ``cmd`` writer loses liveliness (a killed policy), or when silent for
``cmd_timeout_s``; the others go on. Every input is checked (owc_common.validate) and a bad
one dropped and counted. Given ``checkpoint``, the world is the checkpoint's and a world
parameter that disagrees stops the node at start (exit 2, owc_common.world). The logic is in
owc_sim.twin_loop (the lockstep / realtime state machine), owc_sim.twin and owc_sim.sim_params
(pure); this file declares the parameters, converts messages and publishes.
"""
from __future__ import annotations

import json
import time

import numpy as np
from builtin_interfaces.msg import Time
from owc_msgs.msg import EpisodeStatus, MoveCommand, OpticalSignal, OwcLinks, RobotPose
from owc_msgs.srv import ResetWorld
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image

from owc_common import validate as v
from owc_common.image_codec import scan_to_rows
from owc_common.node_io import Guard, steady_clock
from owc_common.node_params import Finished, declare, run_node
from owc_common.qos import CMD_WATCH_LEASE_S, graph_qos, latched_qos, lease_qos

from .sim_params import SimParams
from .twin import Light, State, stamp_of
from .twin_loop import Out, Publish, Round, TwinLoop


class SimNode(Node):
    """The sim twin on the graph: TwinLoop behind topics and a service."""

    def __init__(self) -> None:
        super().__init__("sim")
        p = self.p = declare(self, SimParams, world=True)
        self.loop = TwinLoop.from_params(p)
        n = self.n = self.loop.n
        self.max_s = self.loop.max_distance()
        self.guard = Guard(self, extra=lambda: {
            f"robot{i}.stopped": int(i not in self.loop.twin.active) for i in range(n)})
        qos = graph_qos()
        ns = [f"robot{i}/" for i in range(n)]
        self.pub_pose = [self.create_publisher(RobotPose, s + "pose", qos) for s in ns]
        self.pub_img = [self.create_publisher(Image, s + "camera/image", qos) for s in ns]
        self.pub_light = [self.create_publisher(OpticalSignal, s + "owc/light_in", qos)
                          for s in ns]
        self.pub_ep = self.create_publisher(EpisodeStatus, "episode", qos)
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        self.pub_links = self.create_publisher(OwcLinks, "owc/links", latched_qos())
        self.links_msg = OwcLinks(n_robots=n)
        for i, s in enumerate(ns):
            self.guard.subscribe(MoveCommand, s + "cmd", lambda m, i=i: self.on_cmd(i, m))
            # watch only: its lease makes a killed policy's loss an event (node_io)
            self.create_subscription(
                MoveCommand, s + "cmd", lambda m: None, lease_qos(CMD_WATCH_LEASE_S),
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=lambda e, i=i: self.on_liveliness(i, e),
                    incompatible_qos=lambda e: None))  # writers without a lease: fine
            self.guard.subscribe(OpticalSignal, s + "owc/light_out",
                                 lambda m, i=i: self.on_light(i, m))
        self.create_service(ResetWorld, "reset_world", self.on_reset)
        self.summary = open(p.summary_path, "a") if p.summary_path else None
        self.carry_out(self.loop.start())
        self.create_timer(self.loop.timer_period_s, lambda: self.carry_out(self.loop.timer()),
                          clock=steady_clock())
        self.get_logger().info(f"{p.task} x{n} robots, comm {p.comm}, {p.mode}")

    # -- outputs ---------------------------------------------------------------------
    def carry_out(self, out: Out) -> None:
        log = self.get_logger()
        for level, text in out.log:
            # one call site per severity: rclpy refuses a second severity from the same line
            # ("Logger severity cannot be changed between calls"), which dropped a stop command
            if level == "warn":
                log.warn(text)
            else:
                log.info(text)
        if out.diagnostics:
            self.guard.publish()
        for a in out.actions:
            if isinstance(a, Publish):
                self.publish(a.state)
            elif isinstance(a, Round):
                self.send_round(a.lights)
            elif self.summary:
                self.summary.write(json.dumps(a.record) + "\n")
                self.summary.flush()
        if out.finished:
            time.sleep(0.3)  # let the last messages leave before the process does
            raise Finished()

    def publish(self, st: State) -> None:
        sec, nsec = stamp_of(st.tick, self.loop.dt)
        stamp = Time(sec=sec, nanosec=nsec)
        self.pub_clock.publish(Clock(clock=stamp))
        ep = EpisodeStatus(task=self.p.task, episode=st.episode, step=st.step,
                           max_steps=self.p.max_steps, done=st.done,
                           reward=st.reward.tolist(),
                           covered_fraction=st.covered_fraction, success=st.success,
                           landmark_x=st.landmark_pos[:, 0].tolist(),
                           landmark_y=st.landmark_pos[:, 1].tolist())
        ep.header.stamp, ep.header.frame_id = stamp, "world"
        self.pub_ep.publish(ep)
        links = np.asarray(st.heard, np.uint8).reshape(-1).tolist()
        if links != list(self.links_msg.heard):   # latched: only a change is news
            self.links_msg.heard = links
            self.links_msg.header.stamp, self.links_msg.header.frame_id = stamp, "world"
            self.pub_links.publish(self.links_msg)
        for i in range(self.n):
            pose = RobotPose(robot_id=i, x=float(st.pos[i, 0]), y=float(st.pos[i, 1]),
                             heading=float(st.view_dir[i]),
                             view_direction=float(st.view_dir[i]), valid=True)
            pose.header.stamp, pose.header.frame_id = stamp, "world"
            self.pub_pose[i].publish(pose)
            rows = scan_to_rows(st.scans[i], self.p.image_height)
            img = Image(height=rows.shape[0], width=rows.shape[1], encoding="rgb8",
                        is_bigendian=0, step=3 * rows.shape[1], data=rows.tobytes())
            img.header.stamp, img.header.frame_id = stamp, f"robot{i}/camera"
            self.pub_img[i].publish(img)

    def send_round(self, lights: dict[int, list[Light]]) -> None:
        for i, seen in lights.items():
            for lt in seen:
                m = OpticalSignal(robot_id=i, slot=lt.slot, chip_rate=float(lt.chip_rate),
                                  n_chips=int(lt.chips.size), chips=lt.chips.tobytes())
                m.header.stamp = Time(sec=lt.stamp[0], nanosec=lt.stamp[1])
                self.pub_light[i].publish(m)

    # -- inputs ----------------------------------------------------------------------
    def on_cmd(self, i: int, m: MoveCommand) -> None:
        cmd = self.guard.take(f"robot{i}/cmd", v.check_command, m, i, self.max_s[i])
        if cmd is not None:
            stop, theta, s = cmd
            stamp = (m.header.stamp.sec, m.header.stamp.nanosec)
            self.carry_out(self.loop.command(i, stamp, theta, s, stop))

    def on_liveliness(self, i: int, e) -> None:
        """A policy's cmd writer lost (killed) or gone: its robot stops, the others go on.

        Any change that leaves robot i without a live writer stops it, whatever the deltas
        say: the middleware sums the changes since the last take, so a regain and a loss
        between two executor turns read alive_count_change = not_alive_count_change = 0
        with alive_count = 0, which the old test (a positive not-alive delta) let pass, and
        the team froze for cmd_timeout_s. Stopping a robot whose writer is already lost
        again is a no-op (TwinLoop.lost), and its next valid command brings it back.
        """
        self.get_logger().info(
            f"robot{i}/cmd writers: {e.alive_count} alive ({e.alive_count_change:+d}), "
            f"{e.not_alive_count} not alive ({e.not_alive_count_change:+d})")
        if e.alive_count == 0:
            self.carry_out(self.loop.lost(i))

    def on_light(self, i: int, m: OpticalSignal) -> None:
        light = self.guard.take(f"robot{i}/owc/light_out", v.check_light, m,
                                self.loop.channel.n_slots)
        if light is not None:
            slot, chips, rate = light
            stamp = (m.header.stamp.sec, m.header.stamp.nanosec)
            self.carry_out(self.loop.light(i, slot, chips, rate, stamp))

    def on_reset(self, req: ResetWorld.Request, res: ResetWorld.Response
                 ) -> ResetWorld.Response:
        self.guard.drops.seen("reset_world")
        try:
            v.check_reset(req, self.n, len(self.loop.twin.env.entity_names) - self.n,
                          self.p.env.field_half_size)
        except v.Invalid as e:
            self.guard.drop("reset_world", e.field, str(e))
            res.success, res.message, res.episode = False, f"refused: {e}", 0
            return res

        def xy(x, y):
            return np.stack([x, y], -1) if len(x) else None
        pl = self.loop.placement_for(
            int(req.seed), xy(req.robot_x, req.robot_y),
            np.asarray(req.robot_view_direction) if len(req.robot_view_direction) else None,
            xy(req.landmark_x, req.landmark_y))
        self.carry_out(self.loop.reset_world(pl))
        res.success, res.message = True, f"{self.n} robots, seed {req.seed}"
        res.episode = self.loop.twin.episode
        return res

    def close(self) -> None:
        if self.summary:
            self.summary.close()


def main() -> None:
    run_node(SimNode, "sim_node")


if __name__ == "__main__":
    main()
