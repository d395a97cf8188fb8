"""The numba backend (core/fast.py: one fused kernel call per step / reset) against the torch
reference run with the kernels' camera, links and contacts (bit for bit) and against the plain
torch reference (within float tolerance), on random rollouts of every task and comm mode, with
resets of chosen envs; split over threads it gives the same numbers; its ring-buffer history
carries over block boundaries; its tensors stay fresh."""
import math

import numba
import numpy as np
import pytest
import torch

from owc_sim.core import TASKS, EnvConfig, kernels, make_env, outputs
from owc_sim.core.backend import TorchBackend

pytestmark = pytest.mark.skipif(not kernels.HAVE_NUMBA, reason="numba not installed")

COMMS = [("owc", {}), ("full", {}), ("none", {}), ("owc", dict(owc_ber=0.002)),
         ("owc", dict(owc_max_range=0.8, rx_fov_deg=140.0)), ("owc", dict(scan_dtype="uint8"))]


def _pair(task, comm, extra, batch, seed=2, other="numba", **kw):
    """(numba env, other env) with the same config and seed; other: "numba", "torch" or
    "stages" (the torch reference with the kernels' camera, links and contacts)."""
    cfg = EnvConfig(task=task, comm=comm, batch_size=batch, seed=seed, max_steps=6, **extra,
                    **kw)
    fused = make_env(cfg)
    assert fused.backend.name == "numba"
    ref = make_env(cfg, backend="torch" if other == "stages" else other)
    if other == "stages":
        ref.backend = _NumbaStages(ref)
    return fused, ref


class _NumbaStages(TorchBackend):
    """The torch reference (kinematics, rewards, frame, history in torch) with the numba
    kernels' camera, OWC links and contacts in place of camera.py's and World's: the fused
    kernels must reproduce it bit for bit, apart from the trig of a move (see below)."""

    def __init__(self, env):
        super().__init__(env)
        w = env.world
        args = (w.n_agents, w.radius.numpy(), w._pair.numpy())

        def touching(pos):
            contact = torch.empty(pos.shape[0], w.n_agents, w.n_entities, dtype=torch.bool)
            kernels.overlap_kernel(pos.numpy(), *args, contact.numpy())
            return contact

        def resolve_contacts(pos):
            pos = pos.clone()
            kernels.contact_kernel(pos.numpy(), *args, w._push.numpy(), w.contact_iterations,
                                   w.half_size)
            return pos
        w.touching, w.resolve_contacts = touching, resolve_contacts

    def camera(self):
        w, width = self.world, self.cfg.scan_width
        hit = torch.empty(w.batch_size, w.n_agents, width, dtype=torch.long)
        scan = torch.empty(w.batch_size, w.n_agents, width, 3, dtype=self.env.scan_dtype)
        s_self = torch.empty(w.batch_size, w.n_agents, w.n_entities)
        kernels.sense_kernel(w.agent_pos.numpy(), w.view_dir.numpy(), w.pos.numpy(),
                             w.radius.numpy(), self.palette.numpy(), self.env.fov, width,
                             hit.numpy(), scan.numpy(), s_self.numpy())
        return hit, scan, s_self

    def owc_links(self):
        w, c = self.world, self.cfg
        if c.comm != "owc" or c.owc_ber > 0.0:
            return super().owc_links()
        heard = torch.empty(w.batch_size, w.n_agents, w.n_agents, dtype=torch.bool)
        rng2 = math.inf if c.owc_max_range is None else c.owc_max_range ** 2
        kernels.owc_kernel(w.agent_pos.numpy(), w.view_dir.numpy(), w.pos.numpy(),
                           w.radius.numpy(), self.env.can_comm.numpy(),
                           math.cos(self.env.rx_fov / 2), rng2, heard.numpy())
        return heard


def _act(env, g):
    b, a = env.batch_size, env.n_agents
    return torch.stack([torch.rand(b, a, generator=g) * 8 * math.pi - 4 * math.pi,
                        torch.rand(b, a, generator=g) * 0.4 - 0.05], -1)


