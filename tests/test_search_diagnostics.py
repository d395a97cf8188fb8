"""benchmarks/search_diagnostics.py scores every mode on the checkpoints it is meant for,
including a g that takes the candidate angle (g_theta_input, today's default), and the oracle
mode is what its name promises: the chosen direction is the assigned landmark's bearing."""
import sys
from pathlib import Path

import pytest
import torch

from owc_policy.learning.config import TrainConfig
from owc_policy.learning.evaluate import env_config
from owc_policy.learning.features import EnvSpec
from owc_policy.learning.policy import Policy
from owc_sim.core import make_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import search_diagnostics  # noqa: E402


@pytest.mark.parametrize("theta_input", [True, False])
def test_every_mode_runs_and_the_oracle_faces_the_assigned_landmark(theta_input):
    torch.manual_seed(0)
    cfg = TrainConfig(mlp_hidden=32, fg_hidden=32, conv_filters=8, max_steps=4,
                      g_theta_input=theta_input, g_cone_deg=30 if theta_input else None)
    pol = Policy(cfg, EnvSpec.from_env(make_env(env_config(cfg, 2, 0)))).eval()
    got = {m: search_diagnostics.run(pol, cfg, m, episodes=6, seed=1)
           for m in search_diagnostics.MODES}
    for r in got.values():
        assert 0.0 <= r["success"] <= 100.0 and 0.0 <= r["landmark_in_view"] <= 100.0
    # 36 candidates, 10 deg apart: the oracle turns within half a bin of the bearing
    assert got["oracle"]["median_error_deg"] <= 5.0
    assert got["oracle"]["landmark_in_view"] == 100.0
    assert got["search"]["median_error_deg"] > got["oracle"]["median_error_deg"]


def test_relabel_probe_collects_every_candidates_true_view():
    import f_relabel_probe
    torch.manual_seed(0)
    cfg = TrainConfig(mlp_hidden=32, fg_hidden=32, conv_filters=8, max_steps=3)
    env = make_env(env_config(cfg, 2, 0))
    pol = Policy(cfg, EnvSpec.from_env(env)).eval()
    x, y = f_relabel_probe.collect(pol, cfg, episodes=5, seed=3)
    rows = 5 * env.n_agents * cfg.max_steps                  # one per agent-step
    assert x.shape[0] == rows and y.shape == (rows, cfg.n_directions, env.n_entities)
    assert set(y.unique().tolist()) <= {0.0, 1.0} and 0 < y.mean() < 1
    per = y.reshape(cfg.max_steps, 5, env.n_agents, cfg.n_directions, env.n_entities)
    for i in range(env.n_agents):                            # an agent never sees itself
        assert per[:, :, i, :, i].sum() == 0
    assert 0.0 <= f_relabel_probe.agreement(pol.teams[0].f, x, y) <= 1.0


@pytest.mark.parametrize("theta_input", [True, False])
def test_soft_view_is_the_search_when_f_is_certain(theta_input):
    """soft_view feeds g f's probabilities; where f is sure of every bit (probabilities 0 / 1)
    they are the binarised views, so it must choose exactly what the shipped search chooses."""
    torch.manual_seed(0)
    cfg = TrainConfig(mlp_hidden=32, fg_hidden=32, conv_filters=8, max_steps=4,
                      g_theta_input=theta_input, g_cone_deg=30 if theta_input else None)
    pol = Policy(cfg, EnvSpec.from_env(make_env(env_config(cfg, 2, 0)))).eval()
    last = pol.teams[0].f.mlp.layers[-1]
    with torch.no_grad():        # a constant, saturated f: some bits surely 1, the rest 0
        last.weight.zero_()
        last.bias.copy_(torch.where(torch.rand(last.bias.shape) < 0.4, 60.0, -60.0))
    got = {m: search_diagnostics.run(pol, cfg, m, episodes=6, seed=1)
           for m in ("search", "soft_view")}
    assert got["soft_view"] == got["search"]
