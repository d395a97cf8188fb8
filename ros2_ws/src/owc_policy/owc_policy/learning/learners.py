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

MARL-TRANS (PPO): ppo.py.
"""
from __future__ import annotations

import copy
from typing import Dict, List, Optional

import torch
from torch import nn

from owc_sim.core.env import state_positions

from .actions import clip_s_output, critic_action, history_valid, squash
from .config import TrainConfig
from .features import EnvSpec, obs_vectors
from .fg_train import FGTrainer, params_of
from .learner_state import add_row, load_opts, opts_state, scale_lr
from .policy import Policy
from .ppo import PPOLearner
from .replay import ReplayBuffer
from .team import TeamModel


def record_step(learner, policy: Policy, obs, act_info: dict, reward, prev_reward, done,
                state, next_obs, next_state) -> None:
    """Store one batched env step: the transition, and after an episode's last step (a
    time-limit truncation) the true next observation as a final row, with the policy's
    greedy choice at it for the critic target (replay.py). train.py's loop and the tests
    record through this.
    """
    learner.record(obs, act_info, reward, prev_reward, done, state)
    if bool(done.any()):
        _, fin = policy.act(next_obs, deterministic=True, return_info=True)
        learner.record(next_obs, fin, torch.zeros_like(reward), reward, done, next_state,
                       final=True)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    with torch.no_grad():
        t = list(target.parameters())
        torch._foreach_mul_(t, 1 - tau)
        torch._foreach_add_(t, list(source.parameters()), alpha=tau)


class OffPolicyLearner:
    """MADDPG (centralised critic), DDPG (decentralised), R-MADDPG (LSTM)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, policy: Policy,
                 generator: Optional[torch.Generator] = None) -> None:
        self.cfg, self.spec, self.policy = cfg, spec, policy
        self.target = copy.deepcopy(policy)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.buffer = ReplayBuffer(cfg.buffer_size, cfg.num_envs, generator, policy.device)
        self.gen = generator
        # Which loss trains the conv encoder (and LSTM): the critic's when it reads the
        # features, else the actor's (the state critic never sees a scan).
        self.state_critic = (cfg.ddpg_critic_state if cfg.algo == "ddpg"
                             else cfg.critic_input == "state")
        self.critic_opts, self.actor_opts = {}, {}
        for ti, t in enumerate(policy.teams):
            enc = [t.encoder, t.lstm]
            crit = [t.critic] + ([] if self.state_critic else enc)
            act = [t.actor] + (enc if self.state_critic else [])
            self.critic_opts[ti] = torch.optim.Adam(params_of(*crit), lr=cfg.lr_critic,
                                                    foreach=True)
            self.actor_opts[ti] = torch.optim.Adam(params_of(*act), lr=cfg.lr_actor,
                                                   foreach=True)
        self.fg = FGTrainer(cfg, spec, policy)
        self.n_updates = 0

    # -- state for checkpoints ------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"target": self.target.state_dict(),
                "critic_opts": opts_state(self.critic_opts),
                "actor_opts": opts_state(self.actor_opts),
                "fg_opts": opts_state(self.fg.opts),
                "n_updates": self.n_updates}

    def load_state_dict(self, d: dict) -> None:
        self.target.load_state_dict(d["target"])
        load_opts(self.critic_opts, d["critic_opts"])
        load_opts(self.actor_opts, d["actor_opts"])
        load_opts(self.fg.opts, d["fg_opts"])
        self.n_updates = d["n_updates"]

    def set_lr_scale(self, scale: float) -> None:
        """Learning rates = scale x their configured value (TrainConfig.lr_decay)."""
        scale_lr(self.critic_opts, self.cfg.lr_critic * scale)
        scale_lr(self.actor_opts, self.cfg.lr_actor * scale)
        scale_lr(self.fg.opts, self.cfg.lr_fg * scale)

    # -- data -----------------------------------------------------------------------------
    def record(self, obs, act_info, reward, prev_reward, done, state=None,
               final: bool = False) -> None:
        """One batched transition (or, final=True, the true next observation after an
        episode's last step: a next state only, see replay.py). state [B, S]: the true world
        state of obs (BatchedEnv.state(); for the state critic).
        """
        add_row(self.buffer, obs, act_info, reward, prev_reward, done, state, final,
                rnn=act_info.get("rnn_in"))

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
    def _critic_in(self, team: TeamModel, x: torch.Tensor, state: Optional[torch.Tensor],
                   act: torch.Tensor) -> torch.Tensor:
        if self.cfg.algo == "ddpg" and self.state_critic:
            return self._ddpg_state_in(team, state, act)
        if self.cfg.algo == "ddpg":
            sel = team.agents
            own = x[:, sel, :team.ddpg_critic_dim]                    # [N, n, D']
            return torch.cat([own, act[:, sel]], -1)                  # [N, n, D'+3]
        if self.state_critic:
            parts = [state, act.reshape(act.shape[0], -1)]           # [N, S + A*5]
            if self.cfg.critic_geometry:
                parts.append(self._geometry(state, act).flatten(1))  # [N, A*E*3]
            return torch.cat(parts, -1)
        return torch.cat([x, act], -1).reshape(x.shape[0], -1)         # [N, A*(D+3)]

    def _ddpg_state_in(self, team: TeamModel, state: torch.Tensor,
                       act: torch.Tensor) -> torch.Tensor:
        """[N, n, S + 5 + E*3 + A]: per team agent the true state, its own world-frame
        action, its own post-move geometry and its one-hot (TrainConfig.ddpg_critic_state);
        no teammate's action, so each agent's Q is its own (independent learners).
        """
        sel, a = team.agents, self.spec.n_agents
        n, b = len(sel), state.shape[0]
        geo = self._geometry(state, act)[:, sel].flatten(2)             # [N, n, E*3]
        who = torch.eye(a, device=state.device)[sel].expand(b, n, a)     # [N, n, A]
        return torch.cat([state[:, None].expand(b, n, state.shape[1]), act[:, sel], geo, who],
                         -1)

    def _geometry(self, state: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """[N, A, E, 3]: every entity's position relative to each agent's position after its
        move (world frame, m) and that distance, from the true state and the world-frame
        displacements of ``act`` (TrainConfig.critic_geometry). Differentiable in s, so the
        actor's gradient says directly how far to go.
        """
        a = self.spec.n_agents
        pos = state_positions(state, self.spec.n_entities)              # [N, E, 2] m
        disp = act[..., 3:5] * self.policy.max_dist[:, None]            # [N, A, 2] m
        rel = pos[:, None] - (pos[:, :a] + disp)[:, :, None]            # [N, A, E, 2]
        dist = torch.sqrt((rel * rel).sum(-1, keepdim=True) + 1e-8)
        return torch.cat([rel, dist], -1)

    def _q(self, team: TeamModel, critic_in: torch.Tensor) -> torch.Tensor:
        q = team.critic(critic_in)
        return q.squeeze(-1) if self.cfg.algo == "ddpg" else q         # [N, n]

    def _next_theta(self, team: TeamModel, nrow, env) -> torch.Tensor:
        """vc: theta' = the search's greedy candidate at t+1 (not the explored one)."""
        k = self.buffer.get("bins_greedy", nrow, env)[:, team.agents].clamp_min(0)
        return self.policy.angles[k]

    def _amp(self):
        """bf16 autocast for the encoder and actor passes (TrainConfig.amp_bf16); the critic,
        the targets and the losses stay float32.
        """
        return torch.autocast(self.policy.device.type, dtype=torch.bfloat16,
                              enabled=self.cfg.amp_bf16)

    def _smooth(self, u: torch.Tensor, method: str) -> torch.Tensor:
        """TD3 target policy smoothing: clipped Gaussian noise on the target's outputs (on the
        clipped s output with ``explore_clipped``).
        """
        if self.cfg.target_noise <= 0:
            return u
        if self.cfg.explore_clipped:
            u = clip_s_output(u, method)
        eps = torch.randn(u.shape, generator=self.gen).to(u.device) * self.cfg.target_noise
        return u + eps.clamp(-self.cfg.target_noise_clip, self.cfg.target_noise_clip)

    def sample(self, n: int) -> dict:
        """A batch of n transitions with everything the update reads."""
        buf = self.buffer
        row, env, nrow = buf.sample_index(n)
        dev = self.policy.device
        disc = torch.full((n,), self.cfg.gamma, device=dev)
        ret = None
        if self.cfg.n_step > 1:
            ret, k, nrow = buf.n_step(row, env, self.cfg.n_step, self.cfg.gamma)
            ret, disc = ret.to(dev), (self.cfg.gamma ** k.float()).to(dev)
        a = self.spec.n_agents
        bt = {"row": row, "env": env, "nrow": nrow,
              "x_in": obs_vectors(buf.obs(row, env), None, a),
              "x2_in": obs_vectors(buf.obs(nrow, env), None, a),
              "th": buf.get("theta_rel", row, env), "s": buf.get("s", row, env),
              "th2": buf.get("theta_rel", nrow, env), "s2": buf.get("s", nrow, env),
              "reward": buf.get("reward", row, env) if ret is None else ret,
              "disc": disc, "ws": None, "ws2": None}
        hist = self.spec.history
        bt["valid"] = history_valid(buf.get("steps", row, env), hist)
        bt["valid2"] = history_valid(buf.get("steps", nrow, env), hist)
        bt["vd"] = bt["vd2"] = None
        if self.state_critic and self.cfg.world_frame_actions:  # for the world-frame critic
            bt["vd"], bt["vd2"] = buf.get("view_dir", row, env), buf.get("view_dir", nrow, env)
        bt["act"] = critic_action(bt["th"], bt["s"], self.policy.max_dist, bt["vd"])
        if self.state_critic:
            bt["ws"], bt["ws2"] = buf.get("state", row, env), buf.get("state", nrow, env)
        return bt

    def _rnn(self, ti: int, row, env):
        return (self.buffer.get(f"h{ti}", row, env), self.buffer.get(f"c{ti}", row, env))

    @torch.no_grad()
    def td_target(self, ti: int, bt: dict) -> torch.Tensor:
        """y [N, n] = r + gamma Q'(s', a') (n-step: G + gamma^k Q'(s_k, a_k)). No transition of
        these tasks is terminal: every episode ends by its time limit and its last step
        bootstraps from the true next observation (replay.py's final rows), so nothing is
        masked here.
        """
        team, tt = self.policy.teams[ti], self.target.teams[ti]
        sel, md = team.agents, self.policy.max_dist
        rnn2 = self._rnn(ti, bt["nrow"], bt["env"]) if team.lstm is not None else None
        with self._amp():
            x2 = tt.features(*bt["x2_in"], rnn2)[0].float()
        th_next = self._next_theta(team, bt["nrow"], bt["env"]) if team.method == "vc" \
            else bt["th2"][:, sel]
        with self._amp():
            u2 = self._smooth(tt.actor(tt.actor_input(x2[:, sel], th_next,
                                                      bt["valid2"])).float(), team.method)
        tr2, sd2 = squash(u2, team.method, md[sel], th_next)  # no grad here
        vd2 = bt["vd2"]
        act2 = critic_action(bt["th2"], bt["s2"], md, vd2).clone()
        act2[:, sel] = critic_action(tr2, sd2, md[sel], None if vd2 is None else vd2[:, sel])
        q2 = self._q(tt, self._critic_in(tt, x2, bt["ws2"], act2))
        return bt["reward"][:, sel] + bt["disc"][:, None] * q2

    def update(self) -> Dict[str, float]:
        cfg = self.cfg
        bt = self.sample(cfg.batch_size)
        do_actor = self.n_updates % cfg.policy_delay == 0
        out: Dict[str, float] = {}
        for ti, team in enumerate(self.policy.teams):
            rnn = self._rnn(ti, bt["row"], bt["env"]) if team.lstm is not None else None
            need_x = do_actor or not self.state_critic
            x = None
            if need_x:
                with self._amp():
                    x = team.features(*bt["x_in"], rnn)[0].float()  # [N, A, D], grad
            y = self.td_target(ti, bt)
            q = self._q(team, self._critic_in(team, x, bt["ws"], bt["act"]))
            lc = ((q - y) ** 2).mean()
            self.critic_opts[ti].zero_grad()
            lc.backward()
            nn.utils.clip_grad_norm_(self._opt_params(self.critic_opts[ti]), cfg.grad_clip)
            self.critic_opts[ti].step()
            out[f"critic_loss{ti}"], out[f"q{ti}"] = lc.item(), q.mean().item()
            if do_actor:
                out[f"actor_loss{ti}"] = self._actor_step(ti, team, x, bt)
        if do_actor:
            soft_update(self.target, self.policy, cfg.tau)
        out.update(self.fg.update(self.buffer))
        self.n_updates += 1
        return out

    @staticmethod
    def _opt_params(opt: torch.optim.Optimizer) -> List[nn.Parameter]:
        return [p for g in opt.param_groups for p in g["params"]]

    def _actor_step(self, ti: int, team: TeamModel, x, bt: dict) -> float:
        """Deterministic policy gradient through the (just updated) critic. With the state
        critic the features keep their graph, so this loss trains the encoder too.
        """
        sel, md = team.agents, self.policy.max_dist
        xa = x if self.state_critic else x.detach()
        th_own, vd = bt["th"][:, sel], bt["vd"]
        with self._amp():
            pre = team.actor(team.actor_input(xa[:, sel], th_own, bt["valid"])).float()
        tr, sd = squash(pre, team.method, md[sel], th_own,
                        straight_through=self.cfg.straight_through,
                        inward_only=self.cfg.st_inward_only)
        act_pi = bt["act"].clone()
        act_pi[:, sel] = critic_action(tr, sd, md[sel], None if vd is None else vd[:, sel])
        qa = self._q(team, self._critic_in(team, xa, bt["ws"], act_pi))
        out_of_range = torch.relu(pre.abs() - 1.0)
        la = -qa.mean() + self.cfg.action_penalty * (out_of_range ** 2).mean()
        opt = self.actor_opts[ti]
        opt.zero_grad()
        la.backward()
        nn.utils.clip_grad_norm_(self._opt_params(opt), self.cfg.grad_clip)
        opt.step()
        team.critic.zero_grad(set_to_none=True)
        return la.item()


def make_learner(cfg: TrainConfig, spec: EnvSpec, policy: Policy,
                 generator: Optional[torch.Generator] = None):
    if cfg.algo == "marl_trans":
        return PPOLearner(cfg, spec, policy, generator)
    return OffPolicyLearner(cfg, spec, policy, generator)
