"""TrainConfig.vc_memory: f / g read the inputs of steps t, t-T, t-2T, ..; what the policy
builds while acting is what the trainer rebuilds from the replay."""
import pytest
import torch

from owc_policy.learning import checkpoint as ckpt
from owc_policy.learning import policy as policy_mod
from owc_policy.learning.config import TrainConfig
from owc_policy.learning.evaluate import env_config
from owc_policy.learning.features import EnvSpec, obs_vectors, with_memory
from owc_policy.learning.learners import make_learner, record_step
from owc_policy.learning.policy import Policy
from owc_policy.learning.replay import ReplayBuffer
from owc_policy.learning.train import train
from owc_sim.core import make_env

TINY = dict(mlp_hidden=32, fg_hidden=32, conv_filters=8, num_envs=4, steps=160,
            learning_starts=40, batch_size=16, fg_batch_size=16, log_every=40, save_every=80,
            progress=False, buffer_size=2000)


def test_with_memory_zeroes_slots_before_the_episode_and_flags_them():
    cur = torch.ones(2, 3, 4)
    past = [torch.full((2, 3, 4), 2.0), torch.full((2, 3, 4), 3.0)]
    valid = torch.tensor([[True, False], [True, True]])
    out = with_memory(cur, past, valid)
    assert out.shape == (2, 3, 3 * 4 + 2)
    assert torch.equal(out[0, :, 4:8], torch.full((3, 4), 2.0))
    assert torch.equal(out[0, :, 8:12], torch.zeros(3, 4))        # env 0: t - 2T not in it
    assert torch.equal(out[1, :, 8:12], torch.full((3, 4), 3.0))
    assert torch.equal(out[0, :, -2:], torch.tensor([[1.0, 0.0]] * 3))
    with pytest.raises(ValueError, match="validity"):
        with_memory(cur, past[:1], valid)


def test_replay_back_stays_in_the_episode_and_in_the_buffer():
    buf = ReplayBuffer(capacity_transitions=8, num_envs=1)              # 8 rows
    for step in list(range(5)) + list(range(5)):                        # two episodes
        buf.data.setdefault("steps", torch.zeros(buf.rows, 1, dtype=torch.long))
        buf.data["steps"][buf.ptr] = step
        buf.ptr, buf.size = (buf.ptr + 1) % buf.rows, min(buf.size + 1, buf.rows)
    # rows 0..7 now hold steps 3 4 | 2 3 4 | 0 1 2: rows 5 6 7 0 1 are the 2nd episode, the
    # 1st episode's steps 0, 1 (rows 0, 1) are overwritten; the oldest row is 2
    env = torch.zeros(3, dtype=torch.long)
    row = torch.tensor([1, 0, 4])            # steps 4 (2nd episode), 3, 4 (1st episode)
    prow, ok = buf.back(row, env, 3)
    assert prow.tolist() == [6, 5, 1]
    assert ok.tolist() == [True, True, False]  # row 1 of the 1st episode is overwritten
    assert buf.back(row, env, 5)[1].tolist() == [False, False, False]


def rollout(cfg: TrainConfig, iterations: int, monkeypatch):
    """Act and record like train.py; return the buffer, the learner, what f / g were given
    per recorded buffer row ({row: (hist [B*A, D], hist_g)}) and the policy."""
    env = make_env(env_config(cfg, cfg.num_envs, cfg.seed))
    env.parallel = False
    spec = EnvSpec.from_env(env)
    pol = Policy(cfg, spec)
    learner = make_learner(cfg, spec, pol, torch.Generator().manual_seed(0))
    seen = []
    real = policy_mod.search

    def spy(f, g, hist, hist_g, **kw):
        seen.append((hist.clone(), hist_g.clone()))
        return real(f, g, hist, hist_g, **kw)

    monkeypatch.setattr(policy_mod, "search", spy)
    given = {}
    obs, state = env.reset(), env.state()
    pol.reset()
    prev = torch.full((cfg.num_envs, spec.n_agents), float("nan"))
    for _ in range(iterations):
        row0 = learner.buffer.ptr
        action, info = pol.act(obs, deterministic=False, vc_random_prob=0.3,
                               generator=torch.Generator().manual_seed(1), return_info=True)
        n_seen = len(seen)
        nxt, reward, done, _ = env.step(action)
        nstate = env.state()
        record_step(learner, pol, obs, info, reward, prev, done, state, nxt, nstate)
        given[row0] = seen[n_seen - 1]
        if len(seen) > n_seen:                      # the final row's act (episode end)
            given[(row0 + 1) % learner.buffer.rows] = seen[-1]
        prev = reward
        if bool(done.any()):
            obs, state = env.reset(), env.state()
            pol.reset()
            prev = torch.full_like(prev, float("nan"))
        else:
            obs, state = nxt, nstate
    return learner, given, pol


