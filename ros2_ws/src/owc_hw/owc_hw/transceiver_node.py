"""OWC transceiver node, one per robot: ``beacon`` -> Manchester frame with CRC -> the optical
channel -> decoded ``owc/rx`` frames (only when the Tx was in view and the CRC checked; corrupt
frames are dropped and counted in the OwcFrame counters).

link sim: chips go out on ``owc/light_out`` and come back from the sim channel on
``owc/light_in`` (header stamp = the state the sender's beacon describes). link serial: the
Arduino (owc_hw.phy.SerialLink; docs/RIG.md). Lockstep: a beacon is sent at once
(slots are logical: the channel keeps them apart) and, after the round's last slot, ``owc/round``
(std_msgs/Header: stamp = the round's state, frame_id = number of senders decoded in it) tells
the policy that the round is complete. Realtime: a beacon waits for the start of the own slot.
Every input is checked (owc_common.validate): a beacon that a payload cannot carry, light whose
chips are not 0/1 or whose slot or size is wrong, is dropped and counted on ``diagnostics``.
"""
from __future__ import annotations

import time

import numpy as np
from owc_msgs.msg import Beacon, OpticalSignal, OwcFrame
from rclpy.node import Node
from std_msgs.msg import Header

from owc_common import validate as v
from owc_common.node_io import Guard, steady_clock
from owc_common.node_params import ParamError, declare, robot_index, run_node
from owc_common.qos import graph_qos

from .link import MAX_ENTITIES
from .phy import Link, SerialLink, SimLink
from .transceiver_core import Tdma, TransceiverCore, TransceiverParams


def make_link(p: TransceiverParams, slot: int, log=None) -> Link:
    """The physical layer the parameters name (the factory lives here, beside its one user,
    so that owc_hw.phy and transceiver_core never import each other).
    """
    if p.link == "sim":
        return SimLink()
    return SerialLink(p.serial_port, slot, p.n_slots, p.slot_ms, log=log)


class TransceiverNode(Node):
    """One robot's transceiver: beacons out through its Link, decoded frames in."""

    def __init__(self) -> None:
        super().__init__("transceiver")
        p = self.p = declare(self, TransceiverParams)
        self.robot = robot_index(self, p.robot_id)
        self.slot = self.robot if p.slot < 0 else p.slot
        if self.slot >= p.n_slots:
            raise ParamError(f"parameter 'slot' = {self.slot} (robot {self.robot}) is "
                             f"invalid: allowed 0..n_slots-1 = {p.n_slots - 1}")
        self.core = TransceiverCore(self.robot)
        self.link = make_link(p, self.slot, log=self.get_logger())
        self.tdma = Tdma(p.n_slots, self.slot, p.slot_ms / 1000.0)
        qos = graph_qos()
        self.guard = Guard(self)
        self.pub_rx = self.create_publisher(OwcFrame, "owc/rx", qos)
        self.pub_round = self.create_publisher(Header, "owc/round", qos)
        self.pub_light = self.create_publisher(OpticalSignal, "owc/light_out", qos)
        self.guard.subscribe(Beacon, "beacon", self.on_beacon)
        self.guard.subscribe(OpticalSignal, "owc/light_in", self.on_light)
        self.clock = steady_clock()   # slots and polling run in real time
        if p.link == "serial":
            self.create_timer(0.005, lambda: self.publish(self.link.poll(), None),
                              clock=self.clock)
        self.rounds = {}          # state stamp -> senders decoded in that round
        self.pending = None       # realtime: (chips, stamp) waiting for the own slot
        self.timer = None
        self.last_errors = (0, 0)
        self.get_logger().info(f"robot {self.robot}: link {p.link}, slot {self.slot}/"
                               f"{p.n_slots}, {p.mode}")

    def on_beacon(self, m) -> None:
        b = self.guard.take("beacon", v.check_beacon, m, self.robot, MAX_ENTITIES)
        if b is None:
            return
        try:
            payload = self.core.payload(*b)
        except ValueError as e:        # what the codec refuses beyond the checks
            return self.guard.drop("beacon", "payload", str(e))
        chips = self.link.send(payload)
        if chips is None:
            return
        if self.p.mode == "lockstep":
            return self.emit(chips, m.header.stamp)
        self.pending = (chips, m.header.stamp)
        if self.timer is None:
            now = time.time()
            self.timer = self.create_timer(max(self.tdma.next_start(now) - now, 1e-4),
                                           self.on_slot, clock=self.clock)

    def on_slot(self) -> None:
        self.timer.cancel()
        self.destroy_timer(self.timer)
        self.timer = None
        if self.pending is not None:
            self.emit(*self.pending)
            self.pending = None

    def emit(self, chips: np.ndarray, stamp) -> None:
        out = OpticalSignal(robot_id=self.robot, slot=self.slot,
                            chip_rate=2.0 * self.p.bit_rate, n_chips=int(chips.size),
                            chips=chips.tobytes())
        out.header.stamp, out.header.frame_id = stamp, f"robot{self.robot}/owc"
        self.pub_light.publish(out)

    def on_light(self, m) -> None:
        light = self.guard.take("owc/light_in", v.check_light, m, self.p.n_slots)
        if light is None:
            return
        slot, chips, _ = light
        key = (m.header.stamp.sec, m.header.stamp.nanosec)
        senders = self.rounds.setdefault(key, set())
        senders.update(self.publish(self.link.on_light(chips), m.header.stamp))
        if self.p.mode == "lockstep" and slot == self.p.n_slots - 1:
            marker = Header(stamp=m.header.stamp, frame_id=str(len(senders)))
            self.pub_round.publish(marker)
            self.rounds = {k: s for k, s in self.rounds.items() if k >= key}
        elif len(self.rounds) > 64:
            self.rounds = {key: senders}

    def publish(self, payloads, stamp):
        ok, crc, dec = self.link.stats()
        dec += self.core.beacon_errors
        if (crc, dec) != self.last_errors:
            self.get_logger().warn(f"dropped frames: {crc} CRC errors, {dec} decode errors "
                                   "since start", throttle_duration_sec=2.0)
            self.last_errors = (crc, dec)
        senders = []
        for b in self.core.decode(payloads):
            f = OwcFrame(receiver_id=self.robot, sender_id=b.sender, seq=b.seq,
                         x=b.x, y=b.y, view_direction=b.view_dir,
                         topology=[bool(t) for t in b.topology], crc_ok=True,
                         frames_ok=ok, crc_errors=crc, decode_errors=dec)
            f.header.stamp = self.get_clock().now().to_msg()
            f.header.frame_id = f"robot{self.robot}/owc"
            if stamp is not None:
                f.state_stamp = stamp
            self.pub_rx.publish(f)
            senders.append(b.sender)
        return senders

    def close(self) -> None:
        self.link.close()


def main() -> None:
    run_node(TransceiverNode, "transceiver_node")


if __name__ == "__main__":
    main()
