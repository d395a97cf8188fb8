"""Recorder node: every topic of the graph (found by discovery, re-checked every ``scan_s``)
into one MCAP file of serialized CDR with the message definitions (Foxglove opens it).
Pure part: owc_bringup.mcap_record (also its parameters and the QoS rule). Each topic is
subscribed with the QoS its publishers offer (as rosbag2 does): transient_local where every
publisher latches (``/owc/links``), so the latched message is recorded whenever the recorder
joins; best_effort where any publisher is best effort (a reliable request would match
nothing). A topic is subscribed once it has a publisher.
"""
from __future__ import annotations

import importlib

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from owc_common.node_params import declare, run_node

from .mcap_record import McapRecorder, RecorderParams, subscription_qos


def message_class(type_name: str):
    """'pkg/msg/Type' -> the generated message class (imported on first use)."""
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


class RecorderNode(Node):
    """Every topic it discovers -> one MCAP file (owc_bringup.mcap_record)."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.p = declare(self, RecorderParams)
        self.rec = McapRecorder(self.p.path)
        self.subs = {}
        self.discover()
        self.create_timer(self.p.scan_s, self.discover)
        self.get_logger().info(f"recording to {self.p.path}")

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or not types:
                continue
            offered = [(p.qos_profile.reliability.name.lower(),
                        p.qos_profile.durability.name.lower())
                       for p in self.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # only subscribers so far: wait for a publisher to match its QoS
            rel, dur = subscription_qos(offered)
            qos = QoSProfile(depth=200, reliability=ReliabilityPolicy[rel.upper()],
                             durability=DurabilityPolicy[dur.upper()])
            try:
                cls = message_class(types[0])
                self.rec.add_topic(topic, types[0])
            except (ImportError, AttributeError, FileNotFoundError, ValueError) as e:
                self.get_logger().warn(f"not recording {topic} ({types[0]}): {e}")
                self.subs[topic] = None
                continue
            self.subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self.on_msg(t, data), qos, raw=True)

    def on_msg(self, topic: str, data: bytes) -> None:
        self.rec.write(topic, data, self.get_clock().now().nanoseconds)

    def close(self) -> None:
        self.rec.close()
        print(f"[recorder] {self.rec.count} messages -> {self.p.path}", flush=True)


def main() -> None:
    run_node(RecorderNode, "recorder_node")


if __name__ == "__main__":
    main()
