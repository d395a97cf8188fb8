"""owc_policy.learning: pure torch learning core (no ROS).

    from owc_policy.learning import load_policy
    policy = load_policy("ros2_ws/src/owc_policy/checkpoints/simple_spread_maddpg_owc_vc")
    action = policy.act(obs, deterministic=True)      # [B, A, 2] = (theta abs rad, s m)
    action = policy.act(obs_one_robot, agents=[k])     # policy node: A axis = robot k only
    policy.reset()                                     # new episode (R-MADDPG state)

Modules: config (TrainConfig), features, networks, vc (f / g, 36-angle search), policy
(Policy.act), replay, fg_train (f / g updates and g's labels), learners, checkpoint (save /
load / load_policy / export), train and evaluate (CLIs: python -m owc_policy.learning.train /
.evaluate).
"""
from .checkpoint import CheckpointError, load_policy
from .config import TrainConfig
from .policy import Policy

__all__ = ["CheckpointError", "Policy", "TrainConfig", "load_policy"]
