"""Issue 13's learner defects, one test each (every one fails on the code before the fix):
time-limit truncation bootstraps, no contact penalty for a standing agent, an s that can take
any value with a gradient at the ends, the asymmetric state critic, theta' from the greedy
search, delayed actor updates."""
import json
import math
from types import SimpleNamespace

import pytest
import torch

from owc_policy.learning.config import TrainConfig
from owc_policy.learning.features import EnvSpec
from owc_policy.learning.learners import OffPolicyLearner, record_step
from owc_policy.learning.actions import squash
from owc_policy.learning.policy import Policy
from owc_policy.learning.replay import ReplayBuffer
from owc_policy.learning.train import train
from owc_sim.core import EnvConfig, make_env

SMALL = dict(mlp_hidden=32, fg_hidden=32, conv_filters=8, num_envs=4, batch_size=16,
             fg_batch_size=16, buffer_size=400, progress=False, max_steps=2)


def _learner(**kw):
    cfg = TrainConfig(**{**SMALL, **kw})
    env = make_env(EnvConfig(batch_size=cfg.num_envs, max_steps=cfg.max_steps, seed=3))
    spec = EnvSpec.from_env(env)
    pol = Policy(cfg, spec)
    return cfg, env, pol, OffPolicyLearner(cfg, spec, pol, torch.Generator().manual_seed(0))


def _fill_episode(env, pol, learner):
    """One 2-step episode of every env, recorded as train.py does (final row at the end)."""
    obs, state = env.reset(), env.state()
    prev = torch.full((env.batch_size, env.n_agents), float("nan"))
    last_pos = None
    for _ in range(env.cfg.max_steps):
        act, info = pol.act(obs, deterministic=False, return_info=True)
        nobs, r, done, _ = env.step(act)
        nstate = env.state()
        record_step(learner, pol, obs, info, r, prev, done, state, nobs, nstate)
        if done.all():
            last_pos = nobs.pos.clone()
        obs, state, prev = nobs, nstate, r
    return last_pos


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


def _one_step_gain_args(env, pol, learner, agent_pos, agent_dir, landmarks, act):
    """Place env 0's world, take ``act`` [1, A, 2] for one step, record it (and its final
    row) as train.py does: the arguments of ``learner.fg.reward_gain`` for that step."""
    env.reset()
    obs = env.reset_world_at(0, agent_pos=agent_pos, agent_dir=agent_dir,
                             landmark_pos=torch.as_tensor(landmarks))
    state = env.state()
    _, fin = pol.act(obs, deterministic=True, return_info=True)
    nobs, r, done, _ = env.step(act)
    learner.record(obs, fin, r, torch.full_like(r, float("nan")), done, state)
    learner.record(nobs, fin, torch.zeros_like(r), r, done, env.state(), final=True)
    buf, row = learner.buffer, torch.zeros(1, dtype=torch.long)
    return (buf, row, row, row + 1, buf.get("reward", row, row),
            buf.get("prev_reward", row, row), buf.obs(row, row), buf.obs(row + 1, row))


def test_g_label_is_the_agents_own_contribution():
    """Agent 0 steps onto a landmark while agent 1 walks away from another: the team reward
    falls, but agent 0's difference label is positive and agent 1's negative."""
    cfg, env, pol, learner = _learner(num_envs=1, g_label="difference")
    args = _one_step_gain_args(env, pol, learner, [[0.3, 0.0], [-0.5, 0.0], [0.0, -0.6]],
                               [0.0, math.pi, 0.0], [[0.5, 0.0], [-0.5, 0.0], [0.0, -0.6]],
                               torch.tensor([[[0.0, 0.2], [math.pi, 0.2], [0.0, 0.0]]]))
    gain, known = learner.fg.reward_gain(*args)
    assert known.all()
    assert gain[0, 0] == pytest.approx(0.2, abs=1e-4)    # 0.2 m closer to its landmark
    assert gain[0, 1] == pytest.approx(-0.2, abs=1e-4)   # walked 0.2 m off its landmark
    assert gain[0, 2] == pytest.approx(0.0, abs=1e-6)    # stood still
    learner.cfg.g_label = "team"
    gain_t, known_t = learner.fg.reward_gain(*args)
    assert not known_t.any()  # the team label needs r^t: unknown at the first step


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


