"""Recorder node: every topic of the graph (found by discovery, re-checked every ``scan_s``)
into one MCAP file of serialized CDR with the message definitions (Foxglove opens it).
Pure part: owc_sim.mcap_record."""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from .node_params import ParamError, check_range, declare, run_node


@dataclass
class RecorderParams:
    path: str = "run.mcap"        # output file (its directory must exist)
    scan_s: float = 0.5           # seconds between topic discovery passes

    def __post_init__(self) -> None:
        check_range("scan_s", self.scan_s, 0.0, low_open=True)
        if not Path(self.path).resolve().parent.is_dir():
            raise ParamError(f"parameter 'path' = {self.path!r}: its directory does not "
                             "exist; allowed a file path in an existing directory")


def message_class(type_name: str):
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


def make_node():
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from .mcap_record import McapRecorder

    class RecorderNode(Node):
        def __init__(self) -> None:
            super().__init__("recorder")
            self.p = declare(self, RecorderParams)
            self.rec = McapRecorder(self.p.path)
            self.qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
            self.subs = {}
            self.discover()
            self.create_timer(self.p.scan_s, self.discover)
            self.get_logger().info(f"recording to {self.p.path}")

        def discover(self) -> None:
            for topic, types in self.get_topic_names_and_types():
                if topic in self.subs or not types:
                    continue
                try:
                    cls = message_class(types[0])
                    self.rec.add_topic(topic, types[0])
                except (ImportError, AttributeError, FileNotFoundError, ValueError) as e:
                    self.get_logger().warn(f"not recording {topic} ({types[0]}): {e}")
                    self.subs[topic] = None
                    continue
                self.subs[topic] = self.create_subscription(
                    cls, topic, lambda data, t=topic: self.on_msg(t, data), self.qos, raw=True)

        def on_msg(self, topic: str, data: bytes) -> None:
            self.rec.write(topic, data, self.get_clock().now().nanoseconds)

        def close(self) -> None:
            self.rec.close()
            print(f"[recorder] {self.rec.count} messages -> {self.p.path}", flush=True)

    return RecorderNode()


def main() -> None:
    run_node(make_node, "recorder_node")


if __name__ == "__main__":
    main()
