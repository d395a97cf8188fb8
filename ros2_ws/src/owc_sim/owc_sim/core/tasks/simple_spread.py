"""simple_spread: N agents cover L landmarks; the paper's eq. (1), shared by the team.

``collision_penalty`` (EnvConfig) subtracts that much per other agent an agent touched (MPE's
local term) only when the config asks for it (default 0: the paper). Sizes follow MPE.
"""
from __future__ import annotations

import math
from typing import Dict

import numpy as np
import torch

from .base import Scenario
from ..kernels import njit
from ..world import EntitySpec, World

AGENT_SIZE = 0.15     # m, agent radius (MPE)
LANDMARK_SIZE = 0.05  # m, landmark radius (MPE)


@njit(cache=True)
def reward_envs(b0, b1, pos, contact, ever, kk, cover_threshold, collision_penalty, reward,
                success, metric, flag):
    """SimpleSpread.reward / info of envs b0..b1-1 (kernels.REWARD_ARGS): eq. (1) shared,
    minus each agent's own contacts with other agents; success = covered fraction, metric =
    min_dist_sum. float32 as the torch reference computes them.
    """
    n_a = contact.shape[1]
    n_e = pos.shape[1]
    for b in range(b0, b1):
        dsum = np.float32(0.0)
        cnt = 0
        for m in range(n_a, n_e):
            best = np.float32(np.inf)
            for i in range(n_a):
                dx, dy = pos[b, m, 0] - pos[b, i, 0], pos[b, m, 1] - pos[b, i, 1]
                d = np.float32(math.sqrt(np.float32(dx * dx + dy * dy)))
                if d < best:
                    best = d
            dsum = np.float32(dsum + best)
            if best < cover_threshold:
                cnt += 1
        team = -dsum
        for i in range(n_a):
            c = 0
            for j in range(n_a):
                if contact[b, i, j]:
                    c += 1
            reward[kk, b, i] = np.float32(team - collision_penalty * np.float32(c))
        n_l = n_e - n_a
        success[kk, b] = np.float32(cnt) / np.float32(n_l) if n_l > 0 else np.float32(np.nan)
        metric[kk, b], flag[kk, b] = dsum, False


class SimpleSpread(Scenario):
    """N agents cover N landmarks (n_landmarks: L). Reward eq. (1) shared; info
    covered_fraction (= success) and min_dist_sum.
    """

    name = "simple_spread"
    INFO = {"covered_fraction": "success", "success": "success", "min_dist_sum": "metric"}
    reward_envs = staticmethod(reward_envs)
    agent_size, landmark_size = AGENT_SIZE, LANDMARK_SIZE

    def make_world(self) -> EntitySpec:
        n, n_lm = self.cfg.n_agents, self.cfg.n_landmarks
        n_lm = n if n_lm is None else n_lm
        names = [f"agent_{i}" for i in range(n)] + [f"landmark_{k}" for k in range(n_lm)]
        return EntitySpec(names=names, kinds=["good"] * n + ["landmark"] * n_lm,
                          radius=[self.agent_size] * n + [self.landmark_size] * n_lm,
                          collide=[True] * n + [False] * n_lm,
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
