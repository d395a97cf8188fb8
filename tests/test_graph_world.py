"""One world (issue 11): a node given the policy's checkpoint takes its world from it and
refuses at start, with one line naming both values, a world parameter that disagrees; the
policy drops a scan whose FOV or width is not its checkpoint's.

Before: a sim started at fov_deg 90 with a checkpoint trained at 100 ran, and the policy read
scans of a camera it was never trained on without a word (LineScan.fov was never read).
"""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from graph_helpers import make_checkpoint
from owc_common import validate as v
from owc_common.node_params import ParamError, from_values
from owc_common.world import MUST_AGREE, WORLD_FIELDS, checkpoint_world, with_world
from owc_hw.linescan_core import LineScanParams
from owc_sim.sim_params import SimParams
from ros_helpers import NodeProcess


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return make_checkpoint(tmp_path_factory.mktemp("world") / "ckpt")


def sim_values(**given):
    """SimParams' declared values (defaults, then what was 'set'), as node_params.declare has."""
    values = {**{f: getattr(SimParams.__dataclass_fields__[f], "default")
                 for f in SimParams.__dataclass_fields__}, **given}
    return values, set(given)


def test_the_world_of_a_checkpoint_is_its_training_config(checkpoint):
    world = checkpoint_world(str(checkpoint))
    assert set(world) == set(WORLD_FIELDS)
    assert world == {"task": "simple_spread", "n_agents": 3, "fov_deg": 100.0, "scan_width": 64,
                     "history": 3, "max_steps": 20, "comm": "owc"}
    assert checkpoint_world(str(checkpoint / "checkpoint.pt")) == world   # the file itself


def test_unset_world_parameters_come_from_the_checkpoint(checkpoint, tmp_path):
    values, explicit = sim_values(checkpoint=str(checkpoint), fov_deg=90.0, n_agents=2)
    explicit -= {"fov_deg", "n_agents"}             # declared defaults, not set by the user
    p = from_values(SimParams, with_world(values, explicit))
    assert (p.env.fov_deg, p.env.n_agents, p.env.task) == (100.0, 3, "simple_spread")
    # max_steps and comm are defaults only: longer episodes, another channel (the demo's none)
    values, explicit = sim_values(checkpoint=str(checkpoint), max_steps=1000, comm="none")
    p = from_values(SimParams, with_world(values, explicit))
    assert (p.env.max_steps, p.env.comm, p.env.fov_deg) == (1000, "none", 100.0)
    # set and equal (an int for the float is fine): accepted
    values, explicit = sim_values(checkpoint=str(checkpoint), fov_deg=100, scan_width=64)
    assert from_values(SimParams, with_world(values, explicit)).fov_deg == 100.0


@pytest.mark.parametrize("name, value", [("fov_deg", 90.0), ("scan_width", 32), ("n_agents", 4),
                                         ("task", "predator_prey"), ("history", 1)])
def test_a_world_parameter_that_disagrees_is_refused_naming_both_values(checkpoint, name, value):
    assert name in MUST_AGREE
    trained = checkpoint_world(str(checkpoint))[name]
    values, explicit = sim_values(checkpoint=str(checkpoint), **{name: value})
    with pytest.raises(ParamError) as e:
        with_world(values, explicit)
    text = str(e.value)
    assert f"parameter '{name}' = {value!r}" in text and f"{name} = {trained!r}" in text, text
    assert "\n" not in text


def test_the_line_scan_takes_its_fov_from_the_checkpoint_too(checkpoint):
    values = {"robot_id": -1, "row": -1, "fov_deg": 100.0, "sim2real_model": "",
              "checkpoint": str(checkpoint)}
    assert from_values(LineScanParams, with_world(values, set())).fov_deg == 100.0
    with pytest.raises(ParamError, match=r"'fov_deg' = 120.0 .*fov_deg = 100.0"):
        with_world({**values, "fov_deg": 120.0}, {"fov_deg"})


