"""What every learner keeps the same way: its replay rows and its optimisers' checkpoint state
and learning rates (learners.py's off-policy learner and ppo.py's PPO).
"""
from __future__ import annotations

from typing import Dict

import torch

from .replay import ReplayBuffer


def opts_state(opts: Dict[int, torch.optim.Optimizer]) -> dict:
    """Optimiser states per team index, for a checkpoint."""
    return {k: v.state_dict() for k, v in opts.items()}


def load_opts(opts: Dict[int, torch.optim.Optimizer], saved: dict) -> None:
    """Inverse of opts_state (a checkpoint's JSON keys may be strings)."""
    for k, v in saved.items():
        opts[int(k)].load_state_dict(v)


def scale_lr(opts: Dict[int, torch.optim.Optimizer], lr: float) -> None:
    for opt in opts.values():
        for group in opt.param_groups:
            group["lr"] = lr


def add_row(buf: ReplayBuffer, obs, act_info: dict, reward, prev_reward, done, state,
            final: bool, **extra) -> None:
    """One replay row of what every learner stores (plus its own ``extra`` fields)."""
    if state is not None:
        extra["state"] = state
    buf.add(obs, act_info["theta_rel"], act_info["s"], act_info["bins"], reward, prev_reward,
            done, final=final, bins_greedy=act_info["bins_greedy"], steps=act_info["steps"],
            **extra)
