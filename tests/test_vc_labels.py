"""g's labels (eq. 5's reward change, read per agent: difference, matching, known_matching,
the cone, pursuit, guard), g's scan bearings and where the search aims: what each label says
for hand-placed worlds."""
import json
import math

import pytest
import torch

from owc_policy.learning.config import TrainConfig
from owc_policy.learning.features import EnvSpec
from owc_policy.learning.learners import OffPolicyLearner
from owc_policy.learning.policy import Policy
from owc_sim.core import EnvConfig, make_env

from learning_helpers import SMALL, small_learner as _learner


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
