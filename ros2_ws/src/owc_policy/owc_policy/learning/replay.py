"""Replay buffer of batched env steps, stored row by row (one row = B envs at one step).

The next observation of row i is row i+1 of the same env, so observations are stored once
(not as obs / next-obs pairs). Episodes end only by their time limit (a truncation, which
bootstraps: Gymnasium's truncated, not terminated), so after the last step of an episode the
trainer adds a *final* row holding the true next observation (``add(..., final=True)``); a final
row is a next state only, never sampled as a transition. Scans are stored as uint8 (the palette
is multiples of 51/255, exact); topology and heard as bool.

Per row: the Observation fields, the taken action relative to the view direction
(theta_rel rad, s m), the candidate index (vc, else -1), reward [B, A], the previous step's
reward (NaN at the first step of an episode: no r^t for eq. 5), done [B], and for R-MADDPG
the LSTM input state per team (float16).
"""
from __future__ import annotations

from typing import Dict, Optional

import torch

from .features import scan_float

OBS_FIELDS = ("scans", "pos", "view_dir", "self_topology", "topology", "heard", "comm_pos",
              "comm_dir")
_DTYPES = {"scans": torch.uint8, "self_topology": torch.bool, "topology": torch.bool,
           "heard": torch.bool}


class ReplayBuffer:
    def __init__(self, capacity_transitions: int, num_envs: int,
                 generator: Optional[torch.Generator] = None,
                 device: Optional[torch.device] = None) -> None:
        # rows live in CPU memory (uint8 / bool / float16 compact); ``get`` hands sampled
        # batches to the learner's device
        self.device = torch.device("cpu") if device is None else torch.device(device)
        self.rows = max(4, capacity_transitions // num_envs)
        self.num_envs = num_envs
        self.data: Dict[str, torch.Tensor] = {}
        self.ptr = 0
        self.size = 0
        self.gen = generator
        self.final = torch.zeros(self.rows, dtype=torch.bool)  # [rows] next-state-only rows

    def _alloc(self, name: str, value: torch.Tensor, dtype=None) -> None:
        dtype = dtype or _DTYPES.get(name, value.dtype if value.dtype != torch.float64
                                     else torch.float32)
        self.data[name] = torch.zeros(self.rows, *value.shape, dtype=dtype)

    def add(self, obs, theta_rel, s, bins, reward, prev_reward, done,
            rnn: Optional[Dict[int, tuple]] = None, final: bool = False, **extra) -> None:
        row = {f: getattr(obs, f) for f in OBS_FIELDS}
        if row["scans"].dtype != torch.uint8:  # float scans in [0, 1]; uint8 as they are
            row["scans"] = torch.round(row["scans"] * 255.0)
        row.update(theta_rel=theta_rel, s=s, bins=bins, reward=reward,
                   prev_reward=prev_reward, done=done, **extra)
        for ti, (h, c) in (rnn or {}).items():
            row[f"h{ti}"], row[f"c{ti}"] = h, c
        for k, v in row.items():
            if k not in self.data:
                dtype = torch.float16 if k[0] in "hc" and k[1:].isdigit() else None
                self._alloc(k, v, dtype)
            self.data[k][self.ptr] = v.detach().to(self.data[k].dtype)
        self.final[self.ptr] = final
        self.ptr = (self.ptr + 1) % self.rows
        self.size = min(self.size + 1, self.rows)

    def can_sample(self) -> bool:
        return self.size >= 2

    def sample_index(self, n: int):
        """(row [n], env [n], next_row [n]) of transitions whose next row exists."""
        # valid rows: all written rows except the newest one and the final (next-only) rows
        oldest = (self.ptr - self.size) % self.rows
        rows = (oldest + torch.arange(self.size - 1)) % self.rows
        rows = rows[~self.final[rows]]
        if rows.numel() == 0:
            raise RuntimeError("replay buffer holds no complete transition yet")
        row = rows[torch.randint(0, rows.numel(), (n,), generator=self.gen)]
        env = torch.randint(0, self.num_envs, (n,), generator=self.gen)
        return row, env, (row + 1) % self.rows

    def n_step(self, row: torch.Tensor, env: torch.Tensor, n: int, gamma: float):
        """n-step return of sampled transitions: (G [N, A], k [N] steps used, row k steps on).

        G = sum_{j<k} gamma^j r_{row+j}; k = n, or fewer where the episode ends first (the
        next row is its final row) or the replay has no complete transition further on. The
        caller bootstraps with gamma^k Q(row + k).
        """
        reward = self.data["reward"]
        oldest = (self.ptr - self.size) % self.rows
        g = reward[row, env].float().clone()
        k = torch.ones_like(row)
        alive = torch.ones_like(row, dtype=torch.bool)
        disc = gamma
        for j in range(1, n):
            nxt = (row + j) % self.rows
            complete = (nxt - oldest) % self.rows < self.size - 1  # its next row is written
            alive = alive & complete & ~self.final[nxt]
            g = g + (alive.float() * disc)[:, None] * reward[nxt, env].float()
            k = k + alive.long()
            disc *= gamma
        return g, k, (row + k) % self.rows

    def back(self, row: torch.Tensor, env: torch.Tensor, k: int):
        """(the rows k steps earlier [n], valid [n] bool): valid where that row is in the same
        episode (the stored step count since the reset is >= k) and not yet overwritten.
        """
        steps = self.data["steps"][row, env]
        oldest = (self.ptr - self.size) % self.rows
        inside = (row - oldest) % self.rows >= k
        return (row - k) % self.rows, (steps >= k) & inside

    def get(self, name: str, row: torch.Tensor, env: torch.Tensor) -> torch.Tensor:
        v = self.data[name][row, env].to(self.device, non_blocking=True)
        if name == "scans":
            return scan_float(v)
        if v.dtype in (torch.bool, torch.float16):
            return v.float()
        return v

    def last_rows(self, n: int) -> torch.Tensor:
        """Indices of the n newest rows, oldest first."""
        return (self.ptr - n + torch.arange(n)) % self.rows

    def obs(self, row, env):
        """The Observation-like namespace of the sampled rows (batch = n)."""
        return _Obs(**{f: self.get(f, row, env) for f in OBS_FIELDS})


class _Obs:
    def __init__(self, **kw) -> None:
        self.__dict__.update(kw)
