"""Tasks as small scenario classes: entity layout, random placement, rewards, metrics.

Sizes follow MPE's simple_* tasks. S (max step distance) defaults to 0.2 m for good agents,
so any landmark in the 2 m field is reachable in about 10 of the 20 steps; the predator-prey
adversary is faster (0.25 m). Rewards: good agents share the team reward (plus, if configured,
their own collision penalty in simple_spread, MPE's local term); the adversary has its own
reward.
"""
from __future__ import annotations

import math
from typing import Dict

import torch

from .config import EnvConfig
from .world import EntitySpec, StateField, World


def _uniform(n: int, shape, low: float, high: float, gen: torch.Generator,
             device) -> torch.Tensor:
    return low + (high - low) * torch.rand(n, *shape, generator=gen, device=device)


class Scenario:
    """Base: subclasses fill make_world, reward and info; placement is shared."""
    landmark_range = 1.0   # landmarks drawn uniformly in [-r, r]^2 m
    obstacle_range = 0.9
    ever = StateField()  # [B] bool episode flag (captured / reached), None before a reset

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        self.ever = None

    def make_world(self) -> EntitySpec:
        raise NotImplementedError

    def reset_world_at(self, world: World, env_index: torch.Tensor, gen: torch.Generator) -> None:
        """Random placement of envs env_index [n] long (agents in [-1, 1]^2 as in MPE)."""
        n, a, dev = env_index.numel(), world.n_agents, world.device
        lim = self.cfg.field_half_size
        pos = world.pos[env_index].clone()
        pos[:, :a] = _uniform(n, (a, 2), -lim, lim, gen, dev)
        kinds = world.kinds
        for m in range(a, world.n_entities):  # few fixed entities; one draw each
            r = self.landmark_range if kinds[m] == "landmark" else self.obstacle_range
            pos[:, m] = _uniform(n, (2,), -r * lim, r * lim, gen, dev)
        sub = world.pos.clone()
        sub[env_index] = pos
        world.pos = sub
        world.view_dir = world.view_dir.clone()
        world.view_dir[env_index] = _uniform(n, (a,), -math.pi, math.pi, gen, dev)
        # Separate overlaps only in the envs placed anew: the others must not move.
        sub = world.pos.clone()
        sub[env_index] = world.resolve_contacts(sub[env_index])
        world.pos = sub

    def reset_flags(self, world: World, env_mask: torch.Tensor) -> None:
        if self.ever is None:
            self.ever = torch.zeros(world.batch_size, dtype=torch.bool, device=world.device)
        self.ever = self.ever & ~env_mask

    def reward(self, world: World) -> torch.Tensor:
        """[B, A] reward of the step just taken."""
        raise NotImplementedError

    def info(self, world: World) -> Dict[str, torch.Tensor]:
        raise NotImplementedError

    def _good_default(self) -> float:
        return self.cfg.max_distance or 0.2


class SimpleSpread(Scenario):
    """N agents cover N landmarks. Reward eq. (1) shared; ``collision_penalty`` per other agent
    touched (MPE's local term) only when the config asks for it (default 0: the paper)."""
    agent_size, landmark_size = 0.15, 0.05

    def make_world(self) -> EntitySpec:
        n, l = self.cfg.n_agents, self.cfg.n_landmarks
        l = n if l is None else l
        names = [f"agent_{i}" for i in range(n)] + [f"landmark_{k}" for k in range(l)]
        return EntitySpec(names=names, kinds=["good"] * n + ["landmark"] * l,
                          radius=[self.agent_size] * n + [self.landmark_size] * l,
                          collide=[True] * n + [False] * l,
                          max_distance=[self._good_default()] * n)

    @staticmethod
    def landmark_min_dists(agent_pos: torch.Tensor, landmark_pos: torch.Tensor) -> torch.Tensor:
        """[..., A, 2], [..., L, 2] m -> [..., L] m, each landmark's nearest agent distance."""
        diff = landmark_pos[..., :, None, :] - agent_pos[..., None, :, :]  # [..., L, A, 2]
        return torch.sqrt((diff * diff).sum(-1)).min(-1).values

    @classmethod
    def team_reward(cls, agent_pos: torch.Tensor, landmark_pos: torch.Tensor) -> torch.Tensor:
        """Eq. (1) for any batch shape: [..., A, 2], [..., L, 2] m -> [...]."""
        return -cls.landmark_min_dists(agent_pos, landmark_pos).sum(-1)

    def _min_dists(self, world: World) -> torch.Tensor:
        a = world.n_agents
        return self.landmark_min_dists(world.pos[:, :a], world.pos[:, a:])  # [B, L] m

    def reward(self, world: World) -> torch.Tensor:
        a = world.n_agents
        team = self.team_reward(world.pos[:, :a], world.pos[:, a:])  # [B] eq. (1)
        hits = world.contact[:, :, :a].sum(-1).to(torch.float32)  # [B, A] other agents touched
        return team[:, None] - self.cfg.collision_penalty * hits

    def info(self, world: World) -> Dict[str, torch.Tensor]:
        d = self._min_dists(world)
        covered = (d < self.cfg.cover_threshold).to(torch.float32).mean(-1)  # [B]
        return {"covered_fraction": covered, "success": covered,
                "min_dist_sum": d.sum(-1)}


