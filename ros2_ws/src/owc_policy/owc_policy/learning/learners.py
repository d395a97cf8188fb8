"""Updates: MADDPG / DDPG / R-MADDPG (one off-policy learner) and MARL-TRANS (PPO); f and g.

Off-policy update of a team (Sec. III-D, "usual Actor-Critic training", centralised as MADDPG):

- One batch of transitions; the team's conv encoder runs **once** on every agent's scans
  (with grad) and once in the target copy on the next scans. The critic (centralised: all
  agents' features + actions -> one Q per team agent; DDPG: own features + own action) trains
  the encoder; the actor reads the same features detached (SAC-AE / DrQ style). This is what
  keeps one paper-size update at ~0.1 s on a CPU core instead of several seconds.
- Next actions: this team's target actor gives s'; theta' is the theta actually taken at t+1
  (vc: the search's choice, stored in the replay -- the search is not differentiable and too
  costly to re-run per update; base: the target actor's theta). Other teams' next actions are
  the stored ones. Terminal transitions (episode end) do not bootstrap.
- R-MADDPG: an LSTM cell after the encoder; its input state is the one computed while acting,
  stored in the replay (so it becomes stale as the encoder changes -- the effect the paper
  mentions for its R-MADDPG result).
- f / g (vc teams): eq. 3 / eq. 5 on their own batch, Adam lr 5e-4 (``vc.f_loss / g_loss``).

MARL-TRANS: PPO (clip 0.2, GAE) on the rollout of one episode of every env; actor and value
share the encoder and the attention over received messages; Gaussian policy on the pre-squash
outputs (vc: s only; base: theta and s).
"""
from __future__ import annotations

import copy
import math
from typing import Dict, List, Optional

import torch
from torch import nn

from .config import TrainConfig
from .features import EnvSpec, g_history, obs_vectors
from .policy import Policy, TeamModel, critic_action, squash
from .replay import ReplayBuffer
from .vc import f_loss, g_loss


def _params(*mods) -> List[nn.Parameter]:
    out: List[nn.Parameter] = []
    for m in mods:
        if m is not None:
            out += list(m.parameters()) if isinstance(m, nn.Module) else [m]
    return out


def _opts_state(opts: Dict[int, torch.optim.Optimizer]) -> dict:
    """Optimiser states per team index, for a checkpoint."""
    return {k: v.state_dict() for k, v in opts.items()}


def _load_opts(opts: Dict[int, torch.optim.Optimizer], saved: dict) -> None:
    """Inverse of _opts_state (a checkpoint's JSON keys may be strings)."""
    for k, v in saved.items():
        opts[int(k)].load_state_dict(v)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    with torch.no_grad():
        t = list(target.parameters())
        torch._foreach_mul_(t, 1 - tau)
        torch._foreach_add_(t, list(source.parameters()), alpha=tau)


