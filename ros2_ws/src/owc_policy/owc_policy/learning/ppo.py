"""MARL-TRANS: PPO (clip 0.2, GAE) with attention over received messages.

One rollout = one episode of every env (num_envs x max_steps transitions per agent). The actor
(conv encoder, attention over the messages, MLP; a Gaussian on the pre-squash outputs: vc s
only, base theta and s) is shared by a team's agents. Its value function
(TrainConfig.ppo_value):

- ``shared`` (the default): a value head on the actor's input (sharing the encoder and the
  attention), the values recorded while acting, one clip over both losses.
- ``state`` (MAPPO, Yu et al. 2022): V(true world state, t / max_steps) -> one value per
  team agent, a network of its own with its own gradient clip. The values of a rollout are
  computed here from the states the replay stores, since acting has no state.

With TrainConfig.ppo_value_norm either one regresses GAE returns normalised by a running
mean / std (ReturnNorm, MAPPO's ValueNorm). config.py has what each measured.
"""
from __future__ import annotations

import math
from typing import Dict, Optional

import torch
from torch import nn

from .actions import gaussian_logp, history_valid
from .config import TrainConfig
from .features import EnvSpec, obs_vectors
from .fg_train import FGTrainer, params_of
from .learner_state import add_row, load_opts, opts_state, scale_lr
from .policy import Policy
from .replay import ReplayBuffer
from .team import TeamModel


class ReturnNorm:
    """Running mean / std of value targets (debiased exponential averages, as MAPPO's
    ValueNorm): the value net regresses unit-scale targets whatever the reward's scale, so
    its gradient does not grow with the returns (about -18 on simple_spread).
    """

    def __init__(self, beta: float = 0.99, min_var: float = 1e-4) -> None:
        self.beta, self.min_var = beta, min_var
        self.mean = self.mean_sq = self.debias = 0.0

    def update(self, x: torch.Tensor) -> None:
        b = self.beta
        self.mean = b * self.mean + (1 - b) * float(x.mean())
        self.mean_sq = b * self.mean_sq + (1 - b) * float((x.double() ** 2).mean())
        self.debias = b * self.debias + (1 - b)

    def stats(self):
        if self.debias == 0:
            return 0.0, 1.0
        mean = self.mean / self.debias
        var = max(self.mean_sq / self.debias - mean ** 2, self.min_var)
        return mean, math.sqrt(var)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, std = self.stats()
        return (x - mean) / std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, std = self.stats()
        return x * std + mean

    def state_dict(self) -> dict:
        return {"mean": self.mean, "mean_sq": self.mean_sq, "debias": self.debias}

    def load_state_dict(self, d: dict) -> None:
        self.mean, self.mean_sq, self.debias = d["mean"], d["mean_sq"], d["debias"]


def state_value(team: TeamModel, state: torch.Tensor, steps: torch.Tensor,
                max_steps: int) -> torch.Tensor:
    """The ``state`` value net: state [.., S], steps [..] since reset -> [.., n_team]
    (normalised units, ReturnNorm).
    """
    t = (steps.to(state.dtype) / max_steps)[..., None]
    return team.critic(torch.cat([state, t], -1))


