"""predator_prey: N good agents (predators) chase one faster adversary among obstacles (MPE
simple_tag with the roles as in the paper). Capture = a good agent touches the adversary; each
touching predator earns the team CATCH_REWARD and costs the adversary as much.
"""
from __future__ import annotations

from typing import Dict

import numpy as np
import torch

from .base import Scenario
from ..kernels import njit
from ..world import EntitySpec, World

GOOD_SIZE = 0.075      # m, predator radius (MPE)
ADVERSARY_SIZE = 0.05  # m, prey radius (MPE)
OBSTACLE_SIZE = 0.2    # m (MPE)
N_OBSTACLES = 2        # default of EnvConfig.n_obstacles
ADVERSARY_S = 0.25     # m per step, the prey's default S (faster than the predators' 0.2)
CATCH_REWARD = 10.0    # per predator touching the prey (MPE simple_tag: +-10 per collision)


@njit(cache=True)
def reward_envs(b0, b1, pos, contact, ever, kk, cover_threshold, collision_penalty, reward,
                success, metric, flag):
    """PredatorPrey.reward / info of envs b0..b1-1 (kernels.REWARD_ARGS): +-CATCH_REWARD per
    good agent touching the adversary (agent A - 1); flag = captured this episode.
    """
    n = contact.shape[1] - 1
    for b in range(b0, b1):
        c = 0
        for i in range(n):
            if contact[b, i, n]:
                c += 1
        catches = np.float32(CATCH_REWARD) * np.float32(c)
        for i in range(n):
            reward[kk, b, i] = catches
        reward[kk, b, n] = -catches
        ever[b] = ever[b] or c > 0
        success[kk, b] = np.float32(1.0) if ever[b] else np.float32(0.0)
        metric[kk, b], flag[kk, b] = np.float32(0.0), ever[b]


class PredatorPrey(Scenario):
    """Good agents first, then the adversary, then n_obstacles obstacles. Info: captured
    (ever, this episode) and success (the same as 0 / 1).
    """

    name = "predator_prey"
    INFO = {"captured": "flag", "success": "success"}
    reward_envs = staticmethod(reward_envs)
    good_size, adversary_size, obstacle_size = GOOD_SIZE, ADVERSARY_SIZE, OBSTACLE_SIZE

    def make_world(self) -> EntitySpec:
        n = self.cfg.n_agents
        k = N_OBSTACLES if self.cfg.n_obstacles is None else self.cfg.n_obstacles
        adv_s = self.cfg.adversary_max_distance or ADVERSARY_S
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
        catches = CATCH_REWARD * self._catches(world)  # [B]
        n = world.n_agents - 1
        return torch.cat([catches[:, None].expand(-1, n), -catches[:, None]], 1)

    def info(self, world: World) -> Dict[str, torch.Tensor]:
        self.ever = self.ever | (self._catches(world) > 0)
        return {"captured": self.ever.clone(), "success": self.ever.to(torch.float32)}
