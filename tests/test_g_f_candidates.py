"""g trained on f's predicted views of random candidates (TrainConfig.g_f_candidates): each
candidate's probe label, the loss that trains g and not f, and the config's guards."""
import math

import pytest
import torch

from owc_policy.learning.config import TrainConfig
from owc_policy.learning.fg_train import matching_cost, probe_gains
from owc_policy.learning.vc import g_candidate_loss

from learning_helpers import fill_episode, small_learner
from test_vc_labels import _one_step_gain_args


def test_probe_gains_match_a_brute_force_assignment():
    """Each (agent, direction) gain is the cost drop of moving that agent alone by the probe,
    teammates at their new positions: checked against matching_cost on explicit copies."""
    g = torch.Generator().manual_seed(0)
    old, new = torch.rand(2, 3, 2, generator=g), torch.rand(2, 3, 2, generator=g)
    lm = torch.rand(2, 3, 2, generator=g)
    phi = torch.rand(2, 3, 5, generator=g) * 2 * math.pi
    dirs = torch.stack([torch.cos(phi), torch.sin(phi)], -1)
    gains = probe_gains(old, new, lm, dirs, 0.05)
    assert gains.shape == (2, 3, 5)
    for n in range(2):
        for i in range(3):
            stay = new[n].clone()
            stay[i] = old[n, i]
            for c in range(5):
                moved = stay.clone()
                moved[i] = old[n, i] + 0.05 * dirs[n, i, c]
                want = matching_cost(stay, lm[n]) - matching_cost(moved, lm[n])
                assert gains[n, i, c] == pytest.approx(want.item(), abs=1e-6)


def test_candidate_labels_face_the_agents_landmark():
    """Agent 0 at the origin facing +y, its landmark 0.5 m along +x, teammates parked on
    theirs: the candidate turning -90 deg (to +x) gains the whole probe and passes the cone,
    the one turning +90 deg (away) loses it; the candidate equal to the direction taken gives
    reward_gain's label."""
    cfg, env, pol, learner = small_learner(num_envs=1, g_label="matching", g_cone_deg=30.0,
                                           g_f_candidates=3)
    parked = [[-0.8, 0.8], [-0.8, -0.8]]
    args = _one_step_gain_args(env, pol, learner, [[0.0, 0.0]] + parked,
                               [math.pi / 2, 0.0, 0.0], [[0.5, 0.0]] + parked,
                               torch.tensor([[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]]))  # turns to +x
    buf, row, env_i, nrow, _, _, o, o2 = args
    k = torch.tensor([[[9, 27, 18]] * 3])  # theta_k = -90, +90, 0 deg (36 candidates)
    assert pol.angles[k[0, 0]].tolist() == pytest.approx([-math.pi / 2, math.pi / 2, 0.0])
    gains = learner.fg.candidate_gains(buf, row, env_i, nrow, o, o2, k)
    probe, thr = cfg.g_probe, learner.fg.label_threshold()
    assert gains[0, 0, 0] == pytest.approx(probe, abs=1e-4) and gains[0, 0, 0] > thr
    assert gains[0, 0, 1] == pytest.approx(-probe, abs=1e-4)
    assert abs(gains[0, 0, 2]) < 1e-3 and gains[0, 0, 2] < thr  # sideways: 2nd order
    taken, _ = learner.fg.reward_gain(*args)
    assert taken[0, 0] == pytest.approx(gains[0, 0, 0].item(), abs=1e-5)


def test_candidate_loss_trains_g_not_f_and_masks_rows():
    """The loss's gradient reaches g only (f's views are detached targets of g's input),
    masked rows add nothing, and g learns the candidates' labels."""
    cfg, env, pol, learner = small_learner(g_f_candidates=4)
    team = pol.teams[0]
    rows = 8
    hist = torch.randn(rows, team.f.mlp.layers[0].in_features)
    hist_g = torch.randn(rows, team.g.mlp.layers[0].in_features)
    cand = torch.randint(0, cfg.n_directions, (rows, 4), generator=torch.Generator().manual_seed(1))
    theta = pol.angles[cand]
    y = cand < cfg.n_directions // 2
    mask = torch.ones(rows, dtype=torch.bool)
    loss = g_candidate_loss(team.g, team.f, hist, hist_g, cand, theta, y, mask)
    loss.backward()
    assert all(p.grad is None for p in team.f.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in team.g.parameters())
    half = mask.clone()
    half[4:] = False
    flipped = y.clone()
    flipped[4:] = ~flipped[4:]  # labels of masked rows do not count
    a = g_candidate_loss(team.g, team.f, hist, hist_g, cand, theta, y, half)
    b = g_candidate_loss(team.g, team.f, hist, hist_g, cand, theta, flipped, half)
    assert a.item() == pytest.approx(b.item())
    opt = torch.optim.Adam(team.g.parameters(), lr=3e-3)
    first = loss.item()
    for _ in range(150):
        opt.zero_grad()
        g_candidate_loss(team.g, team.f, hist, hist_g, cand, theta, y, mask).backward()
        opt.step()
    assert g_candidate_loss(team.g, team.f, hist, hist_g, cand, theta, y, mask).item() < \
        0.5 * first


def test_fg_update_with_candidates_runs_and_is_seeded():
    """An f / g update with candidates gives the same losses from the same seed, and a
    different g loss than the paper's update alone."""
    def losses(c: int):
        torch.manual_seed(0)
        cfg, env, pol, learner = small_learner(g_f_candidates=c)
        fill_episode(env, pol, learner)
        return learner.fg.update(learner.buffer)

    a, b, off = losses(4), losses(4), losses(0)
    assert a == b
    assert a["f_loss0"] == pytest.approx(off["f_loss0"])
    assert a["g_loss0"] != pytest.approx(off["g_loss0"])


def test_g_f_candidates_config_guards():
    with pytest.raises(ValueError, match="g-f-candidates"):
        TrainConfig(g_f_candidates=-1)
    with pytest.raises(ValueError, match="g-f-candidates"):
        TrainConfig(g_f_candidates=37)
    with pytest.raises(ValueError, match="matching probe"):
        TrainConfig(g_f_candidates=4, g_label="team")
    old = TrainConfig().__dict__.copy()
    del old["g_f_candidates"]  # a checkpoint written before the field: trained without it
    assert TrainConfig.from_dict(old).g_f_candidates == 0
