"""Batched world: batch == env-by-env, seeding, partial reset, option validation."""
import math

import pytest
import torch

from owc_sim.core import BACKENDS, TASKS, EnvConfig, kernels, make_env


def _actions(env, steps, seed=3):
    g = torch.Generator().manual_seed(seed)
    b, a = env.batch_size, env.n_agents
    theta = torch.rand(steps, b, a, generator=g) * 2 * math.pi - math.pi
    s = torch.rand(steps, b, a, generator=g) * env.max_distance
    return torch.stack([theta, s], -1)


@pytest.mark.parametrize("task", TASKS)
def test_batched_step_equals_env_by_env(task):
    big = make_env(EnvConfig(task=task, batch_size=4, seed=1))
    big.reset()
    w = big.world
    a = big.n_agents
    singles = []
    for b in range(4):
        env = make_env(EnvConfig(task=task, batch_size=1, seed=99))
        env.reset()
        env.reset_world_at(0, agent_pos=w.pos[b, :a], agent_dir=w.view_dir[b],
                           landmark_pos=w.pos[b, a:])
        singles.append(env)
    big.reset_world_at(None, agent_pos=w.pos[:, :a], agent_dir=w.view_dir,
                       landmark_pos=w.pos[:, a:])
    acts = _actions(big, 8)
    for k in range(8):
        obs, rew, done, info = big.step(acts[k])
        for b, env in enumerate(singles):
            o1, r1, d1, i1 = env.step(acts[k, b:b + 1])
            for name, value in o1.to_dict().items():
                assert torch.equal(getattr(obs, name)[b:b + 1], value), (k, b, name)
            assert torch.equal(rew[b:b + 1], r1)
            assert torch.equal(done[b:b + 1], d1)
            for key in info:
                assert torch.equal(info[key][b:b + 1], i1[key]), key


def test_seed_gives_identical_rollouts():
    def rollout(seed):
        env = make_env(EnvConfig(task="predator_prey", batch_size=3, seed=seed))
        out = [env.reset().scans]
        for act in _actions(env, 5):
            obs, rew, _, _ = env.step(act)
            out += [obs.scans, obs.pos, rew]
        return out
    a, b, c = rollout(0), rollout(0), rollout(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))


def test_explicit_generator_is_used():
    e1 = make_env(EnvConfig(batch_size=2), generator=torch.Generator().manual_seed(7))
    e2 = make_env(EnvConfig(batch_size=2, seed=123), generator=torch.Generator().manual_seed(7))
    assert torch.equal(e1.reset().pos, e2.reset().pos)


def test_reset_chosen_envs_and_done():
    env = make_env(EnvConfig(batch_size=3, max_steps=2))
    env.reset()
    before = env.world.pos.clone()
    acts = _actions(env, 2)
    env.step(acts[0])
    _, _, done, _ = env.step(acts[1])
    assert done.all()
    moved = env.world.pos.clone()
    obs = env.reset(env_index=[1])
    assert torch.equal(env.world.pos[0], moved[0]) and torch.equal(env.world.pos[2], moved[2])
    assert not torch.equal(env.world.pos[1], before[1])
    assert env.world.steps.tolist() == [2, 0, 2]
    # History of a reset env: T copies of the reset-time frame.
    assert torch.equal(obs.scans[1, :, 0], obs.scans[1, :, -1])


def test_shapes_and_contract_attributes():
    env = make_env(EnvConfig(task="predator_prey", batch_size=2, n_agents=3, scan_width=16))
    obs = env.reset()
    a, m = env.n_agents, env.n_entities
    assert (a, m) == (4, 6) and env.is_adversary.tolist() == [False] * 3 + [True]
    assert env.entity_names[3] == "adversary_0" and env.palette.shape == (m, 3)
    assert torch.all(env.max_distance[3] > env.max_distance[0])
    assert obs.scans.shape == (2, a, 3, 16, 3) and obs.topology.shape == (2, a, 3, a, m)
    assert obs.heard.shape == (2, a, 3, a) and obs.comm_pos.shape == (2, a, 3, a, 2)
    assert torch.all(torch.round(env.palette * 255) == env.palette * 255 / 51 * 51)
    assert torch.all(torch.remainder(torch.round(env.palette * 255), 51) == 0)
    # the adversary neither sends nor receives
    heard = env.owc_links()
    assert not heard[:, 3, :3].any() and not heard[:, :3, 3].any()


