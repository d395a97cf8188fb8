"""Camera, occlusion, OWC links and Fig. 4's topological information on hand-built layouts."""
import math

import torch

from owc_sim.core import EnvConfig, make_env, topology_from_scan

FAR = [[0.9, 0.9], [0.9, -0.9], [-0.9, 0.9]]  # landmarks out of the way


def _env(comm="owc", **kw):
    env = make_env(EnvConfig(task="simple_spread", comm=comm, **kw))
    env.reset()
    return env


def test_occluder_blocks_ray_and_message():
    env = _env()
    # agent 0 looks along +x at agent 2; agent 1 stands between them.
    obs = env.reset_world_at(0, agent_pos=[[-0.6, 0.0], [0.0, 0.0], [0.6, 0.0]],
                             agent_dir=[0.0, 0.0, math.pi], landmark_pos=FAR)
    centre = obs.scans[0, 0, -1, 32]
    assert torch.equal(centre, env.palette[1])
    assert obs.self_topology[0, 0].tolist()[:3] == [0.0, 1.0, 0.0]
    heard = env.owc_links()[0]
    assert heard[0, 1] and not heard[0, 2] and heard[2, 1] and not heard[2, 0]
    # A small landmark as occluder also blocks the light.
    env.reset_world_at(0, agent_pos=[[-0.6, 0.0], [0.6, 0.0], [0.0, 0.9]],
                       agent_dir=[0.0, math.pi, 0.0],
                       landmark_pos=[[0.0, 0.0], [0.9, -0.9], [-0.9, 0.9]])
    heard = env.owc_links()[0]
    assert not heard[0, 1] and not heard[1, 0]
    assert env.hits[0, 0, 32] == 3  # landmark_0 in the middle of agent 0's scan
    env.reset_world_at(0, landmark_pos=FAR)
    heard = env.owc_links()[0]
    assert heard[0, 1] and heard[1, 0]


def test_tx_outside_rx_fov_not_heard():
    pos = [[0.0, 0.0], [0.0, 0.6], [-0.8, -0.8]]
    env = _env()
    env.reset_world_at(0, agent_pos=pos, agent_dir=[0.0, -math.pi / 2, 0.0], landmark_pos=FAR)
    heard = env.owc_links()[0]
    assert not heard[0, 1]  # 1 is at 90 deg, outside 0's +-50 deg
    assert heard[1, 0]      # 1 faces 0
    wide = _env(rx_fov_deg=360.0)
    wide.reset_world_at(0, agent_pos=pos, agent_dir=[0.0, -math.pi / 2, 0.0], landmark_pos=FAR)
    assert wide.owc_links()[0, 0, 1]


def test_pixel_angle_convention():
    env = _env(scan_width=10, fov_deg=100.0)
    # entity to the left (+y) of an agent facing +x lands in the low pixel indices
    env.reset_world_at(0, agent_pos=[[0.0, 0.0], [0.5, 0.45], [-0.8, -0.8]],
                       agent_dir=[0.0, 0.0, 0.0], landmark_pos=FAR)
    row = env.hits[0, 0].tolist()
    assert 1 in row[:4] and 1 not in row[6:]


def _fig4(comm):
    """Red (0) sees green (1); green sees landmark 0; blue (2) sees landmarks 1 and 2."""
    env = _env(comm)
    obs = env.reset_world_at(0, agent_pos=[[0.0, 0.0], [0.5, 0.0], [0.0, -0.5]],
                             agent_dir=[0.0, 0.0, -math.pi / 2],
                             landmark_pos=[[0.9, 0.0], [-0.2, -0.9], [0.2, -0.9]])
    return obs


S_RED, S_GREEN, S_BLUE = [0, 1, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 1]


def test_self_topology_fig4():
    obs = _fig4("none")
    assert obs.self_topology[0].tolist() == [S_RED, S_GREEN, S_BLUE]


def test_fig4_topology_rows():
    zero = [0] * 6
    expect = {"none": [S_RED, zero, zero], "full": [S_RED, S_GREEN, S_BLUE],
              "owc": [S_RED, S_GREEN, zero]}
    for comm, rows in expect.items():
        obs = _fig4(comm)
        v_red = obs.topology[0, 0, -1]
        assert v_red.tolist() == rows, comm
        heard = [r != zero or k == 0 for k, r in enumerate(rows)]
        assert obs.heard[0, 0, -1].tolist() == heard
        assert torch.equal(obs.comm_pos[0, 0, -1, 1], obs.pos[0, 1] * heard[1])


def test_topology_from_scan_matches_env_and_uint8():
    env = make_env(EnvConfig(task="predator_prey", batch_size=8, scan_width=32))
    obs = env.reset()
    scan = obs.scans[:, :, -1]
    assert torch.equal(topology_from_scan(scan, env.palette), obs.self_topology)
    as_u8 = (scan * 255).round().to(torch.uint8).numpy() / 255.0
    assert torch.equal(topology_from_scan(as_u8, env.palette.numpy()), obs.self_topology)


def test_fov_360_sees_all_around():
    env = _env(fov_deg=360.0, scan_width=180)
    obs = env.reset_world_at(0, agent_pos=[[0.0, 0.0], [-0.5, 0.0], [0.5, 0.0]],
                             agent_dir=[0.0, 0.0, 0.0], landmark_pos=FAR)
    assert obs.self_topology[0, 0, 1] == 1 and obs.self_topology[0, 0, 2] == 1
