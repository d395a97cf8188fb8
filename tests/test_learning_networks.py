"""owc_policy.learning: shapes, f / g learning, the 36-angle search, checkpoints (random tensors
of the ARCHITECTURE contract's shapes; no env needed except where noted)."""
import math

import pytest
import torch

from owc_policy.learning import checkpoint as ckpt
from owc_policy.learning.config import TrainConfig
from owc_policy.learning.features import EnvSpec, g_history, obs_vectors
from owc_policy.learning.networks import ConvEncoder, FNet, GNet
from owc_policy.learning.policy import Policy
from owc_policy.learning.vc import angle_to_bin, candidate_angles, f_loss, g_loss, search
from owc_sim.core import Observation

B, A, T, W, M = 4, 3, 3, 64, 6


def spec(a=A, m=M, adv=()):
    return EnvSpec(n_agents=a, n_entities=m, history=T, scan_width=W,
                   is_adversary=[i in adv for i in range(a)], max_distance=[0.2] * a,
                   entity_names=[f"e{i}" for i in range(m)],
                   palette=[[(i + 1) * 51 / 255.0, 0.0, 1.0] for i in range(m)],
                   world_state_dim=2 * m + 2 * a)


def random_obs(b=B, a=A, m=M, seed=0, a_obs=None):
    g = torch.Generator().manual_seed(seed)
    a_obs = a if a_obs is None else a_obs
    heard = torch.rand(b, a_obs, T, a, generator=g) > 0.5
    return Observation(
        scans=(torch.randint(0, 6, (b, a_obs, T, W, 3), generator=g) * 51 / 255.0),
        pos=torch.rand(b, a_obs, 2, generator=g) * 2 - 1,
        view_dir=torch.rand(b, a_obs, generator=g) * 2 * math.pi - math.pi,
        self_topology=(torch.rand(b, a_obs, m, generator=g) > 0.5).float(),
        topology=(torch.rand(b, a_obs, T, a, m, generator=g) > 0.5).float() * heard[..., None],
        heard=heard, comm_pos=torch.rand(b, a_obs, T, a, 2, generator=g) * heard[..., None],
        comm_dir=torch.rand(b, a_obs, T, a, generator=g) * heard)


SMALL = dict(mlp_hidden=32, fg_hidden=32, lstm_hidden=32, conv_filters=8)


def test_encoder_and_heads_shapes():
    cfg = TrainConfig()
    enc = ConvEncoder(3 * T, W, cfg.conv_filters, cfg.conv_kernel, cfg.conv_layers,
                      cfg.conv_stride, cfg.conv_padding)
    assert enc.out_dim == 256 and enc(torch.rand(B, A, 9, W)).shape == (B, A, 256)
    pol = Policy(cfg, spec())
    t = pol.teams[0]
    # paper sizes: actor / critic 5 linear layers of 256, f / g 4 of 256, conv 4 x 64 k4
    assert len(t.actor.layers) == 5 and t.actor.layers[1].weight.shape == (256, 256)
    assert len(t.critic.mlp.layers) == 5 and t.f.n_layers == 4
    assert len(t.g.mlp.layers) == 4 and t.g.mlp.layers[1].weight.shape == (256, 256)
    convs = [m for m in t.encoder.net if isinstance(m, torch.nn.Conv1d)]
    assert len(convs) == 4 and all(c.out_channels == 64 and c.kernel_size == (4,) for c in convs)
    si, st, cm = obs_vectors(random_obs(), None, A)
    assert si.shape == (B, A, 9, W) and st.shape == (B, A, 4 + A)
    assert cm.shape == (B, A, T * A * (5 + M))
    f_in, _ = pol.vc_inputs(st, cm, range(A), random_obs().scans)
    assert f_in.shape == (B, A, 4 + A + T * A * (5 + M) + T * M * 3)
    assert t.f(f_in).shape == (B, A, 36, M)


def test_scan_bearings_locate_entities():
    from owc_policy.learning.features import scan_bearings
    pal = torch.tensor(spec().palette)
    scans = torch.zeros(1, 1, T, W, 3)
    scans[0, 0, -1, 0:2] = pal[2]            # entity 2 at the leftmost pixels: +fov/2 side
    scans[0, 0, -1, 31:33] = pal[4]          # entity 4 in the centre
    fov = math.radians(100)
    out = scan_bearings(scans, pal, fov).reshape(T, M, 3)
    assert out[-1, :, 0].tolist() == [0, 0, 1, 0, 1, 0] and out[:-1, :, 0].sum() == 0
    ang = torch.atan2(out[-1, :, 2], out[-1, :, 1])
    assert abs(float(ang[2]) - (fov / 2 - fov / W)) < 1e-5 and abs(float(ang[4])) < 1e-5


