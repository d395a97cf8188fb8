"""BatchedEnv: B environments of one task, stepped together (VMAS-style, batch first).

No auto-reset: ``done[b]`` turns True when env b has taken ``max_steps`` steps; call
``reset(env_index=...)`` for the envs you want to restart.
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from .camera import cast_rays, owc_links, palette_uint8, scans_from_hits, topology_from_hits
from . import kernels
from .config import EnvConfig
from .fast import FastPath
from .observation import History, Observation, frame_fields
from .scenarios import SCENARIOS
from .world import World

Index = Union[None, int, Sequence[int], torch.Tensor]

# With numba, each step / reset is one fused kernel call at every batch size (fast.py); from
# PARALLEL_MIN_BATCH envs on it is split over numba's threads (on the 2-core CI machine: B = 32
# about even, B = 128 ~2x; below, the thread hand-off costs more than it saves).
PARALLEL_MIN_BATCH = 32


class BatchedEnv:
    def __init__(self, cfg: EnvConfig, generator: Optional[torch.Generator] = None) -> None:
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        self.generator = generator if generator is not None else \
            torch.Generator(device=self.device).manual_seed(cfg.seed)
        self.scenario = SCENARIOS[cfg.task](cfg)
        self.world = World(self.scenario.make_world(), cfg.batch_size, cfg.field_half_size,
                           cfg.contact_iterations, self.device)
        self.fov = math.radians(cfg.fov_deg)  # rad
        self.rx_fov = math.radians(cfg.rx_fov_deg if cfg.rx_fov_deg is not None else cfg.fov_deg)
        self.history = History(cfg.history)
        self.scan_dtype = torch.uint8 if cfg.scan_dtype == "uint8" else torch.float32
        self._hit: Optional[torch.Tensor] = None  # [B, A, W] entity index per pixel
        self._heard: Optional[torch.Tensor] = None  # [B, A, A] bool
        # numba kernels on CPU (see kernels.py); the torch reference otherwise. With numba,
        # ``fused`` runs each step / reset as one kernel call (fast.py), ``parallel`` splits
        # that call over numba's threads (numba.set_num_threads / NUMBA_NUM_THREADS); fused
        # False runs the unfused numba path (torch glue + separate kernels). All give the
        # same numbers up to float rounding (tests/test_sim_fast.py) and may be switched at
        # any time.
        self.use_numba = kernels.HAVE_NUMBA and self.device.type == "cpu"
        self.world.use_numba = self.use_numba
        self.fused = self.use_numba
        self.parallel = self.use_numba and cfg.batch_size >= PARALLEL_MIN_BATCH and \
            kernels.num_threads() > 1
        self._fast = FastPath(self) if self.use_numba else None
        self._fast_owns = False  # the fused path holds the history (its last observation)

    # -- static description (contract names) ------------------------------------------
    batch_size = property(lambda self: self.cfg.batch_size)
    n_agents = property(lambda self: self.world.n_agents)
    n_entities = property(lambda self: self.world.n_entities)
    entity_names = property(lambda self: self.world.names)
    palette = property(lambda self: self.world.palette)  # [M, 3]
    is_adversary = property(lambda self: self.world.is_adversary)  # [A] bool
    max_distance = property(lambda self: self.world.max_distance)  # [A] m
    can_comm = property(lambda self: ~self.world.is_adversary)  # [A] bool

    def _index(self, env_index: Index) -> torch.Tensor:
        if env_index is None:
            return torch.arange(self.batch_size, device=self.device)
        idx = torch.as_tensor(env_index, dtype=torch.long, device=self.device).reshape(-1)
        if idx.numel() and (idx.min() < 0 or idx.max() >= self.batch_size):
            raise IndexError(f"env_index {idx.tolist()} outside [0, {self.batch_size})")
        return idx

    def _mask(self, idx: torch.Tensor) -> torch.Tensor:
        mask = torch.zeros(self.batch_size, dtype=torch.bool, device=self.device)
        mask[idx] = True
        return mask

    # -- reset ----------------------------------------------------------------------------
    def reset(self, env_index: Index = None) -> Observation:
        """Random placement of all envs (None) or the chosen ones; returns the observation."""
        if self._use_fast():
            idx = None if env_index is None else self._index(env_index).numpy()
            return self._fast.reset(idx, place=True)
        idx = self._index(env_index)
        self.scenario.reset_world_at(self.world, idx, self.generator)
        return self._after_reset(idx)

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
        return self._after_reset(idx)

    def _as(self, x) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32, device=self.device)

    def _use_fast(self) -> bool:
        """True if the fused path runs now; hands the history over between the paths."""
        if self.fused and self.use_numba and self._fast is not None:
            if not self._fast_owns:
                self._fast.adopt_history(self.history.buf)
                self._fast_owns = True
            self._hit = None
            return True
        if self._fast_owns:
            self.history.buf = self._fast.history_dict()
            self._hit = self.hits
            self._fast_owns = False
        return False

    def _after_reset(self, idx: torch.Tensor) -> Observation:
        if self._use_fast():
            return self._fast.reset(idx.cpu().numpy(), place=False)
        w = self.world
        mask = self._mask(idx)
        w.steps = torch.where(mask, torch.zeros_like(w.steps), w.steps)
        w.contact = w.contact & ~mask[:, None, None]
        self.scenario.reset_flags(w, mask)
        frame, extra = self._sense()
        self.history.fill(frame, mask)
        return self._observation(extra)

    # -- step -----------------------------------------------------------------------------
    def step(self, action: torch.Tensor
             ) -> Tuple[Observation, torch.Tensor, torch.Tensor, Dict[str, torch.Tensor]]:
        """action [B, A, 2] = (theta rad, s m) -> (obs, reward [B, A], done [B], info)."""
        action = self._as(action)
        if action.shape != (self.batch_size, self.n_agents, 2):
            raise ValueError(f"action shape {tuple(action.shape)} != "
                             f"{(self.batch_size, self.n_agents, 2)} [B, A, (theta, s)]")
        if self._use_fast():
            if action.requires_grad:
                action = action.detach()
            act = action.numpy()
            if not act.flags.c_contiguous:
                act = np.ascontiguousarray(act)
            return self._fast.step(act)
        self.world.apply_action(action)
        reward = self.scenario.reward(self.world)
        info = self.scenario.info(self.world)
        frame, extra = self._sense()
        self.history.push(frame)
        done = self.world.steps >= self.cfg.max_steps
        return self._observation(extra), reward, done, info

    # -- sensing ----------------------------------------------------------------------------
    def _sense(self):
        w = self.world
        if self.use_numba:
            n_b, n_a, width = self.batch_size, w.n_agents, self.cfg.scan_width
            hit = torch.empty(n_b, n_a, width, dtype=torch.long)
            scan = torch.empty(n_b, n_a, width, 3, dtype=self.scan_dtype)
            s_self = torch.empty(n_b, n_a, w.n_entities)
            kernels.sense_kernel(w.agent_pos.numpy(), w.view_dir.numpy(), w.pos.numpy(),
                                 w.radius.numpy(), self._scan_palette().numpy(), self.fov,
                                 width, hit.numpy(), scan.numpy(), s_self.numpy())
            self._hit = hit
        else:
            self._hit = cast_rays(w.agent_pos, w.view_dir, w.pos, w.radius, self.fov,
                                  self.cfg.scan_width)
            scan = scans_from_hits(self._hit, self._scan_palette())
            s_self = topology_from_hits(self._hit, w.n_entities)
        self._heard = self.owc_links()
        frame = frame_fields(scan, w.agent_pos, w.view_dir, s_self, self._heard)
        return frame, (w.agent_pos.clone(), w.view_dir.clone(), s_self)

    def _scan_palette(self) -> torch.Tensor:
        """The palette [E, 3] in the dtype of Observation.scans (EnvConfig.scan_dtype)."""
        p = self.world.palette
        return palette_uint8(p) if self.scan_dtype == torch.uint8 else p

    def owc_links(self) -> torch.Tensor:
        """heard [B, A, A] bool for the current state (the ROS sim node's optical channel)."""
        w, c = self.world, self.cfg
        if self.use_numba and c.comm == "owc" and c.owc_ber == 0.0:
            heard = torch.empty(self.batch_size, w.n_agents, w.n_agents, dtype=torch.bool)
            rng2 = math.inf if c.owc_max_range is None else c.owc_max_range ** 2
            kernels.owc_kernel(w.agent_pos.numpy(), w.view_dir.numpy(), w.pos.numpy(),
                               w.radius.numpy(), self.can_comm.numpy(),
                               math.cos(self.rx_fov / 2), rng2, heard.numpy())
            return heard
        return owc_links(w.agent_pos, w.view_dir, w.pos, w.radius, self.can_comm, c.comm,
                         self.rx_fov, c.owc_max_range, c.owc_ber, c.owc_frame_bits,
                         self.generator)

    def _observation(self, extra) -> Observation:
        pos, vdir, s_self = extra
        b = self.history.buf
        return Observation(scans=b["scans"], pos=pos, view_dir=vdir, self_topology=s_self,
                           topology=b["topology"], heard=b["heard"], comm_pos=b["comm_pos"],
                           comm_dir=b["comm_dir"])

    @property
    def state_dim(self) -> int:
        """Length of ``state()``: 2 per entity + 2 per agent."""
        return 2 * self.n_entities + 2 * self.n_agents

    def state(self) -> torch.Tensor:
        """[B, 2E + 2A] the true world state after the last reset / step, for a centralised
        critic in training only (no agent observes it): every entity's position (m, field
        frame; agents first), then cos / sin of every agent's view direction."""
        w = self.world
        vd = w.view_dir
        return torch.cat([w.pos.reshape(self.batch_size, -1), torch.cos(vd), torch.sin(vd)],
                         -1).to(torch.float32)

    @property
    def hits(self) -> torch.Tensor:
        """[B, A, W] entity index seen by each pixel now (n_entities = background)."""
        if self._fast_owns and self._hit is None:
            self._hit = torch.from_numpy(self._fast.hits.astype(np.int64))
        return self._hit


def state_positions(state: torch.Tensor, n_entities: int) -> torch.Tensor:
    """The entity positions [..., E, 2] m (agents first) of ``BatchedEnv.state()`` rows."""
    return state[..., :2 * n_entities].reshape(*state.shape[:-1], n_entities, 2)


def make_env(cfg: EnvConfig, generator: Optional[torch.Generator] = None) -> BatchedEnv:
    """The contract's entry point: an env of cfg.task with B = cfg.batch_size."""
    if not isinstance(cfg, EnvConfig):
        raise TypeError(f"make_env expects an EnvConfig, got {type(cfg).__name__}")
    return BatchedEnv(cfg, generator)
