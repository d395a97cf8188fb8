"""Batched world: entity state, the paper's turn-then-move kinematics, contacts, field bounds.

The world holds physics only; scenarios compute rewards and metrics from its state.
Entities are circles in a fixed order: agents (good first, then adversaries), landmarks,
obstacles. Landmarks and obstacles never move.

Its methods are the torch reference's physics (backend.TorchBackend); the numba backend (fast.py)
runs the same physics in its kernels on the same state (World's StateFields).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List

import torch

# 6 levels per channel (multiples of 51/255): exact through uint8 images.
_GOOD = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (0, 255, 255), (255, 0, 255),
         (255, 153, 0), (153, 0, 255), (0, 153, 255), (153, 255, 0), (255, 0, 153), (0, 255, 153)]
_ADVERSARY = [(255, 255, 255), (255, 153, 153)]
_LANDMARK = [(153, 153, 153), (102, 102, 102), (204, 204, 204), (51, 51, 51)]
_OBSTACLE = [(102, 51, 0), (51, 102, 51), (102, 51, 102), (51, 51, 102)]


def make_palette(kinds: List[str]) -> torch.Tensor:
    """Distinct colours for entity kinds ("good", "adversary", "landmark", "obstacle")."""
    preferred = {"good": _GOOD, "adversary": _ADVERSARY, "landmark": _LANDMARK,
                 "obstacle": _OBSTACLE}
    grid = [(r, g, b) for r in range(0, 256, 51) for g in range(0, 256, 51)
            for b in range(0, 256, 51) if (r, g, b) != (0, 0, 0)]
    used: set = set()
    out = []
    for kind in kinds:
        pick = next((c for c in preferred[kind] + grid if c not in used), None)
        if pick is None:
            raise ValueError(f"too many entities ({len(kinds)}) for distinct colours (215)")
        used.add(pick)
        out.append(pick)
    return torch.tensor(out, dtype=torch.float32) / 255.0


class StateField:
    """A torch-tensor attribute of the simulation state (World.pos, Scenario.ever, ...).

    Callers get and set torch tensors exactly as with a plain attribute. The numba backend
    (fast.py) keeps the value as a numpy array instead and updates it in place; the tensor
    is then made (zero-copy, ``torch.from_numpy``) only when someone reads the attribute, and
    an array that was handed out that way is never written again (the next step writes a new
    one), so a tensor a caller holds keeps its values, as when every step made new tensors.
    """

    def __set_name__(self, owner, name: str) -> None:
        self.t, self.n = "_t_" + name, "_n_" + name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        d = obj.__dict__
        t = d.get(self.t)
        if t is None:
            n = d.get(self.n)
            if n is None:
                return None
            t = d[self.t] = torch.from_numpy(n)
        d["_exposed"] = True
        return t

    def __set__(self, obj, value) -> None:
        d = obj.__dict__
        d[self.t], d[self.n] = value, None
        d["_exposed"] = True


@dataclass
class EntitySpec:
    """What a scenario declares: one row per entity, fixed order."""

    names: List[str]
    kinds: List[str]          # good | adversary | landmark | obstacle
    radius: List[float]       # m
    collide: List[bool]       # takes part in contacts
    max_distance: List[float]  # S per agent, m per step (agents only)


class World:
    """State of B environments. Shapes: B envs, A agents, E entities."""

    pos = StateField()       # [B, E, 2] m
    view_dir = StateField()  # [B, A] rad
    steps = StateField()     # [B] long
    contact = StateField()   # [B, A, E] bool, touched this step

    def __init__(self, spec: EntitySpec, batch_size: int, half_size: float,
                 contact_iterations: int, device: torch.device) -> None:
        self.names = list(spec.names)
        self.kinds = list(spec.kinds)
        self.n_agents = len(spec.max_distance)
        self.n_entities = len(spec.names)
        self.batch_size = batch_size
        self.half_size = half_size  # field is [-L, L]^2 m
        self.contact_iterations = contact_iterations
        self.device = device
        self.radius = torch.tensor(spec.radius, dtype=torch.float32, device=device)  # [E] m
        self.collide = torch.tensor(spec.collide, dtype=torch.bool, device=device)  # [E]
        self.palette = make_palette(self.kinds).to(device)  # [E, 3]
        self.is_adversary = torch.tensor([k == "adversary" for k in self.kinds[:self.n_agents]],
                                         dtype=torch.bool, device=device)  # [A]
        self.max_distance = torch.tensor(spec.max_distance, dtype=torch.float32,
                                         device=device)  # [A] m
        a = self.n_agents
        self.pos = torch.zeros(batch_size, self.n_entities, 2, device=device)
        self.view_dir = torch.zeros(batch_size, a, device=device)
        self.steps = torch.zeros(batch_size, dtype=torch.long, device=device)
        self.contact = torch.zeros(batch_size, a, self.n_entities, dtype=torch.bool,
                                   device=device)
        # Contact pairs: agent i vs entity m, both colliding, m != i. Pushing weight: half
        # the overlap when both can move, all of it when m is fixed.
        idx = torch.arange(self.n_entities, device=device)
        self._pair = (self.collide[:a, None] & self.collide[None, :]
                      & (idx[:a, None] != idx[None, :]))  # [A, E]
        movable = idx < a
        self._push = torch.where(movable, 0.5, 1.0)[None, :] * self._pair  # [A, E]
        self._rsum = self.radius[:a, None] + self.radius[None, :]  # [A, E] m

    @property
    def agent_pos(self) -> torch.Tensor:
        return self.pos[:, :self.n_agents]  # [B, A, 2] m

    def apply_action(self, action: torch.Tensor) -> None:
        """action [B, A, 2] = (theta rad, s m): turn to theta, then move s along it.

        theta is wrapped into [-pi, pi), s clamped to [0, S_a]. Contacts are recorded on the
        proposed positions (MPE penalises overlap) and then resolved so that nothing overlaps.
        """
        theta = torch.remainder(action[..., 0] + math.pi, 2 * math.pi) - math.pi  # [B, A]
        s = torch.minimum(action[..., 1].clamp_min(0.0), self.max_distance)  # [B, A] m
        step = torch.stack([torch.cos(theta) * s, torch.sin(theta) * s], -1)
        proposed = self.pos.clone()
        proposed[:, :self.n_agents] += step
        self.contact = self.touching(proposed)
        self.pos = self.resolve_contacts(proposed)
        self.view_dir = theta
        self.steps = self.steps + 1

    def touching(self, pos: torch.Tensor) -> torch.Tensor:
        """[B, A, E] bool: agent i overlaps entity m at positions pos [B, E, 2] m (contact
        pairs only).
        """
        return self._overlap(pos)[0] > 0

    def _overlap(self, pos: torch.Tensor):
        """Overlap depth [B, A, E] m (0 if apart) and unit normals [B, A, E, 2] m -> i."""
        diff = pos[:, :self.n_agents, None, :] - pos[:, None, :, :]  # [B, A, E, 2]
        dist = torch.sqrt((diff * diff).sum(-1))  # [B, A, E] m
        depth = (self._rsum - dist).clamp_min(0.0) * self._pair
        # Coincident centres have no normal: push along +x so the result is deterministic.
        safe = dist.clamp_min(1e-9)[..., None]
        normal = torch.where(dist[..., None] > 1e-9, diff / safe,
                             diff.new_tensor([1.0, 0.0]))
        return depth, normal

    def resolve_contacts(self, pos: torch.Tensor) -> torch.Tensor:
        """A few Jacobi passes of pairwise separation, then clamp agents into the field."""
        a, lim = self.n_agents, self.half_size
        pos = pos.clone()
        for _ in range(self.contact_iterations):
            depth, normal = self._overlap(pos)
            shift = ((depth * self._push)[..., None] * normal).sum(2)  # [B, A, 2] m
            pos[:, :a] = (pos[:, :a] + shift).clamp(-lim, lim)
        pos[:, :a] = pos[:, :a].clamp(-lim, lim)
        return pos