def _equal(x, y, where):
    for name, value in x.to_dict().items():
        ref = getattr(y, name)
        assert value.dtype == ref.dtype and value.shape == ref.shape, (where, name)
        assert torch.equal(value, ref), (where, name)


def _same_state(e1, e2, where):
    w1, w2 = e1.world, e2.world
    for name in ("pos", "view_dir", "steps", "contact"):
        assert torch.equal(getattr(w1, name), getattr(w2, name)), (where, name)
    assert torch.equal(e1.hits, e2.hits), where
    assert torch.equal(e1.scenario.ever, e2.scenario.ever), where
    assert torch.equal(e1.generator.get_state(), e2.generator.get_state()), where


def _resync(src, dst, obs):
    """Make dst's state and history src's (after a step whose motion used trig)."""
    for name in ("pos", "view_dir"):
        setattr(dst.world, name, getattr(src.world, name).clone())
    dst.backend.history.buf = {k: getattr(obs, k).clone()
                               for k in ("scans", "topology", "heard", "comm_pos", "comm_dir")}


@pytest.fixture(params=["blocks", "small_blocks"])
def block_size(request, monkeypatch):
    """Default output blocks, or blocks of MIN_K = 4 steps: then a new block starts inside an
    episode and the first step of it copies the history over (at the default size only a
    reset starts one here)."""
    if request.param == "small_blocks":
        monkeypatch.setattr(outputs, "MAX_K", outputs.MIN_K)
    return request.param


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("comm, extra", COMMS)
def test_numba_backend_equals_reference_with_numba_stages_bit_for_bit(task, comm, extra,
                                                                     block_size):
    # The reference moves with torch's sin/cos (SLEEF) and takes reward distances with
    # torch.sqrt (not correctly rounded at vector width); the fused kernels use libm sinf /
    # cosf and IEEE sqrt: up to 1 ulp apart. Steps that only turn (s = 0) must agree bit for
    # bit in observation, state, done and RNG use (rewards / float info to 1 ulp); steps that
    # move agree to float rounding, then ref is resynced.
    fused, ref = _pair(task, comm, extra, batch=3, other="stages")
    if block_size == "small_blocks":
        assert fused.backend.pool.k == outputs.MIN_K < fused.cfg.max_steps
    g = torch.Generator().manual_seed(7)
    _equal(fused.reset(), ref.reset(), "reset")
    for k in range(16):
        act = _act(fused, g)
        moves = k % 2 == 1
        if not moves:
            act[..., 1] = 0.0
        o1, r1, d1, i1 = fused.step(act)
        o2, r2, d2, i2 = ref.step(act)
        if moves:
            assert torch.allclose(o1.pos, o2.pos, atol=1e-6), k
            _resync(fused, ref, o1)
            continue
        _equal(o1, o2, k)
        assert r1.dtype == r2.dtype and torch.allclose(r1, r2, rtol=0, atol=1e-6), k
        assert torch.equal(d1, d2), k
        assert i1.keys() == i2.keys()
        for key in i1:
            assert i1[key].dtype == i2[key].dtype, (k, key)
            assert torch.allclose(i1[key].float(), i2[key].float(), rtol=0, atol=1e-6), (k, key)
        _same_state(fused, ref, k)
        if bool(d1.any()):
            _equal(fused.reset(env_index=[0, 2]), ref.reset(env_index=[0, 2]), ("reset", k))
    a = fused.n_agents
    place = dict(agent_pos=torch.rand(1, a, 2) - 0.5, agent_dir=torch.zeros(1, a),
                 landmark_pos=torch.rand(1, fused.n_entities - a, 2) - 0.5)
    _equal(fused.reset_world_at(1, **place), ref.reset_world_at(1, **place), "reset_world_at")
    _same_state(fused, ref, "reset_world_at")


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("comm, extra", COMMS)
def test_numba_reset_of_chosen_envs_equals_reference_with_numba_stages(task, comm, extra):
    # No trig in placement: equal bit for bit at any B (same draws, same contact passes).
    fused, ref = _pair(task, comm, extra, batch=9, seed=5, other="stages")
    _equal(fused.reset(), ref.reset(), "reset")
    _same_state(fused, ref, "reset")
    for idx in ([3], [0, 8, 4], torch.tensor([2, 2]), []):
        _equal(fused.reset(env_index=idx), ref.reset(env_index=idx), idx)
        _same_state(fused, ref, idx)


