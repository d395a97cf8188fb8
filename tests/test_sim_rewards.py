"""Rewards and episode metrics against hand computation."""
import math

import torch

from owc_sim.core import EnvConfig, make_env


def test_simple_spread_reward_is_eq1():
    env = make_env(EnvConfig(task="simple_spread"))
    env.reset()
    agents = torch.tensor([[-0.5, -0.5], [0.5, 0.5], [0.5, -0.5]])
    lms = torch.tensor([[-0.45, -0.5], [0.0, 0.5], [0.9, 0.9]])
    env.reset_world_at(0, agent_pos=agents, agent_dir=[0.0, 0.0, 0.0], landmark_pos=lms)
    _, rew, _, info = env.step(torch.zeros(1, 3, 2))  # turn to 0, do not move
    by_hand = -(0.05 + 0.5 + math.hypot(0.4, 0.4))
    assert torch.allclose(rew, torch.full((1, 3), by_hand), atol=1e-6)
    assert torch.allclose(info["covered_fraction"], torch.tensor([1 / 3]))


def test_simple_spread_collision_penalty_and_move():
    """MPE's local term, when asked for (the default is the paper's eq. 1 without it)."""
    env = make_env(EnvConfig(task="simple_spread", collision_penalty=1.0))
    env.reset()
    lms = torch.tensor([[0.9, 0.9], [0.9, -0.9], [-0.9, 0.9]])
    env.reset_world_at(0, agent_pos=[[0.0, 0.0], [0.25, 0.0], [-0.8, -0.8]],
                       agent_dir=[0.0, 0.0, 0.0], landmark_pos=lms)
    act = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [math.pi / 2, 0.1]]])
    _, rew, _, _ = env.step(act)
    p = env.world.pos[0]
    d = torch.cdist(lms, p[:3]).min(-1).values.sum()
    assert torch.allclose(rew[0], -d - torch.tensor([1.0, 1.0, 0.0]), atol=1e-5)
    assert torch.allclose(p[2], torch.tensor([-0.8, -0.7]), atol=1e-6)  # moved 0.1 along +y
    assert torch.dist(p[0], p[1]) >= 0.3 - 1e-4  # contact resolved


def test_step_is_clamped_to_max_distance_and_field():
    env = make_env(EnvConfig(task="simple_spread"))
    env.reset()
    env.reset_world_at(0, agent_pos=[[0.95, 0.0], [0.0, 0.5], [0.0, -0.5]],
                       agent_dir=[0.0, 0.0, 0.0], landmark_pos=[[0.9, 0.9]] * 3)
    obs, _, _, _ = env.step(torch.tensor([[[0.0, 5.0], [3 * math.pi, 5.0], [0.0, -1.0]]]))
    assert torch.allclose(obs.pos[0, 0], torch.tensor([1.0, 0.0]))
    assert torch.allclose(obs.pos[0, 1], torch.tensor([-0.2, 0.5]), atol=1e-6)
    assert abs(float(obs.view_dir[0, 1]) + math.pi) < 1e-5  # 3 pi wraps to -pi
    assert torch.allclose(obs.pos[0, 2], torch.tensor([0.0, -0.5]))


def test_predator_prey_capture():
    env = make_env(EnvConfig(task="predator_prey", n_agents=2))
    env.reset()
    obst = [[0.9, 0.9], [-0.9, 0.9]]
    env.reset_world_at(0, agent_pos=[[0.0, 0.0], [-0.8, -0.8], [0.2, 0.0]],
                       agent_dir=[0.0, 0.0, 0.0], landmark_pos=obst)
    _, rew, _, info = env.step(torch.tensor([[[0.0, 0.1], [0.0, 0.0], [0.0, 0.0]]]))
    assert info["captured"].tolist() == [True] and info["success"].tolist() == [1.0]
    assert rew[0].tolist() == [10.0, 10.0, -10.0]
    _, _, _, info = env.step(torch.tensor([[[math.pi, 0.2], [0.0, 0.0], [0.0, 0.2]]]))
    assert info["captured"].tolist() == [True]  # captured stays true for the episode
    env.reset()
    assert not env.scenario.ever.any()


def test_keep_away_reached_and_rewards():
    env = make_env(EnvConfig(task="keep_away", n_agents=2))
    env.reset()
    env.reset_world_at(0, agent_pos=[[0.5, 0.5], [-0.5, 0.5], [0.0, -0.5]],
                       agent_dir=[0.0, 0.0, 0.0], landmark_pos=[[0.0, -0.35]])
    _, rew, _, info = env.step(torch.zeros(1, 3, 2))
    assert info["adversary_reached"].tolist() == [False] and info["success"].tolist() == [1.0]
    good = 0.15 - math.hypot(0.5, 0.85)
    assert torch.allclose(rew[0], torch.tensor([good, good, -0.15]), atol=1e-6)
    _, _, _, info = env.step(torch.tensor([[[0.0, 0.0], [0.0, 0.0], [math.pi / 2, 0.1]]]))
    assert info["adversary_reached"].tolist() == [True] and info["success"].tolist() == [0.0]
