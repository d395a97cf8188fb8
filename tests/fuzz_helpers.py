"""Helpers of the bad-input, fuzz and kill tests: non-finite fields of any ROS message, the
nodes' ``diagnostics`` counters, stamps of lockstep ticks, and adversarial field values.

Diagnostics contract (owc_common.node_io): every node publishes ``diagnostics``
(diagnostic_msgs/DiagnosticArray) about once a second; one status per node, its values
``received.<topic>`` (messages taken in) and ``dropped.<topic>.<field>`` (messages refused
for that field), integers as text.
"""
from __future__ import annotations

import math
import random
from typing import Dict, List

from ros_helpers import spin_until

NAN, INF = float("nan"), float("inf")
# values a float field is fuzzed with (float32 fields take all of these through rclpy)
BAD_FLOATS = [NAN, INF, -INF, 1e30, -1e30, 3.4e38]


def nonfinite(msg, prefix: str = "") -> List[str]:
    """Names of the float fields of ``msg`` (nested, arrays included) that are NaN or inf."""
    out: List[str] = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            out += nonfinite(value, f"{prefix}{name}.")
        elif isinstance(value, float):
            if not math.isfinite(value):
                out.append(prefix + name)
        elif isinstance(value, (list, tuple)) or type(value).__name__ in ("array", "ndarray"):
            for k, item in enumerate(value):
                if hasattr(item, "get_fields_and_field_types"):
                    out += nonfinite(item, f"{prefix}{name}[{k}].")
                elif isinstance(item, float) and not math.isfinite(item):
                    out.append(f"{prefix}{name}[{k}]")
                    break
    return out


def stamp(tick: int, dt: float = 0.1):
    """builtin_interfaces/Time of a lockstep tick (owc_sim.twin.stamp_of)."""
    from builtin_interfaces.msg import Time

    ns = int(round(tick * dt * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class DiagWatch:
    """Latest counters of each node that publishes on ``topic`` (DiagnosticArray)."""

    def __init__(self, node, topic: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.counts: Dict[str, Dict[str, int]] = {}
        self.messages = 0
        node.create_subscription(DiagnosticArray, topic, self._on, 10)

    def _on(self, msg) -> None:
        self.messages += 1
        for st in msg.status:
            self.counts[st.name] = {kv.key: int(kv.value) for kv in st.values
                                    if kv.value.lstrip("-").isdigit()}

    def of(self, name_part: str) -> Dict[str, int]:
        """Counters of the one node whose status name contains ``name_part``."""
        for name, counts in self.counts.items():
            if name_part in name:
                return counts
        return {}

    def dropped(self, name_part: str, key_part: str = "") -> int:
        return sum(v for k, v in self.of(name_part).items()
                   if k.startswith("dropped.") and key_part in k)

    def received(self, name_part: str) -> int:
        return sum(v for k, v in self.of(name_part).items() if k.startswith("received."))


def wait_diag(node, watch: DiagWatch, name_part: str, key_part: str, timeout: float = 5.0
              ) -> int:
    """Spin until node ``name_part`` reports a drop whose key contains ``key_part``."""
    spin_until(node, lambda: watch.dropped(name_part, key_part) > 0, timeout=timeout)
    return watch.dropped(name_part, key_part)


def wait_matched(node, pubs, timeout: float = 30.0) -> bool:
    return spin_until(node, lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout)


def bad_float(rng: random.Random) -> float:
    return rng.choice(BAD_FLOATS)


def bad_int(rng: random.Random, n: int) -> int:
    """An index that is out of range for ``n`` entries (uint32 fields)."""
    return rng.choice([n, n + 1, 99, 255, 256, 2 ** 31, 2 ** 32 - 1])