@pytest.mark.parametrize("task", TASKS)
def test_uint8_scans_are_the_float_scans_on_every_path(task, block_size):
    # EnvConfig.scan_dtype = "uint8" (training's env): the same colours as 0..255 on the numba
    # backend (serial and parallel) and the torch reference (uint8 / 255 is the float scan bit
    # for bit), every other field unchanged.
    g = torch.Generator().manual_seed(3)
    for path in ("numba", "parallel", "torch"):
        cfg = dict(task=task, batch_size=40, seed=4, max_steps=6)
        backend = "torch" if path == "torch" else "numba"
        f32 = make_env(EnvConfig(**cfg), backend=backend)
        u8 = make_env(EnvConfig(**cfg, scan_dtype="uint8"), backend=backend)
        for e in (f32, u8):
            e.parallel = path == "parallel"
        outs = [f32.reset(), u8.reset()]
        for k in range(14):
            o32, o8 = outs
            assert o8.scans.dtype == torch.uint8, (path, k)
            assert torch.equal(o8.scans.float() / 255.0, o32.scans), (path, k)
            for name, value in o32.to_dict().items():
                if name != "scans":
                    assert torch.equal(value, getattr(o8, name)), (path, k, name)
            act = _act(f32, g)
            outs = [f32.step(act)[0], u8.step(act)[0]]
            if k % 6 == 5:
                outs = [f32.reset(env_index=[1, 30]), u8.reset(env_index=[1, 30])]


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("comm, extra", COMMS[:3])
def test_numba_backend_matches_torch_reference(task, comm, extra):
    fused, ref = _pair(task, comm, extra, batch=16, other="torch")
    g = torch.Generator().manual_seed(11)
    o1, o2 = fused.reset(), ref.reset()
    ref.world.pos, ref.world.view_dir = fused.world.pos.clone(), fused.world.view_dir.clone()
    for k in range(12):
        if k in (4, 9):  # reset chosen envs of both, then keep the two in lock step
            fused.reset(env_index=[1, 7, 12])
            ref.reset(env_index=[1, 7, 12])
            ref.world.pos = fused.world.pos.clone()
        act = _act(fused, g)
        o1, r1, d1, i1 = fused.step(act)
        o2, r2, d2, i2 = ref.step(act)
        assert torch.allclose(fused.world.pos, ref.world.pos, atol=1e-5), k
        assert torch.allclose(o1.view_dir, o2.view_dir, atol=1e-5), k
        assert torch.equal(fused.world.contact, ref.world.contact), k
        assert torch.equal(d1, d2) and torch.equal(fused.world.steps, ref.world.steps), k
        assert (fused.hits == ref.hits).float().mean() > 0.999, k
        assert (o1.scans == o2.scans).all(-1).float().mean() > 0.999, k
        assert torch.equal(o1.heard[:, :, -1], o2.heard[:, :, -1]), k
        assert torch.allclose(r1, r2, atol=1e-4), k
        for key in i1:
            assert torch.allclose(i1[key].float(), i2[key].float(), atol=1e-4), (k, key)
        ref.world.pos = fused.world.pos.clone()
        ref.world.view_dir = fused.world.view_dir.clone()


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("comm, extra", [COMMS[0], COMMS[1], COMMS[3]])
def test_parallel_equals_serial_bit_for_bit(task, comm, extra, block_size):
    # Envs are independent, so splitting them over threads (in chunks of kernels.CHUNK; B = 50
    # leaves a short last chunk) must not change a single bit, moving steps included.
    serial, par = _pair(task, comm, extra, batch=50, seed=3)
    serial.parallel, par.parallel = False, True
    g = torch.Generator().manual_seed(1)
    _equal(serial.reset(), par.reset(), "reset")
    for k in range(14):
        act = _act(serial, g)
        o1, r1, d1, i1 = serial.step(act)
        o2, r2, d2, i2 = par.step(act)
        _equal(o1, o2, k)
        assert torch.equal(r1, r2) and torch.equal(d1, d2), k
        assert all(torch.equal(i1[key], i2[key]) for key in i1), k
        _same_state(serial, par, k)
        if k in (4, 9):
            _equal(serial.reset(env_index=[0, 17, 49]), par.reset(env_index=[0, 17, 49]), k)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one numba thread only")
