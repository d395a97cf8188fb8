"""toio node, one per robot: a toio Core Cube as the robot's body.

  pose          owc_msgs/RobotPose  mat pose mapped to the world (owc_hw.mat_frame); valid=false
                                    while the mat is lost or the cube is silent
  cmd           owc_msgs/MoveCommand  turn the view to theta, then go distance (self-expiring
                                    0x03); honoured cmd_timeout (0.5 s) after its last message
  /estop        std_msgs/Bool (RELIABLE + TRANSIENT_LOCAL)  true: stop now and latch
  toio/status   std_msgs/String (latched)  "ok", "connecting: ...", "silent: ...", ...
  tuning/start  std_msgs/Bool      true starts the OWC tuning mode (owc_hw.tuning), false aborts
  tuning/state  std_msgs/String (latched)
  <tuning_rx_topics>  owc_msgs/OwcFrame  other robots' owc/rx: a frame from this robot = signal

The cube is driven on an asyncio loop in a second thread (owc_hw.toio_driver); ROS callbacks
hand work to it with run_coroutine_threadsafe, so every BLE write happens on that one loop.
A ``cmd`` whose theta or distance is not finite or out of range (distance beyond the field's
diagonal) is dropped and counted on ``diagnostics``; a stop is never refused for them.
"""
from __future__ import annotations

import asyncio
import math
import threading
import time

from owc_msgs.msg import MoveCommand, OwcFrame, RobotPose
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool, String

from owc_common import validate as v
from owc_common.node_io import Guard, steady_clock
from owc_common.node_params import declare, robot_index, run_node
from owc_common.qos import latched_qos

from .toio_driver import Status, ToioDriver
from .toio_params import ToioNodeParams, schedule_silence
from .tuning import TxTuning


class ToioNode(Node):
    """One toio cube as a robot's body: pose out, cmd in, e-stop, OWC tuning."""

    def __init__(self) -> None:
        latched = latched_qos()
        super().__init__("toio")
        self.p = declare(self, ToioNodeParams)
        self.robot = robot_index(self, self.p.robot_id)
        self.iface = self.p.interface()
        self.driver = ToioDriver(self.iface, self.p.frame(), self.p.driver_config())
        self.tuning = TxTuning(self.p.tuning_config())
        self.pose_pub = self.create_publisher(RobotPose, "pose", 10)
        self.status_pub = self.create_publisher(String, "toio/status", latched)
        self.tuning_pub = self.create_publisher(String, "tuning/state", latched)
        self.guard = g = Guard(self)
        self.max_move = math.hypot(self.p.field_width_m, self.p.field_height_m)
        g.subscribe(MoveCommand, "cmd", self.on_cmd, 10)
        g.subscribe(Bool, self.p.estop_topic, self.on_estop, latched)
        g.subscribe(Bool, "tuning/start", self.on_tuning, 10)
        for topic in self.p.rx_topics:
            g.subscribe(OwcFrame, topic, self.on_rx, 10)
        self.create_timer(1.0 / self.p.pose_rate_hz, self.publish, clock=steady_clock())
        self._said = ("", "")
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_until_complete,
                                       args=(self._main(),), daemon=True)
        self.thread.start()
        self.get_logger().info(f"robot {self.robot}: toio {self.p.backend} "
                               f"{self.p.cube_name or '(nearest)'}, field "
                               f"{self.p.field_width_m} x {self.p.field_height_m} m")

    # -- asyncio side ------------------------------------------------------------------
    async def _main(self) -> None:
        self.stop_event = asyncio.Event()
        while not self.stop_event.is_set():
            try:
                await self.driver.start()
                break
            except Exception as e:  # noqa: BLE001 - any BLE failure: report and retry
                self.driver.last_error = f"{type(e).__name__}: {e}"
                await asyncio.sleep(self.p.retry_s)
        if self.p.backend == "fake":
            schedule_silence(self.iface, self.p.fake_silent_after)
        await asyncio.gather(self.driver.run(self.stop_event), self._tuning_loop())
        await self.driver.close()

    async def _tuning_loop(self) -> None:
        while not self.stop_event.is_set():
            if self.tuning.active:
                await self._act(self.tuning.update(time.monotonic(),
                                                   turn_done=not self.driver.moving))
            await asyncio.sleep(0.05)

    async def _act(self, act) -> None:
        if act.turn_to is not None:
            # a turn on the spot: a 0x03 to the current point with the new angle
            await self.driver.write_raw(self.driver.plan(act.turn_to, 0.0))
            self.driver.keep_alive(self.tuning.cfg.turn_timeout_s + 0.5)
        if act.stop:
            await self.driver.send_command(0.0, 0.0, stop=True)

    async def _tuning_cmd(self, start: bool) -> None:
        if start and self.driver.pose.valid and not self.driver.estop:
            await self._act(self.tuning.start(time.monotonic(),
                                              self.driver.pose.view_direction))
        elif not start:
            await self._act(self.tuning.abort())

    async def _tuning_signal(self) -> None:
        await self._act(self.tuning.on_signal(time.monotonic()))

    def _submit(self, coro) -> None:
        asyncio.run_coroutine_threadsafe(coro, self.loop)

    # -- ROS side ----------------------------------------------------------------------
    def on_cmd(self, m) -> None:
        cmd = self.guard.take("cmd", v.check_command, m, self.robot, self.max_move)
        if cmd is None:
            return
        stop, theta, s = cmd
        if self.tuning.active:
            self.get_logger().warn("cmd ignored: tuning in progress",
                                   throttle_duration_sec=2.0)
            return
        key = (m.header.stamp.sec, m.header.stamp.nanosec, theta, s)
        self._submit(self.driver.send_command(theta, s, key, stop=stop))

    def on_estop(self, m) -> None:
        if m.data:
            self._submit(self._tuning_cmd(False))
        self._submit(self.driver.set_estop(bool(m.data)))

    def on_tuning(self, m) -> None:
        self._submit(self._tuning_cmd(bool(m.data)))

    def on_rx(self, m) -> None:
        if m.sender_id == self.robot:
            self._submit(self._tuning_signal())

    def publish(self) -> None:
        d, pose = self.driver, self.driver.pose
        if not v.all_finite(pose.x, pose.y, pose.heading, pose.view_direction):
            return self.guard.drop("out/pose", "x/y/heading", f"driver pose {pose}")
        msg = RobotPose(robot_id=self.robot, x=pose.x, y=pose.y, heading=pose.heading,
                        view_direction=pose.view_direction, valid=pose.valid)
        age = max(0.0, time.monotonic() - pose.stamp) if pose.stamp else 0.0
        msg.header.stamp = (self.get_clock().now() - Duration(seconds=age)).to_msg()
        msg.header.frame_id = self.p.frame_id
        self.pose_pub.publish(msg)
        status = d.status.value + (f": {d.last_error}" if d.last_error else "")
        if d.status is Status.OK and d.estop:
            status = "ok: e-stop latched"
        said = (status, self.tuning.describe())
        if said[0] != self._said[0]:
            if d.status is Status.OK:  # one severity per call site (rclpy rule)
                self.get_logger().info(f"status {status}")
            else:
                self.get_logger().warn(f"status {status}")
            self.status_pub.publish(String(data=status))
        if said[1] != self._said[1]:
            self.tuning_pub.publish(String(data=said[1]))
        self._said = said

    def close(self) -> None:
        if hasattr(self, "stop_event"):
            self.loop.call_soon_threadsafe(self.stop_event.set)
        self.thread.join(timeout=2.0)


def main() -> None:
    run_node(ToioNode, "toio_node")


if __name__ == "__main__":
    main()
