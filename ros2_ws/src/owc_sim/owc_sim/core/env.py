"""BatchedEnv: B environments of one task, stepped together (VMAS-style, batch first).

No auto-reset: ``done[b]`` turns True when env b has taken ``max_steps`` steps; call
``reset(env_index=...)`` for the envs you want to restart.

The simulating is done by a backend (backend.py), chosen once when the env is built: the
numba kernels on the CPU when numba imports, the torch reference otherwise; ``backend="torch"``
forces the reference. Both give the same numbers (tests/test_sim_fast.py); the env checks the
arguments, keeps the world's description and places envs explicitly.
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Type, Union

import torch

from .backend import BACKENDS, Backend, StepResult, TorchBackend, resolve
from .config import EnvConfig
from .fast import NumbaBackend, PARALLEL_MIN_BATCH
from .observation import Observation
from .scenarios import SCENARIOS
from .world import World

Index = Union[None, int, Sequence[int], torch.Tensor]

_BACKEND_CLASSES: Dict[str, Type[Backend]] = {"numba": NumbaBackend, "torch": TorchBackend}
__all__ = ["BACKENDS", "BatchedEnv", "PARALLEL_MIN_BATCH", "make_env", "state_positions"]


class BatchedEnv:
    def __init__(self, cfg: EnvConfig, generator: Optional[torch.Generator] = None,
                 backend: str = "auto") -> None:
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        chosen = resolve(backend, self.device)  # raises on an unknown name before any work
        self.generator = generator if generator is not None else \
            torch.Generator(device=self.device).manual_seed(cfg.seed)
        self.scenario = SCENARIOS[cfg.task](cfg)
        self.world = World(self.scenario.make_world(), cfg.batch_size, cfg.field_half_size,
                           cfg.contact_iterations, self.device)
        self.fov = math.radians(cfg.fov_deg)  # rad
        self.rx_fov = math.radians(cfg.rx_fov_deg if cfg.rx_fov_deg is not None else cfg.fov_deg)
        self.scan_dtype = torch.uint8 if cfg.scan_dtype == "uint8" else torch.float32
        self.backend: Backend = _BACKEND_CLASSES[chosen](self)

    # -- static description (contract names) ------------------------------------------
    batch_size = property(lambda self: self.cfg.batch_size)
    n_agents = property(lambda self: self.world.n_agents)
    n_entities = property(lambda self: self.world.n_entities)
    entity_names = property(lambda self: self.world.names)
    palette = property(lambda self: self.world.palette)  # [M, 3]
    is_adversary = property(lambda self: self.world.is_adversary)  # [A] bool
    max_distance = property(lambda self: self.world.max_distance)  # [A] m
    can_comm = property(lambda self: ~self.world.is_adversary)  # [A] bool

    @property
    def parallel(self) -> bool:
        """numba backend: each step / reset split over numba's threads (numba.set_num_threads
        / NUMBA_NUM_THREADS); default from PARALLEL_MIN_BATCH envs when numba has more than one
        thread. Same numbers either way; may be switched at any time. No effect on torch.
        """
        return self.backend.parallel

    @parallel.setter
    def parallel(self, value: bool) -> None:
        self.backend.parallel = bool(value)

    def _index(self, env_index: Index) -> torch.Tensor:
        if env_index is None:
            return torch.arange(self.batch_size, device=self.device)
        idx = torch.as_tensor(env_index, dtype=torch.long, device=self.device).reshape(-1)
        if idx.numel() and (idx.min() < 0 or idx.max() >= self.batch_size):
            raise IndexError(f"env_index {idx.tolist()} outside [0, {self.batch_size})")
        return idx

    # -- reset ----------------------------------------------------------------------------
    def reset(self, env_index: Index = None) -> Observation:
        """Random placement of all envs (None) or the chosen ones; returns the observation."""
        return self.backend.reset(None if env_index is None else self._index(env_index),
                                  place=True)

    def reset_world_at(self, env_index: Index = None, agent_pos=None, agent_dir=None,
                       landmark_pos=None) -> Observation:
        """Explicit placement (ROS reset service, hand-built tests), no contact resolution.

        agent_pos [n, A, 2] or [A, 2] m, agent_dir [n, A] or [A] rad, landmark_pos
        [n, E - A, 2] or [E - A, 2] m (every non-agent entity: landmarks then obstacles).
        A field left None keeps its current value.
        """
        idx = self._index(env_index)
        w, a = self.world, self.world.n_agents
        pos, vdir = w.pos.clone(), w.view_dir.clone()
        if agent_pos is not None:
            pos[idx, :a] = self._as(agent_pos).expand(idx.numel(), a, 2)
        if landmark_pos is not None:
            pos[idx, a:] = self._as(landmark_pos).expand(idx.numel(), w.n_entities - a, 2)
        if agent_dir is not None:
            vdir[idx] = self._as(agent_dir).expand(idx.numel(), a)
        w.pos, w.view_dir = pos, vdir
        return self.backend.reset(idx, place=False)

    def _as(self, x) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32, device=self.device)

    # -- step -----------------------------------------------------------------------------
    def step(self, action: torch.Tensor) -> StepResult:
        """action [B, A, 2] = (theta rad, s m) -> (obs, reward [B, A], done [B], info)."""
        action = self._as(action)
        if action.shape != (self.batch_size, self.n_agents, 2):
            raise ValueError(f"action shape {tuple(action.shape)} != "
                             f"{(self.batch_size, self.n_agents, 2)} [B, A, (theta, s)]")
        return self.backend.step(action)

    # -- current state --------------------------------------------------------------------
    def owc_links(self) -> torch.Tensor:
        """heard [B, A, A] bool for the current state (the ROS sim node's optical channel)."""
        return self.backend.owc_links()

    @property
    def hits(self) -> torch.Tensor:
        """[B, A, W] entity index seen by each pixel now (n_entities = background)."""
        return self.backend.hits

    @property
    def state_dim(self) -> int:
        """Length of ``state()``: 2 per entity + 2 per agent."""
        return 2 * self.n_entities + 2 * self.n_agents

    def state(self) -> torch.Tensor:
        """[B, 2E + 2A] the true world state after the last reset / step, for a centralised
        critic in training only (no agent observes it): every entity's position (m, field
        frame; agents first), then cos / sin of every agent's view direction.
        """
        w = self.world
        vd = w.view_dir
        return torch.cat([w.pos.reshape(self.batch_size, -1), torch.cos(vd), torch.sin(vd)],
                         -1).to(torch.float32)


def state_positions(state: torch.Tensor, n_entities: int) -> torch.Tensor:
    """The entity positions [..., E, 2] m (agents first) of ``BatchedEnv.state()`` rows."""
    return state[..., :2 * n_entities].reshape(*state.shape[:-1], n_entities, 2)


def state_view_dirs(state: torch.Tensor, n_entities: int) -> torch.Tensor:
    """Every agent's view direction as a unit vector [..., A, 2] (cos, sin) of
    ``BatchedEnv.state()`` rows (which end with A cosines, then A sines).
    """
    vd = state[..., 2 * n_entities:]
    return vd.reshape(*state.shape[:-1], 2, vd.shape[-1] // 2).transpose(-1, -2)


def make_env(cfg: EnvConfig, generator: Optional[torch.Generator] = None,
             backend: str = "auto") -> BatchedEnv:
    """The contract's entry point: an env of cfg.task with B = cfg.batch_size; backend one of
    BACKENDS ("auto": numba on the CPU when it imports, else the torch reference).
    """
    if not isinstance(cfg, EnvConfig):
        raise TypeError(f"make_env expects an EnvConfig, got {type(cfg).__name__}")
    return BatchedEnv(cfg, generator, backend)
