"""Per-team models and the ``Policy`` that acts (training, evaluation and the ROS node).

A team (good agents; the adversary) owns one conv encoder, an actor, a critic and -- with
method vc -- f and g. ``Policy.act(obs)`` is *the* acting code: the trainer, the evaluator and
the policy node all call it, so the 36-angle search is the same everywhere.

Action pipeline per agent (Sec. III-A / III-D): choose the new view direction theta (vc: f/g
search over N_D candidates relative to the current view; base: the actor's first output,
pi * u wrapped), then the distance s = S * (clip(u, -1, 1) + 1) / 2 along theta. The actor's
outputs u are linear (no tanh): a clip keeps the slope of s in u at 1 up to both ends, so the
critic's gradient can stop an agent exactly (a tanh saturated; issue 13), and the actor loss
pulls outputs that leave [-1, 1] back (TrainConfig.action_penalty). The env receives the
absolute theta = view_dir + theta_rel.
"""
from __future__ import annotations

import copy
import math
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from torch import nn

from .config import TrainConfig
from .features import EnvSpec, g_history, obs_vectors, scan_bearings, with_memory
from .networks import AttentionComm, ConvEncoder, Critic, FNet, FNetTheta, GNet, MLP
from .vc import candidate_angles, search


def wrap(x: torch.Tensor) -> torch.Tensor:
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi


