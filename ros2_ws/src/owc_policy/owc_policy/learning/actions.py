"""Action math shared by acting and the learners: angles, the actor's output -> (theta, s),
the action as a critic input, and the Gaussian log-probability of MARL-TRANS's policy.

Per agent (Sec. III-A / III-D): the new view direction theta (vc: the f / g search's
candidate; base: the actor's first output, pi * u wrapped), then the distance
s = S * (clip(u, -1, 1) + 1) / 2 along theta. The actor's outputs u are linear (no tanh): a
clip keeps the slope of s in u at 1 up to both ends, so the critic's gradient can stop an
agent exactly (a tanh saturated; issue 13), and the actor loss pulls outputs that leave
[-1, 1] back (TrainConfig.action_penalty).
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import torch


def wrap(x: torch.Tensor) -> torch.Tensor:
    """Angles (rad) into [-pi, pi)."""
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi


def gaussian_logp(x: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, exp(log_std)) summed over the last dim (MARL-TRANS's policy: acting
    records it, PPO's ratio recomputes it).
    """
    std = log_std.exp()
    return (-((x - mean) ** 2) / (2 * std ** 2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def history_valid(steps: torch.Tensor, history: int) -> torch.Tensor:
    """steps [B] since the episode's reset -> [B, T] float: 1 where the history slot (oldest
    first) holds an observation of this episode, 0 where it is a copy of the reset frame.
    """
    j = torch.arange(history, device=steps.device)
    return (steps[:, None] >= history - 1 - j).float()


def s_slot(method: str) -> int:
    """Where s is in the actor's output u: vc u = (s,), base u = (theta, s)."""
    return 0 if method == "vc" else 1


def clip_s_output(u: torch.Tensor, method: str) -> torch.Tensor:
    """u with its s slot clipped to [-1, 1] (theta's slot of base is periodic: left as is)."""
    slot = s_slot(method)
    out = u.clone()
    out[..., slot] = u[..., slot].clamp(-1, 1)
    return out


class _InwardClip(torch.autograd.Function):
    """clamp(u, -1, 1) whose gradient is the identity inside the range and, past an end, only
    where a descent step (u -= lr * grad) moves u back towards the range; outward it is 0.
    """

    @staticmethod
    def forward(ctx, u: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(u)
        return u.clamp(-1, 1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (u,) = ctx.saved_tensors
        outward = ((u > 1) & (grad < 0)) | ((u < -1) & (grad > 0))
        return torch.where(outward, torch.zeros_like(grad), grad)


def squash(u: torch.Tensor, method: str, max_dist: torch.Tensor,
           theta_rel: Optional[torch.Tensor] = None, straight_through: bool = False,
           inward_only: bool = False) -> Tuple[torch.Tensor, torch.Tensor]:
    """Actor output u (linear, noise added; [-1, 1] is the used range) -> (theta_rel rad, s m).
    vc: u = (s,); base: u = (theta, s), theta_rel = wrap(pi u) (periodic, slope pi).
    straight_through: the clip passes its gradient as if it were the identity (values are
    clipped all the same), so an output past an end still learns which way Q wants it.
    inward_only (with straight_through; TrainConfig.st_inward_only): past an end only the
    part of that gradient that points back into [-1, 1] passes (_InwardClip).
    """
    if inward_only and not straight_through:
        raise ValueError("inward_only is a variant of straight_through: set both")
    if method != "vc":
        theta_rel = wrap(math.pi * u[..., 0])
    s_unit = u[..., s_slot(method)]
    clipped = s_unit.clamp(-1, 1)
    if inward_only:
        clipped = _InwardClip.apply(s_unit)
    elif straight_through:
        clipped = s_unit + (clipped - s_unit).detach()
    s = max_dist * (clipped + 1) / 2
    return theta_rel, s


def critic_action(theta_rel: torch.Tensor, s: torch.Tensor, max_dist: torch.Tensor,
                  view_dir: Optional[torch.Tensor] = None):
    """Action as a critic input. Without view_dir: [.., 3] = cos, sin of theta_rel, s scaled
    to [-1, 1] (the features critics, which see the agent's own frame). With view_dir (the
    state critic, which sees the world frame): [.., 5] = cos, sin of the absolute heading
    view_dir + theta_rel, s scaled to [-1, 1], and the displacement (s / S)(cos, sin): where
    the agent moves, in the frame of the positions the critic reads, so Q need not learn to
    rotate the relative angle by the view direction.
    """
    if view_dir is None:
        return torch.stack([torch.cos(theta_rel), torch.sin(theta_rel), 2 * s / max_dist - 1],
                           -1)
    c, sn = torch.cos(view_dir + theta_rel), torch.sin(view_dir + theta_rel)
    frac = s / max_dist
    return torch.stack([c, sn, 2 * frac - 1, frac * c, frac * sn], -1)


STATE_ACTION_DIM = 5  # critic_action with view_dir