def test_parallel_numbers_do_not_depend_on_the_thread_count():
    outs = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        try:
            env = make_env(EnvConfig(task="keep_away", batch_size=40, seed=8))
            env.parallel = True
            g = torch.Generator().manual_seed(2)
            outs.append([env.reset()] + [env.step(_act(env, g))[0] for _ in range(6)])
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for k, (o1, o2) in enumerate(zip(*outs)):
        _equal(o1, o2, k)


def test_parallel_is_the_default_from_parallel_min_batch():
    from owc_sim.core.env import PARALLEL_MIN_BATCH
    small = make_env(EnvConfig(batch_size=PARALLEL_MIN_BATCH - 1))
    big = make_env(EnvConfig(batch_size=PARALLEL_MIN_BATCH))
    assert small.backend.name == big.backend.name == "numba" and not small.parallel
    assert big.parallel == (kernels.num_threads() > 1)


def _tensors(out):
    """Every tensor of a reset (Observation) or step (obs, reward, done, info) result."""
    if not isinstance(out, tuple):
        return list(out.to_dict().values())
    obs, rew, done, info = out
    return list(obs.to_dict().values()) + [rew, done] + list(info.values())


@pytest.mark.parametrize("batch, parallel", [(1, False), (700, False), (700, True)])
def test_returned_tensors_are_never_overwritten(batch, parallel, block_size):
    # Kept results must keep their values while later steps write into ring buffers that
    # share their history slots, and while blocks are recycled (B = 700: few steps a block).
    env = make_env(EnvConfig(task="predator_prey", batch_size=batch, max_steps=5))
    env.parallel = parallel
    g = torch.Generator().manual_seed(0)
    kept = [_tensors(env.reset())]
    world_pos = env.world.pos
    world_copy = world_pos.clone()
    for k in range(300):  # several output blocks, recycled ones included
        out = env.step(_act(env, g))
        if k % 37 == 0:
            kept.append(_tensors(out))
        if bool(out[2].all()):
            out = env.reset()
            if k % 41 == 0:
                kept.append(_tensors(out))
        if k == 150:
            snap = [[t.clone() for t in ts] for ts in kept]
            n_kept = len(kept)
    assert torch.equal(world_pos, world_copy)  # a held world tensor keeps its values
    for ts, ref in zip(kept[:n_kept], snap):
        assert all(torch.equal(t, r) for t, r in zip(ts, ref))


def test_world_state_writes_reach_the_numba_step():
    env = make_env(EnvConfig(task="simple_spread", batch_size=2))
    env.reset()
    env.world.pos[0, 0] = torch.tensor([0.5, 0.5])  # in place, as with a plain tensor
    env.world.view_dir = torch.zeros(2, 3)           # replaced
    obs, _, _, _ = env.step(torch.zeros(2, 3, 2))
    assert obs.pos[0, 0].tolist() == [0.5, 0.5]
    assert obs.view_dir.abs().max() == 0.0