def test_matching_label_gives_the_agent_nobody_needs_a_direction():
    """Agent 0 is the nearest agent to two landmarks, so under eq. 1 agent 1 walking to L1
    changes nothing (difference label 0); the matching label says it is going the right way,
    and that agent 2 looking off the landmark it stands on is not, whatever step it took."""
    cfg, env, pol, learner = _learner(num_envs=1, g_label="matching")
    to_l1 = math.atan2(-0.5, -0.8)
    args = _one_step_gain_args(env, pol, learner, [[0.3, 0.0], [0.3, 0.5], [0.0, -0.6]],
                               [0.0, to_l1, 0.0], [[0.5, 0.0], [-0.5, 0.0], [0.0, -0.6]],
                               torch.tensor([[[0.0, 0.0], [to_l1, 0.05], [0.0, 0.0]]]))
    gain, known = learner.fg.reward_gain(*args)
    assert known.all()
    probe = cfg.g_probe
    assert gain[0, 0] == pytest.approx(probe, abs=1e-4)   # faces its landmark, s = 0
    assert gain[0, 1] == pytest.approx(probe, abs=1e-4)   # heads for L1, nobody else's
    assert gain[0, 2] == pytest.approx(-probe, abs=1e-4)  # looks off the landmark it is on
    learner.cfg.g_label = "difference"
    gain_d, _ = learner.fg.reward_gain(*args)
    assert gain_d[0, 1] == pytest.approx(0.0, abs=1e-6)   # eq. 1: agent 0 is nearer to L1


def _known_matching_case(comm: str, g_label: str):
    """Agent 0 faces L1 (-x); agent 2, outside its FOV, is the better agent for L1, so the
    best assignment of all three sends agent 0 back to L0. Returns agent 0's gain."""
    cfg = TrainConfig(**{**SMALL, "num_envs": 1, "comm": comm, "g_label": g_label})
    env = make_env(EnvConfig(batch_size=1, max_steps=2, seed=3, comm=comm))
    pol = Policy(cfg, EnvSpec.from_env(env))
    learner = OffPolicyLearner(cfg, EnvSpec.from_env(env), pol,
                               torch.Generator().manual_seed(0))
    args = _one_step_gain_args(env, pol, learner, [[0.0, 0.0], [0.0, -0.9], [-0.5, 0.9]],
                               [math.pi, math.pi / 2, -math.pi / 2],
                               [[0.6, 0.0], [-0.55, 0.0], [0.0, -0.9]],
                               torch.tensor([[[math.pi, 0.0], [math.pi / 2, 0.0],
                                              [-math.pi / 2, 0.0]]]))  # absolute theta
    gain, known = learner.fg.reward_gain(*args)
    assert known.all()
    return float(gain[0, 0]), cfg.g_probe


def test_known_matching_counts_only_the_teammates_the_robot_knows_of():
    """Without comm agent 0 has never seen agent 2 (61 deg off its 50 deg half-FOV) nor
    agent 1 (behind), so its known_matching label is its own nearest landmark, L1: ahead,
    +probe; the full matching (agent 2 takes L1) says -probe. With full comm it has heard
    both, and the two labels agree."""
    g_known, probe = _known_matching_case("none", "known_matching")
    g_full, _ = _known_matching_case("none", "matching")
    assert g_known == pytest.approx(probe, abs=1e-4)
    assert g_full == pytest.approx(-probe, abs=1e-4)
    assert _known_matching_case("full", "known_matching")[0] == pytest.approx(g_full, abs=1e-6)
    with pytest.raises(ValueError, match="known_matching"):
        TrainConfig(task="predator_prey", g_label="known_matching")


def test_known_teammates_reads_own_views_heard_and_next_view():
    from owc_policy.learning.fg_train import known_teammates, matching_cost
    n, a, t, m = 1, 3, 2, 6
    topo = torch.zeros(n, a, t, a, m, dtype=torch.bool)
    heard = torch.zeros(n, a, t, a, dtype=torch.bool)
    nxt = torch.zeros(n, a, m, dtype=torch.bool)
    topo[0, 0, 0, 0, 1] = True     # agent 0 saw agent 1 two steps ago
    topo[0, 1, 1, 0, 2] = True     # a row agent 1 heard from agent 0: not agent 1's own view
    heard[0, 2, 1, 0] = True       # agent 2 heard agent 0
    nxt[0, 1, 2] = True            # agent 1 turns to a view with agent 2 in it
    k = known_teammates(topo, heard, nxt)[0]
    assert k.tolist() == [[True, True, False], [False, True, True], [True, False, True]]
    agents = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
    lms = torch.tensor([[0.9, 0.0], [0.1, 0.0]])
    only0 = torch.tensor([True, False])  # agent 0 alone takes its nearest landmark
    assert float(matching_cost(agents, lms, only0)) == pytest.approx(0.1, abs=1e-6)


def test_matching_cost_is_the_best_assignment():
    from owc_policy.learning.fg_train import matching_cost
    agents = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
    lms = torch.tensor([[0.9, 0.0], [0.1, 0.0]])    # the crossed assignment is the best
    assert float(matching_cost(agents, lms)) == pytest.approx(0.2, abs=1e-6)
    batch = torch.stack([agents, agents.flip(0)])   # [2, A, 2]: any leading shape
    assert matching_cost(batch, lms).shape == (2,)
    with pytest.raises(ValueError, match="as many landmarks as agents"):
        matching_cost(agents, lms[:1])


