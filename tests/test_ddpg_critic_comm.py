"""ddpg_critic_comm: DDPG's decentralised critic with or without the messages in its input."""
import pytest
import torch

from owc_policy.learning import checkpoint as ckpt
from owc_policy.learning.config import TrainConfig
from test_learning_fixes import SMALL, _fill_episode, _learner


def _critic_in(learner, x, act):
    return learner._critic_in(learner.policy.teams[0], x, None, act)


@pytest.mark.parametrize("method", ["vc", "base"])
def test_critic_without_comm_ignores_the_messages(method):
    _, _, pol, learner = _learner(algo="ddpg", method=method, ddpg_critic_comm=False)
    _, _, pol_c, learner_c = _learner(algo="ddpg", method=method, ddpg_critic_comm=True)
    team, comm = pol.teams[0], pol.spec.comm_dim
    assert team.critic.mlp.layers[0].in_features == team.agent_dim - comm + 3
    assert pol_c.teams[0].critic.mlp.layers[0].in_features == team.agent_dim + 3
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(5, pol.spec.n_agents, team.agent_dim, generator=gen)
    act = torch.randn(5, pol.spec.n_agents, 3, generator=gen)
    other = x.clone()
    other[..., -comm:] += 1.0                               # new messages, same scan and state
    assert torch.equal(_critic_in(learner, x, act), _critic_in(learner, other, act))
    assert torch.equal(_critic_in(learner, x, act)[..., :-3], x[..., :-comm])
    assert not torch.equal(_critic_in(learner_c, x, act), _critic_in(learner_c, other, act))
    other[..., -comm - 1] += 1.0                            # the state just before comm counts
    assert not torch.equal(_critic_in(learner, x, act), _critic_in(learner, other, act))


def test_ddpg_without_comm_critic_updates():
    _, env, pol, learner = _learner(algo="ddpg", method="vc", ddpg_critic_comm=False)
    for _ in range(4):
        _fill_episode(env, pol, learner)
    before = [p.clone() for p in pol.teams[0].critic.parameters()]
    stats = learner.update()
    assert stats is not None and torch.isfinite(torch.tensor(stats["critic_loss0"]))
    assert any(not torch.equal(a, b) for a, b in zip(before, pol.teams[0].critic.parameters()))


def test_old_checkpoints_read_comm_and_mismatch_is_refused(tmp_path):
    assert TrainConfig().ddpg_critic_comm is False          # the default since nocc was measured
    cfg = TrainConfig(**SMALL, algo="ddpg", ddpg_critic_comm=True)
    d = {**cfg.__dict__}
    del d["ddpg_critic_comm"]                               # as written before the field
    assert TrainConfig.from_dict(d).ddpg_critic_comm is True
    with pytest.raises(ckpt.CheckpointError, match="ddpg_critic_comm: checkpoint True"):
        ckpt.check_config(cfg, TrainConfig(**SMALL, algo="ddpg", ddpg_critic_comm=False))
    # the field shapes only DDPG's critic: a MADDPG checkpoint does not care
    ckpt.check_config(TrainConfig(**SMALL, ddpg_critic_comm=True), TrainConfig(**SMALL))
