"""A small off-policy learner on a tiny env, shared by the learner tests."""
import torch

from owc_policy.learning.config import TrainConfig
from owc_policy.learning.features import EnvSpec
from owc_policy.learning.learners import OffPolicyLearner, record_step
from owc_policy.learning.policy import Policy
from owc_sim.core import EnvConfig, make_env

SMALL = dict(mlp_hidden=32, fg_hidden=32, conv_filters=8, num_envs=4, batch_size=16,
             fg_batch_size=16, buffer_size=400, progress=False, max_steps=2)


def small_learner(**kw):
    """(cfg, env, policy, learner): TrainConfig(SMALL + kw) on a seeded env of num_envs."""
    cfg = TrainConfig(**{**SMALL, **kw})
    env = make_env(EnvConfig(batch_size=cfg.num_envs, max_steps=cfg.max_steps, seed=3))
    spec = EnvSpec.from_env(env)
    pol = Policy(cfg, spec)
    return cfg, env, pol, OffPolicyLearner(cfg, spec, pol, torch.Generator().manual_seed(0))


def fill_episode(env, pol, learner):
    """One 2-step episode of every env, recorded as train.py does (final row at the end)."""
    obs, state = env.reset(), env.state()
    prev = torch.full((env.batch_size, env.n_agents), float("nan"))
    last_pos = None
    for _ in range(env.cfg.max_steps):
        act, info = pol.act(obs, deterministic=False, return_info=True)
        nobs, r, done, _ = env.step(act)
        nstate = env.state()
        record_step(learner, pol, obs, info, r, prev, done, state, nobs, nstate)
        if done.all():
            last_pos = nobs.pos.clone()
        obs, state, prev = nobs, nstate, r
    return last_pos
