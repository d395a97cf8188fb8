"""Which way imports go (issue 11, docs/ARCHITECTURE.md), read from the sources without
importing them: every ``import`` of every module of ros2_ws/src, at module level or inside a
function, resolved to the module it names.

    owc_common  <-  owc_sim  <-  owc_policy        owc_bringup (top: nothing imports it)
         ^------------ owc_hw  (owc_sim.core only for the offline Sim2Real trainer)

No circle between modules (before: transceiver_core.make_link -> serial_link ->
transceiver_core), and rclpy and the message packages only in node modules (*_node.py) and
owc_common's ROS side (qos, node_io: inside functions, so they import without ROS).
"""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, List, Set, Tuple

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src"
PACKAGES = ("owc_common", "owc_sim", "owc_hw", "owc_policy", "owc_bringup")
# package -> the owc packages it may import (besides itself)
ALLOWED = {"owc_common": set(), "owc_sim": {"owc_common"},
           "owc_policy": {"owc_common", "owc_sim"},
           "owc_hw": {"owc_common", "owc_sim"}, "owc_bringup": {"owc_common"}}
# the one owc_hw -> owc_sim import: rendering the sim scan of a recorded pose (Sim2Real training)
HW_FROM_SIM = {("owc_hw.sim2real_data", "owc_sim.core")}
# compatibility shims allowed in owc_sim, each with its users (none left)
SHIMS: Dict[str, set] = {}
# import circles allowed (none)
KNOWN_CIRCLES: set = set()
ROS_MODULES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs",
               "diagnostic_msgs", "rosgraph_msgs", "owc_msgs", "launch", "launch_ros")


def modules() -> Dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        root = SRC / pkg
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


MODULES = modules()


def imports(name: str, path: Path) -> List[Tuple[str, bool]]:
    """(module imported, at module level?) of every import statement in a module."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                mod = ".".join(anchor + ([mod] if mod else []))
            for a in node.names:   # "from pkg import sub" imports the module pkg.sub
                sub = f"{mod}.{a.name}"
                out.append((sub if sub in MODULES else mod, id(node) in top))
    return out


def owc_edges() -> Dict[str, Set[str]]:
    return {m: {i for i, _ in imports(m, p) if i.split(".")[0] in PACKAGES and i != m}
            for m, p in MODULES.items()}


def test_imports_go_one_way_between_packages():
    bad = []
    for mod, deps in owc_edges().items():
        pkg = mod.split(".")[0]
        for dep in deps:
            other = dep.split(".")[0]
            if other == pkg:
                continue
            if other not in ALLOWED[pkg]:
                bad.append(f"{mod} imports {dep}")
            elif (pkg, other) == ("owc_hw", "owc_sim") and (mod, dep) not in HW_FROM_SIM:
                bad.append(f"{mod} imports {dep} (owc_hw depends on owc_common, not owc_sim)")
    assert not bad, "\n".join(sorted(bad))


def test_the_compatibility_shims_have_only_their_known_users():
    users = {s: sorted(m for m, deps in owc_edges().items() if s in deps) for s in SHIMS}
    for shim, allowed in SHIMS.items():
        assert set(users[shim]) <= allowed, (shim, users[shim])


def test_no_import_circle_between_modules():
    edges = owc_edges()
    done: Set[str] = set()
    circles = []

    def visit(m: str, path: List[str]) -> None:
        if m in path:
            circles.append(" -> ".join(path[path.index(m):] + [m]))
            return
        if m in done or m not in edges:
            return
        for dep in sorted(edges[m]):
            # a module importing its own package's __init__ (pkg.sub -> pkg) is Python's
            # normal order, not a circle of our making
            if not m.startswith(dep + "."):
                visit(dep, path + [m])
        done.add(m)

    for m in sorted(edges):
        visit(m, [])
    assert not set(circles) - KNOWN_CIRCLES, "\n".join(sorted(set(circles) - KNOWN_CIRCLES))


def test_rclpy_only_in_node_modules_and_nothing_imports_a_node():
    bad = []
    for mod, path in MODULES.items():
        node = path.name.endswith("_node.py")
        for dep, top in imports(mod, path):
            if dep.split(".")[0] in ROS_MODULES and top and not node:
                bad.append(f"{mod} (a pure module) imports {dep} at import time")
            if dep in MODULES and MODULES[dep].name.endswith("_node.py") and dep != mod:
                bad.append(f"{mod} imports the node module {dep}")
    assert not bad, "\n".join(sorted(bad))


def test_the_walk_sees_the_graph():
    edges = owc_edges()          # the test itself: it resolves relative and nested imports
    assert "owc_common.node_params" in edges["owc_hw.transceiver_core"]
    assert "owc_common.world" in edges["owc_common.node_params"]          # inside declare()
    assert {"owc_hw.phy", "owc_hw.transceiver_core"} <= edges["owc_hw.transceiver_node"]
    assert "owc_hw.transceiver_core" not in edges["owc_hw.phy"]