def test_output_blocks_are_recycled_when_nothing_holds_them(monkeypatch):
    # A training loop that copies each result and drops it must not allocate without bound:
    # the pool writes into a retired block again once no tensor of it is referenced.
    allocs = []
    real = outputs.OutputPool._alloc
    monkeypatch.setattr(outputs.OutputPool, "_alloc",
                        lambda self: allocs.append(1) or real(self))
    env = make_env(EnvConfig(task="simple_spread", batch_size=64, max_steps=20))
    g = torch.Generator().manual_seed(0)
    env.reset()
    kept = None
    for k in range(400):  # ~40 blocks' worth of steps
        obs, _, done, _ = env.step(_act(env, g))
        if k == 10:
            kept = obs.scans  # one held observation keeps its block alive, and only it
        if bool(done.all()):
            env.reset()
    assert env.backend.pool.k < 400 // 10
    assert len(allocs) <= 4, len(allocs)
    assert kept is not None and kept.shape[2] == env.cfg.history


@numba.njit
def _bump_reward_envs(b0, b1, pos, contact, ever, kk, cover_threshold, collision_penalty,
                      reward, success, metric, flag):
    """_Bumps.reward / info as a kernel (kernels.REWARD_ARGS)."""
    for b in range(b0, b1):
        total = 0
        for i in range(contact.shape[1]):
            c = 0
            for m in range(contact.shape[2]):
                if contact[b, i, m]:
                    c += 1
            reward[kk, b, i] = -np.float32(c)
            total += c
        ever[b] = ever[b] or total > 0
        success[kk, b] = np.float32(0.0) if ever[b] else np.float32(1.0)
        metric[kk, b], flag[kk, b] = np.float32(total), ever[b]


def test_a_new_task_is_one_class_and_its_kernel(monkeypatch):
    # A task declares its reward once per backend, side by side, and registers nothing in
    # kernels.py: the fused step calls whatever kernel the scenario names (TaskKernels). This
    # one (simple_spread's world) costs each agent one per entity it touches and fills every
    # info field the kernels have (success, metric, flag).
    from owc_sim.core.scenarios import SCENARIOS, SimpleSpread

    class _Bumps(SimpleSpread):
        INFO = {"bumped": "flag", "success": "success", "bumps": "metric"}
        reward_envs = staticmethod(_bump_reward_envs)

        def reward(self, world):
            return -world.contact.sum(-1).to(torch.float32)

        def info(self, world):
            total = world.contact.sum((1, 2))
            self.ever = self.ever | (total > 0)
            return {"bumped": self.ever.clone(), "success": (~self.ever).to(torch.float32),
                    "bumps": total.to(torch.float32)}

    monkeypatch.setitem(SCENARIOS, "simple_spread", _Bumps)
    fused, ref = _pair("simple_spread", "owc", {}, batch=6, other="stages", n_agents=5)
    assert isinstance(fused.scenario, _Bumps) and isinstance(ref.scenario, _Bumps)
    g = torch.Generator().manual_seed(4)
    _equal(fused.reset(), ref.reset(), "reset")
    crowd = (torch.rand(6, 5, 2, generator=g) - 0.5) * 0.4  # overlapping agents
    _equal(fused.reset_world_at(None, agent_pos=crowd), ref.reset_world_at(None, agent_pos=crowd),
           "crowd")
    bumped = 0
    for k in range(4):
        act = _act(fused, g)
        act[..., 1] = 0.0  # turn only: no trig in the positions, so bit for bit
        o1, r1, d1, i1 = fused.step(act)
        o2, r2, d2, i2 = ref.step(act)
        _equal(o1, o2, k)
        assert torch.equal(r1, r2) and torch.equal(d1, d2), k
        assert i1.keys() == i2.keys() == _Bumps.INFO.keys(), k
        assert all(i1[key].dtype == i2[key].dtype and torch.equal(i1[key], i2[key])
                   for key in i1), k
        _same_state(fused, ref, k)
        bumped += int(i1["bumps"].sum())
    assert bumped > 0  # the crowd did touch
