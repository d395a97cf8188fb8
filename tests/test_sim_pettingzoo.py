"""PettingZoo ParallelEnv wrapper passes the PettingZoo parallel API test."""
from pettingzoo.test import parallel_api_test

from owc_sim.core.pettingzoo_env import parallel_env


def test_parallel_api():
    env = parallel_env(task="predator_prey", scan_width=16, max_steps=5)
    parallel_api_test(env, num_cycles=12)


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
