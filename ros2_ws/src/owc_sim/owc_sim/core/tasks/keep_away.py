"""keep_away: N good agents keep one adversary from a target landmark (MPE simple_push with
the roles swapped as in the paper). Reached = the adversary within cover_threshold of the
target; the team is rewarded for keeping it far while staying near the target itself.
"""
from __future__ import annotations

import math
from typing import Dict, Tuple

import numpy as np
import torch

from .base import Scenario
from ..kernels import njit
from ..world import EntitySpec, World

AGENT_SIZE = 0.05     # m, good agents and adversary (MPE)
LANDMARK_SIZE = 0.05  # m, the target


@njit(cache=True)
def reward_envs(b0, b1, pos, contact, ever, kk, cover_threshold, collision_penalty, reward,
                success, metric, flag):
    """KeepAway.reward / info of envs b0..b1-1 (kernels.REWARD_ARGS): team = adversary's
    distance to the target (entity A) minus the nearest good agent's; flag = reached.
    """
    n = contact.shape[1] - 1
    for b in range(b0, b1):
        good = np.float32(np.inf)
        adv = np.float32(0.0)
        for i in range(n + 1):
            dx, dy = pos[b, i, 0] - pos[b, n + 1, 0], pos[b, i, 1] - pos[b, n + 1, 1]
            d = np.float32(math.sqrt(np.float32(dx * dx + dy * dy)))
            if i < n:
                if d < good:
                    good = d
            else:
                adv = d
        team = adv - good
        for i in range(n):
            reward[kk, b, i] = team
        reward[kk, b, n] = -adv
        ever[b] = ever[b] or adv < cover_threshold
        success[kk, b] = np.float32(0.0) if ever[b] else np.float32(1.0)
        metric[kk, b], flag[kk, b] = np.float32(0.0), ever[b]


class KeepAway(Scenario):
    """Good agents, the adversary, then the target. Info: adversary_reached (ever, this
    episode) and success (not reached).
    """

    name = "keep_away"
    INFO = {"adversary_reached": "flag", "success": "success"}
    reward_envs = staticmethod(reward_envs)
    agent_size, landmark_size = AGENT_SIZE, LANDMARK_SIZE

    def make_world(self) -> EntitySpec:
        n = self.cfg.n_agents
        adv_s = self.cfg.adversary_max_distance or self._good_default()
        names = [f"agent_{i}" for i in range(n)] + ["adversary_0", "target"]
        return EntitySpec(names=names, kinds=["good"] * n + ["adversary", "landmark"],
                          radius=[self.agent_size] * (n + 1) + [self.landmark_size],
                          collide=[True] * (n + 1) + [False],
                          max_distance=[self._good_default()] * n + [adv_s])

    def _dists(self, world: World) -> Tuple[torch.Tensor, torch.Tensor]:
        """[B] m: the nearest good agent's and the adversary's distance to the target."""
        n = world.n_agents - 1
        diff = world.pos[:, :n + 1] - world.pos[:, n + 1:n + 2]  # [B, A, 2] to target
        d = torch.sqrt((diff * diff).sum(-1))  # [B, A] m
        return d[:, :n].min(-1).values, d[:, n]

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