def test_act_time_memory_is_what_the_trainer_rebuilds(monkeypatch):
    cfg = TrainConfig(**TINY, vc_memory=3, seed=2)
    learner, given, pol = rollout(cfg, 30, monkeypatch)   # 1.5 episodes: both boundaries
    buf, b, a = learner.buffer, cfg.num_envs, pol.spec.n_agents
    t = pol.spec.history
    assert pol.teams[0].f.mlp.layers[0].in_features == given[0][0].shape[-1]
    checked = 0
    for r, (hist_act, hist_g_act) in given.items():
        row, env = torch.full((b,), r), torch.arange(b)
        o = buf.obs(row, env)
        _, st, cm = obs_vectors(o, None, a)
        sel = pol.teams[0].agents
        h, hg = pol.vc_inputs(st[:, sel], cm[:, sel], sel, o.scans[:, sel])
        h, hg = learner.fg.memory_inputs(learner.fg.memory_rows(buf, row, env), sel, h, hg)
        assert torch.allclose(h.reshape(b * a, -1), hist_act, atol=1e-5), r
        assert torch.allclose(hg.reshape(b * a, -1), hist_g_act, atol=1e-5), r
        steps = int(buf.data["steps"][r, 0])
        flags = h[0, 0, -2:]
        assert flags.tolist() == [float(steps >= t), float(steps >= 2 * t)]
        checked += 1
    assert checked == 31                       # 30 steps and the first episode's final row
    assert learner.fg.update(buf)["f_loss0"] > 0


def test_two_vc_teams_read_the_older_rows_once_per_update(monkeypatch):
    """predator_prey with vc on both teams: f / g of both train with memory, and the older
    replay rows are read (ReplayBuffer.back) vc_memory - 1 times per update, not per team."""
    cfg = TrainConfig(**TINY, task="predator_prey", vc_memory=3)
    learner, _, pol = rollout(cfg, 12, monkeypatch)
    assert [t.method for t in pol.teams] == ["vc", "vc"]
    calls = []
    real = ReplayBuffer.back
    monkeypatch.setattr(ReplayBuffer, "back",
                        lambda self, *a: calls.append(a[-1]) or real(self, *a))
    out = learner.fg.update(learner.buffer)
    t = pol.spec.history
    assert calls == [t, 2 * t]
    assert out["f_loss0"] > 0 and out["f_loss1"] > 0


def test_memory_is_kept_across_an_evaluation_mid_episode(tmp_path):
    # train.py evaluates every 20 env steps = 5 steps into an episode; the evaluation resets
    # the policy, and training must go on with its own memory (Policy.remember raises when
    # the step counts are ahead of the kept inputs)
    out = train(TrainConfig(**TINY, vc_memory=2, eval_every=20, eval_episodes=4,
                            runs_dir=str(tmp_path)), final_eval_episodes=8)
    assert out["updates"] > 0
    pol = ckpt.load_policy(tmp_path / out["run"] / "checkpoint")
    assert pol.cfg.vc_memory == 2
    d = pol.spec
    one = d.state_dim + d.comm_dim + d.bearing_dim                    # f_scan_bearings
    assert pol.teams[0].f.mlp.layers[0].in_features == 2 * one + 1


def test_one_policy_per_robot_keeps_the_memory_of_the_batched_one():
    """The policy node's path: each robot has its own Policy acting on its own rows
    (agents=[k]); over 12 steps (both older slots filled) it turns and moves exactly as
    the batched policy does."""
    import copy
    from dataclasses import fields
    cfg = TrainConfig(**TINY, vc_memory=3)
    env = make_env(env_config(cfg, 2, 5))
    env.parallel = False
    pol = Policy(cfg, EnvSpec.from_env(env))
    robots = [copy.deepcopy(pol) for _ in range(3)]
    obs = env.reset()
    for p in [pol] + robots:
        p.reset()
    for _ in range(12):
        full = pol.act(obs)
        for k, rp in enumerate(robots):
            mine = type(obs)(**{f.name: getattr(obs, f.name)[:, k:k + 1] for f in fields(obs)})
            assert torch.allclose(rp.act(mine, agents=[k])[:, 0], full[:, k], atol=1e-5)
        obs = env.step(full)[0]
    assert len(pol.vc_past[(0, (0, 1, 2))]) == 2 * pol.spec.history


def test_policy_refuses_memory_it_was_not_given():
    cfg = TrainConfig(**TINY, vc_memory=2)
    env = make_env(env_config(cfg, 2, 0))
    pol = Policy(cfg, EnvSpec.from_env(env))
    obs = env.reset()
    pol.reset()
    pol.act(obs)
    pol.steps = torch.full((2,), 5)                 # counts say 5 steps, memory holds one
    with pytest.raises(RuntimeError, match="reset"):
        pol.act(obs)


@pytest.mark.parametrize("bad", [dict(vc_memory=0), dict(vc_memory=2, f_theta_input=True)])
def test_config_refuses_a_bad_memory(bad):
    with pytest.raises(ValueError, match="vc-memory"):
        TrainConfig(**bad)