def test_g_scan_bearings_give_g_each_entitys_bearing_and_width():
    from owc_policy.learning.features import scan_bearings
    palette = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    scans = torch.zeros(1, 1, 1, 10, 3)             # [B, A, T, W, 3]
    scans[..., :4, 0] = 1.0                          # entity 0 on the 4 left-most pixels
    out = scan_bearings(scans, palette, math.radians(100), with_width=True).reshape(2, 4)
    assert out[0, 0] == 1.0 and out[0, 3] == pytest.approx(0.4)
    assert math.degrees(math.atan2(out[0, 2], out[0, 1])) == pytest.approx(30.0, abs=1e-4)
    assert out[1].abs().sum() == 0.0                 # entity 1 unseen: all zero
    cfg, env, pol, _ = _learner(g_scan_bearings=True)
    base = Policy(TrainConfig(**SMALL, g_scan_bearings=False), EnvSpec.from_env(env))
    extra = EnvSpec.from_env(env).g_bearing_dim
    assert pol.teams[0].g.mlp.layers[0].in_features == \
        base.teams[0].g.mlp.layers[0].in_features + extra
    act = pol.act(env.reset(), deterministic=True)  # the search runs on the wider input
    assert act.shape == (cfg.num_envs, env.n_agents, 2) and torch.isfinite(act).all()


def test_a_checkpoint_written_before_g_scan_bearings_loads_as_it_was_trained():
    old = json.loads(TrainConfig(**SMALL).to_json())
    del old["g_scan_bearings"]                      # a config.json of an older run
    assert TrainConfig.from_dict(old).g_scan_bearings is False
    assert TrainConfig().g_scan_bearings is True     # today's default


def test_entity_aim_faces_the_entity_g_credits_not_the_middle_of_the_view():
    """Entity 0 is in view at candidates 10..20, entity 1 at 18..28; g wants entity 0 (and a
    little entity 1), so the best view {0, 1} is candidates 18..20: its middle (19) is 40 deg
    off entity 0, which sits at candidate 15."""
    from owc_policy.learning.vc import arc_centre, entity_aim

    class G:  # g's two-stage interface, scores by hand
        def from_first(self, first, s):
            return 5.0 * s[:, 0] + 0.1 * s[:, 1]

    p = torch.zeros(1, 36, 2)
    p[0, 10:21, 0] = 0.9
    p[0, 18:29, 1] = 0.9
    bits = (p > 0.5).float()
    q = torch.sigmoid(G().from_first(None, bits[0]))[None]           # [1, K]
    best = arc_centre(q)
    assert int(best) == 19
    assert int(entity_aim(G(), torch.zeros(1, 4), p, best)) == 15
    p_none = torch.zeros(1, 36, 2)                                   # nothing predicted
    assert int(entity_aim(G(), torch.zeros(1, 4), p_none, best)) == 19  # falls back
    with pytest.raises(ValueError, match="vc-aim"):
        TrainConfig(vc_aim="middle")


def _matching_label(cone, facing: float) -> bool:
    """g's label of agent 0 (at the origin, its landmark 0.5 m along +x) stepping 0 m while
    facing ``facing`` rad, teammates parked on theirs, with TrainConfig.g_cone_deg = cone."""
    cfg, env, pol, learner = _learner(num_envs=1, g_label="matching", g_cone_deg=cone)
    parked = [[-0.8, 0.8], [-0.8, -0.8]]
    args = _one_step_gain_args(env, pol, learner, [[0.0, 0.0]] + parked, [facing, 0.0, 0.0],
                               [[0.5, 0.0]] + parked,
                               torch.tensor([[[facing, 0.0], [0.0, 0.0], [0.0, 0.0]]]))
    gain, _ = learner.fg.reward_gain(*args)
    return bool(gain[0, 0] > learner.fg.label_threshold())


def test_g_cone_labels_only_directions_near_the_landmark():
    """Facing 45 deg off its landmark, the probe still lowers the assignment cost (eq. 5's
    delta_r: y = 1), but by less than g_probe cos(30 deg): with g_cone_deg 30 the label is 0.
    Facing it straight is 1 under both."""
    assert _matching_label(None, 0.0) and _matching_label(None, math.radians(45))
    assert _matching_label(30.0, 0.0) and not _matching_label(30.0, math.radians(45))
    assert _matching_label(60.0, math.radians(45))
    with pytest.raises(ValueError, match="g-cone-deg"):
        TrainConfig(g_cone_deg=95.0)
    old = json.loads(TrainConfig(g_cone_deg=30.0).to_json())
    assert TrainConfig.from_dict(old).g_cone_deg == 30.0  # a value written is kept
    del old["g_cone_deg"]                     # a checkpoint written before the field existed
    assert TrainConfig.from_dict(old).g_cone_deg is None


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


