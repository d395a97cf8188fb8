"""A scripted simple_spread policy that uses only what an agent observes: a reference row.

It needs no training, so it tells whether the env, the observation and the metric allow the
paper's numbers at all (a ceiling check for the learners). Per agent, each step:

1. From its newest scan: for each landmark in view, the bearing (mean pixel ray) and the
   distance from the apparent width (a disc of radius r spans 2 asin(r / d)).
2. A visible landmark is *taken* when a teammate it heard this step (position from the
   message) sits on that landmark's estimated position, or sees it too (its topology row)
   and is closer to it than the agent itself.
3. Target = the nearest visible landmark not taken: turn to it and move min(S, d) onto it;
   an agent that moved the whole remaining distance is *parked* (one bit of memory) and
   stays, unless it then sees a free landmark within 0.3 m (it was pushed off: go back).
   With no target: turn by about one FOV (s = 0) to look elsewhere; after a full turn
   without a target, also move S straight ahead.

It acts through the same ``act(obs) / reset()`` interface as ``Policy``, so
``evaluate(scripted, cfg, ...)`` scores it exactly like a checkpoint.
"""
from __future__ import annotations

import math
from typing import List, Sequence

import torch

from .actions import wrap
from .features import entity_pixels


class ScriptedSpread:
    """Observation-only simple_spread policy (see module doc). Stateful: call reset()."""

    def __init__(self, palette: Sequence[Sequence[float]], entity_names: List[str],
                 n_agents: int, fov_rad: float, max_distance: float,
                 landmark_radius: float) -> None:
        self.palette = torch.as_tensor(palette, dtype=torch.float32)  # [M, 3]
        self.landmarks = [k for k, n in enumerate(entity_names) if n.startswith("landmark")]
        self.n_agents = n_agents
        self.fov = fov_rad
        self.s_max = max_distance
        self.r = landmark_radius
        self.parked = None        # [B, A] bool
        self.turns = None         # [B, A] long, turns without a target

    def eval(self):
        return self

    def reset(self, env_mask=None) -> None:
        self.parked = self.turns = None

    def _landmarks_in_scan(self, scan: torch.Tensor):
        """scan [B, A, W, 3] -> seen [B, A, L] bool, bearing [B, A, L] rad, dist [B, A, L] m."""
        n, bearing = entity_pixels(scan, self.palette[self.landmarks], self.fov)
        width = (n * self.fov / scan.shape[-2]).clamp(max=math.pi - 1e-3)
        dist = self.r / torch.sin(width / 2).clamp_min(1e-6)
        return n > 0, bearing, dist

    @torch.no_grad()
    def act(self, obs, deterministic: bool = True, **_) -> torch.Tensor:
        """Observation -> action [B, A, 2] (theta abs rad, s m)."""
        b, a = obs.pos.shape[:2]
        if self.parked is None:
            self.parked = torch.zeros(b, a, dtype=torch.bool)
            self.turns = torch.zeros(b, a, dtype=torch.long)
        seen, bearing, dist = self._landmarks_in_scan(obs.scans[:, :, -1])
        ang = obs.view_dir[..., None] + bearing                  # [B, A, L] abs rad
        est = obs.pos[:, :, None] + dist[..., None] * torch.stack([ang.cos(), ang.sin()], -1)
        # teammates heard now, at their message positions (own row excluded)
        heard = obs.heard[:, :, -1].clone()                      # [B, A, A]
        heard[:, torch.arange(a), torch.arange(a)] = False
        mate = obs.comm_pos[:, :, -1]                            # [B, A, A, 2]
        d_mate = torch.linalg.norm(est[:, :, :, None] - mate[:, :, None], dim=-1)  # [B,A,L,A]
        # taken: a heard teammate sits on it, or sees it too (its topology row) and is closer
        mate_sees = obs.topology[:, :, -1][..., self.landmarks].transpose(-1, -2)  # [B,A,L,A]
        closer = (d_mate < dist[..., None] - 1e-3) & (mate_sees > 0.5)
        taken = ((closer | (d_mate < 0.15)) & heard[:, :, None]).any(-1)
        ok = seen & ~taken
        cost = torch.where(ok, dist, torch.full_like(dist, math.inf))
        best = cost.argmin(-1)                                   # [B, A]
        has = ok.any(-1)
        tgt_bearing = bearing.gather(-1, best[..., None])[..., 0]
        tgt_dist = dist.gather(-1, best[..., None])[..., 0]
        s_go = tgt_dist.clamp(max=self.s_max)
        search_turn = torch.full_like(tgt_bearing, self.fov * 0.95)
        wander = self.turns >= int(math.ceil(2 * math.pi / (self.fov * 0.95)))
        theta_rel = torch.where(has, tgt_bearing, search_turn)
        s = torch.where(has, s_go, torch.where(wander, torch.full_like(s_go, self.s_max),
                                               torch.zeros_like(s_go)))
        arrive = has & (tgt_dist <= self.s_max)
        # pushed off (a contact moved it): a free landmark close by in view -> go back onto it
        self.parked = self.parked & ~(has & (tgt_dist > 0.08) & (tgt_dist < 0.3))
        theta_rel = torch.where(self.parked, torch.zeros_like(theta_rel), theta_rel)
        s = torch.where(self.parked, torch.zeros_like(s), s)
        self.parked = self.parked | arrive
        self.turns = torch.where(has, torch.zeros_like(self.turns), self.turns + 1)
        return torch.stack([wrap(obs.view_dir + theta_rel), s], -1)


def make_scripted(cfg, env) -> ScriptedSpread:
    """The scripted policy for the env of a TrainConfig (simple_spread only)."""
    if cfg.task != "simple_spread":
        raise ValueError(f"the scripted reference policy is for simple_spread, not {cfg.task!r}")
    from owc_sim.core.scenarios import SimpleSpread
    return ScriptedSpread(env.palette.tolist(), list(env.entity_names), env.n_agents,
                          math.radians(cfg.fov_deg), float(env.max_distance[0]),
                          SimpleSpread.landmark_size)
