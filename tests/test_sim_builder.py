"""ObservationBuilder run per robot from env data reproduces the batched observation."""
import math

import pytest
import torch

from owc_sim.core import EnvConfig, ObservationBuilder, make_env


@pytest.mark.parametrize("task, comm", [("simple_spread", "owc"), ("predator_prey", "owc"),
                                        ("keep_away", "full"), ("simple_spread", "none")])
def test_builder_matches_env(task, comm):
    env = make_env(EnvConfig(task=task, comm=comm, batch_size=1, seed=4))
    a = env.n_agents
    builders = [ObservationBuilder(i, a, env.palette.numpy()) for i in range(a)]
    g = torch.Generator().manual_seed(0)
    obs = env.reset()
    for k in range(6):
        heard = obs.heard[0, :, -1]  # [A, A]
        for i, builder in enumerate(builders):
            msgs = [(j, obs.pos[0, j].numpy(), float(obs.view_dir[0, j]),
                     obs.self_topology[0, j].numpy()) for j in range(a) if heard[i, j]]
            mine = builder.update(obs.scans[0, i, -1].numpy(), obs.pos[0, i].numpy(),
                                  float(obs.view_dir[0, i]), msgs)
            for name, value in mine.to_dict().items():
                ref = getattr(obs, name)[:, i:i + 1]
                assert value.shape == ref.shape, name
                assert torch.allclose(value.to(ref.dtype), ref, atol=1e-6), (k, i, name)
        act = torch.stack([torch.rand(1, a, generator=g) * 2 * math.pi - math.pi,
                           torch.rand(1, a, generator=g) * 0.2], -1)
        obs, _, _, _ = env.step(act)
