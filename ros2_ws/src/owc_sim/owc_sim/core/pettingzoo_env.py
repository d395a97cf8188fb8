"""PettingZoo ParallelEnv over one env of the batched core (B = 1), gymnasium spaces.

Observations are dicts of float32 numpy arrays with the Observation fields minus the batch and
agent axes (heard as 0/1 floats). Episodes end by truncation at max_steps (``max_cycles`` is
accepted as MPE spells it); ``step`` after the end raises until ``reset``. ``render_mode =
"rgb_array"`` makes ``render()`` return the core renderer's frame [H, W, 3] uint8.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Dict, Optional

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .config import EnvConfig
from .env import make_env


class OwcParallelEnv(ParallelEnv):
    metadata = {"name": "owc_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, cfg: Optional[EnvConfig] = None, render_mode: Optional[str] = None,
                 max_cycles: Optional[int] = None, **options) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r}: allowed None or "
                             f"{self.metadata['render_modes']}")
        if cfg is not None and options:
            raise ValueError(f"pass either cfg or EnvConfig options, not both: {sorted(options)}")
        cfg = cfg if cfg is not None else EnvConfig(**options)
        if max_cycles is not None:  # MPE's name for the episode length
            cfg = dataclasses.replace(cfg, max_steps=max_cycles)
        self.render_mode = render_mode
        self.cfg = dataclasses.replace(cfg, batch_size=1)
        self.env = make_env(self.cfg)
        self.possible_agents = list(self.env.entity_names[:self.env.n_agents])
        self.agents = list(self.possible_agents)
        a, m, t, w = self.env.n_agents, self.env.n_entities, self.cfg.history, self.cfg.scan_width
        box = lambda shape, lo=-np.inf, hi=np.inf: spaces.Box(lo, hi, shape, np.float32)  # noqa
        scans = box((t, w, 3), 0.0, 1.0) if self.cfg.scan_dtype == "float32" else \
            spaces.Box(0, 255, (t, w, 3), np.uint8)
        self._obs_space = spaces.Dict({
            "scans": scans, "pos": box((2,)),
            "view_dir": box((), -math.pi, math.pi), "self_topology": box((m,), 0.0, 1.0),
            "topology": box((t, a, m), 0.0, 1.0), "heard": box((t, a), 0.0, 1.0),
            "comm_pos": box((t, a, 2)), "comm_dir": box((t, a), -math.pi, math.pi)})
        self._act_spaces = {
            name: spaces.Box(np.array([-math.pi, 0.0], np.float32),
                             np.array([math.pi, float(self.env.max_distance[i])], np.float32))
            for i, name in enumerate(self.possible_agents)}

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    def _split(self, obs) -> Dict[str, dict]:
        fields = {k: (v[0] if v.dtype == torch.uint8 else v[0].to(torch.float32)).numpy()
                  for k, v in obs.to_dict().items()}  # uint8 scans stay uint8 (scan_dtype)
        return {name: {k: np.array(v[i]) for k, v in fields.items()}
                for i, name in enumerate(self.possible_agents)}

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        if seed is not None:
            self.env.generator.manual_seed(seed)
        self.agents = list(self.possible_agents)
        obs = self.env.reset()
        self._last_obs = obs
        return self._split(obs), {name: {} for name in self.agents}

    def _action_tensor(self, actions: Dict[str, np.ndarray]) -> torch.Tensor:
        unknown = sorted(set(actions) - set(self.possible_agents))
        if unknown:
            raise ValueError(f"actions for unknown agents {unknown}; agents are "
                             f"{self.possible_agents}")
        act = torch.zeros(1, self.env.n_agents, 2)  # missing agents stand still (s = 0)
        for i, name in enumerate(self.possible_agents):
            if name in actions:
                a = np.asarray(actions[name], np.float32).reshape(-1)
                if a.shape != (2,) or not np.isfinite(a).all():
                    raise ValueError(f"action of {name} must be 2 finite numbers "
                                     f"(theta rad, s m), got {actions[name]!r}")
                act[0, i] = torch.as_tensor(a)
        return act

    def step(self, actions: Dict[str, np.ndarray]):
        if not self.agents:
            raise RuntimeError("step() after the episode ended (all agents truncated): call "
                               "reset() first")
        obs, reward, done, info = self.env.step(self._action_tensor(actions))
        self._last_obs = obs
        names = self.agents
        trunc = bool(done[0])
        inf = {k: float(v[0]) for k, v in info.items()}
        out = (self._split(obs), {n: float(reward[0, i]) for i, n in enumerate(names)},
               dict.fromkeys(names, False), {n: trunc for n in names},
               {n: dict(inf) for n in names})
        if trunc:
            self.agents = []
        return out

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode is None:
            return None
        from .render import draw_frame  # matplotlib only when rendering
        return draw_frame(self.env, self._last_obs, int(self.env.world.steps[0]))

    def close(self) -> None:
        pass


def parallel_env(render_mode: Optional[str] = None, max_cycles: Optional[int] = None,
                 **options) -> OwcParallelEnv:
    """PettingZoo-style constructor of OwcParallelEnv; options are EnvConfig's (task, comm, ...)."""
    return OwcParallelEnv(render_mode=render_mode, max_cycles=max_cycles, **options)
