"""Observation -> network inputs. Pure torch, no env import (works on the ARCHITECTURE contract).

Per agent i (shapes for a batch of B envs and the A' agents that the observation holds):

- ``scan_input``  [B, A', T*3, W]: the T stacked RGB scans as conv channels (oldest first).
- ``state``       [B, A', 4 + A]: own position (m), cos / sin of own view direction, one-hot id.
- ``comm``        [B, A', T*A*(5+M)]: per history step t and agent j: heard_j, position of j
  relative to own current position (m), cos / sin of j's view direction, j's topology row
  V_i[t, j, :]; zeros where j was not heard (OWC) -- the communication signal of the paper
  (p, d, topological information), own row included.

The same vectors feed f and g (eq. 2 and 4: positions, directions and V of the communicating
agents over the last T steps). g additionally gets the newest own topology row zeroed out and
the (predicted) next self topology S-hat given separately: "substituting S-hat for S^t in V".
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import torch


@dataclass
class EnvSpec:
    """What the learner needs to know about an env; stored in checkpoints."""

    n_agents: int              # A, all agents (good first, then adversaries)
    n_entities: int            # M
    history: int               # T
    scan_width: int            # W
    is_adversary: List[bool]   # [A]
    max_distance: List[float]  # [A] m, S per agent
    entity_names: List[str]    # [M]
    palette: Optional[List[List[float]]] = None  # [M, 3] RGB in [0, 1] (f's scan bearings)
    world_state_dim: int = 0   # length of BatchedEnv.state() (the state critic's input)

    @classmethod
    def from_env(cls, env) -> "EnvSpec":
        obs_m = len(env.entity_names)
        return cls(n_agents=int(env.is_adversary.shape[0]), n_entities=obs_m,
                   history=int(env.cfg.history), scan_width=int(env.cfg.scan_width),
                   is_adversary=[bool(x) for x in env.is_adversary.tolist()],
                   max_distance=[float(x) for x in env.max_distance.tolist()],
                   entity_names=list(env.entity_names),
                   palette=[[float(c) for c in row] for row in env.palette.tolist()],
                   world_state_dim=int(env.state_dim))

    @property
    def teams(self) -> List[List[int]]:
        """Agent indices per team: [good] or [good, adversary]."""
        good = [i for i, a in enumerate(self.is_adversary) if not a]
        adv = [i for i, a in enumerate(self.is_adversary) if a]
        return [good] + ([adv] if adv else [])

    @property
    def state_dim(self) -> int:
        return 4 + self.n_agents

    @property
    def bearing_dim(self) -> int:
        return self.history * self.n_entities * 3

    @property
    def g_bearing_dim(self) -> int:
        """scan_bearings(with_width=True): seen, cos, sin, width per history step and entity."""
        return self.history * self.n_entities * 4

    @property
    def comm_dim(self) -> int:
        return self.history * self.n_agents * (5 + self.n_entities)


def scan_float(scans: torch.Tensor) -> torch.Tensor:
    """Scans as float RGB in [0, 1]: uint8 ones (EnvConfig.scan_dtype = "uint8", the replay)
    divided by 255, which gives the env palette's float values bit for bit (each colour is
    k/255 and both are the same float32 division); float ones as they are.
    """
    return scans.float() / 255.0 if scans.dtype == torch.uint8 else scans.float()


def scan_input(scans: torch.Tensor) -> torch.Tensor:
    """[B, A, T, W, 3] (float in [0, 1] or uint8) -> [B, A, T*3, W] float in [0, 1]."""
    b, a, t, w, c = scans.shape
    return scan_float(scans).permute(0, 1, 2, 4, 3).reshape(b, a, t * c, w)


def agent_vectors(pos, view_dir, topology, heard, comm_pos, comm_dir,
                  agents: Sequence[int], n_agents: int):
    """state [B, A', 4+A], comm [B, A', T*A*(5+M)] (see module doc)."""
    b, a_obs = pos.shape[:2]
    idx = torch.as_tensor(list(agents), dtype=torch.long, device=pos.device)
    onehot = torch.zeros(b, a_obs, n_agents, device=pos.device)
    onehot[:, torch.arange(a_obs, device=pos.device), idx] = 1.0
    state = torch.cat([pos, torch.cos(view_dir)[..., None], torch.sin(view_dir)[..., None],
                       onehot], -1)
    h = heard.float()                                              # [B, A', T, A]
    rel = (comm_pos - pos[:, :, None, None, :]) * h[..., None]     # [B, A', T, A, 2]
    cd = torch.stack([torch.cos(comm_dir), torch.sin(comm_dir)], -1) * h[..., None]
    comm = torch.cat([h[..., None], rel, cd, topology.float()], -1)  # [B, A', T, A, 5+M]
    return state, comm.reshape(b, a_obs, -1)


def obs_vectors(obs, agents: Optional[Sequence[int]] = None, n_agents: Optional[int] = None):
    """(scan_input, state, comm) of an Observation whose A axis holds ``agents``."""
    a_obs = obs.pos.shape[1]
    agents = list(range(a_obs)) if agents is None else list(agents)
    n_agents = obs.topology.shape[3] if n_agents is None else n_agents
    state, comm = agent_vectors(obs.pos, obs.view_dir, obs.topology, obs.heard, obs.comm_pos,
                                obs.comm_dir, agents, n_agents)
    return scan_input(obs.scans), state, comm


def g_history(state: torch.Tensor, comm: torch.Tensor, agents: Sequence[int], history: int,
              n_agents: int) -> torch.Tensor:
    """The g input without S-hat: [state, comm] with the own newest topology row zeroed."""
    b, a_obs = comm.shape[:2]
    c = comm.reshape(b, a_obs, history, n_agents, -1).clone()
    idx = torch.as_tensor(list(agents), dtype=torch.long, device=comm.device)
    c[:, torch.arange(a_obs, device=comm.device), -1, idx, 5:] = 0.0
    return torch.cat([state, c.reshape(b, a_obs, -1)], -1)


def entity_pixels(scans: torch.Tensor, palette: torch.Tensor, fov: float):
    """Each entity's pixels in scans [..., W, 3] (float in [0, 1] or uint8): (count [..., M],
    mean pixel angle [..., M] rad from the view direction, 0 where unseen). Pixel k looks
    along d + fov/2 - (k + 0.5) fov / W (ARCHITECTURE.md). Colours are compared as uint8
    codes, as ``owc_sim.core.topology_from_scan`` does.
    """
    w = scans.shape[-2]
    if scans.dtype == torch.uint8:
        s8 = scans.to(torch.int64)
    else:
        s8 = torch.round(scans * 255).to(torch.int64)
    p8 = torch.round(palette * 255).to(torch.int64)
    code_s = (s8[..., 0] * 256 + s8[..., 1]) * 256 + s8[..., 2]          # [..., W]
    code_p = (p8[:, 0] * 256 + p8[:, 1]) * 256 + p8[:, 2]                # [M]
    hit = (code_s[..., None] == code_p).float()                          # [..., W, M]
    k = torch.arange(w, dtype=torch.float32, device=scans.device)
    off = fov / 2 - (k + 0.5) * (fov / w)                                # [W] rad
    n = hit.sum(-2)                                                      # [..., M]
    return n, (hit * off[:, None]).sum(-2) / n.clamp_min(1.0)


def scan_bearings(scans: torch.Tensor, palette: torch.Tensor, fov: float,
                  with_width: bool = False) -> torch.Tensor:
    """Where in its own scans each entity is: [B, A', T*M*3] = per history step and entity
    (seen, cos, sin of the mean pixel angle relative to that step's view direction); with
    ``with_width`` a 4th column, the entity's share of the scan's pixels (its apparent width,
    which says how far it is): [B, A', T*M*4].
    """
    b, a = scans.shape[:2]
    n, ang = entity_pixels(scans, palette, fov)                          # [B, A, T, M]
    seen = (n > 0).float()
    cols = [seen, torch.cos(ang) * seen, torch.sin(ang) * seen]
    if with_width:
        cols.append(n / scans.shape[-2])
    return torch.stack(cols, -1).reshape(b, a, -1)


def with_memory(current: torch.Tensor, past: Sequence[torch.Tensor],
                valid: torch.Tensor) -> torch.Tensor:
    """f / g input with memory (TrainConfig.vc_memory): current [B, A', D] and the K-1 older
    inputs past[j] [B, A', D] (steps t - (j+1) T), valid [B, K-1] (1 where that step is in
    the episode) -> [B, A', K*D + K-1]: the inputs newest first, each older one zeroed where
    it is not valid, then the K-1 validity flags (so a zero slot is not read as a view of
    nothing).
    """
    if len(past) != valid.shape[-1]:
        raise ValueError(f"with_memory: {len(past)} older inputs but {valid.shape[-1]} "
                         "validity columns")
    v = valid.to(current.dtype)
    slots = [current] + [p * v[:, j, None, None] for j, p in enumerate(past)]
    flags = v[:, None, :].expand(*current.shape[:2], v.shape[-1])
    return torch.cat(slots + [flags], -1)
