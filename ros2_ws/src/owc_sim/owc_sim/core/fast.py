"""The numba backend: one fused numba call per step (kernels.step_kernel) and per reset, on
one thread or split over numba's threads (``parallel``). CPU only.

It gives the numbers of the torch reference (backend.TorchBackend) with the kernels' camera,
links and contacts, and the same Observation / reward / done / info tensors, with far less
per-call overhead (tests/test_sim_fast.py).

Outputs go into blocks of an OutputPool (outputs.py: what a caller may keep, and why blocks).

The simulation state (World.pos, view_dir, steps, contact, Scenario.ever) lives in numpy
arrays updated in place; see world.StateField for how torch callers still see tensors.
"""
from __future__ import annotations

import math
import threading
from typing import Callable, Optional, Tuple

import numpy as np
import torch

from . import kernels
from .backend import Backend, StepResult, scan_palette
from .camera import owc_links
from .observation import Observation
from .outputs import OutputPool, steps_per_block
from .tasks.base import INFO_FIELDS

# numba's workqueue threading layer (the one without OpenMP / TBB) must not be entered by two
# threads at once: parallel kernel calls of all envs in a process take turns
_PARALLEL_LOCK = threading.Lock()

# Each call is split over numba's threads from PARALLEL_MIN_BATCH envs on (on the 2-core CI
# machine: B = 32 about even, B = 128 ~2x; below, the thread hand-off costs more than it saves).
PARALLEL_MIN_BATCH = 32

# (object, attribute, numpy dtype) of the state the kernels update (kernels.State's order)
_STATE = (("world", "pos", np.float32), ("world", "view_dir", np.float32),
          ("world", "steps", np.int64), ("world", "contact", np.bool_),
          ("scenario", "ever", np.bool_))


class _Bound:
    """A fused kernel called with one fixed set of argument types (the backend builds every
    argument the same way each call). The first call goes through numba's dispatcher (which
    types the arguments, compiles or loads the cache); later calls go straight to that
    overload's entry point. Typing the ~40 arrays of a fused call costs ~8 us in the
    dispatcher, most of it for NamedTuples (numba's C fast path takes plain tuples only),
    more than the kernel work of a B = 1 step; the entry point unboxes them in ~2 us.
    """

    __slots__ = ("dispatcher", "entry")

    def __init__(self, dispatcher: Callable) -> None:
        self.dispatcher, self.entry = dispatcher, None

    def __call__(self, *args) -> None:
        if self.entry is not None:
            self.entry(*args)
            return
        with kernels.first_class_functions():  # typing TaskKernels' field
            self.dispatcher(*args)
        sig = tuple(self.dispatcher.typeof_pyval(a) for a in args)
        self.entry = self.dispatcher.overloads[sig].entry_point