def test_no_checkpoint_leaves_the_parameters_as_given(tmp_path):
    values, explicit = sim_values(fov_deg=90.0)
    assert with_world(values, explicit)["fov_deg"] == 90.0
    bad = tmp_path / "ckpt"
    bad.mkdir()
    (bad / "checkpoint.pt").write_bytes(b"not a zip")
    with pytest.raises(ParamError, match="parameter 'checkpoint'"):
        with_world({**values, "checkpoint": str(bad)}, explicit)


def scan(fov: float, width: int = 64):
    return SimpleNamespace(robot_id=0, header=SimpleNamespace(stamp=SimpleNamespace(sec=1,
                           nanosec=0)), width=width, fov=fov, rgb=[0.0] * (3 * width))


def test_the_policy_drops_a_scan_of_another_camera():
    fov = math.radians(100.0)
    _, s = v.check_scan(scan(float(np.float32(fov))), 0, 64, fov)   # LineScan.fov is float32
    assert s.shape == (64, 3)
    for bad in (math.radians(90.0), math.nan, 0.0):
        with pytest.raises(v.Invalid) as e:
            v.check_scan(scan(bad), 0, 64, fov)
        assert e.value.field == "fov" and "100 deg" in str(e.value)
    with pytest.raises(v.Invalid) as e:
        v.check_scan(scan(fov, width=32), 0, 64, fov)
    assert e.value.field == "width"


@pytest.mark.ros
@pytest.mark.parametrize("pkg, exe, ns", [("owc_sim", "sim_node", ""),
                                          ("owc_hw", "linescan_node", "/robot0")])
def test_a_node_started_with_a_fov_the_checkpoint_disagrees_with_exits_2(
        ros_context, tmp_path, checkpoint, pkg, exe, ns):
    proc = NodeProcess(pkg, exe, log_dir=tmp_path, namespace=ns or None,
                       params={"checkpoint": str(checkpoint), "fov_deg": 90.0})
    try:
        rc = proc.wait_exit(timeout=60.0)
        out = proc.output()
    finally:
        proc.stop()
    assert rc == 2, out
    lines = [ln for ln in out.splitlines() if "bad parameter" in ln]
    assert len(lines) == 1, out
    assert "'fov_deg' = 90.0" in lines[0] and "fov_deg = 100.0" in lines[0], out


SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"


def _declarations(name: str):
    """(file, line) of every class-level annotated assignment of ``name`` under ros2_ws/src."""
    import ast
    out = []
    for f in sorted(SRC.glob("*/*/**/*.py")):
        if "/build/" in str(f) or "/install/" in str(f):
            continue
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.ClassDef):
                out += [(f.relative_to(SRC), st.lineno) for st in node.body
                        if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name)
                        and st.target.id == name]
    return out


def test_the_worlds_fov_is_declared_once():
    """`grep fov_deg` finds one declaration: owc_common.world's; EnvConfig, TrainConfig,
    SimParams and LineScanParams inherit it."""
    found = _declarations("fov_deg")
    assert [str(f) for f, _ in found] == ["owc_common/owc_common/world.py"], found


def test_every_world_config_inherits_the_one_declaration():
    from owc_common.world import CameraFov, World
    from owc_policy.learning.config import TrainConfig
    from owc_sim.core import EnvConfig
    for cls in (EnvConfig, TrainConfig, SimParams):
        assert issubclass(cls, World), cls
        own = cls.__dict__.get("__annotations__", {})
        assert not set(own) & set(WORLD_FIELDS), (cls, set(own) & set(WORLD_FIELDS))
    assert issubclass(LineScanParams, CameraFov)
    assert "fov_deg" not in LineScanParams.__dict__.get("__annotations__", {})
    from owc_policy.learning.cli import field_docs
    assert "FOV" in field_docs(TrainConfig)["fov_deg"]  # --help reads the inherited doc
