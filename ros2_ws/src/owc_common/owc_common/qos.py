"""The graph's QoS profiles, by name (docs/GRAPH.md, "Topics": G, L and lease).

One place, so that a publisher and its subscribers cannot drift apart: a reliable reader does
not match a best-effort writer, and a transient-local reader does not match a volatile one.
rclpy is imported inside the functions, so this module imports without ROS.
"""
from __future__ import annotations

DEPTH = 50
# Liveliness of a policy's ``cmd`` writer (AUTOMATIC: asserted by the DDS threads, so a slow
# policy stays alive and only a dead or frozen process is lost). The sim requests the lease
# on a second, watch-only subscription; Fast DDS reports the loss when the reader's lease
# runs out, so the reader's lease is the stop latency of a killed policy (measured ~0.3 s).
CMD_OFFERED_LEASE_S = 0.1
CMD_WATCH_LEASE_S = 0.3


def graph_qos():  # G
    """Every topic of the graph unless said otherwise: reliable, volatile, keep last 50."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def latched_qos():  # L
    """Reliable, transient local, keep last 1 (a late joiner gets the last value)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def lease_qos(lease_s: float):  # G + lease
    """graph_qos with an AUTOMATIC liveliness lease: offered (publisher) or requested
    (subscriber). A requesting reader matches only writers that offer at most its lease.
    """
    from rclpy.duration import Duration
    from rclpy.qos import LivelinessPolicy
    q = graph_qos()
    q.liveliness = LivelinessPolicy.AUTOMATIC
    q.liveliness_lease_duration = Duration(seconds=lease_s)
    return q
