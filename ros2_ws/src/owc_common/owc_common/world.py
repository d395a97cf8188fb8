"""The world a graph runs in, from one truth: the policy checkpoint it runs (issue 11).

``CameraFov`` and ``World`` declare the world's fields once: the simulator's EnvConfig, the
training's TrainConfig, the sim node's SimParams and the line-scan node's LineScanParams
inherit them (so a field, its default and its meaning are written here only, and the JSON of
a checkpoint keeps them as flat keys under these names).

A policy only works in the world it was trained in: the camera's FOV and scan width, the
number of agents, the task and the observation history shape what it reads. A node that is
given ``checkpoint`` takes these from it (``with_world``), and refuses at start, naming both
values, a parameter set on the command line or in a YAML file that disagrees
(``ParamError``: the node exits 2 with one line). So a sim started at 90 deg with a checkpoint
trained at 100 deg does not run, silently, a world the policy never saw.

Two fields are defaults only: ``max_steps`` and ``comm`` are the checkpoint's unless set. A
graph may run longer episodes than the training's (the kill and fuzz tests run 1000 steps) or
another channel (the demo runs ``comm none`` with the full-comm checkpoint), as
``owc_policy.learning.evaluate.evaluate(comm=...)`` does; neither changes what a policy reads.

Pure (no ROS, no owc_policy import): the checkpoint is read as data through
``owc_common.safe_torch``, so owc_sim and owc_hw can use it without depending on owc_policy
(which depends on owc_sim). The checkpoint format is owc_policy.learning.checkpoint's: a
``checkpoint.pt`` whose ``config`` entry is the TrainConfig as a JSON string, holding the
world fields under EnvConfig's names.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Dict, Iterable, Mapping

from .errors import ParamError

TASKS = ("simple_spread", "predator_prey", "keep_away")
COMM_MODES = ("full", "owc", "none")


@dataclass
class CameraFov:
    fov_deg: float = 100.0
    """Camera FOV in degrees, (0, 360]; also the OWC receiver's unless the simulator's
    ``rx_fov_deg`` is set. *paper*: ~100 deg."""


@dataclass
class World(CameraFov):
    task: str = "simple_spread"
    """MPE-like task: one of TASKS."""
    n_agents: int = 3
    """N good agents (the adversarial tasks add one adversary)."""
    comm: str = "owc"
    """What the channel delivers: full | owc | none (the observation has the same shape)."""
    scan_width: int = 64
    """W, pixels of the 1D RGB line scan."""
    max_steps: int = 20
    """Episode length in steps; *paper*: 20."""
    history: int = 3
    """T, stacked past steps in the observation; *paper*: 3."""


MUST_AGREE = ("task", "n_agents", "fov_deg", "scan_width", "history")
DEFAULTS_ONLY = ("max_steps", "comm")
WORLD_FIELDS = tuple(f.name for f in fields(World))
if sorted(WORLD_FIELDS) != sorted(MUST_AGREE + DEFAULTS_ONLY):  # pragma: no cover
    raise AssertionError("world.py: every World field is either MUST_AGREE or DEFAULTS_ONLY")


def world_values(obj: Any) -> Dict[str, Any]:
    """{field: value} of World's fields on ``obj`` (an EnvConfig, TrainConfig, SimParams)."""
    return {name: getattr(obj, name) for name in WORLD_FIELDS}


CHECKPOINT_FILE = "checkpoint.pt"   # owc_policy.learning.checkpoint.FILE


def checkpoint_file(path: str) -> Path:
    """The .pt file of a checkpoint given as its directory or as the file itself."""
    p = Path(path)
    return p / CHECKPOINT_FILE if p.is_dir() or p.suffix != ".pt" else p


def checkpoint_world(path: str) -> Dict[str, Any]:
    """{field: value} of WORLD_FIELDS that the checkpoint at ``path`` was trained in;
    ParamError naming the parameter 'checkpoint' when it cannot be read.
    """
    from .safe_torch import TorchFileError, load_data

    f = checkpoint_file(path)
    try:
        blob = load_data(f, "owc checkpoint")
    except TorchFileError as e:
        raise ParamError(f"parameter 'checkpoint' = {path!r}: {e}") from None
    try:
        config = json.loads(blob["config"])
        return {k: config[k] for k in WORLD_FIELDS}
    except (TypeError, KeyError, ValueError) as e:
        raise ParamError(f"parameter 'checkpoint' = {path!r}: {f} holds no owc training "
                         f"config with the world fields {list(WORLD_FIELDS)} ({e!r})") from None


def same(a: Any, b: Any) -> bool:
    """Equal, with an int and a float of the same number equal (YAML writes 100 for 100.0)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        return math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=1e-9)
    return a == b


def resolve(values: Mapping[str, Any], explicit: Iterable[str], world: Mapping[str, Any],
            source: str) -> Dict[str, Any]:
    """``values`` with every world field it has taken from ``world``, unless set explicitly;
    an explicit MUST_AGREE field that differs raises ParamError naming both values.
    """
    out, explicit = dict(values), set(explicit)
    for name in WORLD_FIELDS:
        if name not in out:
            continue                       # not a parameter of this node
        if name in explicit and name in MUST_AGREE and not same(out[name], world[name]):
            raise ParamError(f"parameter '{name}' = {out[name]!r} disagrees with {source}, "
                             f"trained with {name} = {world[name]!r}: the world comes from "
                             f"the checkpoint; drop the parameter or set it to "
                             f"{world[name]!r}")
        if name not in explicit:
            out[name] = world[name]
    return out


def with_world(values: Mapping[str, Any], explicit: Iterable[str]) -> Dict[str, Any]:
    """A node's declared parameter values, with the world of its ``checkpoint`` parameter
    when that is set (unchanged when it is empty).
    """
    path = values.get("checkpoint", "")
    if not path:
        return dict(values)
    source = f"the checkpoint {str(checkpoint_file(path))!r}"
    return resolve(values, explicit, checkpoint_world(path), source)
