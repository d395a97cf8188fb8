"""The ROS side that every node of the graph shares: QoS profiles, and ``Guard``, which feeds
each received message through its check (owc_sim.validate), logs a throttled warning naming
the field of a dropped one, and publishes the node's counters on ``diagnostics``
(diagnostic_msgs/DiagnosticArray, relative name) about once a second.

rclpy is imported inside the functions, as in owc_sim.node_params, so the module imports
without ROS.
"""
from __future__ import annotations

import traceback
from typing import Any, Callable, Dict, Optional

from .node_params import Finished
from .validate import Drops

DEPTH = 50
# Liveliness of a policy's ``cmd`` writer (AUTOMATIC: asserted by the DDS threads, so a slow
# policy stays alive and only a dead or frozen process is lost). The sim requests the lease
# on a second, watch-only subscription; Fast DDS reports the loss when the reader's lease
# runs out, so the reader's lease is the stop latency of a killed policy (measured ~0.3 s).
CMD_OFFERED_LEASE_S = 0.1
CMD_WATCH_LEASE_S = 0.3


def graph_qos():
    """Every topic of the graph unless said otherwise: reliable, volatile, keep last 50."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def latched_qos():
    """Reliable, transient local, keep last 1 (a late joiner gets the last value)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def lease_qos(lease_s: float):
    """graph_qos with an AUTOMATIC liveliness lease: offered (publisher) or requested
    (subscriber). A requesting reader matches only writers that offer at most its lease."""
    from rclpy.duration import Duration
    from rclpy.qos import LivelinessPolicy
    q = graph_qos()
    q.liveliness = LivelinessPolicy.AUTOMATIC
    q.liveliness_lease_duration = Duration(seconds=lease_s)
    return q


def steady_clock():
    """Timers that must run in real time whatever use_sim_time says (stepping, TDMA slots,
    watchdogs, diagnostics)."""
    from rclpy.clock import Clock, ClockType
    return Clock(clock_type=ClockType.STEADY_TIME)


class Guard:
    """Input checks, drop counters and the diagnostics publisher of one node."""

    def __init__(self, node, period_s: float = 1.0,
                 extra: Optional[Callable[[], Dict[str, Any]]] = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        self.node, self.drops, self.extra = node, Drops(), extra
        self.log = node.get_logger()
        self.types = (DiagnosticArray, DiagnosticStatus, KeyValue)
        self.pub = node.create_publisher(DiagnosticArray, "diagnostics", 10)
        node.create_timer(period_s, self.publish, clock=steady_clock())

    def take(self, topic: str, check: Callable[..., Any], *args) -> Any:
        """check(*args), or None (counted, warned) when a field fails. Checks never return
        None themselves."""
        ok, value, warning = self.drops.take(topic, check, *args)
        if warning:
            self.log.warn(warning)
        return value if ok else None

    def drop(self, topic: str, field: str, text: str) -> None:
        """Count a drop found outside a check (e.g. a non-finite output that is not sent)."""
        warning = self.drops.drop(topic, field, text)
        if warning:
            self.log.warn(warning)

    def subscribe(self, cls, topic: str, callback: Callable[[Any], None], qos=None, **kw):
        """create_subscription whose callback can never end the node: an exception a check
        did not foresee is counted as <topic>.unexpected and logged with its traceback."""
        def guarded(msg) -> None:
            try:
                callback(msg)
            except Finished:
                raise
            except Exception as e:  # noqa: BLE001 - the last line of defence, counted
                warning = self.drops.drop(topic, "unexpected", f"{type(e).__name__}: {e}")
                if warning:
                    self.log.error(warning + "\n" + traceback.format_exc(limit=4))
        return self.node.create_subscription(cls, topic, guarded,
                                             graph_qos() if qos is None else qos, **kw)

    def publish(self) -> None:
        DiagnosticArray, DiagnosticStatus, KeyValue = self.types
        d = self.drops
        st = DiagnosticStatus(name=self.node.get_fully_qualified_name(),
                              level=DiagnosticStatus.WARN if d.dropped else DiagnosticStatus.OK,
                              message=f"{d.total_dropped} of {sum(d.received.values())} "
                                      "inputs dropped")
        values = d.values() + [(k, str(v)) for k, v in (self.extra() if self.extra else {}
                                                       ).items()]
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)