def _probe_labels(facing: float, g_label: str = "pursuit", task: str = "predator_prey",
                  agents=((0.0, 0.0), (-0.8, 0.8), (-0.8, -0.8), (0.5, 0.0)),
                  landmarks=None):
    """Every agent standing still (s = 0), agent 0 facing ``facing`` rad. predator_prey by
    default: predator 0 at the origin, the prey 0.5 m along +x, the others and the obstacles
    far away. Returns (gain [A], known [A], the labels y [A] of learner.fg with each team's
    threshold)."""
    from owc_policy.learning.evaluate import env_config
    cfg = TrainConfig(**{**SMALL, "num_envs": 1, "task": task, "g_label": g_label})
    env = make_env(env_config(cfg, 1, 3))
    spec = EnvSpec.from_env(env)
    pol = Policy(cfg, spec)
    learner = OffPolicyLearner(cfg, spec, pol, torch.Generator().manual_seed(0))
    agents = [list(p) for p in agents]
    env.reset()
    n_other = env.world.n_entities - env.n_agents
    if landmarks is None:
        landmarks = [[0.9, 0.9 - 0.4 * k] for k in range(n_other)]
    obs = env.reset_world_at(0, agent_pos=agents, agent_dir=[facing] + [0.0] * (len(agents) - 1),
                             landmark_pos=landmarks)
    state = env.state()
    _, fin = pol.act(obs, deterministic=True, return_info=True)
    act = torch.tensor([[[facing, 0.0]] + [[0.0, 0.0]] * (len(agents) - 1)])
    nobs, r, done, _ = env.step(act)
    learner.record(obs, fin, r, torch.zeros_like(r), done, state)
    learner.record(nobs, fin, torch.zeros_like(r), r, done, env.state(), final=True)
    buf, row = learner.buffer, torch.zeros(1, dtype=torch.long)
    gain, known = learner.fg.reward_gain(buf, row, row, row + 1, buf.get("reward", row, row),
                                         buf.get("prev_reward", row, row),
                                         buf.obs(row, row), buf.obs(row + 1, row))
    y = [bool(gain[0, i] > learner.fg.label_threshold(int(spec.is_adversary[i])))
         for i in range(env.n_agents)]
    return gain[0], known[0], y


def test_pursuit_label_faces_the_prey_within_the_cone():
    """g_label pursuit: a predator facing the prey (0 deg) gets y = 1 although no catch
    happened (the team label's r^{t+1} - r^t is 0: y = 0), 45 deg off it gets 0 with the
    30 deg cone, facing away 0; the prey's column stays the team gain."""
    gain, known, y = _probe_labels(0.0)
    assert y[0] and known.all()
    assert gain[0] == pytest.approx(0.02, abs=1e-4)           # the whole probe step
    assert gain[3] == 0.0 and not y[3]                        # the prey: r - pr of no catch
    assert not _probe_labels(math.radians(45))[2][0]
    assert not _probe_labels(math.pi)[2][0]
    assert not _probe_labels(0.0, g_label="team")[2][0]     # the sparse catch reward
    with pytest.raises(ValueError, match="pursuit"):
        TrainConfig(g_label="pursuit")                        # simple_spread: not this label


def test_guard_label_faces_the_point_between_adversary_and_target():
    """g_label guard (keep_away): defender 0 at (0, 0.3), the target at the origin, the
    adversary at (0.6, 0): the guard point is (0.3, 0), 45 deg below +x. Facing it is y = 1;
    facing the target (-90 deg, the way the team reward's "stay near the target" term
    points) is 0. The team label gives both directions the same gain; the adversary's column
    is the team gain."""
    ka = dict(task="keep_away", agents=((0.0, 0.3), (-0.8, 0.8), (-0.8, -0.8), (0.6, 0.0)),
              landmarks=[[0.0, 0.0]])
    gain, known, y = _probe_labels(-math.pi / 4, "guard", **ka)
    assert y[0] and known.all()
    assert gain[0] == pytest.approx(0.02, abs=1e-4)           # the whole probe step
    assert gain[3] == pytest.approx(-0.6)     # r - pr: -(adversary to target), pr = 0 here
    assert not _probe_labels(-math.pi / 2, "guard", **ka)[2][0]
    team_g = _probe_labels(-math.pi / 4, "team", **ka)[0][0]  # the shared r - pr: the
    assert team_g == _probe_labels(-math.pi / 2, "team", **ka)[0][0]  # same either way
    with pytest.raises(ValueError, match="guard"):
        TrainConfig(g_label="guard", task="predator_prey")
