"""The numba backend's kernels agree with the torch reference (camera, OWC links, contacts)."""
import math

import pytest
import torch

from owc_sim.core import TASKS, EnvConfig, kernels, make_env

pytestmark = pytest.mark.skipif(not kernels.HAVE_NUMBA, reason="numba not installed")


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("fov", [100.0, 360.0])
def test_numba_matches_torch(task, fov):
    cfg = EnvConfig(task=task, batch_size=32, fov_deg=fov, seed=2)
    envs = [make_env(cfg, backend=name) for name in ("numba", "torch")]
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
    cfg = EnvConfig(task="predator_prey", batch_size=16, scan_width=width, fov_deg=fov, seed=3)
    envs = [make_env(cfg, backend=name) for name in ("numba", "torch")]
    envs[0].reset()
    envs[1].reset()
    envs[1].world.pos = envs[0].world.pos.clone()
    envs[1].world.view_dir = envs[0].world.view_dir.clone()
    envs[1].reset_world_at()  # re-sense the copied state on the torch path
    agree = (envs[0].hits == envs[1].hits).float().mean()
    assert agree > 0.9995, agree


def _per_pixel_hits(pos, view_dir, radius, fov, width):
    """The camera the slow way: every pixel against every disc with the torch reference's
    quadratic, in the kernels' float types (float32 state, float64 rays), nearest hit wins and
    a tie keeps the earlier disc -> hits [B, A, W] (E = nothing)."""
    import numpy as np

    n_b, n_e = pos.shape[:2]
    n_a = view_dir.shape[1]
    co, so = np.empty(width), np.empty(width)
    kernels.pixel_offsets(fov, width, co, so)
    cs = np.empty((n_b, n_a, 2), np.float32)
    kernels._view_cs(0, n_b, view_dir, cs)  # numba's float32 cos / sin, as the kernels use
    out = np.full((n_b, n_a, width), n_e, np.int64)
    for b in range(n_b):
        for i in range(n_a):
            cd, sd = cs[b, i, 0], cs[b, i, 1]
            ux, uy = cd * co - sd * so, sd * co + cd * so  # [W] float64
            best = np.full(width, np.inf)
            for m in range(n_e):
                wx, wy = pos[b, m, 0] - pos[b, i, 0], pos[b, m, 1] - pos[b, i, 1]  # float32
                d2, r2 = wx * wx + wy * wy, radius[m] * radius[m]
                if d2 <= r2:
                    continue
                t_ca = ux * wx + uy * wy
                disc = t_ca * t_ca + (r2 - d2)
                with np.errstate(invalid="ignore"):
                    t = t_ca - np.sqrt(disc)
                take = (disc >= 0) & (t > 0) & (t < best)
                best[take], out[b, i, take] = t[take], m
    return out


@pytest.mark.parametrize("fov, width", [(100.0, 64), (100.0, 2048), (30.0, 16), (360.0, 90),
                                        (200.0, 33), (170.0, 5)])
def test_camera_hits_are_the_per_pixel_ones(fov, width):
    # The kernels' camera takes the pixels between the two ends of a disc's run without
    # testing them, and computes distances only where discs compete: its hits must be those
    # of testing every pixel against every disc, bit for bit, also where the camera sits on a
    # disc's edge (degenerate: every pixel is tested there), discs touch or overlap, and at
    # fine pixels.
    import numpy as np

    rng = np.random.default_rng(int(fov) + width)
    for task, n_a in (("simple_spread", 3), ("predator_prey", 4)):
        env = make_env(EnvConfig(task=task, batch_size=1))
        radius = env.world.radius.numpy()
        n_e = radius.shape[0]
        b = 600 if width <= 90 else 60
        for spread in (1.0, 0.3):
            pos = ((rng.random((b, n_e, 2)) * 2 - 1) * spread).astype(np.float32)
            # camera 0 on the edge of disc n_a (exactly, or a hair in or out) in a third of envs
            edge = np.arange(b) % 3 == 0
            d = pos[:, n_a] - pos[:, 0]
            d /= np.sqrt((d * d).sum(-1, keepdims=True)) + 1e-12
            scale = 1 + rng.choice([0.0, 1e-7, -1e-7, 1e-4], (b, 1))
            pos[edge, 0] = (pos[edge, n_a] - d[edge] * radius[n_a] * scale[edge])
            vd = ((rng.random((b, n_a)) * 2 - 1) * math.pi).astype(np.float32)
            vd[edge, 0] = np.arctan2(d[edge, 1], d[edge, 0])  # looking at it
            hit = np.empty((b, n_a, width), np.int64)
            scan = np.empty((b, n_a, width, 3), np.float32)
            topo = np.empty((b, n_a, n_e), np.float32)
            kernels.sense_kernel(pos[:, :n_a], vd, pos, radius, env.palette.numpy(),
                                 math.radians(fov), width, hit, scan, topo)
            ref = _per_pixel_hits(pos, vd, radius, math.radians(fov), width)
            assert np.array_equal(hit, ref), (task, spread, int((hit != ref).sum()))
            seen = np.zeros((b, n_a, n_e + 1), np.float32)
            np.put_along_axis(seen, ref, 1.0, -1)
            assert np.array_equal(topo, seen[..., :n_e])
            pal = np.concatenate([env.palette.numpy(), np.zeros((1, 3), np.float32)])
            assert np.array_equal(scan, pal[ref])


def test_contact_passes_stop_only_where_nothing_moves_any_more():
    # The kernel skips the passes after one that changed nothing: k passes at once must be k
    # single passes, bit for bit (the pass is a function of the positions alone).
    import numpy as np

    env = make_env(EnvConfig(task="simple_spread", batch_size=500, seed=1))
    w = env.world
    rng = np.random.default_rng(0)
    pos = ((rng.random((500, w.n_entities, 2)) * 2 - 1) * 0.5).astype(np.float32)
    pos[::7, :3] *= 3.0  # some agents outside the field: the clamp moves them
    args = (w.n_agents, w.radius.numpy(), w._pair.numpy(), w._push.numpy())
    for passes in (0, 1, 2, 4, 9):
        once, stepwise = pos.copy(), pos.copy()
        kernels.contact_kernel(once, *args, passes, 0.9)
        for _ in range(max(passes, 1)):
            kernels.contact_kernel(stepwise, *args, min(passes, 1), 0.9)
        assert np.array_equal(once, stepwise), passes