def test_agents_stay_in_field_and_do_not_overlap():
    env = make_env(EnvConfig(task="predator_prey", batch_size=16))
    env.reset()
    for act in _actions(env, 10):
        env.step(act)
        pos, r = env.world.pos, env.world.radius
        assert pos[:, :env.n_agents].abs().max() <= 1.0
        d = torch.cdist(pos, pos)
        overlap = (r[:, None] + r[None, :]) - d
        overlap.diagonal(dim1=1, dim2=2).fill_(-1)
        overlap[:, env.n_agents:, env.n_agents:] = -1  # fixed obstacles may overlap each other
        assert overlap.max() < 0.02


@pytest.mark.parametrize("bad, field", [
    (dict(task="simple_tag"), "task"), (dict(comm="radio"), "comm"),
    (dict(fov_deg=0.0), "fov_deg"), (dict(fov_deg=-5.0), "fov_deg"),
    (dict(fov_deg=400.0), "fov_deg"), (dict(n_agents=0), "n_agents"),
    (dict(scan_width=0), "scan_width"), (dict(batch_size=0), "batch_size"),
    (dict(owc_ber=2.0), "owc_ber"), (dict(max_distance=-1.0), "max_distance")])
def test_bad_options_raise(bad, field):
    with pytest.raises(ValueError, match=field):
        EnvConfig(**bad)


def test_unknown_option_raises():
    with pytest.raises(ValueError, match="unknown option"):
        EnvConfig.from_dict({"task": "simple_spread", "fov": 90})
    with pytest.raises(ValueError, match="action shape"):
        make_env(EnvConfig()).step(torch.zeros(1, 2, 2))


@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_of_chosen_envs_leaves_the_others_alone(backend):
    """Resetting env 0 must not nudge envs 1..3, even when they hold residual overlaps."""
    env = make_env(EnvConfig(task="simple_spread", batch_size=4, n_agents=3, comm="owc",
                             seed=3), backend=_available(backend))
    env.reset()
    # Envs 1..3 hold overlapping agents (explicit placement does not separate them).
    env.reset_world_at([1, 2, 3], agent_pos=[[0.0, 0.0], [0.05, 0.0], [0.0, 0.05]])
    before = env.world.pos.clone()
    env.reset(env_index=[0])
    after = env.world.pos
    assert torch.equal(after[1:], before[1:])
    assert not torch.equal(after[0], before[0])


def _available(backend):
    if backend == "numba" and not kernels.HAVE_NUMBA:
        pytest.skip("numba not installed")
    return backend


def test_backend_is_chosen_once_and_a_new_name_raises(monkeypatch):
    auto = make_env(EnvConfig())
    assert auto.backend.name == ("numba" if kernels.HAVE_NUMBA else "torch")
    assert make_env(EnvConfig(), backend="torch").backend.name == "torch"
    allowed = r"is invalid: allowed one of \('auto', 'numba', 'torch'\)"
    for bad in ("cuda_graph", "Torch", "", None):
        with pytest.raises(ValueError, match=f"backend={bad!r} " + allowed):
            make_env(EnvConfig(), backend=bad)
    # numba asked for where it cannot run is an error, not a silent fallback to torch
    monkeypatch.setattr(kernels, "HAVE_NUMBA", False)
    with pytest.raises(ValueError, match="backend='numba' cannot run here"):
        make_env(EnvConfig(), backend="numba")
    assert make_env(EnvConfig()).backend.name == "torch"