class PredatorPrey(Scenario):
    """N good agents (predators) chase one faster adversary among obstacles (MPE simple_tag
    with roles as in the paper). Capture = a good agent touches the adversary."""
    good_size, adversary_size, obstacle_size = 0.075, 0.05, 0.2

    def make_world(self) -> EntitySpec:
        n = self.cfg.n_agents
        k = 2 if self.cfg.n_obstacles is None else self.cfg.n_obstacles
        adv_s = self.cfg.adversary_max_distance or 0.25
        names = ([f"agent_{i}" for i in range(n)] + ["adversary_0"]
                 + [f"obstacle_{o}" for o in range(k)])
        return EntitySpec(names=names, kinds=["good"] * n + ["adversary"] + ["obstacle"] * k,
                          radius=[self.good_size] * n + [self.adversary_size]
                          + [self.obstacle_size] * k,
                          collide=[True] * (n + 1 + k),
                          max_distance=[self._good_default()] * n + [adv_s])

    def _catches(self, world: World) -> torch.Tensor:
        n = world.n_agents - 1
        return world.contact[:, :n, n].sum(-1).to(torch.float32)  # [B] good agents touching

    def reward(self, world: World) -> torch.Tensor:
        catches = 10.0 * self._catches(world)  # MPE simple_tag: +-10 per collision
        n = world.n_agents - 1
        return torch.cat([catches[:, None].expand(-1, n), -catches[:, None]], 1)

    def info(self, world: World) -> Dict[str, torch.Tensor]:
        self.ever = self.ever | (self._catches(world) > 0)
        return {"captured": self.ever.clone(), "success": self.ever.to(torch.float32)}


class KeepAway(Scenario):
    """N good agents keep one adversary from a target landmark (MPE simple_push roles
    swapped as in the paper). Reached = adversary within cover_threshold of the target."""
    agent_size, landmark_size = 0.05, 0.05

    def make_world(self) -> EntitySpec:
        n = self.cfg.n_agents
        adv_s = self.cfg.adversary_max_distance or self._good_default()
        names = [f"agent_{i}" for i in range(n)] + ["adversary_0", "target"]
        return EntitySpec(names=names, kinds=["good"] * n + ["adversary", "landmark"],
                          radius=[self.agent_size] * (n + 1) + [self.landmark_size],
                          collide=[True] * (n + 1) + [False],
                          max_distance=[self._good_default()] * n + [adv_s])

    def _dists(self, world: World):
        n = world.n_agents - 1
        diff = world.pos[:, :n + 1] - world.pos[:, n + 1:n + 2]  # [B, A, 2] to target
        d = torch.sqrt((diff * diff).sum(-1))  # [B, A] m
        return d[:, :n].min(-1).values, d[:, n]  # nearest good agent, adversary

    def reward(self, world: World) -> torch.Tensor:
        good_d, adv_d = self._dists(world)
        n = world.n_agents - 1
        team = adv_d - good_d  # MPE simple_push: keep adversary far, stay near target
        return torch.cat([team[:, None].expand(-1, n), -adv_d[:, None]], 1)

    def info(self, world: World) -> Dict[str, torch.Tensor]:
        _, adv_d = self._dists(world)
        self.ever = self.ever | (adv_d < self.cfg.cover_threshold)
        return {"adversary_reached": self.ever.clone(),
                "success": (~self.ever).to(torch.float32)}


SCENARIOS = {"simple_spread": SimpleSpread, "predator_prey": PredatorPrey,
             "keep_away": KeepAway}
