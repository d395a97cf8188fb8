"""owc_policy.learning.ppo (MARL-TRANS): the value function of TrainConfig.ppo_value on a
rollout of the real env, ReturnNorm, and checkpoints written before ppo_value existed."""
import json

import pytest
import torch

from owc_policy.learning import checkpoint as ckpt
from owc_policy.learning.config import TrainConfig
from owc_policy.learning.evaluate import env_config
from owc_policy.learning.features import EnvSpec
from owc_policy.learning.fg_train import params_of
from owc_policy.learning.learners import make_learner, record_step
from owc_policy.learning.actions import wrap
from owc_policy.learning.policy import Policy
from owc_policy.learning.ppo import ReturnNorm, state_value
from owc_policy.learning.train import train
from owc_sim.core import make_env

SMALL = dict(algo="marl_trans", method="base", comm="full", mlp_hidden=256, conv_filters=8,
             num_envs=8, ppo_minibatch=64, ppo_epochs=1, progress=False)


def rollout(cfg: TrainConfig):
    """(policy, learner) after one recorded episode of every env."""
    torch.manual_seed(0)
    env = make_env(env_config(cfg, cfg.num_envs, 0))
    env.parallel = False
    spec = EnvSpec.from_env(env)
    policy = Policy(cfg, spec)
    gen = torch.Generator().manual_seed(1)
    learner = make_learner(cfg, spec, policy, torch.Generator().manual_seed(2))
    obs, state = env.reset(), env.state()
    policy.reset()
    prev = torch.full((cfg.num_envs, spec.n_agents), float("nan"))
    for _ in range(cfg.max_steps):
        _, info = policy.act(obs, deterministic=False, generator=gen, return_info=True)
        action = torch.stack([wrap(obs.view_dir + info["theta_rel"]), info["s"]], -1)
        obs2, reward, done, _ = env.step(action)
        state2 = env.state()
        record_step(learner, policy, obs, info, reward, prev, done, state, obs2, state2)
        obs, state, prev = obs2, state2, reward
    assert bool(done.all()) and learner.rollout_len == cfg.max_steps
    return policy, learner


def gradient_norms(cfg: TrainConfig, updates: int):
    """(policy loss, value loss) gradient norms in the encoder, attention and actor weights,
    on a minibatch of a rollout, once the value has fitted its returns' scale."""
    policy, learner = rollout(cfg)
    team = policy.teams[0]
    for _ in range(updates):
        learner.update()
    rows = learner.buffer.last_rows(cfg.max_steps + 1)
    val, v_final = learner._values(0, team, rows[:-1], rows[-1])
    rew = learner.buffer.data["reward"][rows[:-1]]
    ret = torch.zeros_like(rew)                # discounted returns, about -10 to -18
    for t in reversed(range(cfg.max_steps)):
        ret[t] = rew[t] + cfg.gamma * (ret[t + 1] if t + 1 < cfg.max_steps else 0)
    target = learner.value_norm[0].normalize(ret) if cfg.ppo_value_norm else ret
    batch = learner._batch(team, rows[:-1], ret - val, target)
    lp, lv, _ = learner.losses(team, batch, torch.arange(64))
    params = params_of(team.encoder, team.attn, team.actor)

    def norm(loss):
        g = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
        return sum(float((t ** 2).sum()) for t in g if t is not None) ** 0.5
    return norm(lp), norm(0.5 * lv)


def test_value_gradient_no_longer_drowns_the_policy_gradient():
    # A value head sharing the encoder regresses returns of about -18 (simple_spread,
    # gamma 0.9): its gradient in the shared weights dwarfs the policy's, and one clip of
    # 0.5 over both scaled the policy gradient by ~0.005 (value 107-121 against policy
    # 0.14-0.24 at the first updates of MARL-TRANS Full base). MAPPO's state value is a
    # network of its own.
    p_shared, v_shared = gradient_norms(TrainConfig(**SMALL, ppo_value="shared",
                                                    ppo_value_norm=False), 3)
    assert v_shared > 5 * p_shared > 0      # the defect, as it was (3.8 against 0.27 here)
    p_state, v_state = gradient_norms(TrainConfig(**SMALL, ppo_value="state",
                                                  ppo_value_norm=True), 3)
    assert p_state > 0 and v_state == 0.0
    # normalised targets (ppo_value_norm) keep a shared head's gradient at the policy's scale
    p_norm, v_norm = gradient_norms(TrainConfig(**SMALL, ppo_value="shared",
                                                ppo_value_norm=True), 3)
    assert 0 < v_norm < p_norm              # 0.04 against 0.28 here


