"""Networks of the paper (Sec. III-D, IV-A) and of the comparison algorithms.

- ``ConvEncoder``: 4 x Conv1d(64 filters, kernel 4) over the T stacked scans, shared by the
  actor and the critic of a team (the critic trains it, the actor reads it detached).
- ``MLP``: n linear layers (ReLU between), used for actor / critic (5 x 256) and f / g (4 x 256).
- ``Actor``: [conv features, own state, communication features (, theta)] -> linear outputs
  (the caller clips them to [-1, 1], actions.squash).
  vc: one output (s); base: two (theta, s).
- ``Critic``: centralised (MADDPG / R-MADDPG: all agents' features and actions -> one Q per team
  agent) or decentralised (DDPG: own features and action -> own Q).
- ``FNet`` (eq. 2): history -> logits of S-hat^{t+1} for all N_D candidate directions in one
  pass (theta enters as the index of the output block, i.e. f(., theta_k) for the k-th
  candidate; exactly the quantised thetas Algorithm 2 evaluates).
- ``FNetTheta``: f with theta as an input (TrainConfig.f_theta_input), one network for all
  candidates, the own-scan bearings turned into each candidate's frame.
- ``GNet`` (eq. 4): [history with the own newest row replaced, S-hat] -> logit of
  P(r^{t+1} - r^t > dr). Its first layer is split (history part / S-hat part), which is the
  same linear map as one layer on the concatenation, so the history part is computed once for
  all candidates.
- ``AttentionComm``: MARL-TRANS' attention of the own features over the received messages.
"""
from __future__ import annotations

from typing import List, Optional

import torch
from torch import nn


class MLP(nn.Module):
    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int) -> None:
        super().__init__()
        dims = [n_in] + [hidden] * (layers - 1) + [n_out]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x: torch.Tensor, first: Optional[torch.Tensor] = None) -> torch.Tensor:
        """``first``: precomputed pre-activation of layer 0 (used by the split g)."""
        h = self.layers[0](x) if first is None else first
        for layer in self.layers[1:]:
            h = layer(torch.relu(h))
        return h


