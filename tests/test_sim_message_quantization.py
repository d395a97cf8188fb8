"""Received positions and view directions are what the OWC beacon can carry: the core
quantises them exactly as owc_hw.link.beacon encodes and decodes them, so a policy sees the
same numbers in training, in the evaluator and on the ROS graph."""
import math

import numpy as np
import pytest
import torch

from owc_hw.link import decode_beacon, encode_beacon
from owc_sim.core import EnvConfig, kernels, make_env
from owc_sim.core.observation import quantize_message

EDGE_ANGLES = [-math.pi, math.pi - 1e-7, 0.0, math.pi / 32768 * 0.5, -1e-9, 3.0, -3.14159]
EDGE_POS = [0.0005, -0.0005, 0.0015, 0.9995, -1.0, 1.0, 0.123456]


def _through_beacon(x: float, y: float, d: float):
    b = decode_beacon(encode_beacon(0, 0, x, y, d, [0, 1]))
    return np.float32(b.x), np.float32(b.y), np.float32(b.view_dir)


def test_quantization_equals_the_beacon_codec():
    rng = np.random.default_rng(0)
    xs = np.concatenate([rng.uniform(-1, 1, 2000), EDGE_POS]).astype(np.float32)
    ds = np.concatenate([rng.uniform(-math.pi, math.pi, 2000 + len(EDGE_POS) - len(EDGE_ANGLES)),
                         EDGE_ANGLES]).astype(np.float32)
    ys = xs[::-1].copy()
    q_pos, q_dir = quantize_message(torch.from_numpy(np.stack([xs, ys], -1)), torch.from_numpy(ds))
    for k in range(len(xs)):
        bx, by, bd = _through_beacon(float(xs[k]), float(ys[k]), float(ds[k]))
        assert (q_pos[k, 0].item(), q_pos[k, 1].item(), q_dir[k].item()) == (bx, by, bd), k
    again_pos, again_dir = quantize_message(q_pos, q_dir)  # idempotent
    assert torch.equal(again_pos, q_pos) and torch.equal(again_dir, q_dir)


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_env_quantizes_what_others_sent_not_its_own_row(backend):
    if backend == "numba" and not kernels.HAVE_NUMBA:
        pytest.skip("numba not installed")
    env = make_env(EnvConfig(task="simple_spread", batch_size=8, n_agents=3, comm="full", seed=1),
                   backend=backend)
    env.reset()
    g = torch.Generator().manual_seed(5)
    obs = env.step(torch.stack([torch.rand(8, 3, generator=g) * 6.28 - 3.14,
                                torch.rand(8, 3, generator=g) * 0.2], -1))[0]
    q_pos, q_dir = quantize_message(obs.pos, obs.view_dir)
    for i in range(3):
        for j in range(3):
            got_pos, got_dir = obs.comm_pos[:, i, -1, j], obs.comm_dir[:, i, -1, j]
            want_pos = obs.pos[:, j] if i == j else q_pos[:, j]
            want_dir = obs.view_dir[:, j] if i == j else q_dir[:, j]
            assert torch.equal(got_pos, want_pos) and torch.equal(got_dir, want_dir), (i, j)
    assert not torch.equal(obs.comm_pos[:, 0, -1, 1], obs.pos[:, 1])  # really quantised
