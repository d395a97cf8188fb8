"""The launch descriptions (issue 11): launch/sim_twin.launch.py and launch/rig.launch.py are
parsed and run against stand-ins of launch / launch_ros (the PyPI wheels have neither), and
every node they start, and every node of owc_bringup.graph's descriptions that run_graph.sh and
docker/robot.sh start, names an executable its package installs and only parameters its
parameter dataclass declares, with values that dataclass accepts. The parameter files of
config/ name only nodes and parameters that exist.
"""
from __future__ import annotations

import importlib
import re
import sys
import types
from dataclasses import fields
from pathlib import Path
from typing import Dict, List, Tuple

import pytest
import yaml

from graph_helpers import make_checkpoint
from owc_bringup import graph
from owc_common.node_params import from_values

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src"
LAUNCH = SRC / "owc_bringup" / "launch"


def entry_points(pkg: str) -> Dict[str, str]:
    """console_scripts of a package's setup.py: executable -> module."""
    text = (SRC / pkg / "setup.py").read_text()
    return dict(re.findall(r'"(\w+) = ([\w.]+):main"', text))


def params_class(pkg: str, exe: str):
    module, _, name = graph.PARAMS[(pkg, exe)].partition(":")
    return getattr(importlib.import_module(module), name)


def check_node(pkg: str, exe: str, params: Dict) -> None:
    assert exe in entry_points(pkg), f"{pkg} installs no executable {exe}"
    cls = params_class(pkg, exe)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    assert not unknown, f"{pkg}/{exe}: no parameter(s) {unknown}; it has {sorted(known)}"
    from_values(cls, params)          # the node's own checks accept the values


# -- launch / launch_ros stand-ins: record what the launch file builds -------------------------
class Recorded:
    def __init__(self, *args, **kw) -> None:
        self.args, self.kw = args, kw


class Config:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context) -> str:
        return context.launch_configurations[self.name]


def stand_ins() -> Dict[str, types.ModuleType]:
    mods = {name: types.ModuleType(name) for name in
            ("launch", "launch.actions", "launch.substitutions", "launch_ros",
             "launch_ros.actions")}
    mods["launch"].LaunchDescription = lambda actions: list(actions)
    mods["launch.actions"].DeclareLaunchArgument = type("DeclareLaunchArgument", (Recorded,), {})
    mods["launch.actions"].OpaqueFunction = type("OpaqueFunction", (Recorded,), {})
    mods["launch.substitutions"].LaunchConfiguration = Config
    mods["launch_ros.actions"].Node = type("Node", (Recorded,), {})
    return mods


def run_launch_file(path: Path, given: Dict[str, str]) -> Tuple[Dict[str, str], List[Recorded]]:
    """(declared argument -> default, the Nodes) of a launch file run with ``given``."""
    saved = {k: sys.modules.get(k) for k in stand_ins()}
    sys.modules.update(stand_ins())
    try:
        ns: Dict = {"__name__": path.stem, "__file__": str(path)}
        exec(compile(path.read_text(), str(path), "exec"), ns)
        actions = ns["generate_launch_description"]()
        declared = {a.args[0]: a.kw.get("default_value") for a in actions
                    if type(a).__name__ == "DeclareLaunchArgument"}
        opaque = [a for a in actions if type(a).__name__ == "OpaqueFunction"]
        missing = sorted(k for k, v in declared.items() if v is None and k not in given)
        assert not missing, f"{path.name}: required arguments {missing} not given"
        context = types.SimpleNamespace(launch_configurations={
            **{k: v for k, v in declared.items() if v is not None}, **given})
        nodes = [n for a in opaque for n in a.kw["function"](context)]
    finally:
        for k, mod in saved.items():
            if mod is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = mod
    return declared, nodes


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> str:
    return str(make_checkpoint(tmp_path_factory.mktemp("launch") / "ckpt"))


@pytest.mark.parametrize("launch_file, given", [
    ("sim_twin.launch.py", {}),
    ("sim_twin.launch.py", {"robots": "2", "episodes": "0", "comm": "none"}),
    ("sim_twin.launch.py", {"link": "serial", "sync": "realtime", "ports": "/tmp/owc_mcu"}),
    ("sim_twin.launch.py", {"mode": "hw", "sync": "realtime"}),
    ("rig.launch.py", {"robot_id": "1"}),
    ("rig.launch.py", {"robot_id": "0", "n_robots": "4", "serial_port": "/dev/ttyACM0"}),
])
def test_each_launch_file_names_existing_nodes_and_parameters(launch_file, given, checkpoint,
                                                              tmp_path):
    given = {"checkpoint": checkpoint, **given}
    if launch_file.startswith("sim_twin"):
        given.update(summary=str(tmp_path / "s.jsonl"), mcap=str(tmp_path / "r.mcap"))
    declared, nodes = run_launch_file(LAUNCH / launch_file, given)
    assert nodes, launch_file
    for n in nodes:
        (params,) = n.kw["parameters"]
        check_node(n.kw["package"], n.kw["executable"], params)
    names = {(n.kw["package"], n.kw["executable"]) for n in nodes}
    if launch_file.startswith("rig"):
        assert ("owc_hw", "toio_node") in names and ("owc_policy", "policy_node") in names
    elif given.get("mode") != "hw":
        assert ("owc_sim", "sim_node") in names


def test_the_launch_files_and_the_shell_launchers_start_the_same_nodes(checkpoint, tmp_path):
    """run_graph.sh and robot.sh print owc_bringup.graph's description; so do the launch files."""
    kw = dict(summary=str(tmp_path / "s.jsonl"), mcap=str(tmp_path / "r.mcap"))
    _, nodes = run_launch_file(LAUNCH / "sim_twin.launch.py", {"checkpoint": checkpoint, **kw})
    want = [(n.package, n.executable, n.namespace or None, n.parameters)
            for n in graph.sim_twin(checkpoint, **kw)]
    assert [(n.kw["package"], n.kw["executable"], n.kw["namespace"], n.kw["parameters"][0])
            for n in nodes] == want


@pytest.mark.parametrize("yaml_file", sorted((SRC / "owc_bringup" / "config").glob("*.yaml")))
def test_each_parameter_file_names_existing_nodes_and_parameters(yaml_file):
    nodes = {exe.replace("_node", ""): (pkg, exe) for pkg, exe in graph.PARAMS}
    data = yaml.safe_load(yaml_file.read_text())
    assert data, yaml_file
    for key, body in data.items():
        name = key.rsplit("/", 1)[-1]
        assert name in nodes, f"{yaml_file.name}: no node named {name!r}"
        params = body["ros__parameters"]
        cls = params_class(*nodes[name])
        unknown = sorted(set(params) - {f.name for f in fields(cls)})
        assert not unknown, f"{yaml_file.name}: {name} has no parameter(s) {unknown}"


def test_every_executable_of_the_graph_has_its_parameter_dataclass():
    for pkg in ("owc_sim", "owc_hw", "owc_policy", "owc_bringup"):
        for exe in entry_points(pkg):
            if exe.endswith("_node"):
                assert (pkg, exe) in graph.PARAMS, f"{pkg}/{exe}: not in owc_bringup.graph.PARAMS"
