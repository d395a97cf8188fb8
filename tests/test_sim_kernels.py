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


def test_fast_atan2_error_is_within_the_pixel_span_slack():
    # The camera finds a disc's pixel span with kernels._atan2; ANGLE_SLACK must cover its
    # error everywhere (all octants, any scale), or a disc could lose its edge pixels.
    import numpy as np

    ang = np.linspace(-math.pi, math.pi, 200_001)
    worst = 0.0
    for scale in (1e-4, 1.0, 1e4):
        for a in ang[::7]:
            y, x = scale * math.sin(a), scale * math.cos(a)
            err = abs(kernels._atan2(y, x) - math.atan2(y, x))
            worst = max(worst, min(err, 2 * math.pi - err))
    assert worst < 1.2e-5 < kernels.ANGLE_SLACK
    assert kernels._atan2(0.0, 0.0) == 0.0


@pytest.mark.parametrize("width, fov", [(2048, 100.0), (1000, 360.0)])
def test_numba_camera_matches_torch_at_fine_pixels(width, fov):
    # Fine pixels (0.05 deg at W = 2048 over 100 deg): the span slack is then several pixels
    # wide, and the nearest-hit test must still agree with the torch reference's rays.
    envs = [make_env(EnvConfig(task="predator_prey", batch_size=16, scan_width=width,
                               fov_deg=fov, seed=3)) for _ in (0, 1)]
    envs[1].use_numba = envs[1].world.use_numba = False
    envs[0].reset()
    envs[1].reset()
    envs[1].world.pos = envs[0].world.pos.clone()
    envs[1].world.view_dir = envs[0].world.view_dir.clone()
    envs[1].reset_world_at()  # re-sense the copied state on the torch path
    agree = (envs[0].hits == envs[1].hits).float().mean()
    assert agree > 0.9995, agree
