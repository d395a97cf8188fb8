"""f and g of every vc team, trained from the replay (eq. 3 and eq. 5; both off-policy and
PPO learners use it), and what g's label compares: the team reward's change (the paper), a
difference reward, or a probe step's gain in the best one-to-one assignment of agents to
landmarks (TrainConfig.g_label). Pure torch: arrays in, tensors out; no ROS.
"""
from __future__ import annotations

import functools
import itertools
import math
from typing import Dict, List, Optional, Tuple

import torch
from torch import nn

from owc_sim.core.env import state_positions, state_view_dirs
from owc_sim.core.scenarios import SimpleSpread

from .config import PROBE_TARGET_LABELS, TrainConfig
from .features import EnvSpec, obs_vectors, with_memory
from .policy import Policy, with_lstm_state
from .replay import ReplayBuffer
from .vc import f_loss, g_candidate_loss, g_loss


def params_of(*mods) -> List[nn.Parameter]:
    out: List[nn.Parameter] = []
    for m in mods:
        if m is not None:
            out += list(m.parameters()) if isinstance(m, nn.Module) else [m]
    return out


@functools.lru_cache(maxsize=None)
def _permutations(a: int, device: torch.device) -> torch.Tensor:
    """[A!, A] long: every assignment of A agents to A landmarks (built once per A, device)."""
    return torch.tensor(list(itertools.permutations(range(a))), device=device)


def assignment_costs(agent_pos: torch.Tensor, landmark_pos: torch.Tensor,
                     counted: Optional[torch.Tensor] = None):
    """(costs [..., A!] m, perms [A!, A]): the sum of agent-landmark distances of every
    one-to-one assignment of agents to landmarks (A == L; agent i -> landmark perms[p, i]).
    [..., A, 2], [..., L, 2] m. counted [..., A] bool: only these agents' distances count,
    so the minimum is the best assignment of that subset (any one extends to a full
    permutation). Brute force: A! x A terms, fine up to A ~ 7.
    """
    a = agent_pos.shape[-2]
    if landmark_pos.shape[-2] != a:
        raise ValueError(f"matching_cost needs as many landmarks as agents, got "
                         f"{landmark_pos.shape[-2]} and {a}")
    d = torch.cdist(agent_pos, landmark_pos.expand(*agent_pos.shape[:-2], a, 2))
    perms = _permutations(a, d.device)                                  # [P, A]
    dp = d[..., torch.arange(a, device=d.device), perms]                # [..., P, A] m
    if counted is not None:
        dp = dp * counted[..., None, :].to(dp.dtype)
    return dp.sum(-1), perms


def matching_cost(agent_pos: torch.Tensor, landmark_pos: torch.Tensor,
                  counted: Optional[torch.Tensor] = None) -> torch.Tensor:
    """The cost of the best one-to-one assignment of agents (those ``counted``, default all)
    to landmarks: [...] m.
    """
    return assignment_costs(agent_pos, landmark_pos, counted)[0].min(-1).values


def probe_gains(old: torch.Tensor, new: torch.Tensor, landmarks: torch.Tensor,
                dirs: torch.Tensor, probe: float,
                counted: Optional[torch.Tensor] = None) -> torch.Tensor:
    """[N, A, C] m: how much a probe step of ``probe`` m by agent i alone, from its old
    position along each of its C unit directions, lowers the cost of the best one-to-one
    assignment, with the teammates at their new positions (a teammate's move is not agent
    i's merit). old / new [N, A, 2] m, landmarks [N, A, 2] m, dirs [N, A, C, 2] (cos, sin),
    counted [N, A(i), A(j)] bool: only these agents count (known_matching), or None.
    """
    a = old.shape[1]
    eye = torch.eye(a, dtype=torch.bool, device=old.device)[None, :, None, :, None]
    stay = torch.where(eye[:, :, 0], old[:, None], new[:, None])       # [N, A(i), A, 2]
    moved = torch.where(eye, (old[:, :, None] + probe * dirs)[:, :, :, None],
                        stay[:, :, None])                              # [N, A(i), C, A, 2]
    cost_moved = matching_cost(moved, landmarks[:, None, None],
                               None if counted is None else counted[:, :, None])
    return matching_cost(stay, landmarks[:, None], counted)[..., None] - cost_moved