class FGTrainer:
    """f / g of every vc team, trained from the replay (both learners use it)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, policy: Policy) -> None:
        self.cfg, self.spec, self.policy = cfg, spec, policy
        self.opts = {ti: torch.optim.Adam(_params(t.f, t.g), lr=cfg.lr_fg, foreach=True)
                     for ti, t in enumerate(policy.teams) if t.method == "vc"}

    def update(self, buf: ReplayBuffer) -> Dict[str, float]:
        out: Dict[str, float] = {}
        if not self.opts:
            return out
        row, env, nrow = buf.sample_index(self.cfg.fg_batch_size)
        o, o2 = buf.obs(row, env), buf.obs(nrow, env)
        a = self.spec.n_agents
        _, state, comm = obs_vectors(o, None, a)
        done = buf.get("done", row, env).bool()
        bins = buf.get("bins", row, env)
        r, pr = buf.get("reward", row, env), buf.get("prev_reward", row, env)
        for ti, opt in self.opts.items():
            team = self.policy.teams[ti]
            sel = team.agents
            st, cm = state[:, sel], comm[:, sel]
            hist_g = g_history(st, cm, sel, self.spec.history, a)
            hist_g = hist_g.reshape(-1, hist_g.shape[-1])
            hist = self.policy.f_input(torch.cat([st, cm], -1), o.scans[:, sel])
            hist = hist.reshape(hist_g.shape[0], -1)
            s_next = o2.self_topology[:, sel].reshape(-1, self.spec.n_entities)
            b = bins[:, sel].reshape(-1)
            mask = (~done)[:, None].expand(-1, len(sel)).reshape(-1)
            lf = f_loss(team.f, hist, b.clamp_min(0), s_next, mask & (b >= 0))
            y = ((r - pr)[:, sel] > self.cfg.delta_r).reshape(-1)
            gmask = mask & torch.isfinite(pr[:, sel]).reshape(-1)
            lg = g_loss(team.g, hist_g, s_next, y, gmask)
            opt.zero_grad()
            (lf + lg).backward()
            opt.step()
            out[f"f_loss{ti}"], out[f"g_loss{ti}"] = lf.item(), lg.item()
        return out


class OffPolicyLearner:
    """MADDPG (centralised critic), DDPG (decentralised), R-MADDPG (LSTM)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, policy: Policy,
                 generator: Optional[torch.Generator] = None) -> None:
        self.cfg, self.spec, self.policy = cfg, spec, policy
        self.target = copy.deepcopy(policy)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.buffer = ReplayBuffer(cfg.buffer_size, cfg.num_envs, generator)
        self.critic_opts, self.actor_opts = {}, {}
        for ti, t in enumerate(policy.teams):
            self.critic_opts[ti] = torch.optim.Adam(_params(t.encoder, t.lstm, t.critic),
                                                    lr=cfg.lr_critic, foreach=True)
            self.actor_opts[ti] = torch.optim.Adam(_params(t.actor), lr=cfg.lr_actor,
                                                   foreach=True)
        self.fg = FGTrainer(cfg, spec, policy)
        self.n_updates = 0

    # -- state for checkpoints ------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"target": self.target.state_dict(),
                "critic_opts": _opts_state(self.critic_opts),
                "actor_opts": _opts_state(self.actor_opts),
                "fg_opts": _opts_state(self.fg.opts),
                "n_updates": self.n_updates}

    def load_state_dict(self, d: dict) -> None:
        self.target.load_state_dict(d["target"])
        _load_opts(self.critic_opts, d["critic_opts"])
        _load_opts(self.actor_opts, d["actor_opts"])
        _load_opts(self.fg.opts, d["fg_opts"])
        self.n_updates = d["n_updates"]

    # -- data -----------------------------------------------------------------------------
    def record(self, obs, act_info, reward, prev_reward, done) -> None:
        self.buffer.add(obs, act_info["theta_rel"], act_info["s"], act_info["bins"], reward,
                        prev_reward, done, rnn=act_info.get("rnn_in"))

    def ready(self) -> bool:
        return self.buffer.size * self.cfg.num_envs >= min(self.cfg.learning_starts,
                                                           self.cfg.batch_size * 4)

    def on_step(self, iteration: int, env_steps: int) -> Optional[Dict[str, float]]:
        if env_steps < self.cfg.learning_starts or not self.ready():
            return None
        if iteration % self.cfg.update_every:
            return None
        return self.update()

    # -- update ---------------------------------------------------------------------------
    def _critic_in(self, team: TeamModel, x: torch.Tensor, act: torch.Tensor, sel):
        if self.cfg.algo == "ddpg":
            return torch.cat([x[:, sel], act[:, sel]], -1)            # [N, n, D+3]
        return torch.cat([x, act], -1).reshape(x.shape[0], -1)         # [N, A*(D+3)]

    def _q(self, team: TeamModel, critic_in: torch.Tensor) -> torch.Tensor:
        q = team.critic(critic_in)
        return q.squeeze(-1) if self.cfg.algo == "ddpg" else q         # [N, n]

    def update(self) -> Dict[str, float]:
        cfg, buf = self.cfg, self.buffer
        row, env, nrow = buf.sample_index(cfg.batch_size)
        o, o2 = buf.obs(row, env), buf.obs(nrow, env)
        a = self.spec.n_agents
        si, st, cm = obs_vectors(o, None, a)
        si2, st2, cm2 = obs_vectors(o2, None, a)
        md = self.policy.max_dist
        th, s = buf.get("theta_rel", row, env), buf.get("s", row, env)
        th2, s2 = buf.get("theta_rel", nrow, env), buf.get("s", nrow, env)
        act = critic_action(th, s, md)
        reward = buf.get("reward", row, env)
        notdone = 1.0 - buf.get("done", row, env).float()
        out: Dict[str, float] = {}
        for ti, team in enumerate(self.policy.teams):
            tt = self.target.teams[ti]
            sel = team.agents
            rnn = rnn2 = None
            if team.lstm is not None:
                rnn = (buf.get(f"h{ti}", row, env), buf.get(f"c{ti}", row, env))
                rnn2 = (buf.get(f"h{ti}", nrow, env), buf.get(f"c{ti}", nrow, env))
            x, _ = team.features(si, st, cm, rnn)                      # [N, A, D], grad
            with torch.no_grad():
                x2, _ = tt.features(si2, st2, cm2, rnn2)
                th_next = th2[:, sel]
                u2 = torch.tanh(tt.actor(tt.actor_input(x2[:, sel], th_next)))
                tr2, sd2 = squash(u2, team.method, md[sel], th_next)
                act2 = critic_action(th2, s2, md).clone()
                act2[:, sel] = critic_action(tr2, sd2, md[sel])
                q2 = self._q(tt, self._critic_in(tt, x2, act2, sel))
                y = reward[:, sel] + cfg.gamma * notdone[:, None] * q2
            q = self._q(team, self._critic_in(team, x, act, sel))
            lc = ((q - y) ** 2).mean()
            self.critic_opts[ti].zero_grad()
            lc.backward()
            nn.utils.clip_grad_norm_(_params(team.encoder, team.lstm, team.critic),
                                     cfg.grad_clip)
            self.critic_opts[ti].step()
            # actor: detached features, own team's actions from the actor
            xd = x.detach()
            th_own = th[:, sel]
            pre = team.actor(team.actor_input(xd[:, sel], th_own))
            tr, sd = squash(torch.tanh(pre), team.method, md[sel], th_own)
            act_pi = act.clone()
            act_pi[:, sel] = critic_action(tr, sd, md[sel])
            qa = self._q(team, self._critic_in(team, xd, act_pi, sel))
            la = -qa.mean() + 1e-3 * (pre ** 2).mean()
            self.actor_opts[ti].zero_grad()
            la.backward()
            nn.utils.clip_grad_norm_(_params(team.actor), cfg.grad_clip)
            self.actor_opts[ti].step()
            team.critic.zero_grad(set_to_none=True)
            out[f"critic_loss{ti}"], out[f"actor_loss{ti}"] = lc.item(), la.item()
            out[f"q{ti}"] = q.mean().item()
        soft_update(self.target, self.policy, cfg.tau)
        out.update(self.fg.update(buf))
        self.n_updates += 1
        return out


