"""Visual coordination (Sec. III-C, Algorithm 2): f / g losses and the N_D-direction search.

Candidates are relative to the current view direction: theta_k = -pi + 2 pi k / N_D, so
k = N_D / 2 keeps looking straight ahead; the env gets view_dir + theta_k (absolute).

Search (one batched pass for all agents and all 36 candidates):
1. f gives S-hat^{t+1} for every candidate at once ([N, N_D, M] probabilities).
2. Topological information is binary (Sec. III-B), so S-hat is binarised at 0.5 and g scores
   each *distinct* (agent, S-hat) pair once; candidates with the same prediction share a score.
   This is what makes a 10K-episode evaluation with the paper-size g affordable on a CPU.
3. theta = argmax_k g; ties (the ~FOV-wide arc of angles that predict the same view) go to the
   candidate nearest the circular mean of the tied set: the middle of the arc, i.e. facing the
   entity whose visibility g rewards. (A first version broke ties by f's confidence; measured
   on a 20K-step checkpoint only ~35% of the chosen directions then pointed within 15 deg
   of a landmark.)
"""
from __future__ import annotations

import math
from typing import Optional

import torch
import torch.nn.functional as F

from .config import VC_AIMS, VC_SCORES
from .networks import FNet, GNet

TIE_EPS = 1e-6


def with_theta(g: GNet, s_hat: torch.Tensor, theta: Optional[torch.Tensor]) -> torch.Tensor:
    """g's view argument: S-hat [.., M], with cos, sin of theta [..] appended where g takes
    the candidate angle (GNet.theta_input).
    """
    if not g.theta_input:
        return s_hat
    if theta is None:
        raise ValueError("this g scores (view, angle) pairs (g_theta_input): pass theta")
    return torch.cat([s_hat, torch.cos(theta)[..., None], torch.sin(theta)[..., None]], -1)


def candidate_angles(n_directions: int, device=None) -> torch.Tensor:
    """[N_D] relative angles (rad) in [-pi, pi)."""
    k = torch.arange(n_directions, device=device, dtype=torch.float32)
    return -math.pi + 2 * math.pi * k / n_directions


def angle_to_bin(theta_rel: torch.Tensor, n_directions: int) -> torch.Tensor:
    """Nearest candidate index of relative angles (rad)."""
    k = torch.round((theta_rel + math.pi) * n_directions / (2 * math.pi)).long()
    return torch.remainder(k, n_directions)


def f_loss(f: FNet, hist: torch.Tensor, bins: torch.Tensor, s_next: torch.Tensor,
           mask: torch.Tensor) -> torch.Tensor:
    """Eq. 3: MSE between S^{t+1} and S-hat^{t+1} = sigmoid(f(hist, theta_taken)).
    hist [N, D], bins [N] long, s_next [N, M] in {0, 1}, mask [N] bool.
    """
    pred = torch.sigmoid(f.at(hist, bins))                             # [N, M]
    err = ((pred - s_next) ** 2).sum(-1)
    w = mask.float()
    return (err * w).sum() / w.sum().clamp_min(1.0)


