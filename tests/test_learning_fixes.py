"""Issue 13's learner defects, one test each (every one fails on the code before the fix):
time-limit truncation bootstraps, no contact penalty for a standing agent, an s that can take
any value with a gradient at the ends, the asymmetric state critic, theta' from the greedy
search, delayed actor updates, and the options added while fixing them (g's labels are in
test_vc_labels.py)."""
import json
import math
from types import SimpleNamespace

import pytest
import torch

from owc_policy.learning.config import TrainConfig
from owc_policy.learning.actions import squash
from owc_policy.learning.replay import ReplayBuffer
from owc_policy.learning.train import train
from owc_sim.core import EnvConfig, make_env

from learning_helpers import SMALL, fill_episode as _fill_episode, small_learner as _learner



def test_time_limit_bootstraps_from_the_true_next_state():
    cfg, env, pol, learner = _learner()
    last_pos = _fill_episode(env, pol, learner)
    _fill_episode(env, pol, learner)  # a second episode: its reset row follows the final one
    buf = learner.buffer
    row, e, nrow = buf.sample_index(500)
    assert not buf.final[row].any(), "a final row is a next state only"
    is_last = buf.get("done", row, e).bool()
    assert is_last.any()
    # the last step's next state is the observation after it, not the next reset
    first_ep_last = is_last & (row == 1)
    assert first_ep_last.any()
    assert torch.allclose(buf.get("pos", nrow, e)[first_ep_last],
                          last_pos[e[first_ep_last]])
    # and its target bootstraps: a target critic that says 5 everywhere gives r + gamma 5
    crit = learner.target.teams[0].critic.mlp.layers[-1]
    with torch.no_grad():
        crit.weight.zero_()
        crit.bias.fill_(5.0)
    learner.cfg.target_noise = 0.0
    bt = learner.sample(64)
    y = learner.td_target(0, bt)
    assert torch.allclose(y, bt["reward"] + cfg.gamma * 5.0, atol=1e-5)


def test_standing_agent_gets_no_contact_penalty():
    """Paper eq. (1) has no contact term; agent 0 stands still and agent 1 walks into it."""
    env = make_env(EnvConfig(task="simple_spread"))
    env.reset()
    lms = torch.tensor([[0.9, 0.9], [0.9, -0.9], [-0.9, 0.9]])
    env.reset_world_at(0, agent_pos=[[0.0, 0.0], [0.45, 0.0], [-0.8, -0.8]],
                       agent_dir=[0.0, 0.0, 0.0], landmark_pos=lms)
    _, rew, _, _ = env.step(torch.tensor([[[0.0, 0.0], [math.pi, 0.2], [0.0, 0.0]]]))
    p = env.world.pos[0]
    team = -torch.cdist(lms, p[:3]).min(-1).values.sum()
    assert torch.allclose(rew[0], team.expand(3), atol=1e-5)


def test_s_reaches_every_value_with_a_gradient_at_the_ends():
    md = torch.tensor([0.2])
    u = torch.tensor([[-0.999], [-0.5], [0.0], [0.999]], requires_grad=True)
    _, s = squash(u, "vc", md, torch.zeros(4))
    assert torch.allclose(s.detach(), 0.1 * (u.detach()[:, 0] + 1), atol=1e-6)
    s.sum().backward()
    # ds/du = S / 2 everywhere in range, ends included (tanh gave ~0 at |pre| > 2.5)
    assert torch.allclose(u.grad[:, 0], torch.full((4,), 0.1))
    _, s_out = squash(torch.tensor([[-3.0], [3.0]]), "vc", md, torch.zeros(2))
    assert s_out.tolist() == pytest.approx([0.0, 0.2])


