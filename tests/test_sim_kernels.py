"""The numba kernels agree with the torch reference (camera, OWC links, contacts)."""
import math

import pytest
import torch

from owc_sim.core import TASKS, EnvConfig, kernels, make_env

pytestmark = pytest.mark.skipif(not kernels.HAVE_NUMBA, reason="numba not installed")


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("fov", [100.0, 360.0])
def test_numba_matches_torch(task, fov):
    envs = [make_env(EnvConfig(task=task, batch_size=32, fov_deg=fov, seed=2)) for _ in (0, 1)]
    envs[1].use_numba = envs[1].world.use_numba = False
    assert envs[0].use_numba
    obs = [e.reset() for e in envs]
    g = torch.Generator().manual_seed(5)
    for _ in range(4):
        act = torch.stack([torch.rand(32, envs[0].n_agents, generator=g) * 2 * math.pi - math.pi,
                           torch.rand(32, envs[0].n_agents, generator=g) * 0.3], -1)
        out = [e.step(act) for e in envs]
        assert torch.allclose(envs[0].world.pos, envs[1].world.pos, atol=1e-5)
        envs[1].world.pos = envs[0].world.pos.clone()  # keep the two in lock step
        assert torch.equal(envs[0].world.contact, envs[1].world.contact)
        agree = (envs[0].hits == envs[1].hits).float().mean()
        assert agree > 0.999
        assert torch.equal(out[0][0].heard, out[1][0].heard)
        assert torch.allclose(out[0][1], out[1][1], atol=1e-4)
