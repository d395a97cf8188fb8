"""One team's networks (good agents; the adversary): a conv encoder (+ an LSTM for R-MADDPG,
+ attention over the messages for MARL-TRANS), an actor, a critic and -- with method vc -- f
and g. ``Policy`` (policy.py) holds one per team and does the acting.
"""
from __future__ import annotations

from typing import List, Optional

import torch
from torch import nn

from .actions import STATE_ACTION_DIM
from .config import TrainConfig
from .features import EnvSpec
from .networks import AttentionComm, ConvEncoder, Critic, FNet, FNetTheta, GNet, MLP
from .vc import candidate_angles


class TeamModel(nn.Module):
    """The networks of the agents ``agents`` of one team, trained with ``method`` (vc | base)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, agents: List[int], method: str) -> None:
        super().__init__()
        self.agents = list(agents)
        self.method = method
        self.algo = cfg.algo
        a, m, t = spec.n_agents, spec.n_entities, spec.history
        self.encoder = ConvEncoder(3 * t, spec.scan_width, cfg.conv_filters, cfg.conv_kernel,
                                   cfg.conv_layers, cfg.conv_stride, cfg.conv_padding)
        feat = self.encoder.out_dim
        self.lstm: Optional[nn.LSTMCell] = None
        if cfg.algo == "rmaddpg":
            self.lstm = nn.LSTMCell(feat, cfg.lstm_hidden)
            feat = cfg.lstm_hidden
        self.attn: Optional[AttentionComm] = None
        if cfg.algo == "marl_trans":
            self.attn = AttentionComm(feat + spec.state_dim, 5 + m, cfg.mlp_hidden,
                                      cfg.attn_heads)
            self.agent_dim = feat + spec.state_dim + self.attn.out_dim
        else:
            self.agent_dim = feat + spec.state_dim + spec.comm_dim
        # DDPG's critic reads x[..., :ddpg_critic_dim]: x = [z, state, comm] (head_input), less
        # its trailing comm part without ddpg_critic_comm
        self.ddpg_critic_dim = self.agent_dim - (0 if cfg.ddpg_critic_comm else spec.comm_dim)
        self.n_act = 1 if method == "vc" else 2
        self.history_mask = cfg.history_mask
        extra = (2 if method == "vc" else 0) + (t if cfg.history_mask else 0)
        self.actor = MLP(self.agent_dim + extra, self.n_act, cfg.mlp_hidden, cfg.mlp_layers)
        if cfg.algo == "marl_trans":
            self.log_std = nn.Parameter(torch.full((self.n_act,), -0.5))
            if cfg.ppo_value == "state":  # V(true state, t / T) -> one value per team agent
                if spec.world_state_dim < 1:
                    raise ValueError("ppo_value 'state' needs EnvSpec.world_state_dim")
                self.critic = MLP(spec.world_state_dim + 1, len(agents), cfg.mlp_hidden,
                                  cfg.mlp_layers)
            else:                         # a value head on the actor's input
                self.critic = MLP(self.agent_dim + extra, 1, cfg.mlp_hidden, cfg.mlp_layers)
        elif cfg.algo == "ddpg" and cfg.ddpg_critic_state:  # true state + own action only
            if spec.world_state_dim < 1:
                raise ValueError("ddpg_critic_state needs EnvSpec.world_state_dim")
            # learners._critic_in: state, own world-frame action, own geometry, agent one-hot
            self.critic = Critic(spec.world_state_dim + STATE_ACTION_DIM + m * 3 + a, 1,
                                 cfg.mlp_hidden, cfg.mlp_layers)
        elif cfg.algo == "ddpg":  # decentralised: own features + action
            self.critic = Critic(self.ddpg_critic_dim + 3, 1, cfg.mlp_hidden, cfg.mlp_layers)
        elif cfg.critic_input == "state":  # centralised, asymmetric: true state + all actions
            if spec.world_state_dim < 1:
                raise ValueError("critic_input 'state' needs EnvSpec.world_state_dim")
            if cfg.critic_geometry and not cfg.world_frame_actions:
                raise ValueError("critic_geometry needs world_frame_actions (displacements)")
            act_dim = STATE_ACTION_DIM if cfg.world_frame_actions else 3
            geo = a * m * 3 if cfg.critic_geometry else 0  # learners._geometry
            self.critic = Critic(spec.world_state_dim + a * act_dim + geo, len(agents),
                                 cfg.mlp_hidden, cfg.mlp_layers)
        else:  # centralised: every agent's features and action -> Q per team agent
            self.critic = Critic(a * (self.agent_dim + 3), len(agents), cfg.mlp_hidden,
                                 cfg.mlp_layers)
        self.f: Optional[nn.Module] = None
        self.g: Optional[GNet] = None
        if method == "vc":
            hist = spec.state_dim + spec.comm_dim
            extra_f = spec.bearing_dim if cfg.f_scan_bearings else 0
            k = cfg.vc_memory  # features.with_memory: K inputs and K - 1 validity flags
            h_in = cfg.lstm_hidden if cfg.fg_lstm_state else 0  # with_lstm_state, in front
            if cfg.f_theta_input:
                if not cfg.f_scan_bearings:
                    raise ValueError("f_theta_input needs f_scan_bearings (it turns them)")
                self.f = FNetTheta(h_in + hist + extra_f, extra_f, m,
                                   candidate_angles(cfg.n_directions), cfg.fg_hidden,
                                   cfg.fg_layers)
            else:
                self.f = FNet(h_in + k * (hist + extra_f) + k - 1, m, cfg.n_directions,
                              cfg.fg_hidden, cfg.fg_layers)
            extra_g = spec.g_bearing_dim if cfg.g_scan_bearings else 0
            self.g = GNet(h_in + k * (hist + extra_g) + k - 1, m, cfg.fg_hidden, cfg.fg_layers,
                          cfg.g_theta_input)

    # -- feature pipeline --------------------------------------------------------------
    def features(self, scan_in, state, comm, rnn=None):
        """[.., C, W], [.., S], [.., Cm] (+ LSTM state ([.., H], [.., H])) -> x [.., D], new rnn."""
        z = self.encoder(scan_in)
        new_rnn = None
        if self.lstm is not None:
            lead = z.shape[:-1]
            if rnn is None:
                zero = z.new_zeros(*lead, self.lstm.hidden_size)
                rnn = (zero, zero)
            h, c = self.lstm(z.reshape(-1, z.shape[-1]),
                             (rnn[0].reshape(-1, rnn[0].shape[-1]),
                              rnn[1].reshape(-1, rnn[1].shape[-1])))
            h, c = h.reshape(*lead, -1), c.reshape(*lead, -1)
            z, new_rnn = h, (h, c)
        return self.head_input(z, state, comm), new_rnn

    def head_input(self, z, state, comm):
        if self.attn is None:
            return torch.cat([z, state, comm], -1)
        lead = z.shape[:-1]
        q = torch.cat([z, state], -1).reshape(-1, z.shape[-1] + state.shape[-1])
        n_tok = comm.shape[-1]
        d = self.attn.kv.in_features
        msgs = comm.reshape(-1, n_tok // d, d)
        mask = msgs[..., 0] > 0.5
        ctx = self.attn(q, msgs, mask).reshape(*lead, -1)
        return torch.cat([z, state, ctx], -1)

    def actor_input(self, x: torch.Tensor, theta_rel: Optional[torch.Tensor],
                    valid: Optional[torch.Tensor] = None) -> torch.Tensor:
        """x [.., n, D] (+ cos, sin of theta_rel [.., n] for vc) (+ history validity
        [.., T] of each env, TrainConfig.history_mask).
        """
        parts = [x]
        if self.method == "vc":
            parts += [torch.cos(theta_rel)[..., None], torch.sin(theta_rel)[..., None]]
        if self.history_mask:
            if valid is None:
                raise ValueError("this policy reads the history validity: pass valid")
            parts.append(valid[..., None, :].expand(*x.shape[:-1], valid.shape[-1]))
        return torch.cat(parts, -1)
