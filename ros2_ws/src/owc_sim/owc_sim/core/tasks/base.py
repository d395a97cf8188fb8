"""Scenario: what a task declares, once for both backends (backend.py, fast.py).

A task file (tasks/*.py) subclasses Scenario and fills in

- ``make_world``: the entities (EntitySpec: names, kinds, radii, contacts, S per agent);
- ``landmark_range`` / ``obstacle_range``: where its fixed entities are drawn (``placement``
  turns them into the per-entity bounds both backends draw from, in the same order);
- ``reward`` / ``info``: the torch reference, batched over envs;
- ``reward_envs``: the same reward and info as a numba kernel (kernels.REWARD_ARGS) that the
  fused step calls for each chunk of envs, written with the same float32 arithmetic;
- ``INFO``: which kernel output (``kernels.Results``: success, metric, flag) each info key
  is, so the numba backend hands out the same dict as ``info``.

Constants a reward uses (MPE's catch bonus, ...) are module globals of the task file, read by
both implementations (numba freezes a global when it compiles the kernel, and the kernel is
cached against its own file, so editing one recompiles it).
"""
from __future__ import annotations

import math
from typing import Callable, ClassVar, Dict, List, Tuple

import torch

from ..config import EnvConfig
from ..world import EntitySpec, StateField, World

INFO_FIELDS = ("success", "metric", "flag")  # kernels.Results fields a task may fill


def _uniform(n: int, shape, low: float, high: float, gen: torch.Generator,
             device) -> torch.Tensor:
    return low + (high - low) * torch.rand(n, *shape, generator=gen, device=device)


class Scenario:
    """Base of every task: placement and episode flags are shared; see the module doc."""

    name: ClassVar[str] = ""
    INFO: ClassVar[Dict[str, str]] = {}  # info key -> "success" | "metric" | "flag"
    reward_envs: ClassVar[Callable]      # numba kernel (staticmethod), kernels.REWARD_ARGS
    landmark_range = 1.0   # landmarks drawn uniformly in [-r L, r L]^2 m
    obstacle_range = 0.9
    ever = StateField()  # [B] bool episode flag (captured / reached), None before a reset

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        self.ever = None

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        bad = {k: v for k, v in cls.INFO.items() if v not in INFO_FIELDS}
        if bad:
            raise TypeError(f"{cls.__name__}.INFO {bad}: values must be in {INFO_FIELDS}")

    def make_world(self) -> EntitySpec:
        raise NotImplementedError

    # -- placement -------------------------------------------------------------------------
    def placement(self, kinds: List[str], n_agents: int) -> List[Tuple[float, float]]:
        """(low, high) of the uniform draws of each entity (m, x and y alike; agents first,
        anywhere in the field as in MPE), then of the view directions (rad). Both backends
        draw agents [n, A, 2], then each fixed entity [n, 2], then view directions [n, A],
        value low + (high - low) * u.
        """
        lim = self.cfg.field_half_size
        bounds = []
        for m, kind in enumerate(kinds):
            if m < n_agents:
                bounds.append((-lim, lim))
            else:
                r = self.landmark_range if kind == "landmark" else self.obstacle_range
                bounds.append((-r * lim, r * lim))
        bounds.append((-math.pi, math.pi))
        return bounds

    def reset_world_at(self, world: World, env_index: torch.Tensor, gen: torch.Generator) -> None:
        """Random placement of envs env_index [n] long (the torch reference's draws)."""
        n, a, dev = env_index.numel(), world.n_agents, world.device
        bounds = self.placement(world.kinds, a)
        if len(set(bounds[:a])) != 1:  # agents are one [n, A, 2] draw
            raise ValueError(f"{type(self).__name__}.placement: agents must share one range")
        pos = world.pos[env_index].clone()
        pos[:, :a] = _uniform(n, (a, 2), *bounds[0], gen, dev)
        for m in range(a, world.n_entities):  # few fixed entities; one draw each
            pos[:, m] = _uniform(n, (2,), *bounds[m], gen, dev)
        sub = world.pos.clone()
        sub[env_index] = pos
        world.pos = sub
        world.view_dir = world.view_dir.clone()
        world.view_dir[env_index] = _uniform(n, (a,), *bounds[-1], gen, dev)
        # Separate overlaps only in the envs placed anew: the others must not move.
        sub = world.pos.clone()
        sub[env_index] = world.resolve_contacts(sub[env_index])
        world.pos = sub

    # -- episode ---------------------------------------------------------------------------
    def reset_flags(self, world: World, env_mask: torch.Tensor) -> None:
        if self.ever is None:
            self.ever = torch.zeros(world.batch_size, dtype=torch.bool, device=world.device)
        self.ever = self.ever & ~env_mask

    def reward(self, world: World) -> torch.Tensor:
        """[B, A] reward of the step just taken (torch reference)."""
        raise NotImplementedError

    def info(self, world: World) -> Dict[str, torch.Tensor]:
        """The keys of INFO, [B] each (torch reference; updates ``ever``)."""
        raise NotImplementedError

    def _good_default(self) -> float:
        return self.cfg.max_distance or 0.2  # m, S of good agents (module doc of scenarios)