def test_actor_penalty_pulls_outputs_back_into_range():
    cfg, env, pol, learner = _learner(policy_delay=1, action_penalty=10.0)
    _fill_episode(env, pol, learner)
    last = pol.teams[0].actor.layers[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(3.0)  # s far out of range: the clip has no gradient there
    before = last.bias.item()
    for _ in range(5):
        learner.update()
    assert last.bias.item() < before


def test_state_critic_reads_the_true_state():
    cfg, env, pol, learner = _learner(critic_geometry=False)  # geometry: its own test
    assert learner.state_critic
    env.reset()
    st = env.state()
    a, e = env.n_agents, env.n_entities
    assert st.shape == (cfg.num_envs, env.state_dim) == (cfg.num_envs, 2 * e + 2 * a)
    assert torch.allclose(st[:, :2 * e].reshape(-1, e, 2), env.world.pos)
    assert torch.allclose(st[:, 2 * e:2 * e + a], torch.cos(env.world.view_dir))
    critic_in = pol.teams[0].critic.mlp.layers[0].in_features
    assert critic_in == env.state_dim + 5 * a  # world-frame actions (actions.critic_action)
    # the encoder is trained through the actor: its weights move on an actor update
    _fill_episode(env, pol, learner)
    w0 = pol.teams[0].encoder.net[0].weight.clone()
    learner.update()  # n_updates 0: critic and actor
    assert not torch.equal(w0, pol.teams[0].encoder.net[0].weight)


def test_features_critic_is_kept_as_the_papers_option():
    cfg, env, pol, learner = _learner(critic_input="features")
    assert not learner.state_critic
    _fill_episode(env, pol, learner)
    out = learner.update()
    assert math.isfinite(out["critic_loss0"])


def test_next_theta_is_the_greedy_choice_not_the_explored_one():
    cfg, env, pol, learner = _learner()
    _fill_episode(env, pol, learner)
    buf = learner.buffer
    buf.data["bins"][:] = 0
    buf.data["bins_greedy"][:] = 9
    row, e, nrow = buf.sample_index(8)
    th = learner._next_theta(pol.teams[0], nrow, e)
    assert torch.allclose(th, pol.angles[9].expand_as(th))


def test_delayed_actor_updates():
    cfg, env, pol, learner = _learner(policy_delay=2)
    _fill_episode(env, pol, learner)
    w = pol.teams[0].actor.layers[0].weight
    w0 = w.clone()
    out0 = learner.update()              # update 0: critic + actor
    w1 = w.clone()
    out1 = learner.update()              # update 1: critic only
    assert "actor_loss0" in out0 and "actor_loss0" not in out1
    assert not torch.equal(w0, w1) and torch.equal(w1, w)


def test_replay_never_samples_final_rows():
    buf = ReplayBuffer(40, 2, torch.Generator().manual_seed(0))
    env = make_env(EnvConfig(batch_size=2, max_steps=3))
    obs = env.reset()
    z = torch.zeros(2, env.n_agents)
    for k in range(12):
        buf.add(obs, z, z, z.long(), z, z, torch.zeros(2, dtype=torch.bool), final=k % 4 == 3,
                bins_greedy=z.long())
    row, _, _ = buf.sample_index(1000)
    assert not buf.final[row].any() and set(row.tolist()) == {0, 1, 2, 4, 5, 6, 8, 9, 10}


def test_lr_decays_to_the_final_fraction(tmp_path):
    cfg = TrainConfig(runs_dir=str(tmp_path), **{**SMALL, "max_steps": 20}, steps=160,
                      learning_starts=40, lr_final_frac=0.25)
    train(cfg, final_eval_episodes=0)
    from owc_policy.learning import checkpoint as ckpt
    blob = ckpt.read(tmp_path / cfg.run_name / "checkpoint")
    lr = blob["learner"]["critic_opts"][0]["param_groups"][0]["lr"]
    # the last batched step started at 156 of 160 env steps: lr = 1e-3 (1 + 156/160 (0.25 - 1))
    assert lr == pytest.approx(1e-3 * (1 - 156 / 160 * 0.75), rel=1e-6)
    assert lr < 0.5e-3


def test_bad_optimisation_settings_are_refused():
    for kw, flag in [({"gamma": float("nan")}, "--gamma"), ({"batch_size": 0}, "--batch-size"),
                     ({"steps": -5}, "--steps"), ({"critic_input": "x"}, "--critic-input"), ({"device": "gpu"}, "--device")]:
        with pytest.raises(ValueError, match=flag):
            TrainConfig(**kw)


@pytest.mark.parametrize("kw,flag", [({"save_every": 0}, "--save-every"),
                                     ({"log_every": 0}, "--log-every"),
                                     ({"eval_every": -1}, "--eval-every"),
                                     ({"eval_every": 2.5}, "--eval-every")])
def test_bad_logging_intervals_are_refused_at_start(kw, flag):
    """A zero save/log interval used to pass the config and crash train() with a
    ZeroDivisionError after the env was built; eval_every=0 (no evaluation) stays allowed."""
    with pytest.raises(ValueError, match=flag):
        TrainConfig(**kw)
    assert TrainConfig(eval_every=0).eval_every == 0


def test_scripted_reference_policy_covers_most_landmarks():
    """The observation-only scripted row: far above random actions, with consistent metrics
    (0.2 m >= 0.1 m; reached at any step >= covered at step 20; all covered <= covered)."""
    from owc_policy.learning.evaluate import env_config, evaluate
    from owc_policy.learning.scripted import make_scripted
    cfg = TrainConfig(comm="owc")
    pol = make_scripted(cfg, make_env(env_config(cfg, 1, 0)))
    r = evaluate(pol, cfg, 200, 200, seed=7)
    assert r["success_rate"] > 60.0  # random actions: ~2 %
    assert r["success_r02"] >= r["success_rate"] and r["reached_any"] >= r["success_rate"]
    assert r["all_covered"] <= r["success_rate"]
    with pytest.raises(ValueError, match="simple_spread"):
        make_scripted(TrainConfig(task="keep_away"), None)


def test_training_logs_tensorboard_scalars(tmp_path):
    """metrics.csv rows are also TensorBoard scalars (event file read back, CRCs checked),
    with the evaluation curve when eval_every is set."""
    import csv
    from owc_policy.learning.tb import read_scalars
    cfg = TrainConfig(runs_dir=str(tmp_path), **{**SMALL, "max_steps": 20}, steps=160,
                      learning_starts=40, log_every=40, eval_every=80, eval_episodes=8)
    train(cfg, final_eval_episodes=0)
    run = tmp_path / cfg.run_name
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    events = list((run / "tb").glob("events.out.tfevents.*"))
    assert len(events) == 1
    sc = read_scalars(events[0])
    finite = [int(r["env_steps"]) for r in rows if r["ep_return"] != "nan"]  # NaN: not logged
    assert [s for s, _ in sc["ep_return"]] == finite and len(finite) >= 2
    assert sc["ep_return"][-1][1] == pytest.approx(float(rows[-1]["ep_return"]), rel=1e-6)
    assert [s for s, _ in sc["eval_success"]] == [80, 160]
    data = bytearray(events[0].read_bytes())
    data[30] ^= 0xFF
    events[0].write_bytes(bytes(data))
    with pytest.raises(ValueError, match="CRC"):
        read_scalars(events[0])


def test_n_step_returns_stop_at_the_episode_end():
    """Rows: episode of 3 steps (rewards 1, 2, 4), its final row, then a new episode (8, 16)."""
    buf = ReplayBuffer(40, 1, torch.Generator().manual_seed(0))
    env = make_env(EnvConfig(batch_size=1, max_steps=3))
    obs = env.reset()
    z = torch.zeros(1, env.n_agents)
    for rew, final in [(1, False), (2, False), (4, False), (0, True), (8, False), (16, False)]:
        buf.add(obs, z, z, z.long(), z + rew, z, torch.zeros(1, dtype=torch.bool), final=final,
                bins_greedy=z.long())
    row = torch.tensor([0, 1, 2, 4])
    g, k, nxt = buf.n_step(row, torch.zeros(4, dtype=torch.long), 3, 0.5)
    # row 0: 1 + .5*2 + .25*4 -> row 3 (final); row 1: 2 + .5*4 -> row 3; row 2: 4 -> row 3;
    # row 4: 8 only (row 5 is the newest row: its next row is not written yet)
    assert g[:, 0].tolist() == [3.0, 4.0, 4.0, 8.0]
    assert k.tolist() == [3, 2, 1, 1] and nxt.tolist() == [3, 3, 3, 5]
    cfg, e2, pol, learner = _learner(n_step=3)
    _fill_episode(e2, pol, learner)
    bt = learner.sample(32)
    k_used = (bt["disc"].log() / math.log(cfg.gamma)).round()  # disc = gamma^k
    assert set(k_used.tolist()) == {1.0, 2.0}  # 2-step episodes: 2 from the first, 1 from the last


def test_state_critic_gets_world_frame_displacements():
    """The same relative turn means different moves for agents facing different ways; the
    state critic's action input is the world-frame displacement (s / S)(cos, sin)."""
    from owc_policy.learning.actions import critic_action
    md = torch.tensor([0.2, 0.2])
    a = critic_action(torch.tensor([math.pi / 2, math.pi / 2]), torch.tensor([0.2, 0.1]), md,
                      torch.tensor([0.0, math.pi / 2]))
    assert torch.allclose(a[0], torch.tensor([0.0, 1.0, 1.0, 0.0, 1.0]), atol=1e-6)
    assert torch.allclose(a[1], torch.tensor([-1.0, 0.0, 0.0, -0.5, 0.0]), atol=1e-6)
    rel = critic_action(torch.tensor([0.0]), torch.tensor([0.1]), md[:1])
    assert rel.shape == (1, 3)  # the features critics keep the agent's own frame


def _first_direct(f, x, theta):
    """FNetTheta's first layer computed directly: bearings turned per candidate, then the
    layers (what its three-product form must equal)."""
    hist, bear = x[:, :-f.nb], x[:, -f.nb:].reshape(x.shape[0], -1, 3)
    seen, c, s = bear[..., 0], bear[..., 1], bear[..., 2]
    ct, st = torch.cos(theta)[..., None], torch.sin(theta)[..., None]
    turned = torch.stack([seen[:, None].expand(-1, theta.shape[1], -1),
                          c[:, None] * ct + s[:, None] * st, s[:, None] * ct - c[:, None] * st],
                         -1).reshape(*theta.shape, -1)
    return (f.hist(hist)[:, None] + f.bear(turned)
            + f.theta(torch.stack([ct[..., 0], st[..., 0]], -1)))


def test_f_with_theta_input_is_one_rule_for_every_candidate():
    """FNetTheta: all-candidate logits equal the per-candidate ones, and it learns 'visible
    after the turn' for all 36 candidates from one taken candidate per sample."""
    from owc_policy.learning.networks import FNetTheta
    from owc_policy.learning.vc import candidate_angles, f_loss
    torch.manual_seed(0)
    k_n, m, t = 36, 4, 1
    ang = candidate_angles(k_n)
    f = FNetTheta(5 + t * m * 3, t * m * 3, m, ang, 64, 4)
    assert len(f.mlp.layers) + 1 == 4  # the paper's 4-layer f
    n = 256
    bearing = (torch.rand(n) * 2 - 1) * math.radians(50)          # entity 0 seen at bearing
    bear = torch.zeros(n, t, m, 3)
    bear[:, 0, 0] = torch.stack([torch.ones(n), bearing.cos(), bearing.sin()], -1)
    x = torch.cat([torch.zeros(n, 5), bear.reshape(n, -1)], -1)
    k = torch.randint(0, k_n, (n,))
    assert torch.allclose(f(x)[torch.arange(n), k], f.at(x, k), atol=1e-5)
    theta = ang[None].expand(n, -1)
    assert torch.allclose(f._first(x, theta), _first_direct(f, x, theta), atol=1e-5)
    # visible after turning by theta_k iff |bearing - theta_k| < 50 deg
    opt = torch.optim.Adam(f.parameters(), lr=3e-3)
    for _ in range(300):
        kk = torch.randint(0, k_n, (n,))
        rel = torch.remainder(bearing - ang[kk] + math.pi, 2 * math.pi) - math.pi
        target = torch.zeros(n, m)
        target[:, 0] = (rel.abs() < math.radians(50)).float()
        loss = f_loss(f, x, kk, target, torch.ones(n, dtype=torch.bool))
        opt.zero_grad()
        loss.backward()
        opt.step()
    rel = torch.remainder(bearing[:, None] - ang[None] + math.pi, 2 * math.pi) - math.pi
    truth = rel.abs() < math.radians(50)
    pred = torch.sigmoid(f(x)[..., 0]) > 0.5
    assert (pred == truth).float().mean() > 0.93  # 'never visible' would score ~0.72


def test_actor_knows_which_history_slots_are_real():
    """At an episode's first step the T slots are copies of the reset frame; standing still
    for T - 1 steps must not look the same (history_mask): the step count since reset()
    sets the validity input, and a reset clears it."""
    from owc_policy.learning.actions import history_valid
    assert history_valid(torch.tensor([0, 1, 2, 7]), 3).tolist() == [
        [0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 1, 1]]
    cfg, env, pol, learner = _learner(num_envs=2, history_mask=True)
    obs = env.reset()
    pol.reset()
    steps = []
    for _ in range(3):
        _, info = pol.act(obs, return_info=True)
        steps.append(info["steps"].tolist())
    assert steps == [[0, 0], [1, 1], [2, 2]]
    pol.reset(torch.tensor([True, False]))
    _, info = pol.act(obs, return_info=True)
    assert info["steps"].tolist() == [0, 3]
    team = pol.teams[0]
    x = torch.zeros(2, 3, team.agent_dim)
    th = torch.zeros(2, 3)
    with pytest.raises(ValueError, match="valid"):
        team.actor_input(x, th)
    inp = team.actor_input(x, th, history_valid(torch.tensor([0, 5]), 3))
    assert not torch.equal(inp[0], inp[1])  # same frames, different validity


def test_cli_refuses_bad_values_with_one_line(capsys):
    from owc_policy.learning.train import main as train_main
    for argv, flag in ([["--steps", "-5"], "--steps"], [["--gamma", "nan"], "--gamma"],
                       [["--batch-size", "0"], "--batch-size"]):
        with pytest.raises(SystemExit) as e:
            train_main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert flag in err and "Traceback" not in err
    with pytest.raises(SystemExit) as e:
        train_main(["--help"])  # help text with a '%' in a docstring must not crash
    assert e.value.code == 0 and "--history-mask" in capsys.readouterr().out


def test_straight_through_clip_keeps_a_gradient_past_the_end():
    md = torch.tensor([0.2])
    u = torch.tensor([[-1.5], [1.5], [0.0]], requires_grad=True)
    _, s = squash(u, "vc", md, torch.zeros(3), straight_through=True)
    assert s.detach().tolist() == pytest.approx([0.0, 0.2, 0.1])  # values still clipped
    s.sum().backward()
    assert u.grad[:, 0].tolist() == pytest.approx([0.1, 0.1, 0.1])
    u2 = u.detach().clone().requires_grad_(True)
    squash(u2, "vc", md, torch.zeros(3))[1].sum().backward()
    assert u2.grad[:, 0].tolist() == pytest.approx([0.0, 0.0, 0.1])  # plain clip: dead zone


def test_inward_only_clip_drops_the_push_further_past_the_end():
    """Past +1 a gradient asking for more s (descent would raise u) is dropped, one asking
    for less passes; inside the range both pass; values are clipped as before."""
    md = torch.tensor([0.2])
    u = torch.tensor([[1.5], [1.5], [0.0], [-1.5], [-1.5]], requires_grad=True)
    _, s = squash(u, "vc", md, torch.zeros(5), straight_through=True, inward_only=True)
    assert s.detach().tolist() == pytest.approx([0.2, 0.2, 0.1, 0.0, 0.0])
    (s * torch.tensor([-1.0, 1.0, -1.0, 1.0, -1.0])).sum().backward()  # loss weights
    # d loss / d u = weight * S / 2: outward (u > 1, grad < 0; u < -1, grad > 0) -> 0
    assert u.grad[:, 0].tolist() == pytest.approx([0.0, 0.1, -0.1, 0.0, -0.1])
    with pytest.raises(ValueError, match="straight_through"):
        squash(u, "vc", md, torch.zeros(5), inward_only=True)
    with pytest.raises(ValueError, match="--straight-through true"):
        TrainConfig(st_inward_only=True, straight_through=False)
    old = json.loads(TrainConfig().to_json())
    del old["st_inward_only"]                         # a config.json of an older run
    assert TrainConfig.from_dict(old).st_inward_only is False


def test_critic_geometry_is_the_post_move_layout():
    cfg, env, pol, learner = _learner(critic_geometry=True, f_theta_input=True,
                                      history_mask=True)  # every option together
    a, e = env.n_agents, env.n_entities
    state = torch.zeros(1, env.state_dim)
    state[0, :2 * e] = torch.arange(2 * e, dtype=torch.float32) / 10.0
    from owc_policy.learning.actions import critic_action
    s = torch.tensor([[0.2, 0.0, 0.1]], requires_grad=True)
    act = critic_action(torch.zeros(1, a), s, pol.max_dist, torch.zeros(1, a))  # heading +x
    geo = learner._geometry(state, act).reshape(1, a, e, 3)
    pos = state[0, :2 * e].reshape(e, 2)
    moved0 = pos[0] + torch.tensor([0.2, 0.0])
    assert torch.allclose(geo[0, 0, 3, :2].detach(), pos[3] - moved0, atol=1e-6)
    assert geo[0, 0, 3, 2].item() == pytest.approx(float(torch.linalg.norm(pos[3] - moved0)),
                                                   abs=1e-5)
    geo[0, 2, 4, 2].backward()  # agent 2's distance to entity 4 depends on its own s only
    assert s.grad[0, 2] != 0 and s.grad[0, 0] == 0 and s.grad[0, 1] == 0
    assert pol.teams[0].critic.mlp.layers[0].in_features == env.state_dim + 5 * a + a * e * 3
    _fill_episode(env, pol, learner)
    assert math.isfinite(learner.update()["critic_loss0"])
    with pytest.raises(ValueError, match="world_frame_actions"):
        _learner(critic_geometry=True, world_frame_actions=False)


def test_device_option_is_checked_and_the_cpu_path_copies_nothing(capsys):
    from owc_policy.learning.policy import obs_to
    from owc_policy.learning.train import main as train_main, resolve_device
    assert resolve_device("cpu") == torch.device("cpu")
    if not torch.cuda.is_available():  # this machine: a one-line refusal, exit 2
        with pytest.raises(ValueError, match="no CUDA device"):
            resolve_device("cuda")
        with pytest.raises(SystemExit) as e:
            train_main(["--device", "cuda", "--steps", "64"])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "--device=cuda" in err and "Traceback" not in err
    with pytest.raises(SystemExit):
        train_main(["--device", "tpu"])
    assert "--device" in capsys.readouterr().err
    obs = SimpleNamespace(pos=torch.zeros(1, 3, 2), view_dir=torch.zeros(1, 3), note="x")
    assert obs_to(obs, torch.device("cpu")) is obs  # no copy on the device it is on
    moved = obs_to(obs, torch.device("meta"))     # another device: every tensor, a new object
    assert moved is not obs and moved.pos.device.type == "meta" and moved.note == "x"
    assert obs.pos.device.type == "cpu"


def test_cli_none_unsets_an_optional_field_and_refuses_other_words(capsys):
    """The cone's default is 30 deg: ``--g-cone-deg none`` gives eq. 5's delta_r (None), a
    number gives its value, and any other word a one-line error naming the flag."""
    from owc_policy.learning.cli import parse
    assert TrainConfig().g_cone_deg == 30.0
    assert parse(TrainConfig, ["--g-cone-deg", "none"]).g_cone_deg is None
    assert parse(TrainConfig, ["--g-cone-deg", "20"]).g_cone_deg == 20.0
    assert parse(TrainConfig, ["--adv-method", "None"]).adv_method is None
    with pytest.raises(SystemExit) as e:
        parse(TrainConfig, ["--g-cone-deg", "wide"])
    assert e.value.code == 2 and "--g-cone-deg" in capsys.readouterr().err
