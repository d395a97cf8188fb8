"""Recorder node: every topic of the graph (found by discovery, re-checked every ``scan_s``)
into one MCAP file of serialized CDR with the message definitions (Foxglove opens it).
Pure part: owc_sim.mcap_record. Each topic is subscribed with the QoS its publishers offer (as
rosbag2 does): transient_local where every publisher latches (``/owc/links``), so the latched
message is recorded whenever the recorder joins; best_effort where any publisher is best effort
(a reliable request would match nothing). A topic is subscribed once it has a publisher."""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import List, Tuple

from .node_params import ParamError, check_range, declare, run_node


@dataclass
class RecorderParams:
    path: str = "run.mcap"        # output file (its directory must exist)
    scan_s: float = 0.1           # seconds between topic discovery passes (short: early
                                  # messages of volatile topics are lost before it)

    def __post_init__(self) -> None:
        check_range("scan_s", self.scan_s, 0.0, low_open=True)
        if not Path(self.path).resolve().parent.is_dir():
            raise ParamError(f"parameter 'path' = {self.path!r}: its directory does not "
                             "exist; allowed a file path in an existing directory")


def message_class(type_name: str):
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


def subscription_qos(offered: List[Tuple[str, str]]) -> Tuple[str, str]:
    """(reliability, durability) to request from publishers offering ``offered`` [(reliability,
    durability)] ('reliable' | 'best_effort', 'transient_local' | 'volatile'): the strongest
    request every publisher can serve."""
    if not offered:
        raise ValueError("no publishers: nothing to match yet")
    reliability = "reliable" if all(r == "reliable" for r, _ in offered) else "best_effort"
    durability = ("transient_local" if all(d == "transient_local" for _, d in offered)
                  else "volatile")
    return reliability, durability


def make_node():
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from .mcap_record import McapRecorder

    class RecorderNode(Node):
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

    return RecorderNode()


def main() -> None:
    run_node(make_node, "recorder_node")


if __name__ == "__main__":
    main()
