"""The owc graph's launch descriptions as data, pure (no ROS, no launch): which nodes start,
under which namespace, with which parameters. One description for every way the graph starts:

- ``launch/sim_twin.launch.py`` and ``launch/rig.launch.py`` turn it into launch_ros Nodes
  (``ros2 launch owc_bringup ...`` where launch exists: the rig's apt ROS; the PyPI wheels
  have no launch);
- ``scripts/run_graph.sh`` (sim twin, firmware in the loop, ``--mode hw``) and
  ``docker/robot.sh`` (one rig robot) start the same nodes from the command lines that
  ``python -m owc_bringup.graph`` prints (through ``owc_graph`` in scripts/node_params.sh).

Parameters beyond the nodes' defaults come from the parameter files of ``config/``
(``link_sim.yaml``, ``link_serial.yaml``: the truth, also usable with ``--params-file``) and
from what depends on the run (robot count, checkpoint, episodes). The checkpoint goes to the
sim and the line scans as well as the policies: their world (FOV, scan width, N, task,
history) is the checkpoint's, and a node set otherwise refuses to start (owc_common.world).
tests/test_launch_descriptions.py checks that every executable and parameter named here
exists in its package and parameter dataclass.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

import yaml

# Over a serial link each robot sends once a TDMA cycle (n_robots * slot): the policy keeps the
# frames heard within one cycle plus this margin, so it never forgets a robot between beacons.
FRAME_AGE_MARGIN_MS = 100

# (package, executable) -> "module:Class" of its ONE parameter dataclass (docs/GRAPH.md)
PARAMS = {
    ("owc_sim", "sim_node"): "owc_sim.sim_params:SimParams",
    ("owc_hw", "linescan_node"): "owc_hw.linescan_core:LineScanParams",
    ("owc_hw", "transceiver_node"): "owc_hw.transceiver_core:TransceiverParams",
    ("owc_hw", "camera_node"): "owc_hw.camera_source:CameraNodeParams",
    ("owc_hw", "toio_node"): "owc_hw.toio_params:ToioNodeParams",
    ("owc_hw", "mcu_bridge_node"): "owc_hw.mcu_bridge:BridgeParams",
    ("owc_policy", "policy_node"): "owc_policy.agent:PolicyParams",
    ("owc_bringup", "recorder_node"): "owc_bringup.mcap_record:RecorderParams",
}


@dataclass
class NodeSpec:
    name: str                      # the launcher's name for it (log file, dry-run line)
    package: str
    executable: str
    namespace: str = ""            # "" = /
    parameters: Dict[str, Any] = field(default_factory=dict)

    def argv(self) -> List[str]:
        """``ros2 run`` arguments after PKG EXE: --ros-args, the namespace, -p name:=value."""
        out = ["--ros-args"] + (["-r", f"__ns:={self.namespace}"] if self.namespace else [])
        for k, v in self.parameters.items():
            out += ["-p", f"{k}:={param_text(v)}"]
        return out


def param_text(value: Any) -> str:
    """A value as ``-p name:=TEXT`` writes it (ROS parses TEXT as YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def config_dir() -> Path:
    """config/ of this source tree, else share/owc_bringup/config of the install."""
    here = Path(__file__).resolve().parents[1] / "config"
    if here.is_dir():
        return here
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        d = Path(prefix) / "share" / "owc_bringup" / "config"
        if prefix and d.is_dir():
            return d
    raise FileNotFoundError("no owc_bringup config/ (source tree or AMENT_PREFIX_PATH)")


def link_params(link: str) -> Dict[str, Dict[str, Any]]:
    """{node name: parameters} of config/link_<link>.yaml (ROS 2 parameter file, /**/ keys)."""
    text = (config_dir() / f"link_{link}.yaml").read_text()
    return {key.rsplit("/", 1)[-1]: dict((body or {}).get("ros__parameters") or {})
            for key, body in (yaml.safe_load(text) or {}).items()}


def robot_nodes(i: int, n: int, checkpoint: str, link: str, sync: str, port: str = "",
                ns: Optional[str] = None, suffix: Optional[str] = None) -> List[NodeSpec]:
    """Line scan, transceiver and (with a checkpoint) policy of robot i of n."""
    cfg = link_params(link)
    ns = f"/robot{i}" if ns is None else ns
    sfx = str(i) if suffix is None else suffix
    world = {"checkpoint": checkpoint} if checkpoint else {}
    tx = {"mode": sync, **cfg.get("transceiver", {}), "n_slots": n}
    if link == "serial":
        tx["serial_port"] = port
    out = [NodeSpec(f"linescan{sfx}", "owc_hw", "linescan_node", ns, dict(world)),
           NodeSpec(f"transceiver{sfx}", "owc_hw", "transceiver_node", ns, tx)]
    if checkpoint:
        pol = {"checkpoint": checkpoint, "mode": sync, **cfg.get("policy", {})}
        if link == "serial":
            ms = n * float(tx["slot_ms"]) + FRAME_AGE_MARGIN_MS
            pol["frame_max_age_s"] = round(ms / 1000.0, 3)
        out.append(NodeSpec(f"policy{sfx}", "owc_policy", "policy_node", ns, pol))
    return out


def sim_twin(checkpoint: str, robots: int = 3, task: str = "", comm: str = "owc",
             episodes: int = 10, seed: int = 12345, sync: str = "lockstep", rate: float = 10.0,
             summary: str = "", mcap: str = "", link: str = "sim", ports: str = "",
             mode: str = "sim", serial_prefix: str = "/dev/owc_r") -> List[NodeSpec]:
    """scripts/run_graph.sh's graph: the recorder (mcap set), the sim (mode sim), the MCU bridge
    (link serial: firmware in the loop, ports under ``ports``), per robot toio + camera (mode
    hw) and the robot nodes. episodes > 0 also sets the sim's block: episode k is env k of
    evaluate(episodes=N, batch_size=N) (docs/GRAPH.md); 0 runs until stopped.
    """
    out: List[NodeSpec] = []
    if mcap:
        out.append(NodeSpec("recorder", "owc_bringup", "recorder_node", "", {"path": mcap}))
    if mode == "sim":
        sim: Dict[str, Any] = {"checkpoint": checkpoint}
        if task:
            sim["task"] = task
        sim.update(n_agents=robots, comm=comm, mode=sync, rate_hz=float(rate), seed=seed,
                   episodes=episodes)
        if episodes > 0:
            sim["block"] = episodes
        if summary:
            sim["summary_path"] = summary
        out.append(NodeSpec("sim", "owc_sim", "sim_node", "", sim))
    tx_link = "serial" if (link == "serial" or mode == "hw") else "sim"
    if link == "serial":
        out.append(NodeSpec("bridge", "owc_hw", "mcu_bridge_node", "",
                            {"n_robots": robots, "links_dir": ports}))
        serial_prefix = f"{ports}/robot"
    for i in range(robots):
        if mode == "hw":
            out += [NodeSpec(f"toio{i}", "owc_hw", "toio_node", f"/robot{i}"),
                    NodeSpec(f"camera{i}", "owc_hw", "camera_node", f"/robot{i}")]
        out += robot_nodes(i, robots, checkpoint, tx_link, sync, f"{serial_prefix}{i}")
    return out


def rig(robot_id: int, n_robots: int = 3, checkpoint: str = "", serial_port: str = "/dev/ttyUSB0",
        cube_name: str = "", camera_source: str = "/dev/video0", sim2real_model: str = "",
        estop_topic: str = "/estop") -> List[NodeSpec]:
    """docker/robot.sh's robot: toio, camera, line scan (+ Sim2Real), serial transceiver and,
    with a checkpoint, the policy, under /robot<robot_id>.
    """
    ns = f"/robot{robot_id}"
    out = [NodeSpec("toio", "owc_hw", "toio_node", ns,
                    {"cube_name": cube_name, "estop_topic": estop_topic}),
           NodeSpec("camera", "owc_hw", "camera_node", ns, {"source": camera_source})]
    robot = robot_nodes(robot_id, n_robots, checkpoint, "serial", "realtime", serial_port,
                        ns=ns, suffix="")
    robot[0].parameters["sim2real_model"] = sim2real_model
    return out + robot


def main(argv: Optional[List[str]] = None) -> None:
    """Print one shell-quoted line per node: NAME PKG EXE --ros-args ... (for the launchers)."""
    ap = argparse.ArgumentParser(prog="python -m owc_bringup.graph", description=main.__doc__)
    sub = ap.add_subparsers(dest="graph", required=True)
    s = sub.add_parser("sim_twin", help="scripts/run_graph.sh's nodes")
    s.add_argument("--checkpoint", required=True)
    for name, kind, default in (("robots", int, 3), ("task", str, ""), ("comm", str, "owc"),
                                ("episodes", int, 10), ("seed", int, 12345),
                                ("sync", str, "lockstep"), ("rate", float, 10.0),
                                ("summary", str, ""), ("mcap", str, ""), ("link", str, "sim"),
                                ("ports", str, ""), ("mode", str, "sim"),
                                ("serial-prefix", str, "/dev/owc_r")):
        s.add_argument(f"--{name}", type=kind, default=default)
    r = sub.add_parser("rig", help="docker/robot.sh's nodes")
    r.add_argument("--robot-id", type=int, required=True)
    for name, kind, default in (("n-robots", int, 3), ("checkpoint", str, ""),
                                ("serial-port", str, "/dev/ttyUSB0"), ("cube-name", str, ""),
                                ("camera-source", str, "/dev/video0"),
                                ("sim2real-model", str, ""), ("estop-topic", str, "/estop")):
        r.add_argument(f"--{name}", type=kind, default=default)
    a = vars(ap.parse_args(argv))
    build = sim_twin if a.pop("graph") == "sim_twin" else rig
    for node in build(**a):
        print(shlex.join([node.name, node.package, node.executable, *node.argv()]))


if __name__ == "__main__":
    main(sys.argv[1:])
