"""explore_clipped: exploration (and TD3's target smoothing) around the s that is used.

An actor whose s output sits past +1 is clipped to full speed S. Noise added to the raw
output leaves it past +1, so it explores no slower step at all (DDPG Full + vc, seed 0: 99.9 %
of its agent-steps pinned, benchmarks/policy_diagnostics.py); noise on the clipped output does.
"""
import torch

from test_learning_fixes import _fill_episode, _learner


def _pin_s(pol, value):
    last = pol.teams[0].actor.layers[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(value)


def _explored_s(explore_clipped):
    cfg, env, pol, _ = _learner(explore_clipped=explore_clipped)
    assert cfg.method == "vc"
    _pin_s(pol, 3.0)
    pol.noise_std = 0.3
    obs = env.reset()
    _, info = pol.act(obs, deterministic=False, return_info=True,
                      generator=torch.Generator().manual_seed(1))
    return info["s"], pol.max_dist


def test_noise_on_the_raw_output_explores_no_slower_step():
    s, md = _explored_s(False)
    assert torch.allclose(s, md.expand_as(s))


def test_noise_on_the_clipped_output_explores_slower_steps():
    s, md = _explored_s(True)
    slower = s < md.expand_as(s) - 1e-6
    assert slower.float().mean() > 0.2, s           # about half: clip(3) = 1, noise std 0.3
    assert (s > 0.5 * md.expand_as(s)).all()        # still near full speed, not anywhere


def test_target_smoothing_on_the_clipped_output():
    for flag, centre in ((False, 3.0), (True, 1.0)):
        cfg, env, pol, learner = _learner(explore_clipped=flag)
        _fill_episode(env, pol, learner)
        u = torch.full((256, 3, 1), 3.0)
        out = learner._smooth(u, "vc")
        assert (out - centre).abs().max() <= cfg.target_noise_clip + 1e-6, flag
        assert (out - centre).abs().max() > 0, flag