def test_state_value_reads_the_stored_state_and_bootstraps_the_time_limit():
    cfg = TrainConfig(**SMALL, ppo_value="state")
    policy, learner = rollout(cfg)
    team, d = policy.teams[0], learner.buffer.data
    rows = learner.buffer.last_rows(cfg.max_steps + 1)
    val, v_final = learner._values(0, team, rows[:-1], rows[-1])
    with torch.no_grad():
        want = state_value(team, d["state"][rows], d["steps"][rows], cfg.max_steps)
    assert val.shape == (cfg.max_steps, cfg.num_envs, 3)
    assert torch.allclose(val, want[:-1]) and torch.allclose(v_final, want[-1])
    assert int(d["steps"][rows[-1]].max()) == cfg.max_steps  # V(s_T) sees t / T = 1
    # acting records no value in this mode (it has no state); the learner computes them
    assert float(d["value"][rows].abs().max()) == 0.0
    # the value net is the team's critic: a policy-only export drops it
    assert all(".critic." in k for k in policy.state_dict() if k.startswith("teams.0.critic"))


def test_state_value_update_normalises_targets_and_resumes_its_statistics():
    cfg = TrainConfig(**SMALL, ppo_value="state", ppo_value_norm=True)
    policy, learner = rollout(cfg)
    out = learner.update()
    mean, std = learner.value_norm[0].stats()
    assert -40 < mean < -2 and 0.1 < std < 20  # simple_spread returns at gamma 0.9
    assert out["value_loss0"] < 10            # unit-scale targets
    saved = json.loads(json.dumps(learner.state_dict()["value_norm"]))
    _, fresh = rollout(cfg)
    fresh.load_state_dict({**learner.state_dict(), "value_norm": saved})
    assert fresh.value_norm[0].stats() == (mean, std)


def test_return_norm_tracks_mean_and_std():
    g = torch.Generator().manual_seed(0)
    n = ReturnNorm(beta=0.9)
    assert n.stats() == (0.0, 1.0)
    for _ in range(200):
        n.update(torch.randn(1000, generator=g) * 5 - 18)
    mean, std = n.stats()
    assert abs(mean + 18) < 0.3 and abs(std - 5) < 0.3
    x = torch.linspace(-30, 0, 3)
    assert torch.allclose(n.denormalize(n.normalize(x)), x, atol=1e-5)


def test_checkpoint_without_ppo_value_loads_with_the_shared_head(tmp_path):
    cfg = TrainConfig(**SMALL, ppo_value="shared")
    policy, _ = rollout(cfg)
    d = ckpt.save(tmp_path / "old", cfg, policy.spec, policy)
    blob = torch.load(d / ckpt.FILE, weights_only=False)
    old = json.loads(blob["config"])
    del old["ppo_value"], old["ppo_value_norm"]          # as written before 2026-12-24 #13
    blob["config"] = json.dumps(old)
    torch.save(blob, d / ckpt.FILE)
    loaded, _, _, _ = ckpt.load(d)
    assert loaded.ppo_value == "shared" and loaded.ppo_value_norm is False
    with pytest.raises(ckpt.CheckpointError, match="ppo_value"):
        ckpt.load(d, expected_cfg=TrainConfig(**SMALL, ppo_value="state"))
    # its value head regressed raw returns: a resume under today's default (normalised
    # targets) is refused, not silently switched; one that asks for raw targets goes on
    with pytest.raises(ckpt.CheckpointError, match="ppo_value_norm: checkpoint False"):
        ckpt.load(d, expected_cfg=TrainConfig(**SMALL))
    ckpt.load(d, expected_cfg=TrainConfig(**SMALL, ppo_value_norm=False))
    # ppo_value shapes only MARL-TRANS: an off-policy run trained with another value resumes
    mcfg = TrainConfig(**{**SMALL, "algo": "maddpg"})
    mpol = Policy(mcfg, policy.spec)
    ckpt.save(tmp_path / "m", TrainConfig(**{**SMALL, "algo": "maddpg", "ppo_value": "state",
                                             "ppo_value_norm": False}), policy.spec, mpol)
    assert ckpt.load(tmp_path / "m", expected_cfg=mcfg)[0].algo == "maddpg"


def test_metrics_noise_is_the_learned_policy_std(tmp_path):
    # MARL-TRANS explores with its own learned std, not the off-policy noise schedule
    cfg = TrainConfig(**{**SMALL, "mlp_hidden": 32}, steps=320, log_every=160,
                      save_every=320, eval_every=0, runs_dir=str(tmp_path))
    train(cfg, final_eval_episodes=0)
    last = (tmp_path / cfg.run_name / "metrics.csv").read_text().splitlines()[-1].split(",")
    policy = ckpt.load_policy(tmp_path / cfg.run_name / "checkpoint")
    std = float(policy.teams[0].log_std.detach().exp().mean())
    assert abs(float(last[6]) - std) < 1e-4 and abs(std - cfg.expl_noise_final) > 0.1
