"""Fused CPU path of BatchedEnv: one numba call per step (kernels.step_kernel) and per
reset, on one thread or split over numba's threads (``BatchedEnv.parallel``).

BatchedEnv uses it when numba imports and the device is CPU; it gives the numbers of the
unfused numba path (torch kinematics/rewards + separate kernels) and the same Observation /
reward / done / info tensors, with far less per-call overhead (tests/test_sim_fast.py).

Outputs go into blocks of an OutputPool (outputs.py: what a caller may keep, and why blocks).

The simulation state (World.pos, view_dir, steps, contact, Scenario.ever) lives in numpy
arrays updated in place; see world.StateField for how torch callers still see tensors.
"""
from __future__ import annotations

import math
import threading
from typing import Optional, Tuple

import numpy as np
import torch

from . import kernels
from .observation import Observation
from .outputs import OutputPool, steps_per_block

# numba's workqueue threading layer (the one without OpenMP / TBB) must not be entered by two
# threads at once: parallel kernel calls of all envs in a process take turns
_PARALLEL_LOCK = threading.Lock()

# (object, attribute, numpy dtype) of the state the kernels update
_STATE = (("world", "pos", np.float32), ("world", "view_dir", np.float32),
          ("world", "steps", np.int64), ("world", "contact", np.bool_),
          ("scenario", "ever", np.bool_))


def _hist_of(o: list) -> tuple:
    """The history fields (scans, topology, heard, comm_pos, comm_dir) of the output arrays."""
    return o[0], o[4], o[5], o[6], o[7]


class FastPath:
    def __init__(self, env) -> None:
        cfg, w = env.cfg, env.world
        self.env, self.world, self.scenario = env, w, env.scenario
        b, a, e, t, wd = cfg.batch_size, w.n_agents, w.n_entities, cfg.history, cfg.scan_width
        self.task = cfg.task
        f32 = np.float32
        pal = env._scan_palette().numpy()  # in the scans' dtype (EnvConfig.scan_dtype)
        palette = np.concatenate([pal, np.zeros((1, 3), pal.dtype)])  # + background
        self.consts = tuple(np.array(c, order="C") for c in (  # copies
            w.radius.numpy(), w._pair.numpy(), w._push.numpy(), palette,
            w.max_distance.numpy(), (~w.is_adversary).numpy()))
        co, so = np.empty(wd), np.empty(wd)
        kernels.pixel_offsets(env.fov, wd, co, so)
        rng2 = math.inf if cfg.owc_max_range is None else cfg.owc_max_range ** 2
        self.ber = cfg.comm == "owc" and cfg.owc_ber > 0.0
        p_ok = (1.0 - cfg.owc_ber) ** cfg.owc_frame_bits
        self.params = (co, so,
                       np.array([kernels.TASK_CODE[cfg.task], kernels.COMM_CODE[cfg.comm],
                                 cfg.contact_iterations, cfg.max_steps, cfg.history], np.int64),
                       np.array([env.fov, math.cos(env.rx_fov / 2), rng2, cfg.field_half_size]),
                       np.array([cfg.cover_threshold, p_ok, cfg.collision_penalty], f32))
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
        f32t, boolt = torch.float32, torch.bool
        # Observation fields (history ones are ring buffers), then reward, done, info
        specs = [((b, a, t, wd, 3), env.scan_dtype, True), ((b, a, 2), f32t, False),
                 ((b, a), f32t, False), ((b, a, e), f32t, False), ((b, a, t, a, e), f32t, True),
                 ((b, a, t, a), boolt, True), ((b, a, t, a, 2), f32t, True),
                 ((b, a, t, a), f32t, True),
                 ((b, a), f32t, False), ((b,), boolt, False), ((b,), f32t, False),
                 ((b,), f32t if cfg.task == "simple_spread" else boolt, False)]
        k = steps_per_block(specs, t, cfg.max_steps)
        self.pool = OutputPool(specs, k, t)
        self.hits = np.zeros((b, a, wd), np.int16)
        self._dummy = np.zeros((k, b), f32), np.zeros((k, b), np.bool_)
        self._nodraw = np.zeros((0, 0, 0), f32)
        self._all = np.arange(b, dtype=np.int64)
        self._ones = np.ones(b, np.bool_)
        self._st: Optional[tuple] = None
        # where the last observation's history is: (5 flat time-major arrays, first slot,
        # pool block or None for one adopted from the torch path)
        self.prev: Optional[tuple] = None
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

    def _take(self, reset: bool) -> Tuple[int, tuple, tuple, int, bool]:
        """(k, outs, hist, pk, fill_all) for the next result: k in the pool, the flat history
        fields written and read, the first slot of the previous observation in hist, and
        whether there is none (every slot gets the new frame). A reset, or a step after an
        observation not in the pool's current block, starts a new block (k = 0: all T slots
        are written)."""
        prev = self.prev
        fresh = reset or prev is None or prev[2] is not self.pool.block
        kk = self.pool.take(fresh)
        outs = _hist_of(self.pool.flats)
        if prev is None:
            return kk, outs, outs, 0, True
        return kk, outs, prev[0], prev[1], False

    def adopt_history(self, buf: Optional[dict]) -> None:
        """Continue from the torch path's History buffers (None: no history yet)."""
        if buf is None:
            self.prev = None
            return
        arrs = tuple(np.ascontiguousarray(buf[k].detach().cpu().movedim(2, 0).numpy())
                     .reshape(-1)
                     for k in ("scans", "topology", "heard", "comm_pos", "comm_dir"))
        self.prev = (arrs, 0, None)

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

    def _run(self, serial, parallel, *args) -> None:
        """The serial kernel, or (env.parallel) its parallel twin under the process lock."""
        if self.env.parallel:
            with _PARALLEL_LOCK:
                parallel(*args)
        else:
            serial(*args)

    # -- step / reset --------------------------------------------------------------------------
    def step(self, action: np.ndarray):
        st, changed = self._state()
        draw = self._draw()
        pool = self.pool
        kk, outs, hist, pk, fill_all = self._take(reset=False)
        o = pool.arrays
        if self.task == "simple_spread":
            res = (o[8], o[9], o[10], o[11], self._dummy[1])
        else:
            res = (o[8], o[9], o[10], self._dummy[0], o[11])
        f = pool.flats
        self._run(kernels.step_kernel, kernels.step_kernel_par,
                  action, st, self.consts, self.params, hist, pk, fill_all, outs,
                  (f[1], f[2], f[3]), res, kk, self.hits, draw)
        if changed:
            self._commit(st)
        g = pool.step_views(kk)
        self.prev = (outs, kk, pool.block)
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
        pool = self.pool
        kk, outs, hist, pk, fill_all = self._take(reset=True)
        f = pool.flats
        self._run(kernels.reset_kernel, kernels.reset_kernel_par,
                  place, idx, u, self.lo, self.scale, st, self.consts, self.params, mask,
                  fill_all, hist, pk, outs, (f[1], f[2], f[3]), kk, self.hits, draw)
        if changed:
            self._commit(st)
        self.prev = (outs, kk, pool.block)
        obs = self.last = Observation(*pool.step_views(kk)[:8])
        return obs
