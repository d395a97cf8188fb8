"""PettingZoo ParallelEnv wrapper passes the PettingZoo parallel API test."""
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from owc_sim.core.pettingzoo_env import parallel_env


@pytest.mark.parametrize("scan_dtype", ["float32", "uint8"])
def test_parallel_api(scan_dtype):
    env = parallel_env(task="predator_prey", scan_width=16, max_steps=5, scan_dtype=scan_dtype)
    parallel_api_test(env, num_cycles=12)
    obs, _ = env.reset(seed=0)
    assert obs["agent_0"]["scans"].dtype == np.dtype(scan_dtype)
    assert env.observation_space("agent_0").contains(obs["agent_0"])


def test_episode_and_spaces():
    env = parallel_env(task="simple_spread", max_steps=3)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"agent_0", "agent_1", "agent_2"}
    assert env.observation_space("agent_0").contains(obs["agent_0"])
    steps = 0
    while env.agents:
        acts = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        steps += 1
    assert steps == 3 and all(trunc.values()) and "covered_fraction" in info["agent_0"]


def test_mpe_options_render_and_end_of_episode():
    env = parallel_env(task="simple_spread", max_cycles=2, render_mode="rgb_array",
                       scan_width=16)
    assert env.render_mode == "rgb_array" and env.cfg.max_steps == 2
    env.reset(seed=1)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    for _ in range(2):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=1)
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({"agent_9": np.zeros(2, np.float32)})
    with pytest.raises(ValueError, match="finite"):
        env.step({"agent_0": np.array([np.nan, 0.1], np.float32)})
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="human")
    assert parallel_env(scan_width=16).render() is None


def test_inside_supersuit_vector_wrappers():
    ss = pytest.importorskip("supersuit")
    env = parallel_env(task="simple_spread", max_steps=4, scan_width=16)
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0,
                                 base_class="gymnasium")
    obs, _ = venv.reset(seed=0)
    n = 2 * len(env.possible_agents)  # 2 copies x 3 agents, stacked on the first axis
    assert obs["scans"].shape == (n, env.cfg.history, 16, 3)
    for _ in range(6):  # crosses an episode end: the vector env resets itself
        acts = np.stack([env.action_space("agent_0").sample() for _ in range(n)])
        obs, rew, term, trunc, _ = venv.step(acts)
        assert rew.shape == (n,) and np.isfinite(rew).all()
    venv.close()