class PPOLearner:
    """MARL-TRANS: PPO with attention over received messages (per team, shared weights)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, policy: Policy,
                 generator: Optional[torch.Generator] = None) -> None:
        self.cfg, self.spec, self.policy = cfg, spec, policy
        self.gen = generator
        self.buffer = ReplayBuffer(max(cfg.buffer_size // 4, cfg.num_envs * cfg.max_steps * 2),
                                   cfg.num_envs, generator)
        self.opts = {ti: torch.optim.Adam(_params(t.encoder, t.attn, t.actor, t.critic,
                                                  t.log_std), lr=cfg.ppo_lr)
                     for ti, t in enumerate(policy.teams)}
        self.fg = FGTrainer(cfg, spec, policy)
        self.rollout_len = 0
        self.n_updates = 0

    def state_dict(self) -> dict:
        return {"opts": _opts_state(self.opts), "fg_opts": _opts_state(self.fg.opts),
                "n_updates": self.n_updates}

    def load_state_dict(self, d: dict) -> None:
        _load_opts(self.opts, d["opts"])
        _load_opts(self.fg.opts, d["fg_opts"])
        self.n_updates = d["n_updates"]

    def record(self, obs, act_info, reward, prev_reward, done) -> None:
        self.buffer.add(obs, act_info["theta_rel"], act_info["s"], act_info["bins"], reward,
                        prev_reward, done, u=act_info["u"], logp=act_info["logp"],
                        value=act_info["value"])
        self.rollout_len += 1
        self._last_done = bool(done.all())

    def on_step(self, iteration: int, env_steps: int) -> Optional[Dict[str, float]]:
        if not (self.rollout_len > 0 and self._last_done):
            return None
        out = self.update()
        for _ in range(max(1, self.rollout_len // 4)):
            out.update(self.fg.update(self.buffer))
        self.rollout_len = 0
        return out

    def update(self) -> Dict[str, float]:
        cfg, buf = self.cfg, self.buffer
        n_t, b = self.rollout_len, cfg.num_envs
        rows = buf.last_rows(n_t)
        d = buf.data
        out: Dict[str, float] = {}
        for ti, team in enumerate(self.policy.teams):
            sel = team.agents
            n = len(sel)
            rew = d["reward"][rows][:, :, sel]                          # [T, B, n]
            val = d["value"][rows][:, :, sel]
            done = d["done"][rows].float()[:, :, None].expand(-1, -1, n)
            adv = torch.zeros_like(rew)
            last = torch.zeros(b, n)
            for t in reversed(range(n_t)):
                nv = val[t + 1] if t + 1 < n_t else torch.zeros(b, n)
                nd = 1.0 - done[t]
                delta = rew[t] + cfg.gamma * nv * nd - val[t]
                last = delta + cfg.gamma * cfg.ppo_lambda * nd * last
                adv[t] = last
            ret = adv + val
            flat = n_t * b
            r_idx = rows[:, None].expand(n_t, b).reshape(-1)
            e_idx = torch.arange(b)[None].expand(n_t, b).reshape(-1)
            adv_f, ret_f = adv.reshape(flat, n), ret.reshape(flat, n)
            adv_f = (adv_f - adv_f.mean()) / (adv_f.std() + 1e-8)
            old_logp = d["logp"][rows][:, :, sel].reshape(flat, n)
            u_old = d["u"][rows][:, :, sel].reshape(flat, n, 2)[..., :team.n_act]
            th_old = d["theta_rel"][rows][:, :, sel].reshape(flat, n)
            opt = self.opts[ti]
            for _ in range(cfg.ppo_epochs):
                perm = torch.randperm(flat, generator=self.gen)
                for start in range(0, flat, cfg.ppo_minibatch):
                    mb = perm[start:start + cfg.ppo_minibatch]
                    o = buf.obs(r_idx[mb], e_idx[mb])
                    si, st, cm = obs_vectors(o, None, self.spec.n_agents)
                    x, _ = team.features(si[:, sel], st[:, sel], cm[:, sel])
                    inp = team.actor_input(x, th_old[mb] if team.method == "vc" else None)
                    mean = team.actor(inp)
                    std = team.log_std.exp()
                    logp = (-((u_old[mb] - mean) ** 2) / (2 * std ** 2) - team.log_std
                            - 0.5 * math.log(2 * math.pi)).sum(-1)
                    ratio = torch.exp(logp - old_logp[mb])
                    a_mb = adv_f[mb]
                    lp = -torch.min(ratio * a_mb, ratio.clamp(1 - cfg.ppo_clip,
                                                              1 + cfg.ppo_clip) * a_mb).mean()
                    v = team.critic(inp).squeeze(-1)
                    lv = ((v - ret_f[mb]) ** 2).mean()
                    ent = (team.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()
                    loss = lp + 0.5 * lv - cfg.ppo_entropy * ent
                    opt.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(_params(team.encoder, team.attn, team.actor,
                                                     team.critic, team.log_std), 0.5)
                    opt.step()
            out[f"policy_loss{ti}"], out[f"value_loss{ti}"] = lp.item(), lv.item()
        self.n_updates += 1
        return out


def make_learner(cfg: TrainConfig, spec: EnvSpec, policy: Policy,
                 generator: Optional[torch.Generator] = None):
    if cfg.algo == "marl_trans":
        return PPOLearner(cfg, spec, policy, generator)
    return OffPolicyLearner(cfg, spec, policy, generator)