def g_loss(g: GNet, hist_g: torch.Tensor, s_next: torch.Tensor, y: torch.Tensor,
           mask: torch.Tensor, theta: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Eq. 5: BCE of g(V with the own row replaced by S^{t+1}) against y = [dr exceeded].
    The true next self topology (binary) is used as S-hat here (teacher forcing); at execution
    the binarised f prediction lives in the same {0, 1} domain. theta [N] rad: the relative
    angle taken, for a g with ``theta_input``.
    """
    logit = g(hist_g, with_theta(g, s_next, theta))
    err = F.binary_cross_entropy_with_logits(logit, y.float(), reduction="none")
    w = mask.float()
    return (err * w).sum() / w.sum().clamp_min(1.0)


def g_candidate_loss(g: GNet, f: FNet, hist: torch.Tensor, hist_g: torch.Tensor,
                     cand: torch.Tensor, theta: torch.Tensor, y: torch.Tensor,
                     mask: torch.Tensor) -> torch.Tensor:
    """g on f's predicted views (TrainConfig.g_f_candidates): BCE of g(hist_g, S-hat_k,
    theta_k) against y_k for C candidates per row, S-hat_k = f's probabilities (detached: this
    loss trains g only). hist [B, D] f's input, hist_g [B, Dg], cand [B, C] long, theta [B, C]
    rad relative, y [B, C] bool, mask [B] bool.
    """
    with torch.no_grad():
        p = torch.sigmoid(f(hist))                                     # [B, K, M]
    s_hat = p.gather(1, cand[..., None].expand(-1, -1, p.shape[-1]))   # [B, C, M]
    first = g.first_hist(hist_g)[:, None].expand(-1, cand.shape[1], -1)
    logit = g.from_first(first, with_theta(g, s_hat, theta))           # [B, C]
    err = F.binary_cross_entropy_with_logits(logit, y.float(), reduction="none").mean(-1)
    w = mask.float()
    return (err * w).sum() / w.sum().clamp_min(1.0)


@torch.no_grad()
def search(f: FNet, g: GNet, hist: torch.Tensor, hist_g: torch.Tensor, return_scores=False,
           aim: str = "view", score: str = "map"):
    """Algorithm 2 for N agents: hist / hist_g [N, D] -> best candidate index [N] (long).
    With return_scores also the per-candidate g probabilities [N, N_D]. ``aim``: "view" = the
    middle of the best view's arc (``arc_centre``); "entity" = the middle of the arc where f
    sees the entity of that view which g credits most (``entity_aim``). ``score``: "map" = g
    scores f's views binarised at 0.5; "belief" = g scores f's probabilities
    (TrainConfig.vc_score).
    """
    if score not in VC_SCORES:
        raise ValueError(f"search: score {score!r}: allowed {', '.join(VC_SCORES)}")
    n = hist.shape[0]
    p = torch.sigmoid(f(hist))                                         # [N, K, M]
    k = p.shape[1]
    bits = p > 0.5
    if n == 0:
        idx = torch.zeros(0, dtype=torch.long, device=hist.device)
        return (idx, p.new_zeros(0, k)) if return_scores else idx
    first = g.first_hist(hist_g)                                       # [N, H]
    if g.theta_input or score == "belief":  # every (agent, candidate) scored on its own
        if g.theta_input and aim != "view":
            raise ValueError(f"search: aim {aim!r} needs a g without theta input (this g "
                             "scores each candidate angle itself: aim 'view')")
        s_hat = p if score == "belief" else bits.float()                # [N, K, M]
        ang = candidate_angles(k, hist.device).expand(n, k)
        q = torch.sigmoid(g.from_first(first[:, None].expand(n, k, first.shape[-1]),
                                       with_theta(g, s_hat, ang)))     # [N, K]
    else:  # binary views: g scores each distinct (agent, view) once
        q = _distinct_view_scores(g, first, bits)
    best = arc_centre(q)
    if aim == "entity":
        best = entity_aim(g, first, p, best)
    elif aim != "view":
        raise ValueError(f"search: aim {aim!r}: allowed {', '.join(VC_AIMS)}")
    return (best, q) if return_scores else best


def _distinct_view_scores(g: GNet, first: torch.Tensor, bits: torch.Tensor) -> torch.Tensor:
    """g probabilities [N, K] of binary views bits [N, K, M], g run once per distinct
    (agent, view) pair and shared by the candidates that predict it. first [N, H].
    """
    n, k, m = bits.shape
    weights = (2 ** torch.arange(m, device=bits.device, dtype=torch.long))
    code = (bits.long() * weights).sum(-1)                             # [N, K]
    key = torch.arange(n, device=bits.device)[:, None] * (2 ** m) + code
    uniq, inv = torch.unique(key.reshape(-1), return_inverse=True)
    rows = torch.div(uniq, 2 ** m, rounding_mode="floor")
    pat = ((torch.remainder(uniq, 2 ** m)[:, None] // weights) % 2).float()  # [U, M]
    q_u = torch.sigmoid(g.from_first(first[rows], pat))                # [U]
    return q_u[inv].reshape(n, k)


def entity_aim(g: GNet, first: torch.Tensor, p: torch.Tensor, best: torch.Tensor):
    """Turn to the entity that makes the best view best, not to the middle of that view.

    The best view's candidates form an arc cut short wherever another entity enters or
    leaves the FOV, so its middle can be tens of degrees off the entity g wants in view.
    Here: e* = the entity of the best predicted view S* whose removal lowers g the most,
    and the candidate nearest the middle of the arc where f predicts e* visible (an arc one
    FOV wide centred on e*'s bearing). Falls back to ``best`` where S* is empty, no entity
    raises g, or f sees e* at every candidate or none. first [N, H] (g.first_hist),
    p [N, K, M] f's probabilities, best [N] -> [N] long.
    """
    n, k, m = p.shape
    rows = torch.arange(n, device=p.device)
    s_best = (p[rows, best] > 0.5).float()                             # [N, M]
    q_best = g.from_first(first, s_best)                               # [N] logit
    without = s_best[:, None, :].repeat(1, m, 1)                       # [N, M(e), M]
    eye = torch.arange(m, device=p.device)
    without[:, eye, eye] = 0.0
    q_wo = g.from_first(first[:, None].expand(n, m, first.shape[-1]).reshape(n * m, -1),
                        without.reshape(n * m, m)).reshape(n, m)
    credit = torch.where(s_best > 0, q_best[:, None] - q_wo, torch.full_like(q_wo, -1e9))
    e = credit.argmax(1)                                               # [N]
    arc = p[rows, :, e] > 0.5                                          # [N, K]
    ok = (credit.max(1).values > 0) & arc.any(1) & ~arc.all(1)
    return torch.where(ok, arc_centre(arc.float()), best)


def arc_centre(q: torch.Tensor) -> torch.Tensor:
    """Index of the highest score; among equal best scores (candidates whose predicted view is
    the same, an arc of about one FOV around the entity that makes it best) the candidate
    nearest the circular mean of that set, i.e. facing the middle of the arc. q [N, K].
    """
    n, k = q.shape
    ang = candidate_angles(k, q.device)
    mask = q >= q.max(1, keepdim=True).values - TIE_EPS
    c = (mask * torch.cos(ang)).sum(1)
    s = (mask * torch.sin(ang)).sum(1)
    phi = torch.where(c * c + s * s > 1e-6, torch.atan2(s, c), torch.zeros_like(c))
    dist = torch.remainder(ang[None] - phi[:, None] + math.pi, 2 * math.pi) - math.pi
    return torch.where(mask, dist.abs(), torch.full_like(dist, 10.0)).argmin(1)