def with_lstm_state(hist: torch.Tensor, hist_g: torch.Tensor,
                    h: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """f / g inputs [.., D_f], [.., D_g] with the LSTM state h [.., H] in front
    (TrainConfig.fg_lstm_state; in front so FNetTheta still finds the bearings last).
    Detached: f / g's losses do not train the actor's LSTM.
    """
    h = h.detach().to(hist.dtype)
    return torch.cat([h, hist], -1), torch.cat([h, hist_g], -1)


class TeamModel(nn.Module):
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


def obs_to(obs, device: torch.device):
    """The observation (an Observation or the replay's namespace) with every tensor on
    ``device``; the same object when it is there already (the CPU path copies nothing).
    """
    fields = vars(obs)
    if all(not torch.is_tensor(v) or v.device == device for v in fields.values()):
        return obs
    out = copy.copy(obs)
    for k, v in fields.items():
        if torch.is_tensor(v):
            setattr(out, k, v.to(device, non_blocking=True))
    return out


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


def squash(u: torch.Tensor, method: str, max_dist: torch.Tensor,
           theta_rel: Optional[torch.Tensor] = None, straight_through: bool = False
           ) -> Tuple[torch.Tensor, torch.Tensor]:
    """Actor output u (linear, noise added; [-1, 1] is the used range) -> (theta_rel rad, s m).
    vc: u = (s,); base: u = (theta, s), theta_rel = wrap(pi u) (periodic, slope pi).
    straight_through: the clip passes its gradient as if it were the identity (values are
    clipped all the same), so an output past an end still learns which way Q wants it.
    """
    if method != "vc":
        theta_rel = wrap(math.pi * u[..., 0])
    s_unit = u[..., s_slot(method)]
    clipped = s_unit.clamp(-1, 1)
    if straight_through:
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


class Policy(nn.Module):
    """All teams' models. ``act`` is the one acting function (see module doc)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec) -> None:
        super().__init__()
        self.cfg, self.spec = cfg, spec
        self.teams = nn.ModuleList(
            TeamModel(cfg, spec, agents, cfg.team_method(adversary=ti == 1))
            for ti, agents in enumerate(spec.teams))
        self.register_buffer("max_dist", torch.tensor(spec.max_distance, dtype=torch.float32))
        self.register_buffer("angles", candidate_angles(cfg.n_directions))
        if (cfg.f_scan_bearings or cfg.g_scan_bearings) and spec.palette is None and any(
                cfg.team_method(ti == 1) == "vc" for ti in range(len(spec.teams))):
            raise ValueError("f_scan_bearings / g_scan_bearings need EnvSpec.palette (the entity "
                             "colours)")
        pal = spec.palette if spec.palette is not None else [[0.0] * 3] * spec.n_entities
        self.register_buffer("palette", torch.tensor(pal, dtype=torch.float32))
        self.fov = math.radians(cfg.fov_deg)
        self.rnn: Dict[int, Tuple[torch.Tensor, torch.Tensor]] = {}
        # vc_memory: per (team, agents) the f / g inputs of the last (K-1) T steps, newest last
        self.vc_past: Dict[tuple, List[Tuple[torch.Tensor, torch.Tensor]]] = {}
        self.steps: Optional[torch.Tensor] = None  # [B] act calls since each env's reset
        self.noise_std = 0.0

    @property
    def device(self) -> torch.device:
        """Where the networks are (``policy.to(device)``; TrainConfig.device in training)."""
        return self.max_dist.device

    def reset(self, env_mask: Optional[torch.Tensor] = None) -> None:
        """Clear recurrent state and step counts (all envs, or where env_mask [B] is True).
        Call it at every episode start: the step count says which history slots are real.
        """
        if env_mask is None:
            self.rnn = {}
            self.vc_past = {}
            self.steps = None
            return
        # (vc_past needs no clearing: a reset env's step count marks its older slots invalid)
        if self.steps is not None:
            self.steps = torch.where(env_mask, torch.zeros_like(self.steps), self.steps)
        for k, (h, c) in self.rnn.items():
            keep = (~env_mask).float().view(-1, *([1] * (h.dim() - 1)))
            self.rnn[k] = (h * keep, c * keep)

    def episode_state(self) -> tuple:
        """What ``act`` carries between the steps of an episode (LSTM state, step counts,
        vc_memory inputs), to put back with ``set_episode_state`` after an interleaved run.
        """
        return self.rnn, self.steps, self.vc_past

    def set_episode_state(self, kept: tuple) -> None:
        self.rnn, self.steps, self.vc_past = kept

    def check_obs(self, obs, agents: Sequence[int]) -> None:
        """Raise ValueError naming the field when obs does not fit this policy's env spec."""
        sp = self.spec
        t, w, m, a = sp.history, sp.scan_width, sp.n_entities, sp.n_agents
        n = len(agents)
        want = {"scans": (n, t, w, 3), "topology": (n, t, a, m), "heard": (n, t, a),
                "comm_pos": (n, t, a, 2), "comm_dir": (n, t, a), "pos": (n, 2),
                "view_dir": (n,)}
        for name, shape in want.items():
            got = tuple(getattr(obs, name).shape[1:])
            if got != shape:
                raise ValueError(f"observation {name} has shape [B, {', '.join(map(str, got))}]"
                                 f" but this policy was trained for [B, "
                                 f"{', '.join(map(str, shape))}] (A={a}, T={t}, W={w}, M={m})")
        if any(not 0 <= ag < a for ag in agents):
            raise ValueError(f"agent indices {list(agents)} outside [0, {a})")

    def vc_inputs(self, state: torch.Tensor, comm: torch.Tensor, agents: Sequence[int],
                  scans: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """(f's input [B, A', D_f], g's input [B, A', D_g]): [state, comm] and g_history, each
        with the own-scan bearings its flag asks for (TrainConfig.f_scan_bearings: seen, cos,
        sin; g_scan_bearings: also the width). The scans' entity pixels are read once for both.
        """
        hist = torch.cat([state, comm], -1)
        hist_g = g_history(state, comm, agents, self.spec.history, self.spec.n_agents)
        if not (self.cfg.f_scan_bearings or self.cfg.g_scan_bearings):
            return hist, hist_g
        bear = scan_bearings(scans, self.palette, self.fov, with_width=True)  # [B, A', T*M*4]
        if self.cfg.f_scan_bearings:
            no_width = bear.reshape(*bear.shape[:-1], -1, 4)[..., :3]
            hist = torch.cat([hist, no_width.reshape(*bear.shape[:-1], -1)], -1)
        if self.cfg.g_scan_bearings:
            hist_g = torch.cat([hist_g, bear], -1)
        return hist, hist_g

    def remember(self, key: tuple, hist: torch.Tensor, hist_g: torch.Tensor,
                 steps: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """f / g inputs with the TrainConfig.vc_memory older slots (steps t - T, t - 2T, ..);
        hist, hist_g [B, A', D] of this step, steps [B] since each env's reset. Keeps this
        step's inputs for the next calls. The trainer builds the same from the replay.
        """
        t, k = self.spec.history, self.cfg.vc_memory
        past = self.vc_past.get(key, [])
        if past and past[-1][0].shape != hist.shape:  # another batch size: start over
            past = []
        valid = torch.stack([steps >= j * t for j in range(1, k)], -1)  # [B, K-1]
        old_f, old_g = [], []
        for j in range(1, k):
            if len(past) >= j * t:
                pf, pg = past[-j * t]
            elif bool(valid[:, j - 1].any()):  # the trainer would read a real row here
                raise RuntimeError("vc_memory: step counts run ahead of the kept inputs; call "
                                   "Policy.reset() at every episode start")
            else:
                pf, pg = hist * 0, hist_g * 0
            old_f.append(pf)
            old_g.append(pg)
        self.vc_past[key] = (past + [(hist, hist_g)])[-(k - 1) * t:]
        return with_memory(hist, old_f, valid), with_memory(hist_g, old_g, valid)

    def team_of(self, agent: int) -> int:
        return 1 if self.spec.is_adversary[agent] else 0

    @torch.no_grad()
    def act(self, obs, deterministic: bool = True, agents: Optional[Sequence[int]] = None,
            vc_random_prob: float = 0.0, generator: Optional[torch.Generator] = None,
            return_info: bool = False):
        """Observation (A axis = ``agents``, default all) -> action [B, A', 2] (theta abs rad, s m).

        deterministic=False adds Gaussian noise of std ``self.noise_std`` (DDPG family) or
        samples the Gaussian policy (MARL-TRANS), and for vc takes a random candidate with
        probability ``vc_random_prob``. return_info adds a dict with theta_rel, bins (taken),
        bins_greedy (the search's choice before any random candidate), u.
        """
        a_obs = obs.pos.shape[1]
        agents = list(range(a_obs)) if agents is None else list(agents)
        self.check_obs(obs, agents)
        obs = obs_to(obs, self.device)  # the env's CPU tensors -> the networks' device
        scan_in, state, comm = obs_vectors(obs, agents, self.spec.n_agents)
        b = scan_in.shape[0]
        dev = scan_in.device
        theta_rel = torch.zeros(b, a_obs, device=dev)
        s = torch.zeros(b, a_obs, device=dev)
        bins = torch.full((b, a_obs), -1, dtype=torch.long, device=dev)
        bins_greedy = bins.clone()
        u_all = torch.zeros(b, a_obs, 2, device=dev)
        logp = torch.zeros(b, a_obs, device=dev)
        value = torch.zeros(b, a_obs, device=dev)
        rnn_in: Dict[int, Tuple[torch.Tensor, torch.Tensor]] = {}
        if self.steps is None or self.steps.shape[0] != b:
            self.steps = torch.zeros(b, dtype=torch.long, device=dev)
        steps = self.steps
        valid = history_valid(steps, self.spec.history)                # [B, T]
        self.steps = steps + 1
        for ti, team in enumerate(self.teams):
            sel = [k for k, ag in enumerate(agents) if self.team_of(ag) == ti]
            if not sel:
                continue
            # R-MADDPG with the full observation: run this team's LSTM over all agents (the
            # centralised critic needs everyone's state); the actor reads its own rows.
            rows = list(range(a_obs)) if (team.lstm is not None and len(agents) ==
                                          self.spec.n_agents) else sel
            prev = self.rnn.get(ti)
            if team.lstm is not None and (prev is None or prev[0].shape[:2] != (b, len(rows))):
                zero = scan_in.new_zeros(b, len(rows), team.lstm.hidden_size)
                prev = (zero, zero)
            if prev is not None:
                rnn_in[ti] = prev
            x, new = team.features(scan_in[:, rows], state[:, rows], comm[:, rows], prev)
            if new is not None:
                self.rnn[ti] = new
            pos_in_rows = [rows.index(k) for k in sel]
            x = x[:, pos_in_rows]
            ag_idx = [agents[k] for k in sel]
            md = self.max_dist[ag_idx]
            th = None
            if team.method == "vc":
                hist, hist_g = self.vc_inputs(state[:, sel], comm[:, sel], ag_idx,
                                              obs.scans[:, sel])
                if self.cfg.vc_memory > 1:
                    hist, hist_g = self.remember((ti, tuple(ag_idx)), hist, hist_g, steps)
                if self.cfg.fg_lstm_state:  # h_{t-1}: the state the replay stores (rnn_in)
                    hist, hist_g = with_lstm_state(hist, hist_g, prev[0][:, pos_in_rows])
                hist = hist.reshape(b * len(sel), -1)
                k_best = search(team.f, team.g, hist, hist_g.reshape(b * len(sel), -1),
                                aim=self.cfg.vc_aim, score=self.cfg.vc_score)
                k_best = k_best.reshape(b, len(sel))
                bins_greedy[:, sel] = k_best
                if not deterministic and vc_random_prob > 0:
                    # drawn on the CPU generator on every device: one seed, one exploration
                    rnd = torch.rand(b, len(sel), generator=generator).to(dev)
                    k_rand = torch.randint(0, self.cfg.n_directions, (b, len(sel)),
                                           generator=generator).to(dev)
                    k_best = torch.where(rnd < vc_random_prob, k_rand, k_best)
                bins[:, sel] = k_best
                th = self.angles[k_best]
            inp = team.actor_input(x, th, valid)
            mean = team.actor(inp)
            if team.algo == "marl_trans":
                std = team.log_std.exp()
                pre = mean if deterministic else mean + std * torch.randn(
                    mean.shape, generator=generator).to(dev)
                logp[:, sel] = gaussian_logp(pre, mean, team.log_std)
                if self.cfg.ppo_value == "shared":  # 'state': the learner computes V
                    value[:, sel] = team.critic(inp).squeeze(-1)
                u = pre.clamp(-1, 1)
            else:
                u = mean
                if not deterministic and self.noise_std > 0:
                    if self.cfg.explore_clipped:        # explore around the s that is used
                        u = clip_s_output(u, team.method)
                    u = u + self.noise_std * torch.randn(u.shape,
                                                         generator=generator).to(dev)
                pre = u
            tr, sd = squash(u, team.method, md, th)
            theta_rel[:, sel], s[:, sel] = tr, sd
            u_all[:, sel, :team.n_act] = pre
        action = torch.stack([wrap(obs.view_dir + theta_rel), s], -1)
        if return_info:
            return action, {"theta_rel": theta_rel, "s": s, "bins": bins,
                            "bins_greedy": bins_greedy, "u": u_all, "steps": steps,
                            "logp": logp, "value": value, "rnn_in": rnn_in}
        return action