def best_assignment(agent_pos: torch.Tensor, landmark_pos: torch.Tensor) -> torch.Tensor:
    """[..., A] long: each agent's landmark in the best one-to-one assignment."""
    costs, perms = assignment_costs(agent_pos, landmark_pos)
    return perms[costs.argmin(-1)]


def known_teammates(topology: torch.Tensor, heard: torch.Tensor,
                    next_self_topology: torch.Tensor) -> torch.Tensor:
    """[N, A(i), A(j)] bool: the agents robot i has information about at a decision step:
    itself, those in its own views of the last T steps or in the view it turns to (g's
    S-hat input), and those it heard from in the last T steps (g_label "known_matching").
    topology [N, A, T, A, M], heard [N, A, T, A] bool, next_self_topology [N, A, M].
    """
    a = heard.shape[-1]
    own_rows = torch.stack([topology[:, i, :, i, :a] for i in range(a)], 1)  # [N, A, T, A]
    return own_rows.any(2) | heard.any(2) | next_self_topology[..., :a].bool() | \
        torch.eye(a, dtype=torch.bool, device=heard.device)


class FGTrainer:
    """f / g of every vc team, trained from the replay (both learners use it)."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec, policy: Policy) -> None:
        self.cfg, self.spec, self.policy = cfg, spec, policy
        self.opts = {ti: torch.optim.Adam(params_of(t.f, t.g), lr=cfg.lr_fg, foreach=True)
                     for ti, t in enumerate(policy.teams) if t.method == "vc"}

    def update(self, buf: ReplayBuffer) -> Dict[str, float]:
        out: Dict[str, float] = {}
        if not self.opts:
            return out
        row, env, nrow = buf.sample_index(self.cfg.fg_batch_size)
        o, o2 = buf.obs(row, env), buf.obs(nrow, env)
        a = self.spec.n_agents
        _, state, comm = obs_vectors(o, None, a)
        bins = buf.get("bins", row, env)
        r, pr = buf.get("reward", row, env), buf.get("prev_reward", row, env)
        gain, known = self.reward_gain(buf, row, env, nrow, r, pr, o, o2)  # [N, A]: every team
        # the older rows are read and decoded once per update, for every vc team
        past = self.memory_rows(buf, row, env) if self.cfg.vc_memory > 1 else None
        cand = cand_gain = None
        if self.cfg.g_f_candidates:  # [N, A, C] candidate indices, drawn as the rows are
            cand = torch.randint(self.cfg.n_directions, (*gain.shape, self.cfg.g_f_candidates),
                                 generator=buf.gen).to(gain.device)
            cand_gain = self.candidate_gains(buf, row, env, nrow, o, o2, cand)
        for ti, opt in self.opts.items():
            team = self.policy.teams[ti]
            sel = team.agents
            hist, hist_g = self.policy.vc_inputs(state[:, sel], comm[:, sel], sel,
                                                 o.scans[:, sel])
            if past is not None:
                hist, hist_g = self.memory_inputs(past, sel, hist, hist_g)
            if self.cfg.fg_lstm_state:  # the h Policy.act read for this row (replay's rnn_in)
                h = buf.get(f"h{ti}", row, env)[:, sel]  # float16 rows come back as float32
                hist, hist_g = with_lstm_state(hist, hist_g, h)
            hist_g = hist_g.reshape(-1, hist_g.shape[-1])
            hist = hist.reshape(hist_g.shape[0], -1)
            s_next = o2.self_topology[:, sel].reshape(-1, self.spec.n_entities)
            b = bins[:, sel].reshape(-1)
            # every sampled row has its true next row (final rows, replay.py)
            lf = f_loss(team.f, hist, b.clamp_min(0), s_next, b >= 0)
            threshold = self.label_threshold(ti)
            y = (gain[:, sel] > threshold).reshape(-1)
            gmask = known[:, sel].reshape(-1)
            theta = self.policy.angles[b.clamp_min(0)] if self.cfg.g_theta_input else None
            lg = g_loss(team.g, hist_g, s_next, y, gmask & (b >= 0), theta)
            if cand is not None:
                kk = cand[:, sel].reshape(hist.shape[0], -1)             # [B, C]
                yc = (cand_gain[:, sel] > threshold).reshape(kk.shape)
                lg = lg + g_candidate_loss(team.g, team.f, hist, hist_g, kk,
                                           self.policy.angles[kk], yc, gmask & (b >= 0))
            opt.zero_grad()
            (lf + lg).backward()
            opt.step()
            out[f"f_loss{ti}"], out[f"g_loss{ti}"] = lf.item(), lg.item()
        return out

    def memory_rows(self, buf: ReplayBuffer, row, env) -> List[Tuple]:
        """The TrainConfig.vc_memory - 1 older rows T, 2T, .. steps before the sampled ones,
        decoded: [(state, comm, scans, valid [N] bool)], every agent (Policy.remember's
        slots; ``valid`` is False where that row is before the episode or overwritten).
        """
        t, out = self.spec.history, []
        for j in range(1, self.cfg.vc_memory):
            prow, ok = buf.back(row, env, j * t)
            po = buf.obs(prow, env)
            _, pst, pcm = obs_vectors(po, None, self.spec.n_agents)
            out.append((pst, pcm, po.scans, ok))
        return out

    def memory_inputs(self, past: List[Tuple], sel, hist, hist_g):
        """hist, hist_g [N, A', D] of the sampled rows of team ``sel`` -> with the older slots
        of ``past`` (memory_rows) appended by features.with_memory.
        """
        old_f, old_g, valid = [], [], []
        for pst, pcm, pscans, ok in past:
            pf, pg = self.policy.vc_inputs(pst[:, sel], pcm[:, sel], sel, pscans[:, sel])
            old_f.append(pf)
            old_g.append(pg)
            valid.append(ok.to(hist.device))
        v = torch.stack(valid, -1)
        return with_memory(hist, old_f, v), with_memory(hist_g, old_g, v)

    def label_threshold(self, team: int = 0) -> float:
        """What g's label of team ``team`` (0 good, 1 adversary) compares the gain with:
        eq. 5's delta_r, or with a probe label (matching on simple_spread, pursuit for the
        predators, guard for keep_away's good team) and ``g_cone_deg`` the probe's cost drop
        at the cone's edge.
        """
        cfg = self.cfg
        probe = (cfg.g_label in ("matching", "known_matching") and
                 cfg.task == "simple_spread") or \
            (cfg.g_label in PROBE_TARGET_LABELS and team == 0)
        if probe and cfg.g_cone_deg is not None:
            return cfg.g_probe * math.cos(math.radians(cfg.g_cone_deg))
        return cfg.delta_r

    def reward_gain(self, buf: ReplayBuffer, row, env, nrow, r, pr, o, o2):
        """(gain [N, A], known [N, A] bool): what eq. 5 compares with delta_r.

        g_label "team": r^{t+1} - r^t of the shared reward (unknown at an episode's first
        step). "difference" (simple_spread): R(P^{t+1}) - R(P^{t+1} with agent i still at
        its P^t), R = eq. 1 on the true positions of the replay's state rows: the change
        of the team reward that agent i's own move made (a difference reward, Wolpert and
        Tumer 2002), so teammates' progress does not count as the agent's view's merit.
        ``o`` / ``o2`` are the sampled rows' and their next rows' observations (buf.obs),
        already read by update, so known_matching does not read the replay again.
        """
        if self.cfg.g_label in PROBE_TARGET_LABELS:
            return self.target_gain(buf, row, env, nrow, r - pr)
        if self.cfg.g_label == "team" or self.cfg.task != "simple_spread":
            gain = r - pr
            return gain, torch.isfinite(gain)
        a, e = self.spec.n_agents, self.spec.n_entities
        pos = state_positions(buf.get("state", row, env), e)
        nstate = buf.get("state", nrow, env)
        pos2 = state_positions(nstate, e)
        lm, new, old = pos2[:, a:], pos2[:, :a], pos[:, :a]
        if self.cfg.g_label in ("matching", "known_matching"):
            # the direction taken is the agent's view direction after the step (state rows
            # end with cos / sin of every agent's view direction)
            vd = state_view_dirs(nstate, e)                            # [N, A, 2] cos, sin
            gain = probe_gains(old, new, lm, vd[:, :, None], self.cfg.g_probe,
                               self.counted(o, o2))[..., 0]
            return gain, torch.ones_like(gain, dtype=torch.bool)
        cf = new[:, None].repeat(1, a, 1, 1)                            # [N, A(i), A, 2]
        idx = torch.arange(a, device=cf.device)
        cf[:, idx, idx] = old
        r_new = SimpleSpread.team_reward(new, lm)                       # [N]
        r_cf = SimpleSpread.team_reward(cf, lm[:, None])                # [N, A]
        gain = r_new[:, None] - r_cf
        return gain, torch.ones_like(gain, dtype=torch.bool)

    def counted(self, o, o2) -> Optional[torch.Tensor]:
        """The agents whose distances g's matching label counts: [N, A(i), A(j)] bool for
        known_matching (known_teammates), None (all) for matching.
        """
        if self.cfg.g_label != "known_matching":
            return None
        return known_teammates(o.topology, o.heard, o2.self_topology)

    def candidate_gains(self, buf: ReplayBuffer, row, env, nrow, o, o2,
                        cand: torch.Tensor) -> torch.Tensor:
        """[N, A, C] m: the matching probe gain (reward_gain's) of candidates ``cand``
        [N, A, C] long: a probe step along the row's view direction + theta_k (the direction
        candidate k turns to) instead of along the direction taken.
        """
        a, e = self.spec.n_agents, self.spec.n_entities
        state = buf.get("state", row, env)
        old = state_positions(state, e)[:, :a]                          # [N, A, 2] m
        pos2 = state_positions(buf.get("state", nrow, env), e)
        vd = state_view_dirs(state, e)                                  # [N, A, 2] cos, sin
        phi = torch.atan2(vd[..., 1], vd[..., 0])[..., None] + self.policy.angles[cand]
        dirs = torch.stack([torch.cos(phi), torch.sin(phi)], -1)        # [N, A, C, 2]
        return probe_gains(old, pos2[:, :a], pos2[:, a:], dirs, self.cfg.g_probe,
                           self.counted(o, o2))

    def target_gain(self, buf: ReplayBuffer, row, env, nrow, team_gain):
        """g_label "pursuit" (predator_prey) or "guard" (keep_away): (gain [N, A] m, known
        [N, A] bool). A good agent's gain is how much a g_probe step from its old position
        along the direction taken (its view direction after the step) shortens its distance
        to a target point at the step's end: the prey (pursuit), or the midpoint between the
        adversary and the target landmark (guard: the place on the adversary's straight way
        in where a defender blocks it). The adversary's column is the team gain
        r^{t+1} - r^t.
        """
        a, e = self.spec.n_agents, self.spec.n_entities
        adv = self.spec.is_adversary.index(True)
        old = state_positions(buf.get("state", row, env), e)[:, :a]     # [N, A, 2] m
        nstate = buf.get("state", nrow, env)
        pos2 = state_positions(nstate, e)                               # [N, E, 2] m
        target = pos2[:, adv:adv + 1]                                   # [N, 1, 2] m
        if self.cfg.g_label == "guard":
            target = 0.5 * (target + pos2[:, a:a + 1])  # keep_away: entity a is the target
        vd = state_view_dirs(nstate, e)                                # [N, A, 2] cos, sin
        gain = (old - target).norm(dim=-1) - \
            (old + self.cfg.g_probe * vd - target).norm(dim=-1)
        known = torch.ones_like(gain, dtype=torch.bool)
        gain[:, adv], known[:, adv] = team_gain[:, adv], torch.isfinite(team_gain[:, adv])
        return gain, known
