"""ROS packaging as the rig expects it (issue 11): every third-party module a package imports is
a run dependency of its package.xml, under a rosdep key, and every key is one rosdep resolves:
a ROS package, a key of rosdistro's rosdep/*.yaml (those used here were checked against
ros/rosdistro, listed below), or one of ros2_ws/rosdep.yaml (pip keys rosdistro lacks).
`rosdep check` itself needs rosdep and the network (docs/RIG.md, "Dependencies").
"""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Dict, Set

import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src"
PACKAGES = ("owc_common", "owc_sim", "owc_hw", "owc_policy", "owc_bringup")
# import name -> rosdep key
KEYS = {"numpy": "python3-numpy", "torch": "python3-torch", "numba": "python3-numba",
        "matplotlib": "python3-matplotlib", "PIL": "python3-pil", "tqdm": "python3-tqdm",
        "gymnasium": "python3-gymnasium-pip", "pettingzoo": "python3-pettingzoo-pip",
        "cv2": "python3-opencv", "serial": "python3-serial", "cobs": "python-cobs-pip",
        "toio": "python3-toio-py-pip", "mcap": "python3-mcap-pip",
        "mcap_ros2": "mcap-ros2-support", "yaml": "python3-yaml"}
# keys of rosdistro's rosdep/python.yaml used here (checked in ros/rosdistro, 2026)
ROSDISTRO_KEYS = {"python3-numpy", "python3-torch", "python3-numba", "python3-matplotlib",
                  "python3-pil", "python3-tqdm", "python3-gymnasium-pip", "python3-opencv",
                  "python3-serial", "python-cobs-pip", "python3-bleak", "mcap-ros2-support",
                  "python3-yaml", "python3-pytest"}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs",
                "diagnostic_msgs", "rosgraph_msgs", "launch", "launch_ros", "owc_msgs",
                "ament_cmake", "rosidl_default_generators", "rosidl_default_runtime"}
# imported but deliberately not a dependency (the package.xml comment says why)
NOT_DEPS = {("owc_hw", "picamera2"),   # Raspberry Pi OS only (apt python3-picamera2)
            ("owc_hw", "owc_sim")}      # only the offline Sim2Real trainer, lazily


def deps(pkg: str) -> Set[str]:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    return {e.text.strip() for tag in ("exec_depend", "depend") for e in root.iter(tag)}


def third_party_imports(pkg: str) -> Set[str]:
    std = set(sys.stdlib_module_names)
    out = set()
    for f in (SRC / pkg / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            out |= {n.split(".")[0] for n in names if n and n.split(".")[0] not in std}
    return out - {pkg, "setuptools"}


def test_every_imported_module_is_a_run_dependency():
    missing: Dict[str, list] = {}
    for pkg in PACKAGES:
        have = deps(pkg)
        for mod in sorted(third_party_imports(pkg)):
            if (pkg, mod) in NOT_DEPS:
                continue
            key = KEYS.get(mod, mod)     # ROS packages are their own keys
            if key not in have:
                missing.setdefault(pkg, []).append(f"{mod} (key {key})")
    assert not missing, missing


def test_every_key_resolves():
    ours = set(yaml.safe_load((REPO / "ros2_ws" / "rosdep.yaml").read_text()))
    known = ours | ROSDISTRO_KEYS | ROS_PACKAGES | set(PACKAGES)
    bad = {pkg: sorted(deps(pkg) - known) for pkg in PACKAGES + ("owc_msgs",)}
    assert not any(bad.values()), bad
    assert not ours & ROSDISTRO_KEYS, "a key of ours shadows rosdistro's"