class PPOLearner:
    """MARL-TRANS: PPO with attention over received messages (per team, shared weights)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, policy: Policy,
                 generator: Optional[torch.Generator] = None) -> None:
        self.cfg, self.spec, self.policy = cfg, spec, policy
        self.gen = generator
        self.buffer = ReplayBuffer(max(cfg.buffer_size // 4, cfg.num_envs * cfg.max_steps * 2),
                                   cfg.num_envs, generator, policy.device)
        self.opts = {ti: torch.optim.Adam(params_of(t.encoder, t.attn, t.actor, t.critic,
                                                    t.log_std), lr=cfg.ppo_lr)
                     for ti, t in enumerate(policy.teams)}
        self.state_value = cfg.ppo_value == "state"
        self.value_norm = {ti: ReturnNorm() for ti in range(len(policy.teams))}
        self.fg = FGTrainer(cfg, spec, policy)
        self.rollout_len = 0
        self.n_updates = 0

    def state_dict(self) -> dict:
        return {"opts": opts_state(self.opts), "fg_opts": opts_state(self.fg.opts),
                "n_updates": self.n_updates,
                "value_norm": {ti: n.state_dict() for ti, n in self.value_norm.items()}}

    def load_state_dict(self, d: dict) -> None:
        load_opts(self.opts, d["opts"])
        load_opts(self.fg.opts, d["fg_opts"])
        self.n_updates = d["n_updates"]
        for ti, saved in d.get("value_norm", {}).items():  # absent before ppo_value
            self.value_norm[int(ti)].load_state_dict(saved)

    def set_lr_scale(self, scale: float) -> None:
        scale_lr(self.opts, self.cfg.ppo_lr * scale)
        scale_lr(self.fg.opts, self.cfg.lr_fg * scale)

    def record(self, obs, act_info, reward, prev_reward, done, state=None,
               final: bool = False) -> None:
        """A transition, or (final) the observation after the episode's time limit, whose
        value V(s_T) bootstraps the last step (a truncation, not a terminal state).
        """
        if self.state_value and state is None:
            raise ValueError("ppo_value 'state' needs the true state of every row "
                             "(record(..., state=env.state()))")
        add_row(self.buffer, obs, act_info, reward, prev_reward, done, state, final,
                u=act_info["u"], logp=act_info["logp"], value=act_info["value"])
        if final:
            self._last_done = True
        else:
            self.rollout_len += 1
            self._last_done = False

    def on_step(self, iteration: int, env_steps: int) -> Optional[Dict[str, float]]:
        if not (self.rollout_len > 0 and self._last_done):
            return None
        out = self.update()
        for _ in range(max(1, self.rollout_len // 4)):
            out.update(self.fg.update(self.buffer))
        self.rollout_len = 0
        return out

    def _values(self, ti: int, team: TeamModel, rows: torch.Tensor,
                final_row: torch.Tensor):
        """V of the rollout's rows [T, B, n] and of its final row [B, n], in return units."""
        d, sel, dev = self.buffer.data, team.agents, self.policy.device
        both = torch.cat([rows, final_row.reshape(1)])
        if self.state_value:
            with torch.no_grad():
                v = state_value(team, d["state"][both].to(dev), d["steps"][both].to(dev),
                                self.cfg.max_steps)
        else:                             # recorded while acting, with these weights
            v = d["value"][both][:, :, sel].to(dev)
        if self.cfg.ppo_value_norm:
            v = self.value_norm[ti].denormalize(v)
        return v[:-1], v[-1]

    def update(self) -> Dict[str, float]:
        cfg, buf = self.cfg, self.buffer
        n_t, b = self.rollout_len, cfg.num_envs
        rows = buf.last_rows(n_t + 1)          # the rollout's transitions, then its final row
        final_row, rows = rows[-1], rows[:-1]
        d = buf.data
        out: Dict[str, float] = {}
        for ti, team in enumerate(self.policy.teams):
            sel = team.agents
            n = len(sel)
            dev = self.policy.device  # the rollout lives in the CPU replay; PPO runs on dev
            rew = d["reward"][rows][:, :, sel].to(dev)                  # [T, B, n]
            val, v_final = self._values(ti, team, rows, final_row)      # [T, B, n], [B, n]
            adv = torch.zeros_like(rew)
            last = torch.zeros(b, n, device=dev)
            # GAE over one episode; its end is a time limit, so the last step bootstraps
            # from V(s_T) (no state of these tasks is terminal).
            for t in reversed(range(n_t)):
                nv = val[t + 1] if t + 1 < n_t else v_final
                delta = rew[t] + cfg.gamma * nv - val[t]
                last = delta + cfg.gamma * cfg.ppo_lambda * last
                adv[t] = last
            ret = adv + val
            if cfg.ppo_value_norm:
                self.value_norm[ti].update(ret)
                ret = self.value_norm[ti].normalize(ret)
            out.update(self._epochs(ti, team, rows, adv, ret))
        self.n_updates += 1
        return out

    def _batch(self, team: TeamModel, rows: torch.Tensor, adv: torch.Tensor,
               ret: torch.Tensor) -> Dict[str, torch.Tensor]:
        """The rollout (adv, ret [T, B, n]) flattened to [T*B, ..] for minibatches."""
        d, dev, sel = self.buffer.data, self.policy.device, team.agents
        n_t, b, n = adv.shape
        flat = n_t * b
        adv_f = adv.reshape(flat, n)
        out = {"row": rows[:, None].expand(n_t, b).reshape(-1),
               "env": torch.arange(b)[None].expand(n_t, b).reshape(-1),
               "adv": (adv_f - adv_f.mean()) / (adv_f.std() + 1e-8), "ret": ret.reshape(flat, n),
               "logp": d["logp"][rows][:, :, sel].reshape(flat, n).to(dev),
               "u": d["u"][rows][:, :, sel].reshape(flat, n, 2)[..., :team.n_act].to(dev),
               "theta_rel": d["theta_rel"][rows][:, :, sel].reshape(flat, n).to(dev),
               "steps": d["steps"][rows].reshape(flat).to(dev)}
        if self.state_value:
            out["state"] = d["state"][rows].reshape(flat, -1).to(dev)
        return out

    def losses(self, team: TeamModel, batch: Dict[str, torch.Tensor], mb: torch.Tensor):
        """(clipped policy loss, value loss, entropy) of the minibatch ``mb`` of ``batch``."""
        cfg = self.cfg
        sel = team.agents
        o = self.buffer.obs(batch["row"][mb], batch["env"][mb])
        si, st, cm = obs_vectors(o, None, self.spec.n_agents)
        x, _ = team.features(si[:, sel], st[:, sel], cm[:, sel])
        steps = batch["steps"][mb]
        inp = team.actor_input(x, batch["theta_rel"][mb] if team.method == "vc" else None,
                               history_valid(steps, self.spec.history))
        logp = gaussian_logp(batch["u"][mb], team.actor(inp), team.log_std)
        ratio = torch.exp(logp - batch["logp"][mb])
        a_mb = batch["adv"][mb]
        lp = -torch.min(ratio * a_mb, ratio.clamp(1 - cfg.ppo_clip, 1 + cfg.ppo_clip)
                        * a_mb).mean()
        if self.state_value:
            v = state_value(team, batch["state"][mb], steps, cfg.max_steps)
        else:
            v = team.critic(inp).squeeze(-1)
        lv = ((v - batch["ret"][mb]) ** 2).mean()
        ent = (team.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()
        return lp, lv, ent

    def _epochs(self, ti: int, team: TeamModel, rows: torch.Tensor, adv: torch.Tensor,
                ret: torch.Tensor) -> Dict[str, float]:
        """ppo_epochs passes of minibatches over the rollout (adv, ret [T, B, n])."""
        cfg = self.cfg
        batch = self._batch(team, rows, adv, ret)
        flat = batch["row"].shape[0]
        actor_params = params_of(team.encoder, team.attn, team.actor, team.log_std)
        value_params = params_of(team.critic)
        opt = self.opts[ti]
        for _ in range(cfg.ppo_epochs):
            perm = torch.randperm(flat, generator=self.gen)
            for start in range(0, flat, cfg.ppo_minibatch):
                lp, lv, ent = self.losses(team, batch, perm[start:start + cfg.ppo_minibatch])
                loss = lp + 0.5 * lv - cfg.ppo_entropy * ent
                opt.zero_grad()
                loss.backward()
                if self.state_value:  # the value's gradient cannot scale the policy's down
                    nn.utils.clip_grad_norm_(actor_params, 0.5)
                    nn.utils.clip_grad_norm_(value_params, 0.5)
                else:  # every parameter of the team's optimiser, in its order
                    nn.utils.clip_grad_norm_(opt.param_groups[0]["params"], 0.5)
                opt.step()
        return {f"policy_loss{ti}": lp.item(), f"value_loss{ti}": lv.item()}