class ConvEncoder(nn.Module):
    def __init__(self, in_channels: int, width: int, filters: int, kernel: int, layers: int,
                 stride: int, padding: int) -> None:
        super().__init__()
        mods: List[nn.Module] = []
        c, w = in_channels, width
        for _ in range(layers):
            mods += [nn.Conv1d(c, filters, kernel, stride, padding), nn.ReLU()]
            c, w = filters, (w + 2 * padding - kernel) // stride + 1
        if w < 1:
            raise ValueError(f"conv stack reduces width {width} to {w}: fewer layers or stride 1")
        self.net = nn.Sequential(*mods)
        self.out_dim = c * w

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [..., C, W] -> [..., out_dim]."""
        lead = x.shape[:-2]
        y = self.net(x.reshape(-1, *x.shape[-2:]))
        return y.reshape(*lead, -1)


class Actor(nn.Module):
    """Deterministic actor: returns linear outputs (caller adds noise, squashes)."""

    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.mlp = MLP(n_in, n_out, hidden, layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x)


class Critic(nn.Module):
    """centralised: x [N, A*D + A*3] -> [N, n_team]; decentralised: x [N, D + 3] -> [N, 1]."""

    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.mlp = MLP(n_in, n_out, hidden, layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x)


class FNet(nn.Module):
    """f: history [N, D] -> logits [N, N_D, M]."""

    def __init__(self, n_in: int, n_entities: int, n_directions: int, hidden: int,
                 layers: int) -> None:
        super().__init__()
        self.m, self.k = n_entities, n_directions
        self.mlp = MLP(n_in, n_entities * n_directions, hidden, layers)

    @property
    def n_layers(self) -> int:
        return len(self.mlp.layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x).reshape(*x.shape[:-1], self.k, self.m)

    def at(self, x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """Logits [N, M] at one candidate index per row (training: the taken one)."""
        logits = self(x)                                                # [N, K, M]
        return logits.gather(1, k[:, None, None].expand(-1, 1, self.m))[:, 0]


class FNetTheta(nn.Module):
    """f(history, theta) with theta an input (eq. 2 as written), shared by all candidates.

    The input's last ``bearing_dim`` columns are the own-scan bearings (per history step and
    entity: seen, cos, sin of its angle from the view direction; features.scan_bearings).
    For candidate theta_k they are turned into the candidate's frame (angle - theta_k), so
    "the landmark at -30 deg is ahead after turning by -30 deg" is one rule for every k,
    learnt once, where FNet must learn it per output block. The first layer is split
    (history / turned bearings / cos, sin theta), the same linear map as one layer on the
    concatenation, so the history part is computed once for all candidates.
    """

    def __init__(self, n_in: int, bearing_dim: int, n_entities: int, angles: torch.Tensor,
                 hidden: int, layers: int) -> None:
        super().__init__()
        self.m, self.k, self.nb = n_entities, angles.numel(), bearing_dim
        self.register_buffer("angles", angles.clone())
        self.hist = nn.Linear(n_in - bearing_dim, hidden)
        self.bear = nn.Linear(bearing_dim, hidden, bias=False)
        self.theta = nn.Linear(2, hidden, bias=False)
        # the split first layer + layers - 1 more = the paper's 4-layer f
        self.mlp = MLP(hidden, n_entities, hidden, layers - 1)

    def _first(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        """x [N, D], theta [N, K'] rad -> first-layer pre-activation [N, K', H].

        The bearing layer applied to the turned bearings (seen, cos(a - theta),
        sin(a - theta)) is linear in (cos theta, sin theta): W turned = W_seen seen
        + cos theta (W_c c + W_s s) + sin theta (W_c s - W_s c), so three [N, H] products
        are computed once and each candidate costs two multiply-adds.
        """
        hist, bear = x[:, :-self.nb], x[:, -self.nb:].reshape(x.shape[0], -1, 3)
        seen, c, s = bear[..., 0], bear[..., 1], bear[..., 2]            # [N, T*M]
        w = self.bear.weight                                              # [H, T*M*3]
        w_seen, w_c, w_s = w[:, 0::3], w[:, 1::3], w[:, 2::3]
        w_th = self.theta.weight                                          # [H, 2]
        base = self.hist(hist) + seen @ w_seen.T                          # [N, H]
        along_cos = c @ w_c.T + s @ w_s.T + w_th[:, 0]
        along_sin = s @ w_c.T - c @ w_s.T + w_th[:, 1]
        ct, st = torch.cos(theta)[..., None], torch.sin(theta)[..., None]  # [N, K', 1]
        return base[:, None] + ct * along_cos[:, None] + st * along_sin[:, None]

    def _rest(self, first: torch.Tensor) -> torch.Tensor:
        h = first
        for layer in self.mlp.layers:
            h = layer(torch.relu(h))
        return h

    @property
    def n_layers(self) -> int:
        return 1 + len(self.mlp.layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [..., D] -> logits [..., N_D, M] for every candidate."""
        flat = x.reshape(-1, x.shape[-1])
        theta = self.angles[None].expand(flat.shape[0], -1)
        return self._rest(self._first(flat, theta)).reshape(*x.shape[:-1], self.k, self.m)

    def at(self, x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """Logits [N, M] at one candidate index per row (training: the taken one)."""
        return self._rest(self._first(x, self.angles[k][:, None]))[:, 0]


class GNet(nn.Module):
    """g: (history [N, D], S-hat [N, M] (+ cos, sin of the candidate angle)) -> logit [N].
    ``theta_input`` (TrainConfig.g_theta_input): the S-hat argument carries 2 more columns.
    """

    def __init__(self, n_in: int, n_entities: int, hidden: int, layers: int,
                 theta_input: bool = False) -> None:
        super().__init__()
        self.theta_input = theta_input
        self.mlp = MLP(n_in, 1, hidden, layers)
        self.s_in = nn.Linear(n_entities + (2 if theta_input else 0), hidden, bias=False)

    def first_hist(self, hist: torch.Tensor) -> torch.Tensor:
        return self.mlp.layers[0](hist)

    def from_first(self, first: torch.Tensor, s_hat: torch.Tensor) -> torch.Tensor:
        return self.mlp(None, first=first + self.s_in(s_hat)).squeeze(-1)

    def forward(self, hist: torch.Tensor, s_hat: torch.Tensor) -> torch.Tensor:
        return self.from_first(self.first_hist(hist), s_hat)


class AttentionComm(nn.Module):
    """Multi-head attention of the agent (query: own features) over messages (key / value:
    one token per history step and sender: heard, relative pos, direction, topology row).
    Own message is always present, so no row is fully masked.
    """

    def __init__(self, query_dim: int, msg_dim: int, embed: int, heads: int) -> None:
        super().__init__()
        self.q = nn.Linear(query_dim, embed)
        self.kv = nn.Linear(msg_dim, embed)
        self.attn = nn.MultiheadAttention(embed, heads, batch_first=True)
        self.out_dim = embed

    def forward(self, query: torch.Tensor, msgs: torch.Tensor, mask: torch.Tensor):
        """query [N, Q], msgs [N, L, D], mask [N, L] bool (True = heard) -> [N, embed]."""
        q = self.q(query)[:, None]
        kv = self.kv(msgs)
        out, _ = self.attn(q, kv, kv, key_padding_mask=~mask, need_weights=False)
        return out[:, 0]