@pytest.mark.parametrize("algo", ["maddpg", "ddpg", "rmaddpg", "marl_trans"])
@pytest.mark.parametrize("method", ["vc", "base"])
def test_policy_act_shapes(algo, method):
    pol = Policy(TrainConfig(algo=algo, method=method, **SMALL), spec())
    obs = random_obs()
    act, info = pol.act(obs, deterministic=False, vc_random_prob=0.5, return_info=True)
    assert act.shape == (B, A, 2)
    assert bool((act[..., 0] >= -math.pi).all() and (act[..., 0] < math.pi).all())
    assert bool((act[..., 1] >= 0).all() and (act[..., 1] <= 0.2 + 1e-6).all())
    if method == "vc":  # theta is one of the 36 candidates relative to the view direction
        assert bool((info["bins"] >= 0).all())
        rel = torch.remainder(act[..., 0] - obs.view_dir + math.pi, 2 * math.pi) - math.pi
        diff = candidate_angles(36)[angle_to_bin(rel, 36)] - rel
        assert float((torch.remainder(diff + math.pi, 2 * math.pi) - math.pi).abs().max()) < 1e-4
    # the policy node's case: one robot's observation (A axis = that robot only)
    one = random_obs(b=1, a_obs=1)
    assert pol.act(one, agents=[2]).shape == (1, 1, 2)


def test_adversarial_teams_and_mismatched_obs():
    sp = spec(a=4, m=6, adv=(3,))
    pol = Policy(TrainConfig(task="predator_prey", method="base", adv_method="vc", **SMALL), sp)
    assert [t.method for t in pol.teams] == ["base", "vc"] and pol.teams[1].agents == [3]
    assert pol.act(random_obs(a=4)).shape == (B, 4, 2)
    with pytest.raises(ValueError, match="scans"):
        pol.act(random_obs(a=4, m=6).__class__(**{**random_obs(a=4).to_dict(),
                                                   "scans": torch.zeros(B, 4, T, 32, 3)}))


def test_f_and_g_losses_fall_on_fixed_batch():
    torch.manual_seed(0)
    n, d = 128, 40
    hist, bins = torch.randn(n, d), torch.randint(0, 36, (n,))
    s_next = (torch.rand(n, M) > 0.5).float()
    y = torch.rand(n) > 0.5
    mask = torch.ones(n, dtype=torch.bool)
    f, g = FNet(d, M, 36, 64, 4), GNet(d, M, 64, 4)
    opt = torch.optim.Adam(list(f.parameters()) + list(g.parameters()), lr=5e-4)
    first = None
    for _ in range(150):
        lf, lg = f_loss(f, hist, bins, s_next, mask), g_loss(g, hist, s_next, y, mask)
        first = first or (lf.item(), lg.item())
        opt.zero_grad()
        (lf + lg).backward()
        opt.step()
    assert lf.item() < 0.5 * first[0] and lg.item() < 0.7 * first[1]


def test_search_picks_angle_of_highest_g():
    torch.manual_seed(1)
    n, d = 64, 30
    f, g = FNet(d, M, 36, 32, 4), GNet(d, M, 32, 4)
    hist, hist_g = torch.randn(n, d), torch.randn(n, d)
    best, q = search(f, g, hist, hist_g, return_scores=True)
    with torch.no_grad():  # brute force: g on the binarised f prediction of every candidate
        s_hat = (torch.sigmoid(f(hist)) > 0.5).float()                      # [n, 36, M]
        brute = torch.sigmoid(g(hist_g[:, None].expand(-1, 36, -1), s_hat))  # [n, 36]
    assert torch.allclose(q, brute, atol=1e-5)
    assert torch.allclose(brute.gather(1, best[:, None])[:, 0], brute.max(1).values, atol=1e-6)


def test_search_prefers_direction_g_likes():
    """Hand-built f / g: f says entity 0 is seen only at candidate 7; g rewards seeing it."""
    n, d = 5, 8
    f, g = FNet(d, M, 36, 16, 4), GNet(d, M, 16, 4)
    with torch.no_grad():
        for p in list(f.parameters()) + list(g.parameters()):
            p.zero_()
        bias = torch.full((36, M), -5.0)
        bias[7, 0] = 5.0
        f.mlp.layers[-1].bias.copy_(bias.reshape(-1))
        g.s_in.weight[0, 0] = 1.0                      # unit 0 of layer 0 = S-hat[0]
        for lin in g.mlp.layers[1:]:
            lin.weight[0, 0] = 1.0
    assert search(f, g, torch.randn(n, d), torch.randn(n, d)).tolist() == [7] * n


