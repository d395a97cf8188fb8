"""Observation: what each agent has (camera history, own pose, what it heard), T steps.

History rule: slots are oldest first, newest last; at reset every slot holds the reset-time
observation (so a fresh episode looks like T identical frames, never zeros).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterable, Optional, Sequence, Tuple

import torch

from .camera import topology_from_scan

# What a received message carries is what the OWC beacon can carry (owc_hw.link.beacon):
# positions in whole mm, view directions in units of pi/32768 rad. The core quantises received
# values the same way so that a policy sees the same numbers in training and on the graph.
MESSAGE_MM_PER_M = 1000.0  # position LSBs per m (whole mm)
MESSAGE_ANGLE_UNIT = math.pi / 32768.0  # rad per LSB


def quantize_message(pos: torch.Tensor, view_dir: torch.Tensor
                     ) -> Tuple[torch.Tensor, torch.Tensor]:
    """pos [..., 2] m, view_dir [...] rad -> the values a decoded beacon holds (float32).

    Computed in float64 with round-half-even, exactly as the beacon codec does in Python.
    """
    q_pos = torch.round(pos.double() * MESSAGE_MM_PER_M) / MESSAGE_MM_PER_M
    wrapped = torch.remainder(view_dir.double() + math.pi, 2.0 * math.pi) - math.pi
    units = torch.round(wrapped / MESSAGE_ANGLE_UNIT)
    units = torch.remainder(units + 32768.0, 65536.0) - 32768.0  # +pi is -pi
    return q_pos.float(), (units * MESSAGE_ANGLE_UNIT).float()


@dataclass
class Observation:
    """What each agent has, T steps (fields below; docs/ARCHITECTURE.md). ``scans`` is float32
    RGB in [0, 1] by default; with EnvConfig.scan_dtype = "uint8" it is uint8 0..255, the
    same colours exactly (every palette value is k/255: uint8 / 255 in float32 gives the float
    scan bit for bit). A consumer that needs floats converts where it uses them
    (owc_policy.learning.features.scan_input).
    """

    scans: torch.Tensor          # [B, A, T, W, 3] RGB: float32 in [0, 1], or uint8 0..255
    pos: torch.Tensor            # [B, A, 2] m, own position
    view_dir: torch.Tensor       # [B, A] rad, own view direction
    self_topology: torch.Tensor  # [B, A, M] S_i now
    topology: torch.Tensor       # [B, A, T, A, M] V_i: own row, rows heard, zero rows else
    heard: torch.Tensor          # [B, A, T, A] bool, diagonal True
    comm_pos: torch.Tensor       # [B, A, T, A, 2] m, zeros where not heard
    comm_dir: torch.Tensor       # [B, A, T, A] rad, zeros where not heard

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def frame_fields(scan: torch.Tensor, pos: torch.Tensor, view_dir: torch.Tensor,
                 self_topo: torch.Tensor, heard: torch.Tensor) -> Tuple[torch.Tensor, ...]:
    """One step's per-agent frame: scan [B,A,W,3], pos [B,A,2], dir [B,A], S [B,A,M],
    heard [B,A,A] -> (scan, V [B,A,A,M], heard, comm_pos [B,A,A,2], comm_dir [B,A,A]).
    """
    h = heard.to(torch.float32)
    topo = h[..., None] * self_topo[:, None, :, :]
    q_pos, q_dir = quantize_message(pos, view_dir)
    own = torch.eye(pos.shape[1], dtype=torch.bool, device=pos.device)  # [A, A]
    # own row exact, others as their beacon carried them
    sent_pos = torch.where(own[None, :, :, None], pos[:, None, :, :], q_pos[:, None, :, :])
    sent_dir = torch.where(own[None], view_dir[:, None, :], q_dir[:, None, :])
    comm_pos = h[..., None] * sent_pos
    comm_dir = h * sent_dir
    return scan, topo, heard, comm_pos, comm_dir


_HIST = ("scans", "topology", "heard", "comm_pos", "comm_dir")


class History:
    """Rolling T-step buffers of the history fields for B envs (new tensors every push)."""

    def __init__(self, length: int) -> None:
        self.length = length
        self.buf: Optional[dict] = None

    def push(self, frame: Sequence[torch.Tensor], fill: Optional[torch.Tensor] = None) -> None:
        """Append a frame ([B, A, ...] each). fill [B] bool: those envs get T copies instead."""
        t = self.length
        if self.buf is None:
            self.buf = {k: v[:, :, None].expand(*v.shape[:2], t, *v.shape[2:]).clone()
                        for k, v in zip(_HIST, frame)}
            return
        new = {}
        for k, v in zip(_HIST, frame):
            rolled = torch.cat([self.buf[k][:, :, 1:], v[:, :, None]], 2)
            if fill is not None:
                rep = v[:, :, None].expand_as(rolled)
                rolled = torch.where(fill.view(-1, *([1] * (rolled.dim() - 1))), rep, rolled)
            new[k] = rolled
        self.buf = new

    def fill(self, frame: Sequence[torch.Tensor], env_mask: torch.Tensor) -> None:
        """Reset chosen envs: their T slots become copies of frame (out of place)."""
        if self.buf is None:
            self.push(frame)
            return
        new = {}
        for k, v in zip(_HIST, frame):
            rep = v[:, :, None].expand_as(self.buf[k])
            new[k] = torch.where(env_mask.view(-1, *([1] * (rep.dim() - 1))), rep, self.buf[k])
        self.buf = new


class ObservationBuilder:
    """The observation of one robot from what it has itself (policy node side, batch 1).

    Each step call ``update(scan [W,3], pos [2], view_dir, messages)`` (scan float in [0, 1]
    or uint8 0..255; the observation holds it as float32 in [0, 1]), messages being
    (sender_index, pos [2], view_dir, S_j [M]) of frames received. S_i comes from the scan via
    ``topology_from_scan``. Returns an Observation with B = 1 and A-axis = this robot only:
    scans [1,1,T,W,3], topology [1,1,T,A,M], ... The first update after ``reset()`` fills
    all T slots, as the env does at reset.
    """

    def __init__(self, agent_index: int, n_agents: int, palette, history: int = 3) -> None:
        self.index = agent_index
        self.n_agents = n_agents
        self.palette = torch.as_tensor(palette, dtype=torch.float32)
        self.history = History(history)

    def reset(self) -> None:
        self.history = History(self.history.length)

    def update(self, scan, pos, view_dir: float,
               messages: Iterable[Tuple[int, object, float, object]] = ()) -> Observation:
        a, m = self.n_agents, self.palette.shape[0]
        scan_t = torch.as_tensor(scan)
        scan_t = scan_t.float() / 255.0 if scan_t.dtype == torch.uint8 else \
            scan_t.to(torch.float32)
        pos_t = torch.as_tensor(pos, dtype=torch.float32).reshape(2)
        dir_t = torch.as_tensor(view_dir, dtype=torch.float32).reshape(())
        s_i = topology_from_scan(scan_t, self.palette)  # [M]
        all_pos = torch.zeros(a, 2)
        all_dir = torch.zeros(a)
        all_s = torch.zeros(a, m)
        heard = torch.zeros(a, dtype=torch.bool)
        for j, p_j, d_j, s_j in messages:
            if j == self.index:
                continue
            # idempotent on values that came through a beacon; quantises exact ones
            q_pos, q_dir = quantize_message(torch.as_tensor(p_j, dtype=torch.float32).reshape(2),
                                            torch.as_tensor(float(d_j), dtype=torch.float32))
            all_pos[j], all_dir[j] = q_pos, q_dir
            all_s[j] = torch.as_tensor(s_j, dtype=torch.float32)
            heard[j] = True
        all_pos[self.index], all_dir[self.index], all_s[self.index] = pos_t, dir_t, s_i
        heard[self.index] = True
        h = heard.to(torch.float32)
        frame = (scan_t[None, None], (h[:, None] * all_s)[None, None], heard[None, None],
                 (h[:, None] * all_pos)[None, None], (h * all_dir)[None, None])
        self.history.push(frame)
        buf = self.history.buf
        return Observation(scans=buf["scans"], pos=pos_t[None, None], view_dir=dir_t[None, None],
                           self_topology=s_i[None, None], topology=buf["topology"],
                           heard=buf["heard"], comm_pos=buf["comm_pos"],
                           comm_dir=buf["comm_dir"])
