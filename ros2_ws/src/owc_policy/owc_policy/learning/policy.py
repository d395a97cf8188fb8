"""The ``Policy`` that acts (training, evaluation and the ROS node): every team's models
(team.TeamModel) and ``act``, *the* acting code. The trainer, the evaluator and the policy
node all call it, so the 36-angle search is the same everywhere.

Per agent and step (Sec. III-A / III-D): vc searches the new view direction over N_D
candidates relative to the current view (vc.search; a random candidate while exploring),
base takes it from the actor; the actor gives the distance along it (actions.squash). The
env receives the absolute theta = view_dir + theta_rel.
"""
from __future__ import annotations

import copy
import math
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from torch import nn

from .actions import clip_s_output, gaussian_logp, history_valid, squash, wrap
from .config import TrainConfig
from .features import EnvSpec, g_history, obs_vectors, scan_bearings, with_memory
from .team import TeamModel
from .vc import candidate_angles, search


def with_lstm_state(hist: torch.Tensor, hist_g: torch.Tensor,
                    h: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """f / g inputs [.., D_f], [.., D_g] with the LSTM state h [.., H] in front
    (TrainConfig.fg_lstm_state; in front so FNetTheta still finds the bearings last).
    Detached: f / g's losses do not train the actor's LSTM.
    """
    h = h.detach().to(hist.dtype)
    return torch.cat([h, hist], -1), torch.cat([h, hist_g], -1)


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
