"""fg_lstm_state: f and g read R-MADDPG's LSTM state h_{t-1}, the same h when acting and
when trained from the replay (what was trained is what runs)."""
import pytest
import torch

from owc_policy.learning.config import TrainConfig
from test_learning_fixes import SMALL, _fill_episode, _learner

H = 16  # lstm_hidden of these small nets


def _inputs_of(module, store):
    return module.register_forward_pre_hook(lambda _m, args: store.append(args[0].detach()))


def test_needs_rmaddpg_and_a_vc_team():
    for kw in ({"algo": "maddpg"}, {"algo": "rmaddpg", "method": "base"}):
        with pytest.raises(ValueError, match="fg-lstm-state"):
            TrainConfig(**{**SMALL, **kw, "fg_lstm_state": True})


def test_f_and_g_inputs_grow_by_the_lstm_state():
    sizes = {}
    for flag in (False, True):
        _, _, pol, _ = _learner(algo="rmaddpg", lstm_hidden=H, fg_lstm_state=flag)
        team = pol.teams[0]
        sizes[flag] = (team.f.mlp.layers[0].in_features, team.g.mlp.layers[0].in_features)
    assert sizes[True] == (sizes[False][0] + H, sizes[False][1] + H)


def test_acting_f_and_g_read_the_state_fed_to_the_lstm():
    cfg, env, pol, _ = _learner(algo="rmaddpg", lstm_hidden=H, fg_lstm_state=True)
    team = pol.teams[0]
    f_in, g_in = [], []
    hooks = [_inputs_of(team.f, f_in), _inputs_of(team.g.mlp.layers[0], g_in)]  # search: first_hist
    obs = env.reset()
    pol.reset()
    for step in range(2):
        f_in.clear(), g_in.clear()
        action, info = pol.act(obs, return_info=True)
        h_prev = info["rnn_in"][0][0].reshape(-1, H)     # [B * A, H], rows = all agents
        assert torch.equal(f_in[0][:, :H], h_prev)
        assert torch.equal(g_in[0][:, :H], h_prev)
        assert (h_prev.abs().sum() > 0) == (step > 0)   # zero at the start, then the LSTM's
        obs = env.step(action)[0]
    for h in hooks:
        h.remove()


def test_training_f_and_g_read_the_state_stored_with_the_row():
    cfg, env, pol, learner = _learner(algo="rmaddpg", lstm_hidden=H, fg_lstm_state=True)
    _fill_episode(env, pol, learner)
    _fill_episode(env, pol, learner)
    buf, team = learner.buffer, pol.teams[0]
    drawn, f_in, g_in = [], [], []
    sample = buf.sample_index
    buf.sample_index = lambda n: drawn.append(sample(n)) or drawn[-1]
    hooks = [_inputs_of(team.f, f_in), _inputs_of(team.g.mlp.layers[0], g_in)]
    learner.fg.update(buf)
    for h in hooks:
        h.remove()
    row, e, _ = drawn[0]
    stored = buf.get("h0", row, e)[:, team.agents].float().reshape(-1, H)
    assert stored.abs().sum() > 0                        # second steps carry a real state
    assert torch.equal(f_in[0][:, :H], stored)
    assert torch.equal(g_in[0][:, :H], stored)
