"""Fused CPU path of BatchedEnv: one numba call per step (kernels.step_kernel) and per reset.

BatchedEnv uses it when numba imports and the device is CPU; it gives the numbers of the
unfused numba path (torch kinematics/rewards + separate kernels) and the same Observation /
reward / done / info tensors, with far less per-call overhead (tests/test_sim_fast.py).

Returned tensors are fresh: nothing this path returns is written again by a later step or
reset, so callers (replay buffers, the ROS twin) may keep them. To make that cheap at small B,
each output field is allocated for K steps at once (``torch.empty([K, ...])``, ``unbind``) and
step k writes slice k; a tensor kept by a caller keeps its K-step block alive (at most ~4 MB
per field; K = 1 for large B).

The simulation state (World.pos, view_dir, steps, contact, Scenario.ever) lives in numpy
arrays updated in place; see world.StateField for how torch callers still see tensors.
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

import numpy as np
import torch

from . import kernels
from .observation import Observation

_BLOCK_BYTES = 4 << 20  # outputs allocated per block of steps, per field
_MAX_K = 64

# (object, attribute, numpy dtype) of the state the kernels update
_STATE = (("world", "pos", np.float32), ("world", "view_dir", np.float32),
          ("world", "steps", np.int64), ("world", "contact", np.bool_),
          ("scenario", "ever", np.bool_))


def _hist_of(o: list) -> list:
    """The history fields (scans, topology, heard, comm_pos, comm_dir) of the output arrays."""
    return [o[0], o[4], o[5], o[6], o[7]]


def _uses(t: torch.Tensor) -> int:
    """Tensors (views included) that reference t's storage."""
    return torch._C._storage_Use_Count(t.untyped_storage()._cdata)


class _Pool:
    """Output tensors for K steps at a time: take() -> index k of the current block.

    A retired block is written again only once no tensor of it is referenced any more (its
    storage's use count is back to the block's own), and never the one retired last (it
    holds the history the next step reads). Fresh memory costs page faults: at B = 1024
    recycling saves about a third of the step.
    """

    def __init__(self, specs, k: int) -> None:
        self.specs, self.k, self.i = specs, k, k
        self.arrays: list = []
        self.views: list = []
        self.block: Optional[tuple] = None  # (tensors, arrays, base use counts)
        self.retired: list = []

    def take(self) -> int:
        i = self.i + 1
        if i >= self.k:
            self._renew()
            i = 0
        self.i = i
        return i

    def _renew(self) -> None:
        self.views = []  # drop our views of the current block before checking use counts
        if self.block is not None:
            self.retired.append(self.block)
        block = None
        for k in range(len(self.retired) - 1):
            cand = self.retired[k]
            if all(_uses(t) == n for t, n in zip(cand[0], cand[2])):
                del self.retired[k]
                block = cand
                break
        if block is None:
            tensors = [torch.empty((self.k,) + shape, dtype=dt) for shape, dt in self.specs]
            block = (tensors, [t.numpy() for t in tensors], [_uses(t) for t in tensors])
        del self.retired[:-3]
        self.block = block
        self.arrays = block[1]
        self.views = list(zip(*[t.unbind(0) for t in block[0]]))