class NumbaBackend(Backend):
    name = "numba"

    def __init__(self, env) -> None:
        cfg, w, sc = env.cfg, env.world, env.scenario
        self.env, self.world, self.scenario = env, w, sc
        b, a, e, t, wd = cfg.batch_size, w.n_agents, w.n_entities, cfg.history, cfg.scan_width
        f32 = np.float32
        self.parallel = b >= PARALLEL_MIN_BATCH and kernels.num_threads() > 1
        pal = scan_palette(w.palette, env.scan_dtype).numpy()
        palette = np.concatenate([pal, np.zeros((1, 3), pal.dtype)])  # + background
        self.consts = kernels.Consts(*(np.array(c, order="C") for c in (  # copies
            w.radius.numpy(), w._pair.numpy(), w._push.numpy(), palette,
            w.max_distance.numpy(), env.can_comm.numpy())))
        co, so = np.empty(wd), np.empty(wd)
        kernels.pixel_offsets(env.fov, wd, co, so)
        self.ber = cfg.comm == "owc" and cfg.owc_ber > 0.0
        self.params = kernels.Params(
            pixel_cos=co, pixel_sin=so, comm=kernels.COMM_CODE[cfg.comm],
            contact_iterations=int(cfg.contact_iterations), max_steps=int(cfg.max_steps),
            history=int(t), fov=float(env.fov), rx_cos_half=math.cos(env.rx_fov / 2),
            max_range2=math.inf if cfg.owc_max_range is None else float(cfg.owc_max_range) ** 2,
            half_size=float(cfg.field_half_size), cover_threshold=f32(cfg.cover_threshold),
            frame_ok=f32((1.0 - cfg.owc_ber) ** cfg.owc_frame_bits),
            collision_penalty=f32(cfg.collision_penalty))
        bounds = sc.placement(w.kinds, a)  # the torch reference draws from the same bounds
        self.placement = kernels.Placement(np.array([lo for lo, _ in bounds], f32),
                                           np.array([hi - lo for lo, hi in bounds], f32))
        self.n_draw = 3 * a + 2 * (e - a)  # uniform draws per placed env
        f32t, boolt = torch.float32, torch.bool
        # Observation fields (history ones are ring buffers), reward, done, then the info
        # fields the scenario fills (Scenario.INFO)
        specs = [((b, a, t, wd, 3), env.scan_dtype, True), ((b, a, 2), f32t, False),
                 ((b, a), f32t, False), ((b, a, e), f32t, False), ((b, a, t, a, e), f32t, True),
                 ((b, a, t, a), boolt, True), ((b, a, t, a, 2), f32t, True),
                 ((b, a, t, a), f32t, True), ((b, a), f32t, False), ((b,), boolt, False)]
        used = [f for f in INFO_FIELDS if f in sc.INFO.values()]  # pool fields 10, 11, ...
        specs += [((b,), boolt if f == "flag" else f32t, False) for f in used]
        self._info = [(key, 10 + used.index(f)) for key, f in sc.INFO.items()]
        self._results = [10 + used.index(f) if f in used else f for f in INFO_FIELDS]
        k = steps_per_block(specs, t, cfg.max_steps)
        self.pool = OutputPool(specs, k, t)
        self._hits = np.zeros((b, a, wd), np.int16)  # [B, A, W] entity index per pixel
        self._hits_t: Optional[torch.Tensor] = None
        self._dummy = {"success": np.zeros((k, b), f32), "metric": np.zeros((k, b), f32),
                       "flag": np.zeros((k, b), np.bool_)}
        self._nodraw = np.zeros((0, 0, 0), f32)
        self._noplace = np.zeros(0, f32)
        self._all = np.arange(b, dtype=np.int64)
        self._ones = np.ones(b, np.bool_)
        self._st: Optional[kernels.State] = None
        self._block: Optional[tuple] = None  # (pool block, its Ring, Now, Results)
        self._bind()
        # where the last observation's history is: (Ring of flat time-major arrays, its first
        # slot, the pool block holding it)
        self.prev: Optional[tuple] = None

    def _bind(self) -> None:
        """The scenario's TaskKernels and the fused kernels, bound afresh (see _Bound)."""
        self.task = kernels.task_kernels(self.scenario.reward_envs)
        self._kernels = {k: _Bound(getattr(kernels, k)) for k in
                         ("step_kernel", "step_kernel_par", "reset_kernel", "reset_kernel_par")}

    # An env may be pickled (supersuit's vector envs copy it that way); the kernel handles are
    # numba objects that cannot be, and are rebuilt instead (with the block's argument tuples).
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("task", "_kernels", "_block")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, _block=None)
        self._bind()

    # -- state -------------------------------------------------------------------------------
    def _state(self) -> Tuple[kernels.State, bool]:
        """(in, out) numpy arrays of every state field; out is a new array where the current
        one was handed out as a tensor (or set from one).
        """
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
        return kernels.State(*out), True

    def _commit(self, st: kernels.State) -> None:
        w, sc = self.world.__dict__, self.scenario.__dict__
        for k, (owner, name, _) in enumerate(_STATE):
            d = w if owner == "world" else sc
            new = st[2 * k + 1]
            if d["_n_" + name] is not new:
                d["_n_" + name], d["_t_" + name] = new, None
        w["_exposed"] = sc["_exposed"] = False
        self._st = kernels.State(*(x for k in range(len(_STATE)) for x in (st[2 * k + 1],) * 2))

    def _take(self, reset: bool) -> Tuple[int, kernels.Ring, kernels.Ring, int, bool]:
        """(k, outs, hist, pk, fill_all) for the next result: k in the pool, the history
        fields written and read, the first slot of the previous observation in hist, and
        whether there is none (every slot gets the new frame). A reset, or a step after an
        observation not in the pool's current block, starts a new block (k = 0: all T slots
        are written).
        """
        prev = self.prev
        fresh = reset or prev is None or prev[2] is not self.pool.block
        kk = self.pool.take(fresh)
        outs = self._of_block()[1]
        if prev is None:
            return kk, outs, outs, 0, True
        return kk, outs, prev[0], prev[1], False

    def _draw(self) -> np.ndarray:
        """[B, A, A] float32 uniform draws for the BER of the OWC links (none without BER)."""
        if not self.ber:
            return self._nodraw
        b, a = self.env.batch_size, self.world.n_agents
        return torch.rand(b, a, a, generator=self.env.generator).numpy()

    def _run(self, name: str, *args) -> None:
        """The serial kernel, or (parallel) its parallel twin under the process lock."""
        if self.parallel:
            with _PARALLEL_LOCK:
                self._kernels[name + "_par"](*args)
        else:
            self._kernels[name](*args)

    def _of_block(self) -> Tuple[tuple, kernels.Ring, kernels.Now, kernels.Results]:
        """(block, Ring, Now, Results) of the pool's current block, made once per block."""
        pool = self.pool
        if self._block is None or self._block[0] is not pool.block:
            f, o = pool.flats, pool.arrays
            ring = kernels.Ring(f[0], f[4], f[5], f[6], f[7])  # Observation's field order
            res = kernels.Results(o[8], o[9], *(o[r] if isinstance(r, int) else self._dummy[r]
                                                for r in self._results))
            self._block = (pool.block, ring, kernels.Now(f[1], f[2], f[3]), res)
        return self._block

    # -- step / reset --------------------------------------------------------------------------
    def step(self, action: torch.Tensor) -> StepResult:
        act = (action.detach() if action.requires_grad else action).numpy()
        if not act.flags.c_contiguous:
            act = np.ascontiguousarray(act)
        st, changed = self._state()
        draw = self._draw()
        pool = self.pool
        kk, outs, hist, pk, fill_all = self._take(reset=False)
        _, _, now, res = self._block
        self._run("step_kernel", act, st, self.consts, self.params, self.task, hist, pk,
                  fill_all, outs, now, res, kk, self._hits, draw)
        if changed:
            self._commit(st)
        self._hits_t = None
        g = pool.step_views(kk)
        self.prev = (outs, kk, pool.block)
        return Observation(*g[:8]), g[8], g[9], {key: g[i] for key, i in self._info}

    def reset(self, env_index: Optional[torch.Tensor], place: bool) -> Observation:
        b = self.env.batch_size
        if env_index is None:
            idx, mask = self._all, self._ones
        else:
            idx = np.ascontiguousarray(env_index.cpu().numpy(), dtype=np.int64)
            mask = np.zeros(b, np.bool_)
            mask[idx] = True
        if place:
            u = torch.rand(idx.shape[0] * self.n_draw, generator=self.env.generator).numpy()
        else:
            u = self._noplace
        st, changed = self._state()
        draw = self._draw()
        pool = self.pool
        kk, outs, hist, pk, fill_all = self._take(reset=True)
        self._run("reset_kernel", place, idx, u, self.placement, st, self.consts, self.params,
                  mask, fill_all, hist, pk, outs, self._block[2], kk, self._hits, draw)
        if changed:
            self._commit(st)
        self._hits_t = None
        self.prev = (outs, kk, pool.block)
        return Observation(*pool.step_views(kk)[:8])

    # -- current state -------------------------------------------------------------------------
    @property
    def hits(self) -> torch.Tensor:
        if self._hits_t is None:
            self._hits_t = torch.from_numpy(self._hits.astype(np.int64))
        return self._hits_t

    def owc_links(self) -> torch.Tensor:
        """The kernels' links without BER; with BER (or another comm mode) the torch
        reference's, whose draws come from env.generator.
        """
        env, w, c = self.env, self.world, self.env.cfg
        if c.comm == "owc" and c.owc_ber == 0.0:
            heard = torch.empty(env.batch_size, w.n_agents, w.n_agents, dtype=torch.bool)
            kernels.owc_kernel(w.agent_pos.numpy(), w.view_dir.numpy(), w.pos.numpy(),
                               w.radius.numpy(), env.can_comm.numpy(), self.params.rx_cos_half,
                               self.params.max_range2, heard.numpy())
            return heard
        return owc_links(w.agent_pos, w.view_dir, w.pos, w.radius, env.can_comm, c.comm,
                         env.rx_fov, c.owc_max_range, c.owc_ber, c.owc_frame_bits,
                         env.generator)
