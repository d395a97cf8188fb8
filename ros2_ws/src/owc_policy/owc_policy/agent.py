"""One robot's policy, pure (no ROS): observation assembly with the core's ObservationBuilder,
the checkpoint's actor + f/g 36-angle search (``Policy.act``), and the lockstep bookkeeping
that tells the policy node when a tick's inputs are complete.

Lockstep (docs/GRAPH.md): for tick t the node needs scan_t, pose_t and episode status_t; it
then sends its beacon (p_i, d_i, S_i^t); it acts once the transceiver marked round t complete
(``owc/round``, with the number of senders decoded in it) and all those frames are in. So V_i at
t holds S_j^t of exactly the agents heard at state t, as in the core.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np
import torch

from owc_common.node_params import ParamError, check_choice, check_range


@dataclass
class PolicyParams:
    robot_id: int = -1             # -1: K of the namespace /robotK
    checkpoint: str = ""           # checkpoint directory (or its checkpoint.pt)
    mode: str = "lockstep"         # lockstep | realtime (latest frames)
    frame_max_age_s: float = 0.3   # realtime: frames older than this are not used
    threads: int = 1               # torch threads

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, ("lockstep", "realtime"))
        check_range("frame_max_age_s", self.frame_max_age_s, 0.0, low_open=True)
        check_range("threads", self.threads, 1)
        p = Path(self.checkpoint)
        if not self.checkpoint or not (p.is_file() or (p / "checkpoint.pt").is_file()):
            raise ParamError(f"parameter 'checkpoint' = {self.checkpoint!r}: no checkpoint "
                             "there; allowed a checkpoint directory holding checkpoint.pt "
                             "(e.g. share/owc_policy/checkpoints/<name>) or a .pt file")


def load(path: str):
    """(TrainConfig, EnvSpec, Policy) of a checkpoint; ParamError with the reason."""
    from .learning.checkpoint import CheckpointError, load as load_ckpt
    try:
        cfg, spec, policy, _ = load_ckpt(path)
    except CheckpointError as e:
        raise ParamError(f"parameter 'checkpoint' = {path!r}: {e}") from e
    return cfg, spec, policy


def palette_of(cfg) -> np.ndarray:
    """Entity colours of the checkpoint's task (the core's palette: S_i from the scan)."""
    from owc_sim.core import make_env
    from .learning.evaluate import env_config
    return make_env(env_config(cfg, 1, 0)).palette.numpy()


class RobotAgent:
    def __init__(self, policy, cfg, spec, robot: int) -> None:
        from owc_sim.core import ObservationBuilder
        if not 0 <= robot < spec.n_agents:
            raise ParamError(f"parameter 'robot_id' = {robot}: the checkpoint has "
                             f"{spec.n_agents} agents; allowed 0..{spec.n_agents - 1}")
        self.policy, self.cfg, self.spec, self.robot = policy, cfg, spec, robot
        self.palette = palette_of(cfg)
        self.builder = ObservationBuilder(robot, spec.n_agents, self.palette, spec.history)

    def topology(self, scan: np.ndarray) -> List[bool]:
        from owc_sim.core import topology_from_scan
        return [bool(v) for v in topology_from_scan(scan, self.palette).tolist()]

    def act(self, scan: np.ndarray, pos, view_dir: float, messages, first: bool
            ) -> Tuple[float, float]:
        """One step: (theta rad absolute, s m). ``first``: the episode's first step."""
        if first:
            self.builder.reset()
            self.policy.reset()
        obs = self.builder.update(scan, pos, view_dir, messages)
        with torch.no_grad():
            action = self.policy.act(obs, deterministic=True, agents=[self.robot])
        return float(action[0, 0, 0]), float(action[0, 0, 1])


@dataclass
class Tick:
    stamp: object = None                                 # builtin_interfaces/Time of the tick
    scan: Optional[np.ndarray] = None
    pose: Optional[Tuple[float, float, float]] = None   # x, y, view_dir
    status: Optional[Tuple[int, bool]] = None            # step, done
    frames: Dict[int, tuple] = field(default_factory=dict)  # sender -> (pos, dir, S_j)
    round_count: Optional[int] = None
    beacon: Optional[tuple] = None                       # (x, y, dir, S_i) once sent
    command: Optional[Tuple[float, float]] = None        # once acted


class Lockstep:
    """Inputs per tick; ``ready_*`` say what the node may do next."""

    def __init__(self, keep: int = 8) -> None:
        self.ticks: Dict[int, Tick] = {}
        self.keep = keep

    def at(self, tick: int) -> Tick:
        t = self.ticks.get(tick)
        if t is None:
            t = self.ticks[tick] = Tick()
            for old in sorted(self.ticks)[:-self.keep]:
                del self.ticks[old]
        return t

    def ready_beacon(self, tick: int) -> bool:
        t = self.ticks.get(tick)
        return (t is not None and t.scan is not None and t.pose is not None
                and t.status is not None and not t.status[1])

    def ready_act(self, tick: int) -> bool:
        t = self.ticks.get(tick)
        return (t is not None and t.beacon is not None and t.command is None
                and t.round_count is not None and len(t.frames) >= t.round_count)

    def messages(self, tick: int):
        return [(j, pos, d, s) for j, (pos, d, s) in sorted(self.ticks[tick].frames.items())]