class FastPath:
    def __init__(self, env) -> None:
        cfg, w = env.cfg, env.world
        self.env, self.world, self.scenario = env, w, env.scenario
        b, a, e, t, wd = cfg.batch_size, w.n_agents, w.n_entities, cfg.history, cfg.scan_width
        self.task = cfg.task
        f32 = np.float32
        self.consts = (w.radius.numpy().copy(), w._pair.numpy().copy(),
                       w._push.numpy().copy(), w.palette.numpy().copy(),
                       w.max_distance.numpy().copy(), (~w.is_adversary).numpy().copy())
        co, so = np.empty(wd), np.empty(wd)
        kernels.pixel_offsets(env.fov, wd, co, so)
        rng2 = math.inf if cfg.owc_max_range is None else cfg.owc_max_range ** 2
        self.ber = cfg.comm == "owc" and cfg.owc_ber > 0.0
        p_ok = (1.0 - cfg.owc_ber) ** cfg.owc_frame_bits
        self.params = (co, so,
                       np.array([kernels.TASK_CODE[cfg.task], kernels.COMM_CODE[cfg.comm],
                                 cfg.contact_iterations, cfg.max_steps], np.int64),
                       np.array([env.fov, math.cos(env.rx_fov / 2), rng2, cfg.field_half_size]),
                       np.array([cfg.cover_threshold, p_ok], f32))
        # placement: value = lo + scale * u per entity (agents, fixed entities), then view dir
        lim = cfg.field_half_size
        lo, scale = [], []
        for m, kind in enumerate(w.kinds):
            if m < a:
                low, high = -lim, lim
            else:
                r = env.scenario.landmark_range if kind == "landmark" else \
                    env.scenario.obstacle_range
                low, high = -r * lim, r * lim
            lo.append(low), scale.append(high - low)
        lo.append(-math.pi), scale.append(math.pi - -math.pi)
        self.lo, self.scale = np.array(lo, f32), np.array(scale, f32)
        self.n_draw = 3 * a + 2 * (e - a)  # uniform draws per placed env
        obs_specs = [((b, a, t, wd, 3), torch.float32), ((b, a, 2), torch.float32),
                     ((b, a), torch.float32), ((b, a, e), torch.float32),
                     ((b, a, t, a, e), torch.float32), ((b, a, t, a), torch.bool),
                     ((b, a, t, a, 2), torch.float32), ((b, a, t, a), torch.float32)]
        extra = [((b, a), torch.float32), ((b,), torch.bool), ((b,), torch.float32)]
        if cfg.task == "simple_spread":
            extra.append(((b,), torch.float32))
        else:
            extra.append(((b,), torch.bool))
        specs = obs_specs + extra
        per_step = sum(int(np.prod(s)) * torch.empty((), dtype=d).element_size()
                       for s, d in specs)
        k = max(1, min(_MAX_K, _BLOCK_BYTES // max(1, per_step)))
        self.pool = _Pool(specs, k)
        self.reset_pool = _Pool(obs_specs, max(1, k // 8))
        self.hits = np.zeros((b, a, wd), np.int16)
        self._dummy = np.zeros((k, b), f32), np.zeros((k, b), np.bool_)
        self._nodraw = np.zeros((0, 0, 0), f32)
        self._all = np.arange(b, dtype=np.int64)
        self._ones = np.ones(b, np.bool_)
        self._st: Optional[tuple] = None
        self.prev: Optional[tuple] = None  # history block arrays (5) and index
        self.last: Optional[Observation] = None

    # -- state -------------------------------------------------------------------------------
    def _state(self) -> Tuple[tuple, bool]:
        """(in, out) numpy arrays of every state field; out is a new array where the current
        one was handed out as a tensor (or set from one)."""
        w, sc = self.world.__dict__, self.scenario.__dict__
        if self._st is not None and not w["_exposed"] and not sc["_exposed"]:
            return self._st, False
        out = []
        for owner, name, dt in _STATE:
            d = w if owner == "world" else sc
            arr, ten = d["_n_" + name], d["_t_" + name]
            if arr is None:
                if ten is None:  # Scenario.ever before the first reset
                    arr = np.zeros(self.env.batch_size, np.bool_)
                else:
                    ten = ten.detach().to("cpu")
                    arr = np.ascontiguousarray(ten.numpy(), dtype=dt)
                    ten = True
            out += [arr, arr if ten is None else np.empty_like(arr)]
        return tuple(out), True

    def _commit(self, st: tuple) -> None:
        w, sc = self.world.__dict__, self.scenario.__dict__
        for k, (owner, name, _) in enumerate(_STATE):
            d = w if owner == "world" else sc
            new = st[2 * k + 1]
            if d["_n_" + name] is not new:
                d["_n_" + name], d["_t_" + name] = new, None
        w["_exposed"] = sc["_exposed"] = False
        self._st = tuple(x for k in range(len(_STATE)) for x in (st[2 * k + 1],) * 2)

    def _history(self, o: list):
        """(5 arrays, index, fill_all) of the history the next frame is pushed onto; with no
        history yet the outputs o stand in (fill_all: every slot gets the new frame)."""
        if self.prev is None:
            return _hist_of(o), 0, True
        return self.prev[0], self.prev[1], False

    def adopt_history(self, buf: Optional[dict]) -> None:
        """Continue from the torch path's History buffers (None: no history yet)."""
        if buf is None:
            self.prev = None
            return
        arrs = tuple(np.ascontiguousarray(buf[k].detach().cpu().numpy())[None]
                     for k in ("scans", "topology", "heard", "comm_pos", "comm_dir"))
        self.prev = (arrs, 0)

    def history_dict(self) -> Optional[dict]:
        """The history buffers of the last observation, for the torch path."""
        if self.last is None:
            return None
        o = self.last
        return {"scans": o.scans, "topology": o.topology, "heard": o.heard,
                "comm_pos": o.comm_pos, "comm_dir": o.comm_dir}

    def _draw(self) -> np.ndarray:
        if not self.ber:
            return self._nodraw
        b, a = self.env.batch_size, self.world.n_agents
        return torch.rand(b, a, a, generator=self.env.generator).numpy()

    # -- step / reset --------------------------------------------------------------------------
    def step(self, action: np.ndarray):
        st, changed = self._state()
        draw = self._draw()
        pool = self.pool
        kk = pool.take()
        o = pool.arrays
        hist, pk, fill_all = self._history(o)
        if self.task == "simple_spread":
            outs = o[8:11] + [o[11], self._dummy[1]]
        else:
            outs = o[8:11] + [self._dummy[0], o[11]]
        kernels.step_kernel(action, *st, *self.consts, *self.params, *hist, pk, fill_all,
                            *o[:8], *outs, kk, self.hits, draw)
        if changed:
            self._commit(st)
        g = pool.views[kk]
        self.prev = (_hist_of(o), kk)
        obs = self.last = Observation(*g[:8])
        if self.task == "simple_spread":
            info = {"covered_fraction": g[10], "success": g[10], "min_dist_sum": g[11]}
        elif self.task == "predator_prey":
            info = {"captured": g[11], "success": g[10]}
        else:
            info = {"adversary_reached": g[11], "success": g[10]}
        return obs, g[8], g[9], info

    def reset(self, idx: Optional[np.ndarray], place: bool) -> Observation:
        """Reset envs idx (None: all); place: random placement from the env's generator."""
        b = self.env.batch_size
        if idx is None:
            idx, mask = self._all, self._ones
        else:
            mask = np.zeros(b, np.bool_)
            mask[idx] = True
        if place:
            u = torch.rand(idx.shape[0] * self.n_draw, generator=self.env.generator).numpy()
        else:
            u = self.lo[:0]
        st, changed = self._state()
        draw = self._draw()
        pool = self.reset_pool
        kk = pool.take()
        o = pool.arrays
        hist, pk, fill_all = self._history(o)
        radius, pair, push, palette, _, can_comm = self.consts
        kernels.reset_kernel(place, idx, u, self.lo, self.scale, *st, radius, pair, push,
                             palette, can_comm, *self.params, mask, fill_all, *hist, pk,
                             *o, kk, self.hits, draw)
        if changed:
            self._commit(st)
        self.prev = (_hist_of(o), kk)
        obs = self.last = Observation(*pool.views[kk])
        return obs
