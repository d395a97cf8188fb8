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
owc_sim.twin and owc_sim.sim_params (pure); this file only converts messages.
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
from .twin import Light, OpticalChannel, SimTwin, Timeouts, stamp_of, tick_of


class SimNode(Node):
    """The sim twin on the graph: SimTwin + OpticalChannel behind topics and a service."""

    def __init__(self) -> None:
        super().__init__("sim")
        p = self.p = declare(self, SimParams, world=True)
        self.dt = 1.0 / p.rate_hz
        self.twin = SimTwin(p.env, seed=p.seed, block=p.block,
                            timeouts=Timeouts(p.resend_s, p.cmd_timeout_s))
        n = self.n = self.twin.n
        self.max_s = [float(s) for s in self.twin.env.max_distance.tolist()]
        self.channel = OpticalChannel(n, p.n_slots or n, p.channel_ber, p.channel_seed)
        self.guard = Guard(self, extra=lambda: {
            f"robot{i}.stopped": int(i not in self.twin.active) for i in range(n)})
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
        self.covered, self.summary = [], None
        if p.summary_path:
            self.summary = open(p.summary_path, "a")
        self.publish(self.twin.reset())
        period = self.dt if p.mode == "realtime" else 0.05
        self.create_timer(period, self.on_timer, clock=steady_clock())
        self.get_logger().info(f"{p.task} x{n} robots, comm {p.comm}, {p.mode}")

    # -- publishing ------------------------------------------------------------------
    def stamp(self, tick: int):
        sec, nsec = stamp_of(tick, self.dt)
        return Time(sec=sec, nanosec=nsec)

    def publish(self, st, repeat: bool = False) -> None:
        stamp = self.stamp(st.tick)
        self.pub_clock.publish(Clock(clock=stamp))
        if not repeat:
            self.round_sent = None
            self.covered = [] if st.step == 0 else self.covered
            self.covered.append(st.covered_fraction)
        ep = EpisodeStatus(task=self.p.task, episode=st.episode, step=st.step,
                           max_steps=self.p.max_steps, done=st.done,
                           reward=st.reward.tolist(),
                           covered_fraction=st.covered_fraction, success=st.success,
                           landmark_x=st.landmark_pos[:, 0].tolist(),
                           landmark_y=st.landmark_pos[:, 1].tolist())
        ep.header.stamp, ep.header.frame_id = stamp, "world"
        self.pub_ep.publish(ep)
        links = np.asarray(st.heard, np.uint8).reshape(-1).tolist()
        if links != list(self.links_msg.heard):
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

    def send_round(self, lights) -> None:
        for i, seen in lights.items():
            for lt in seen:
                m = OpticalSignal(robot_id=i, slot=lt.slot, chip_rate=float(lt.chip_rate),
                                  n_chips=int(lt.chips.size), chips=lt.chips.tobytes())
                m.header.stamp = Time(sec=lt.stamp[0], nanosec=lt.stamp[1])
                self.pub_light[i].publish(m)

    # -- inputs ----------------------------------------------------------------------
    def on_cmd(self, i: int, m) -> None:
        cmd = self.guard.take(f"robot{i}/cmd", v.check_command, m, i, self.max_s[i])
        if cmd is None:
            return
        stop, theta, s = cmd
        was_active = i in self.twin.active
        if self.p.mode == "realtime":
            self.twin.command_realtime(i, theta, s, stop)
        else:
            tick = tick_of(m.header.stamp.sec, m.header.stamp.nanosec, self.dt)
            if self.twin.command(i, tick, theta, s, stop):
                self.go_on()
        if stop and was_active:       # say so at once: who watches sees the stop now
            self.get_logger().info(f"robot {i} stopped (its stop command)")
            self.guard.publish()

    def on_liveliness(self, i: int, e) -> None:
        """A policy's cmd writer lost (killed) or gone: stop its robot, the others go on."""
        if e.alive_count == 0 and (e.not_alive_count_change > 0 or e.alive_count_change < 0):
            if self.twin.stop(i, "liveliness"):
                self.get_logger().warn(f"robot {i} silent (its policy's liveliness lost): "
                                       "stopped; the others go on")
                self.guard.publish()
                if self.p.mode == "lockstep":
                    self.go_on()

    def go_on(self) -> None:
        """After a command or a stop: deliver the round / step if nobody is missing."""
        if self.round_sent is None:
            self.maybe_deliver()
        self.maybe_step()

    def on_light(self, i: int, m) -> None:
        light = self.guard.take(f"robot{i}/owc/light_out", v.check_light, m,
                                self.channel.n_slots)
        if light is None:
            return
        slot, chips, rate = light
        st = self.twin.state
        tick = tick_of(m.header.stamp.sec, m.header.stamp.nanosec, self.dt)
        if self.p.mode == "lockstep" and (tick != st.tick or self.round_sent is not None):
            if tick == st.tick and self.round_sent is not None:
                self.send_round(self.round_sent)  # a resent beacon: someone missed it
            return
        self.channel.add(Light(i, slot, chips, (m.header.stamp.sec, m.header.stamp.nanosec),
                               rate))
        self.maybe_deliver()

    def maybe_deliver(self) -> None:
        st = self.twin.state
        if self.p.mode == "lockstep" and self.channel.complete(self.twin.active):
            self.round_sent = self.channel.deliver(st.heard, True, stamp_of(st.tick, self.dt))
            self.send_round(self.round_sent)

    def maybe_step(self) -> None:
        if self.twin.all_commanded():
            self.advance(self.twin.step())

    def advance(self, st) -> None:
        if st.done:
            self.publish(st)
            self.finish_episode(st)
            if self.p.episodes and st.episode + 1 >= self.p.episodes:
                time.sleep(0.3)  # let the last messages leave before the process does
                raise Finished()
            st = self.twin.reset()
        self.publish(st)

    def finish_episode(self, st) -> None:
        c = self.covered
        rec = {"episode": st.episode, "covered": c, "arrival_10": c[min(10, len(c) - 1)],
               "arrival_20": c[min(20, len(c) - 1)],
               "stopped": sorted(set(range(self.n)) - self.twin.active),
               "final_pos": st.pos.round(5).tolist()}
        if self.summary:
            self.summary.write(json.dumps(rec) + "\n")
            self.summary.flush()

    def on_timer(self) -> None:
        if self.p.mode == "realtime":
            if self.channel.pending:
                st = self.twin.state
                self.send_round(self.channel.deliver(st.heard, False, stamp_of(st.tick, self.dt)))
            if self.twin.realtime_silent():
                self.guard.publish()
            return self.advance(self.twin.step())
        beacons = None if self.round_sent is not None else set(self.channel.pending)
        action, silent = self.twin.stalled(beacons)
        if action == "drop":
            self.get_logger().warn(f"robots {silent} silent for more than "
                                   f"{self.p.cmd_timeout_s:g} s: stopped")
            self.guard.publish()
            self.go_on()
        elif action == "resend":
            self.publish(self.twin.state, repeat=True)  # same tick again (start-up)
            if self.round_sent is not None:
                self.send_round(self.round_sent)

    def on_reset(self, req, res):
        res.success, res.message, res.episode = self.reset_world(req)
        return res

    def reset_world(self, req):
        n, tw = self.n, self.twin
        m = len(tw.env.entity_names) - n
        self.guard.drops.seen("reset_world")
        try:
            v.check_reset(req, n, m, self.p.env.field_half_size)
        except v.Invalid as e:
            self.guard.drop("reset_world", e.field, str(e))
            return False, f"refused: {e}", 0
        if req.seed >= 0:
            pl = tw.random_placement(int(req.seed))
        else:
            pl = tw.placement(tw.episode + 1)
        if len(req.robot_x):
            pl.agent_pos = np.stack([req.robot_x, req.robot_y], -1).astype(np.float32)
        if len(req.robot_view_direction):
            pl.agent_dir = np.asarray(req.robot_view_direction, np.float32)
        if len(req.landmark_x):
            pl.landmark_pos = np.stack([req.landmark_x, req.landmark_y], -1).astype(np.float32)
        self.channel.pending = {}
        self.publish(tw.reset(pl))
        return True, f"{n} robots, seed {req.seed}", tw.episode

    def close(self) -> None:
        if self.summary:
            self.summary.close()


def main() -> None:
    run_node(SimNode, "sim_node")


if __name__ == "__main__":
    main()
