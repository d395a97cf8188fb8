"""ddpg_critic_state: DDPG's decentralised critic on the true state and the agent's own action."""
import pytest
import torch

from owc_policy.learning import checkpoint as ckpt
from owc_policy.learning.actions import critic_action
from owc_policy.learning.config import TrainConfig
from learning_helpers import SMALL, fill_episode, small_learner


def _state_and_act(env, pol, seed=1):
    gen = torch.Generator().manual_seed(seed)
    a = env.n_agents
    state = torch.rand(5, env.state_dim, generator=gen)
    th = torch.rand(5, a, generator=gen) * 6.28 - 3.14
    s = torch.rand(5, a, generator=gen) * pol.max_dist
    vd = torch.rand(5, a, generator=gen) * 6.28 - 3.14
    return state, th, s, vd


def test_each_agents_q_reads_the_state_and_its_own_action_only():
    _, env, pol, learner = small_learner(algo="ddpg", method="base", ddpg_critic_state=True)
    assert learner.state_critic
    team, a, e = pol.teams[0], env.n_agents, env.n_entities
    assert team.critic.mlp.layers[0].in_features == env.state_dim + 5 + e * 3 + a
    state, th, s, vd = _state_and_act(env, pol)
    s = s.requires_grad_(True)
    cin = learner._critic_in(team, None, state, critic_action(th, s, pol.max_dist, vd))
    assert cin.shape == (5, a, env.state_dim + 5 + e * 3 + a)
    assert torch.equal(cin[:, 1, :env.state_dim], state)
    assert torch.equal(cin[:, 2, -a:], torch.eye(a)[2].expand(5, a))
    # agent 1's row: its own distance to every entity moves with its own s, not with another's
    cin[:, 1].sum().backward()
    assert (s.grad[:, 1] != 0).all() and (s.grad[:, [0, 2]] == 0).all()
    th2 = th.clone()
    th2[:, 0] += 1.0                                    # a teammate turns: my row is unchanged
    cin2 = learner._critic_in(team, None, state, critic_action(th2, s, pol.max_dist, vd))
    assert torch.equal(cin2[:, 1], cin[:, 1]) and not torch.equal(cin2[:, 0], cin[:, 0])


@pytest.mark.parametrize("method", ["vc", "base"])
def test_the_encoder_learns_through_the_actor_and_the_critic_updates(method):
    _, env, pol, learner = small_learner(algo="ddpg", method=method, ddpg_critic_state=True)
    for _ in range(4):
        fill_episode(env, pol, learner)
    team = pol.teams[0]
    enc0 = [p.clone() for p in team.encoder.parameters()]
    crit0 = [p.clone() for p in team.critic.parameters()]
    stats = learner.update()  # n_updates 0: critic and actor
    assert torch.isfinite(torch.tensor(stats["critic_loss0"]))
    assert any(not torch.equal(x, y) for x, y in zip(crit0, team.critic.parameters()))
    assert any(not torch.equal(x, y) for x, y in zip(enc0, team.encoder.parameters()))
    # the critic's optimiser holds no encoder weight (the state critic never reads a scan)
    held = {id(p) for g in learner.critic_opts[0].param_groups for p in g["params"]}
    assert not held & {id(p) for p in team.encoder.parameters()}


@pytest.mark.parametrize("kw, word", [(dict(algo="maddpg"), "--algo maddpg"),
                                      (dict(algo="ddpg", ddpg_critic_comm=True),
                                       "--ddpg-critic-comm True"),
                                      (dict(algo="ddpg", world_frame_actions=False),
                                       "--world-frame-actions False")])
def test_bad_combinations_are_refused(kw, word):
    with pytest.raises(ValueError, match=word):
        TrainConfig(**SMALL, ddpg_critic_state=True, **kw)


def test_old_checkpoints_read_false_and_a_mismatch_is_refused():
    assert TrainConfig().ddpg_critic_state is False
    cfg = TrainConfig(**SMALL, algo="ddpg", ddpg_critic_state=True)
    d = {**cfg.__dict__}
    del d["ddpg_critic_state"]                          # as written before the field
    assert TrainConfig.from_dict(d).ddpg_critic_state is False
    with pytest.raises(ckpt.CheckpointError, match="ddpg_critic_state: checkpoint True"):
        ckpt.check_config(cfg, TrainConfig(**SMALL, algo="ddpg"))
