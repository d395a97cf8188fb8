"""The ROS side that every node of the graph shares: ``Guard``, which feeds each received
message through its check (owc_common.validate), logs a throttled warning naming the field of
a dropped one, and publishes the node's counters on ``diagnostics``
(diagnostic_msgs/DiagnosticArray, relative name) about once a second; and the steady clock of
the timers that must run in real time. The QoS profiles are owc_common.qos.

rclpy is imported inside the functions, as in owc_common.node_params, so the module imports
without ROS (the pure checks it wraps are tested without it).
"""
from __future__ import annotations

import traceback
from typing import Any, Callable, Dict, Optional

from .node_params import Finished
from .qos import graph_qos
from .validate import Drops


def steady_clock():
    """Timers that must run in real time whatever use_sim_time says (stepping, TDMA slots,
    watchdogs, diagnostics).
    """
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
        None themselves.
        """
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
        did not foresee is counted as <topic>.unexpected and logged with its traceback.
        """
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
        values = d.values() + [(k, str(v)) for k, v in
                               (self.extra() if self.extra else {}).items()]
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)
