"""MCU bridge node: firmware in the loop with the sim twin.

Starts the simavr harness (owc_hw.mcu_bridge.Harness: one simulated ATmega328P per robot
running the real OWC firmware, UART K on a pty symlinked at ``<links_dir>/robotK``) and drives
its optical gates from the sim node's ``owc/links`` (owc_msgs/OwcLinks, heard[rx, tx],
latched): MCU tx's LED reaches MCU rx's phototransistor iff the sim twin says rx hears tx. Each
robot then runs ``transceiver_node link:=serial serial_port:=<links_dir>/robotK`` instead of
``link:=sim``; nothing else in the graph changes (scripts/run_graph.sh --link serial).

All gates are closed until the first ``owc/links`` message. Every ``stats_period_s`` the
harness's lag behind real time is checked (warned above 0.1 s). A harness that exits or whose
simulated MCU crashes stops the node with an error (exit 1); the transceivers then report the
lost port and retry. An ``owc/links`` message of the wrong size or with entries other than
0/1 is dropped and counted on ``diagnostics``.
"""
from __future__ import annotations

from pathlib import Path

from owc_msgs.msg import OwcLinks
from rclpy.node import Node

from owc_common import validate as v
from owc_common.node_io import Guard, steady_clock
from owc_common.node_params import ParamError, declare, run_node
from owc_common.qos import latched_qos

from .mcu_bridge import BridgeParams, Harness, gates_mask, robot_links


class BridgeNode(Node):
    """The simavr harness of N MCUs, its optical gates following /owc/links."""

    def __init__(self) -> None:
        super().__init__("mcu_bridge")
        p = self.p = declare(self, BridgeParams)
        try:
            self.harness = Harness(robot_links(Path(p.links_dir), p.n_robots),
                                   harness=p.harness or None, firmware=p.firmware or None,
                                   gates=0)
        except FileNotFoundError as e:
            raise ParamError(f"parameter 'harness'/'firmware': {e}") from e
        self.guard = Guard(self)
        self.guard.subscribe(OwcLinks, p.links_topic, self.on_links, latched_qos())
        self.create_timer(p.stats_period_s, self.on_stats, clock=steady_clock())
        self.updates = 0
        self.get_logger().info(
            f"{p.n_robots} simulated MCUs, ports "
            f"{', '.join(str(x) for x in self.harness.links)}; gates closed until "
            f"{p.links_topic}")

    def on_links(self, m) -> None:
        n = self.p.n_robots
        data = self.guard.take(self.p.links_topic, v.check_links, m, n)
        if data is None:
            return
        mask = gates_mask([data[r * n:(r + 1) * n] for r in range(n)])
        if self.harness.set_gates(mask):
            self.updates += 1
            self.get_logger().debug(f"gates 0x{mask:x}")

    def on_stats(self) -> None:
        s = self.harness.stats()
        lag = float(s.get("lag_s", 0.0))
        msg = (f"sim {s.get('sim_s', 0):.1f} s, lag {lag:.3f} s, gates "
               f"0x{int(s.get('gates', 0)):x}, {self.updates} gate updates")
        if lag > 0.1:
            self.get_logger().warn(msg + ": the simulated MCUs run behind real time "
                                   "(loaded machine)", throttle_duration_sec=30.0)
        else:
            self.get_logger().info(msg, throttle_duration_sec=30.0)

    def close(self) -> None:
        self.harness.close()


def main() -> None:
    run_node(BridgeNode, "mcu_bridge_node")


if __name__ == "__main__":
    main()