def test_g_history_replaces_own_newest_row():
    obs = random_obs()
    _, st, cm = obs_vectors(obs, None, A)
    hg = g_history(st, cm, [0, 1, 2], T, A)[..., st.shape[-1]:].reshape(B, A, T, A, 5 + M)
    for i in range(A):
        assert float(hg[:, i, -1, i, 5:].abs().sum()) == 0.0
        assert torch.equal(hg[:, i, :-1, i, 5:], obs.topology[:, i, :-1, i].float())


def test_checkpoint_roundtrip_and_refusals(tmp_path):
    cfg = TrainConfig(**SMALL)
    sp = spec()
    pol = Policy(cfg, sp)
    d = ckpt.save(tmp_path / "c", cfg, sp, pol, policy_only=True)
    assert (d / "config.json").exists()
    loaded = ckpt.load_policy(d)
    obs = random_obs()
    assert torch.equal(loaded.act(obs), pol.act(obs))
    with pytest.raises(ckpt.CheckpointError, match="mlp_hidden"):
        ckpt.load(d, expected_cfg=TrainConfig(**{**SMALL, "mlp_hidden": 64}))
    with pytest.raises(ckpt.CheckpointError, match="n_entities"):
        ckpt.load(d, expected_spec=spec(m=7))
    blob = torch.load(d / ckpt.FILE, weights_only=False)
    blob["format_version"] = 99
    torch.save(blob, tmp_path / "v.pt")
    with pytest.raises(ckpt.CheckpointError, match="format_version 99"):
        ckpt.load_policy(tmp_path / "v.pt")
    blob["format_version"] = ckpt.FORMAT_VERSION
    key = next(k for k in blob["policy"] if k.endswith("actor.layers.0.weight"))
    blob["policy"][key] = torch.zeros(3, 3)
    torch.save(blob, tmp_path / "s.pt")
    with pytest.raises(ckpt.CheckpointError, match="shape mismatches"):
        ckpt.load_policy(tmp_path / "s.pt")
    with pytest.raises(ckpt.CheckpointError, match="no checkpoint"):
        ckpt.load_policy(tmp_path / "nothing")


def test_uint8_scans_give_the_float_network_inputs_bit_for_bit():
    # Training's env has uint8 scans (EnvConfig.scan_dtype, evaluate.env_config); the learner
    # converts at its input: every value the conv encoder, the scan bearings, the actions and
    # the replay see must be the float scans' exactly.
    from owc_policy.learning.features import entity_pixels, scan_float, scan_input
    from owc_policy.learning.replay import ReplayBuffer
    from owc_sim.core import EnvConfig, make_env
    codes = torch.arange(256)
    ref = codes.float() / 255.0  # how make_palette turns its 0..255 codes into floats
    for n in (1, 3, 17, 256, 4099):  # scalar and vectorised division paths alike
        v = codes[torch.arange(n) % 256]
        assert torch.equal(scan_float(v.to(torch.uint8)), ref[v])
        assert torch.equal(scan_float(v.to(torch.uint8)), v.float() / 255.0)
    obs = random_obs()
    u8 = Observation(**{**obs.to_dict(), "scans": torch.round(obs.scans * 255).to(torch.uint8)})
    assert torch.equal(scan_input(u8.scans), scan_input(obs.scans))
    pal = torch.tensor(spec().palette)
    for a, b in zip(entity_pixels(u8.scans, pal, 1.7), entity_pixels(obs.scans, pal, 1.7)):
        assert torch.equal(a, b)
    pol = Policy(TrainConfig(**SMALL), spec())
    act, info = pol.act(obs, return_info=True)
    pol.reset()
    act8, info8 = pol.act(u8, return_info=True)
    assert torch.equal(act, act8)
    assert all(torch.equal(info[k], info8[k]) for k in info if torch.is_tensor(info[k]))
    # the env's two dtypes, and what the replay hands back for each
    envs = [make_env(EnvConfig(batch_size=8, seed=4, scan_dtype=d)) for d in ("float32", "uint8")]
    o32, o8 = [e.reset() for e in envs]
    assert o8.scans.dtype == torch.uint8 and torch.equal(scan_float(o8.scans), o32.scans)
    assert torch.equal(scan_input(o8.scans), scan_input(o32.scans))
    bufs = [ReplayBuffer(64, 8) for _ in range(2)]
    z = torch.zeros(8, 3)
    for buf, o in zip(bufs, (o32, o8)):
        for _ in range(3):
            buf.add(o, z, z, z.long(), z, z, torch.zeros(8, dtype=torch.bool))
    row, env = torch.tensor([0, 1, 2]), torch.tensor([0, 5, 7])
    assert torch.equal(bufs[0].data["scans"], bufs[1].data["scans"])
    assert torch.equal(bufs[0].get("scans", row, env), bufs[1].get("scans", row, env))


def test_search_with_g_theta_scores_each_candidate():
    """A g with the candidate angle as input (g_theta_input) scores every candidate itself:
    hand-built so that only the angle matters, the search turns to the angle g likes (here
    cos theta = 1: straight ahead, candidate 18), though f predicts the same view everywhere;
    and the brute-force scores match. It refuses the entity aim, which has nothing to pick."""
    n, d = 4, 8
    f, g = FNet(d, M, 36, 16, 4), GNet(d, M, 16, 4, theta_input=True)
    with torch.no_grad():
        for p in list(f.parameters()) + list(g.parameters()):
            p.zero_()
        g.s_in.weight[0, M] = 1.0                      # unit 0 of layer 0 = cos(theta)
        for lin in g.mlp.layers[1:]:
            lin.weight[0, 0] = 1.0
    hist, hist_g = torch.randn(n, d), torch.randn(n, d)
    best, q = search(f, g, hist, hist_g, return_scores=True)
    assert best.tolist() == [18] * n
    ang = candidate_angles(36)
    with torch.no_grad():
        s_hat = (torch.sigmoid(f(hist)) > 0.5).float()
        brute = torch.sigmoid(g(hist_g[:, None].expand(-1, 36, -1),
                                torch.cat([s_hat, torch.cos(ang).expand(n, 36)[..., None],
                                           torch.sin(ang).expand(n, 36)[..., None]], -1)))
    assert torch.allclose(q, brute, atol=1e-6)
    with pytest.raises(ValueError, match="aim 'view'"):
        search(f, g, hist, hist_g, aim="entity")
    with pytest.raises(ValueError, match="pass theta"):
        g_loss(g, hist_g, s_hat[:, 0], torch.ones(n, dtype=torch.bool),
               torch.ones(n, dtype=torch.bool))


@pytest.mark.parametrize("theta_input", [False, True])
def test_belief_score_counts_an_entity_f_is_unsure_of(theta_input):
    """Hand-built f / g: f gives entity 0 probability 0.45 at candidate 11 and ~0 elsewhere;
    g rewards seeing it. Binarised at 0.5 (score map) every candidate predicts the same empty
    view, so g cannot tell them apart and the tie goes to the middle of the circle (candidate
    18, straight ahead); scoring f's belief turns to candidate 11. The belief scores are g on
    f's probabilities, brute force."""
    n, d = 3, 8
    f, g = FNet(d, M, 36, 16, 4), GNet(d, M, 16, 4, theta_input=theta_input)
    with torch.no_grad():
        for p in list(f.parameters()) + list(g.parameters()):
            p.zero_()
        bias = torch.full((36, M), -60.0)
        bias[11, 0] = math.log(0.45 / 0.55)
        f.mlp.layers[-1].bias.copy_(bias.reshape(-1))
        g.s_in.weight[0, 0] = 1.0                      # unit 0 of layer 0 = S-hat[0]
        for lin in g.mlp.layers[1:]:
            lin.weight[0, 0] = 1.0
    hist, hist_g = torch.randn(n, d), torch.randn(n, d)
    assert search(f, g, hist, hist_g).tolist() == [18] * n
    best, q = search(f, g, hist, hist_g, return_scores=True, score="belief")
    assert best.tolist() == [11] * n
    with torch.no_grad():
        p = torch.sigmoid(f(hist))
        if theta_input:
            ang = candidate_angles(36).expand(n, 36)[..., None]
            p = torch.cat([p, torch.cos(ang), torch.sin(ang)], -1)
        brute = torch.sigmoid(g(hist_g[:, None].expand(-1, 36, -1), p))
    assert torch.allclose(q, brute, atol=1e-6)
    with pytest.raises(ValueError, match="score 'mean'"):
        search(f, g, hist, hist_g, score="mean")
