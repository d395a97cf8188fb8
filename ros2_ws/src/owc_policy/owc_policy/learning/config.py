"""Configuration of a training run: one dataclass, one docstring per field (CleanRL style).

Everything that shapes the networks or the algorithm lives here, so a checkpoint that stores
``asdict(TrainConfig)`` as JSON can rebuild the exact policy with nothing else. Values taken
from the paper (Sec. IV-A) are marked *paper*; the others are our choices, each with its reason.

"Steps" everywhere means **environment transitions summed over the batch of environments**:
one batched ``env.step`` on B environments counts B steps (agents are not multiplied in). A
200K-step run with ``num_envs=64`` is therefore 3,125 batched steps = 10,000 episodes of 20
steps.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass
from typing import Optional

from owc_common.world import COMM_MODES as COMMS
from owc_common.world import TASKS, World
from owc_sim.core.config import strict_from_dict

ALGOS = ("maddpg", "ddpg", "rmaddpg", "marl_trans")
METHODS = ("vc", "base")
CRITIC_INPUTS = ("state", "features")
PPO_VALUES = ("state", "shared")
G_LABELS = ("difference", "team", "matching", "known_matching", "pursuit", "guard")
# g labels made for one task (what each needs of it), refused on any other
LABEL_TASKS = {"known_matching": ("simple_spread", "assigns agents to landmarks"),
               "pursuit": ("predator_prey", "probes the way to the prey"),
               "guard": ("keep_away", "probes the way between the adversary and the target")}
# of those, the ones that score a probe step towards a target point (fg_train.target_gain)
PROBE_TARGET_LABELS = ("pursuit", "guard")
VC_AIMS = ("view", "entity")  # where the search turns (vc.search)
VC_SCORES = ("map", "belief")  # what g scores per candidate (vc.search)


@dataclass
class TrainConfig(World):
    # ---- the world: task, n_agents, comm, fov_deg, scan_width, max_steps, history ------
    # are owc_common.world.World's fields (the simulator's EnvConfig has the same ones), so
    # the checkpoint's config carries the world it was trained in.
    # ---- experiment -------------------------------------------------------------------
    algo: str = "maddpg"
    """maddpg (centralised critic) | ddpg (decentralised critic) | rmaddpg (LSTM after the conv
    encoder) | marl_trans (PPO with attention over received messages)."""
    method: str = "vc"
    """Good team: vc (theta by the f/g 36-angle search, actor outputs s only) | base (actor
    outputs theta and s)."""
    adv_method: Optional[str] = None
    """Adversary team (predator_prey, keep_away): vc | base; None = same as ``method``. The
    paper's two cases are ``--method vc`` (both teams) and ``--method base --adv-method vc``
    (only the adversary uses visual coordination)."""
    steps: int = 200_000
    """Total environment steps (transitions summed over the env batch, see module doc)."""
    seed: int = 0
    """Seeds torch (networks, sampling, noise) and the env; same seed -> same numbers."""
    name: Optional[str] = None
    """Run name; logs go to runs/<name>/ (default task_algo_comm_method_s<seed>)."""
    # ---- environment ------------------------------------------------------------------
    num_envs: int = 64
    """B, environments stepped together. Ours: with one batch-256 update per 64 env steps
    (``update_every`` 1), 64 envs act once per update instead of 4 times (16 envs,
    ``update_every`` 4): 650 vs 590 env steps/s on one core here, same replay ratio (each
    transition sampled ~4 times)."""
    # ---- networks (paper sizes) ---------------------------------------------------------
    conv_layers: int = 4
    """*paper*: four 1D conv layers."""
    conv_filters: int = 64
    """*paper*: 64 filters."""
    conv_kernel: int = 4
    """*paper*: kernel size 4."""
    conv_stride: int = 2
    """Ours (paper silent): stride 2 halves the width per layer, 64 px -> 4 positions x 64
    filters = 256 features; stride 1 would cost ~8x the compute for no gain in this
    resolution."""
    conv_padding: int = 1
    """Ours (paper silent): padding 1 with kernel 4 / stride 2 halves the width exactly."""
    mlp_layers: int = 5
    """*paper*: actor and critic MLPs have 5 linear layers ..."""
    mlp_hidden: int = 256
    """*paper*: ... of 256 units."""
    fg_layers: int = 4
    """*paper*: f and g are 4-layer MLPs ..."""
    fg_hidden: int = 256
    """*paper*: ... of 256 units."""
    lstm_hidden: int = 256
    """R-MADDPG: LSTM cell size (paper silent; equals the conv feature size)."""
    attn_heads: int = 4
    """MARL-TRANS: attention heads over received messages (ours)."""
    share_team_params: bool = True
    """Ours: agents of a team share actor / critic / f / g weights, with a one-hot agent id
    in the input. Homogeneous agents; one batched pass for all agents is much cheaper."""
    # ---- optimisation -----------------------------------------------------------------
    lr_actor: float = 1e-3
    """*paper*: Adam lr of the actor."""
    lr_critic: float = 1e-3
    """*paper*: Adam lr of the critic (and of the conv encoder with ``critic_input`` features;
    with the state critic the encoder is trained by the actor, at ``lr_actor``)."""
    lr_fg: float = 5e-4
    """*paper*: Adam lr of f and g."""
    gamma: float = 0.9
    """Ours (paper silent): horizon ~10 steps, the time any landmark of the 2 m field needs at
    S = 0.2 m per step within the 20-step episode. With the MPE value 0.95 and tau 0.01 the
    critic had not even converged after 50K steps of our budget."""
    tau: float = 0.02
    """Ours (paper silent): Polyak rate of target networks, applied on actor updates (every
    ``policy_delay`` critic updates, as TD3). MPE uses 0.01 with far more updates."""
    batch_size: int = 256
    """Ours: sampled transitions per update, one update per 64 env steps. Issue 13's scratch
    runs with this ratio learned where batch 64 every 16 steps (the earlier default, same
    replay ratio) stayed near random: less noise per gradient step, a quarter of the
    per-update overhead."""
    update_every: int = 1
    """Ours: batched env steps between updates (1 = one update every 64 env steps at 64 envs)."""
    buffer_size: int = 200_000
    """Ours: replay capacity in transitions (last 10,000 episodes; scans stored as uint8)."""
    learning_starts: int = 4_000
    """Ours: env steps of uniform random actions before the first update (250 episodes)."""
    grad_clip: float = 1.0
    """Ours: max grad norm for actor and critic (MADDPG reference uses 0.5)."""
    expl_noise: float = 0.3
    """Ours: std of Gaussian exploration noise added to the actor's outputs (in [-1, 1] units,
    before the clip that maps them to s and theta), decayed linearly to ``expl_noise_final``
    over training."""
    expl_noise_final: float = 0.05
    """Ours: final exploration noise std."""
    critic_input: str = "state"
    """Centralised critics (maddpg, rmaddpg): ``state`` = the true world state (every entity's
    position, every agent's view direction; ``BatchedEnv.state()``) plus all actions, an
    asymmetric actor-critic (Pinto et al. 2018), which centralised training allows and which
    is standard for sim-to-real: the actor still sees only its scans and messages, and the
    conv encoder is trained through the actor. ``features`` = the paper's critic on every
    agent's visual features (the encoder is trained by the critic). Issue 13 measured that
    argmax_theta Q of the ``features`` critic pointed no closer to a landmark than chance.
    DDPG's critic is decentralised: the agent's own features (``ddpg_critic_state``: the
    true state with its own action only)."""
    ddpg_critic_comm: bool = False
    """Ours: DDPG's decentralised critic reads the conv features and own state only, not the
    messages (the actor keeps them), so Q cannot be fitted to teammates' reported positions
    in place of the agent's own scan. True: the paper's critic on the actor's whole input.
    With the messages in it DDPG Full + vc pinned s at full speed on both seeds (36.4 %);
    without them both seeds stop on landmarks (86.4 %), OWC + vc seed 0 and none + vc seed
    0 too (86.8 / 87.6), but OWC + vc seed 1 pinned all the same (35.3 %; see
    ``st_inward_only``): the messages made the trap likelier, they are not its only cause
    (results/README.md, DDPG critic without comm)."""
    ddpg_critic_state: bool = False
    """Ours (off until measured): DDPG's decentralised critic reads the true world state
    (``BatchedEnv.state()``), the agent's own world-frame action, its own post-move geometry
    (every entity relative to where it moves, and the distance, as ``critic_geometry``) and a
    one-hot of which agent it is, in place of its conv features: the asymmetric critic of
    ``critic_input`` = state without the teammates' actions, so the learners stay independent
    (no agent's Q reads another's action) and the conv encoder is trained through the actor.
    Why: DDPG + vc seeds pinned s at full speed with the features critic, which must infer
    from one scan how far the landmark is before it can value a slower step. Measured
    (``paper_grid.py --recipe dst``, OWC, seeds 0 / 1, 10K episodes): vc 75.5 / 76.1 %
    (belief 82.9 / 83.2; the features critic had 86.8 / 35.3, seed 1 pinned), base 89.1 /
    87.7 % (64.6 / 44.6). No seed pins, but base gains far more than vc, so vc < base and
    the paper's comparison is lost; the vc agents stand still far from every landmark on 29-46
    % of their steps (benchmarks/policy_diagnostics.py). Off: the paper's DDPG critic."""
    world_frame_actions: bool = True
    """Ours: the state critic reads each agent's action in the world frame (absolute heading
    and displacement, actions.critic_action) like the positions it reads, instead of the
    turn relative to the agent's own view, which Q would have to rotate by the view
    direction itself (measured in results/ablation.md)."""
    critic_geometry: bool = True
    """Ours: the state critic also reads every entity's position relative to each agent's
    position *after* its move, and that distance (learners._geometry): the reward is a
    function of exactly these, so Q need not learn cm-precise differences of raw coordinates,
    and its gradient in s points straight at the landmark. Issue 13 had found agents facing
    a landmark 0.1-0.3 m ahead stopping short (median s / d 0.69 at 1.8M steps). Measured
    with ``straight_through`` (OWC + vc, seed 0, results/ablation.md): 34.9 / 52.7 / 67.1 /
    63.7 % at 100-400K env steps, where the run without both had 14.7 / 21.1 / 26.4 / 35.1 %
    and reached 64.3 % only at 1.8M. The shipped checkpoints were trained without it."""
    straight_through: bool = True
    """Ours: the clip of the actor's s output passes its gradient as the identity (values
    still clipped), so an output past -1 still learns which way Q wants it; with a plain
    clip, 26 % of the agent-steps of the 1.8M-step run sat in the clip's dead zone. Measured
    together with ``critic_geometry`` (see there)."""
    st_inward_only: bool = False
    """Ours (with ``straight_through``): past an end of [-1, 1] the clip passes only the part
    of Q's gradient that points back into the range; the part pushing further out is
    dropped (like Hausknecht and Stone's inverted gradients for bounded actions, 2016,
    without the scaling inside the range). Why: with the plain straight-through, where Q
    says "faster" the raw s output walks ever further past +1 (its action_penalty
    balances it only far out), and then exploration noise no longer brings a step below
    full speed, so the replay holds no slower step for the critic to learn that stopping
    pays. DDPG OWC + vc nocc seed 1 ended at 35.3 % (0.2 m: 82.2 %) with 99.5 % of its
    agent-steps at full speed and the raw output at 3.2 / 4.9 / 6.4 (10 / 50 / 90 %
    quantiles; benchmarks/policy_diagnostics.py); seed 0 of that cell, unpinned, had -3.8
    / -1.6 / +1.8. Measured (``paper_grid.py --recipe noccin``, DDPG OWC + vc, the cell's
    800K schedule, 10K episodes): seed 1 35.3 -> 56.8 %, seed 0 86.8 -> 70.2 %. The raw
    output now stays at the ends (quantiles -1.0 / -1.0 / +1.0) and full speed falls to
    10-13 % of the steps, but the agents stand still far from every landmark on 36 % of
    their steps (12 % before) and reach fewer landmarks at any step (67-78 %, 94 %): the
    same trade as ``explore_clipped``. Off: DDPG's critic, not the clip, decides s badly."""
    action_penalty: float = 0.1
    """Ours: weight of mean(relu(|u| - 1)^2) in the actor loss. The actor's outputs u are used
    clipped to [-1, 1] (s = S (u + 1) / 2), so the gradient of Q reaches every s in [0, S] in
    full (a tanh squash gave median slopes of 0.03-0.08 and agents that could not stop); this
    term pulls outputs that left the range back, where the clip has no gradient."""
    target_noise: float = 0.1
    """TD3's target policy smoothing: std of the Gaussian noise on the target actor's outputs
    (in [-1, 1] units) in the critic target, clipped to +-``target_noise_clip``."""
    target_noise_clip: float = 0.25
    """Clip of the target policy noise."""
    explore_clipped: bool = False
    """Ours (off until measured on more than one cell): the exploration noise and TD3's target
    smoothing noise are added to the actor's s output *clipped* to [-1, 1], not to the raw
    output. Raw, an output pinned past +1 (full speed) stays past it with the noise too, so
    the replay never holds a slower step and the critic never learns that stopping pays:
    DDPG Full + vc (seed 0) had 99.9 % of its agent-steps pinned at full speed and stopped on
    no landmark (benchmarks/policy_diagnostics.py). TD3 adds its noise to an action inside
    its bounds for the same reason. Measured, DDPG + vc seed 0, 500-episode evaluations at
    100-600K env steps (results/README.md): Full 25 / 26 / 55 / 34 / 27 / 33 % against 21 /
    26 / 29 / 31 / 33 / 34 without; OWC 18 / 9 / 54 / 65 / 26 / 23 % against 12 / 19 / 62 /
    72 / 50 / 75. It unpins s (13 % of steps at full speed at 600K) but those agents then
    idle far from the landmarks (42 % of their steps there): off."""
    policy_delay: int = 2
    """TD3's delayed actor updates: one actor (and target) update every this many critic
    updates."""
    amp_bf16: bool = False
    """Ours: run the conv encoder and the actor of the off-policy update under bf16 autocast
    (weights, critic, targets, losses and Adam stay float32). ~2x on those passes on a CPU
    with AMX (benchmarks/update_cost.py); off by default until measured on learning."""
    history_mask: bool = False
    """Ours, off (measured, see ``f_theta_input``): the actor also reads which of the T
    history slots hold observations of this episode (1) and which are copies of the reset
    frame (0); Policy counts its act calls since reset(). The idea: 'I have not moved for
    two steps' (parked on a landmark, out of sight from inside its disc) reads the same as
    an episode's first step, whose history is T copies. With it, agents left the landmark
    they stood on less often (19 vs 40 % of their steps there) but idled far from every
    landmark on 56 % of their steps."""
    n_step: int = 1
    """Critic targets from n-step returns (G + gamma^k Q', k <= n, cut at the episode's end;
    replay.py ``n_step``): reward reaches the value n times faster, at the price of a bias
    from the exploring behaviour policy (Rainbow, D4PG use 3-5). 1 = one-step TD."""
    lr_decay: bool = True
    """Ours: learning rates decay linearly to ``lr_final_frac`` of their start over the run
    (against late oscillation of the final policy, which is what is shipped and scored)."""
    lr_final_frac: float = 0.1
    """Final learning rate as a fraction of the initial one (with ``lr_decay``)."""
    # ---- visual coordination ---------------------------------------------------------
    n_directions: int = 36
    """*paper*: N_D = 36 candidate view directions, every 2 pi / N_D, relative to the current
    view direction."""
    delta_r: float = 0.001
    """*paper*: y = 1 iff r^{t+1} - r^t > delta_r (eq. 5)."""
    g_label: str = "matching"
    """What eq. 5's r^{t+1} - r^t is for g's label. ``team``: the shared team reward, the
    paper's literal reading; it mixes teammates' progress into 'did my view direction
    help' (issue 13: at 600K steps only ~30 % of the directions the search chose faced an
    uncovered landmark). ``difference`` (simple_spread; other tasks fall back to team): the
    change of the team reward that the agent's own move made, R(P') - R(P' with the agent
    still at its old position), on the true positions centralised training has -- a
    difference reward (Wolpert and Tumer 2002). ``matching`` (simple_spread): whether a
    ``g_probe`` step along the direction taken lowers the cost of the best one-to-one
    assignment of agents to landmarks (the sum of agent-landmark distances, minimised over
    assignments), teammates at their new positions: every agent then has a landmark of its
    own to turn to, where eq. 1's minimum gives an agent that is nobody's nearest no signal,
    and the label does not depend on the step length the actor chose. ``known_matching``
    (simple_spread; ours): ``matching`` with only the agents the robot has information about
    counted in the assignment (itself, those in its own views of the last T steps or in the
    view it turns to, those it heard from; fg_train.known_teammates), so the label is a
    function of what g reads plus true positions: without communication ``matching``'s
    best assignment depends on teammates the robot never saw, which g cannot predict (none
    + vc crowded onto the same landmarks, all covered 27 %). With full comm it is
    ``matching``. Measured without comm (MADDPG none + vc, 800K steps, seed 0, 10K episodes,
    results/ablation_known.md): 66.9 % with ``matching``, 81.1 % with ``known_matching``
    (all covered 60 %), 86.5 % (89.6 with ``vc_score belief``) with ``vc_memory`` 3 too;
    seed 1 of that: 81.5 % (86.7 belief); none base 84.9 %. At OWC with ``vc_memory`` 3
    (seed 0) it neither helps nor loses: 86.6 / 89.2 % map / belief against 86.1 / 89.8
    with ``matching``. Not the default (decided on paper_grid.py --recipe km3's cells):
    with ``vc_memory`` 3 it gives OWC 84.2 / 88.2 % (2 seeds) and Full 85.4 / 89.9 (seed 0)
    against 85.1 / 87.0 and 85.8 / 89.1 for this default over 3 seeds, level within the
    seed spread; it pays only without comm, where the shipped none_vc uses it. ``pursuit``
    (predator_prey only; ours): the good agents' label is whether a ``g_probe`` step along
    the direction taken brings the predator closer to the prey by more than ``g_probe``
    cos(``g_cone_deg``), i.e. it faces within the cone of the way to the prey; the prey keeps
    the team label. The catch reward is sparse (+10 per touch, nothing between), so with
    ``team`` r^{t+1} - r^t > delta_r is 1 only on the step a catch starts and g learns no
    direction. Measured (200K steps, seed 0, 10K episodes, results/README.md): capture with
    vc 47.2 % OWC / 67.0 % Full with ``team``, 66.0 / 86.5 % with ``pursuit``, against
    80.7 / 73.0 % with base. ``guard`` (keep_away only; ours): the same probe towards the
    midpoint between the adversary and the target (a defender there blocks the adversary's
    straight way in). Measured (200K steps, seed 0, 10K episodes; results/fig6_guard.md): no
    gain, 14.1 / 13.3 % defended at Full / OWC against 14.9 / 13.2 with ``team`` and 20.2 /
    21.0 with base; its curve led early (OWC 31.4 % at 80K, team 19.2) and then fell as the
    adversary's vc learned, as every keep_away cell's does. keep_away and
    predator_prey with ``difference`` or ``matching`` use ``team``. Training-time only;
    acting is unchanged."""
    vc_random_prob: float = 0.3
    """Ours: during training theta is a uniformly random candidate with this probability, else
    the f/g search result (Algorithm 2). Random directions give f and g data about every angle;
    the search keeps the visited states close to those at execution."""
    f_scan_bearings: bool = True
    """Ours, beyond eq. 2: f also gets, per history step and entity, whether and at which
    angle (mean pixel ray) the entity appears in the agent's *own* scans. Eq. 2's inputs say
    only *that* an entity is somewhere in the ~100 deg FOV, so f cannot tell which of the
    36 candidates faces it; measured with f/g from eq. 2 alone, even an oracle distance s
    covered only 23% of the landmarks. Set False for the paper's inputs exactly."""
    g_scan_bearings: bool = True
    """Ours, beyond eq. 4: g also gets the own-scan bearings f gets, with each entity's apparent
    width (``features.scan_bearings(with_width=True)``). Eq. 4's g sees positions, view
    directions and topology rows only, so it cannot tell whether the landmark a candidate view
    shows is near or far, or the one a teammate already stands on. Measured together with
    ``g_label = "matching"`` (OWC + vc, 400K steps, seed 0, 4,000 episodes, results/ablation.md):
    75.9 +- 0.9 % against 69.5 +- 0.9 % with neither."""
    g_theta_input: bool = True
    """Ours, beyond eq. 4: g also takes the candidate's angle (cos, sin, relative to the current
    view), g(history, S-hat, theta), so it scores each of the N_D candidates itself instead of
    each distinct predicted view: with its own-scan bearings (``g_scan_bearings``) and the
    cone label (``g_cone_deg``) it can prefer the candidate that faces the agent's landmark
    within a view, where a view-only g gives the whole arc of about one FOV one score
    (``vc_aim`` then has no choice to make: it must be ``view``). 36 g rows per agent when
    acting instead of one per distinct view (training about 25 % slower). Measured
    (simple_spread, 800K steps, 10K episodes; results/table1.md, results/ablation_cone.md):
    with ``g_cone_deg`` 30, the first vc runs at or above base; without the cone 56.1 % at
    400K (OWC, seed 0), where the view-only g had 76.0 %. False = one g score per distinct
    predicted view (Algorithm 2 as written; checkpoints before 2026-12-21)."""
    g_probe: float = 0.02
    """m: the probe step of the probe labels (matching, known_matching, pursuit, guard;
    small: the label is the sign of a directional derivative, so it does not depend on the
    step length the actor chose)."""
    g_cone_deg: Optional[float] = 30.0
    """deg, the probe labels only: y = 1 iff the probe lowers the assignment cost (pursuit /
    guard: the distance to the target point) by more than ``g_probe`` cos(cone), i.e. the
    direction taken is within this cone of the way to the agent's landmark in the best
    assignment or to the target point (the cost's gradient in the agent's position is
    the unit vector to that landmark). None (``--g-cone-deg none``) = eq. 5's ``delta_r``,
    which with a 2 cm probe labels a whole half-plane of directions (within 87 deg) 1: g then
    cannot prefer a view with the landmark ahead to one with it at the edge. Measured (OWC +
    vc, seed 0; results/ablation_cone.md): it is what makes ``g_theta_input`` work (78.7 %
    at 400K with it, 56.1 % without); with the view-only g it does not pay (a 1.0M-step run
    ended at 72.0 %, 10K episodes, below the 78.4 % of the 1.2M run without it); trained with
    ``vc_aim entity``, 74.9 % at 400K with 30 deg against 56.6 % without. Training-time only."""
    g_f_candidates: int = 0
    """Ours, beyond the paper: g also learns, on every update, from f's predicted views (its
    probabilities, detached) of this many random candidate directions per sampled row, each
    labelled by the probe label of that candidate's direction (the current view direction +
    theta_k; the matching labels on simple_spread only). Why: eq. 5 teaches g on the true view
    of the direction taken (teacher forcing) while the search scores f's predictions, and with
    true views the same g and actor score 93.5 % (OWC) against 85.7 with f's
    (results/search_diagnostics.md): g learns what f's views of good and bad directions look
    like, and on the candidates it never took. 0 = off (the paper). Training-time only (acting
    is unchanged); 4 candidates add about 29 ms to an f / g update on one core here (g's own
    loss: 8 ms; a one-off timing of the losses at the update's 384 rows). Measured (MADDPG OWC
    + vc, ``paper_grid.py --recipe gf4``, 800K env steps, seeds 0 / 1 / 2, 10K episodes,
    against the grid cells of the same seeds without it): 87.1 / 87.1 / 87.8 % with ``map``
    scoring (85.9 / 85.3 / 84.0 without; mean 87.3 against 85.1) and 89.7 / 90.3 / 91.0 % with
    ``vc_score belief`` (86.4 / 87.6 / 86.9; mean 90.3 against 87.0), where OWC base scores
    86.1 / 87.5 / 85.1. So the belief search beats base by 4.1 points on the mean, the paper's
    order (vc > base), though not its +10. Full (seed 0): 87.8 map / 92.8 belief against 87.1 /
    89.0 without, base 89.5 over 3 seeds (88.5 on seed 0). Off by default so the archived grid
    cells keep their meaning; its rows are in results/table1.md."""
    vc_aim: str = "view"
    """Where the search turns once g has picked the best predicted view (vc.search): ``view``
    = the middle of the arc of candidates predicting that view (as Algorithm 2 reads: the
    best candidate); ``entity`` = the middle of the arc where f sees the entity of that view
    that g credits most (vc.entity_aim), i.e. facing it. Acting only: it changes no network
    and applies to any vc checkpoint (``evaluate --vc-aim``)."""
    vc_score: str = "map"
    """What g scores for each candidate (vc.search): ``map`` = f's prediction binarised at 0.5
    (topological information is binary, Sec. III-B; g was trained on true binary views);
    ``belief`` = f's probabilities themselves (ours): g's first layer is linear in S-hat, so
    an entity f is unsure of counts in proportion to f's belief instead of all or nothing.
    Acting only, any vc checkpoint (``evaluate --vc-score``); the shipped owc_vc / full_vc use
    it. Measured on the final checkpoints of results/table1.md, 10K episodes each: MADDPG OWC
    85.1 -> 87.0 and Full 85.8 -> 89.1 % (3 seeds), none 66.9 -> 65.8, DDPG / R-MADDPG /
    MARL-TRANS OWC +3.8 / +3.3 / +6.9 points; median turn error 22 -> 17 deg
    (results/search_diagnostics.md). Training keeps ``map``: with ``belief`` in the rollouts
    too (km3 at OWC, seed 0, 800K) the final policy scored 87.8 % belief / 83.5 % map against
    89.2 / 86.6 trained with ``map`` (results/README.md, 2026-12-24 #12)."""
    vc_memory: int = 1
    """Ours, beyond the paper: f and g read the vc inputs (eq. 2 and 4: positions, directions,
    topology and own-scan bearings of the last T steps) of this many decision steps spaced T
    apart, newest first: steps t, t-T, t-2T, ..., so ``vc_memory`` x T frames in all, with a
    validity flag per older slot (0 and the slot zeroed before the episode's start;
    features.with_memory). 1 = the paper's T-step history. Why: on the true next views g
    chose well (93.5 % OWC, search_diagnostics.md) where f's predictions gave 85.7 %: f does
    not know where entities are that left every FOV more than T steps ago, and landmarks do
    not move. The actor keeps its T frames. Changes f / g's input size (ARCH_FIELDS).
    Measured (MADDPG, OWC, seed 0, 800K env steps, 10K episodes; results/ablation_memory.md):
    with 3 it reached 85 % at 500K (the 3 seeds without: 600-700K) and ended at 86.1 % with
    the ``map`` search (86.0 without, same seed) but 89.8 % with ``vc_score belief`` (86.4
    without; 87.0 over 3 seeds); Full: 88.0 map, 91.1 belief (87.1 / 88.9 without, same
    seed). What memory adds to f shows in its probabilities; the binarised view throws it
    away. Without comm, with ``g_label known_matching`` (800K, seed 0, 10K episodes;
    results/ablation_known.md): 86.5 % map / 89.6 % belief against 81.1 / 80.9 without
    memory, where a robot must remember teammates it saw (seed 1: 81.5 / 86.7). The shipped
    owc_vc / full_vc / none_vc use 3."""
    fg_lstm_state: bool = False
    """Ours, beyond the paper (R-MADDPG only): f and g also read the actor's LSTM state
    h_{t-1} (lstm_hidden numbers per agent, the state before this step's scan: what
    Policy.act feeds the LSTM, stored in the replay beside each row), detached, so f / g's
    losses do not train the LSTM. Why: R-MADDPG OWC base (96.6 %) beat vc (89.6; 92.9 with
    belief scoring); its recurrent actor can remember where it saw the landmarks, while f /
    g read only the last T steps (results/README.md). Changes f / g's input size
    (ARCH_FIELDS). Measured (R-MADDPG OWC + vc, seed 0, the grid cell's 800K schedule, 10K
    episodes; results/runs/ablation_fgh): 90.5 +- 0.4 % map / 93.3 +- 0.3 % belief against
    89.6 / 92.9 without, level within a seed's spread and still 6 points below base (96.6);
    its curve was slower early (26.7 / 82.0 % at 100 / 200K against 45.2 / 87.7). Off: the
    actor's LSTM state, read this way, does not close the gap to base (one seed)."""
    vc_random_prob_final: float = 0.1
    """Ours: ``vc_random_prob`` decays linearly to this over training (the critic's theta'
    target is the search's greedy choice, stored beside the taken one, so exploration does
    not leak into the target)."""
    f_theta_input: bool = False
    """Ours, off (measured): f takes theta as an input, f(history, theta) as eq. 2 writes it,
    one network for all candidates with the own-scan bearings turned into each candidate's
    frame (networks.FNetTheta), instead of one output block per candidate (FNet, which
    learns the same geometry 36 times: its per-candidate landmark visibility was right 79 %
    of the time at 200K steps, 'never visible' scores 72 %). It evaluates f 36 times per
    agent when acting (training 550 -> 400 env steps/s here), and together with
    ``history_mask`` the run peaked at 42.6 % (300K) and fell to 23 % at 700K, where the
    run without both rose to 47 % (results/ablation.md); the two were not separated."""
    fg_batch_size: int = 128
    """Ours: transitions per f / g update (one f and one g step per actor-critic update); f and
    g see no pixels, so this is cheap."""
    # ---- PPO (MARL-TRANS) ------------------------------------------------------------
    ppo_epochs: int = 4
    """Ours: PPO epochs per rollout (a rollout = one episode of every env)."""
    ppo_minibatch: int = 160
    """Ours: transitions per PPO minibatch."""
    ppo_clip: float = 0.2
    """Ours: PPO ratio clip (the PPO paper's value)."""
    ppo_lambda: float = 0.95
    """Ours: GAE lambda."""
    ppo_entropy: float = 0.003
    """Ours: entropy bonus coefficient."""
    ppo_lr: float = 3e-4
    """Ours: PPO Adam lr. Paper's 1e-3 is for the DDPG family; PPO with 5x256 MLPs is
    unstable there."""
    ppo_value: str = "shared"
    """Ours: MARL-TRANS's value function. ``shared`` = a value head on the actor's input,
    sharing the conv encoder and the attention, one gradient clip (0.5) over both losses.
    ``state`` = MAPPO's (Yu et al. 2022): a centralised V on the true world state
    (``BatchedEnv.state()``) and the episode's step fraction t / max_steps (the 20-step
    limit is a truncation, Pardo et al. 2018), one value per team agent, a network of its
    own with its own clip; the actor still sees only its scans and messages. Why it was
    tried: with ``shared`` the value loss's gradient norm was 107-121 against the policy
    loss's 0.14-0.24 at the first updates of Full base, so the encoder learns what the
    value needs and the joint clip scales the policy gradient by ~0.005. Measured (seed 0,
    10K episodes, results/ablation_ppo_value.md): ``state`` lifts Full base from 3.2 to
    7.5 % (paper 53) but drops Full + vc from 59.1 to 52.7 % (paper 72), so ``shared``
    stays (a guess at why, not measured: the value regression also trains the encoder's
    features). Those ``state`` runs had ``ppo_value_norm`` on."""
    ppo_value_norm: bool = True
    """Ours: the value function regresses its GAE returns normalised by a running mean / std
    (ppo.ReturnNorm, MAPPO's ValueNorm) and V is read back in return units for GAE, so its
    loss and gradient do not scale with the returns' size (about -18 on simple_spread; with
    ``shared`` the value's gradient in the encoder falls below the policy's,
    tests/test_ppo.py). On in the ``state`` runs above. With ``shared``, MARL-TRANS on
    simple_spread, seed 0, 10K episodes (results/ablation_ppo_value.md), off -> on: Full vc
    59.1 -> 59.5, Full base 3.2 -> 47.7, OWC vc 74.1 -> 74.2, OWC base 12.7 -> 18.9, none
    vc 50.3 -> 62.3, none base 16.4 -> 22.1 %: level or better in all six cells, so on by
    default since 2026-12-25 (with the search scoring f's belief, acting only, vc goes
    66.9 -> 64.1 Full, 81.0 -> 73.5 OWC, 55.4 -> 62.6 none: lower at two of three).
    Checkpoints written before the field load with it off (ADDED_LATER) and resume only
    with it off (ARCH_FIELDS); the grid's MARL-TRANS cells without a recipe keep it off
    (grid_report.PINNED: runs/grid5's cells were trained so), ``paper_grid.py --recipe vn``
    trains the cells with it."""
    # ---- logging / checkpoints -------------------------------------------------------
    eval_every: int = 50_000
    """Env steps between deterministic evaluations during training (the learning curve:
    ``eval_success`` in metrics.csv); 0 = none."""
    eval_episodes: int = 500
    """Episodes of each evaluation during training (seeded apart from training)."""
    log_every: int = 5_000
    """Env steps between CSV log rows."""
    save_every: int = 10_000
    """Env steps between checkpoints (and one at the end); >= 1 (a value above ``steps``
    saves only the final one)."""
    runs_dir: str = "runs"
    """Parent directory of run directories."""
    device: str = "cpu"
    """Ours: torch device of the networks and updates: cpu | cuda | cuda:N. The env always
    steps on the CPU (numba kernels); observations go to the device inside ``Policy.act``
    and replay batches in ``ReplayBuffer.get``; random draws stay on the CPU generators, so
    a seed gives the same exploration on any device. Not part of the checkpoint's identity:
    a run trained on a GPU loads and acts on a CPU."""
    progress: bool = True
    """tqdm progress bar."""

    def __post_init__(self) -> None:
        for name, allowed in (("task", TASKS), ("algo", ALGOS), ("comm", COMMS),
                              ("method", METHODS), ("critic_input", CRITIC_INPUTS),
                              ("g_label", G_LABELS), ("vc_aim", VC_AIMS),
                              ("vc_score", VC_SCORES), ("ppo_value", PPO_VALUES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"--{name.replace('_', '-')}={getattr(self, name)!r}: allowed "
                                 f"{', '.join(allowed)}")
        for name in ("steps", "num_envs", "batch_size", "update_every", "policy_delay",
                     "buffer_size", "n_step", "vc_memory", "log_every", "save_every",
                     "eval_every", "g_f_candidates"):
            # 0: no evaluation / no candidate views
            v, low = getattr(self, name), 0 if name in ("eval_every", "g_f_candidates") else 1
            if not isinstance(v, int) or isinstance(v, bool) or v < low:
                raise ValueError(f"--{name.replace('_', '-')}={v!r}: must be an integer >= {low}")
        for name in ("gamma", "tau", "lr_actor", "lr_critic", "lr_fg", "lr_final_frac",
                     "expl_noise", "expl_noise_final", "target_noise", "target_noise_clip",
                     "action_penalty", "vc_random_prob", "vc_random_prob_final"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"--{name.replace('_', '-')}={v!r}: must be a finite number >= 0")
        if self.g_theta_input and self.vc_aim != "view":
            raise ValueError(f"--vc-aim={self.vc_aim!r}: a g with theta input (--g-theta-input) "
                             "scores every candidate itself; use --vc-aim view")
        if self.ddpg_critic_state and (self.algo != "ddpg" or self.ddpg_critic_comm
                                       or not self.world_frame_actions):
            raise ValueError("--ddpg-critic-state true is DDPG's critic on the true state: it "
                             "needs --algo ddpg, --world-frame-actions true and "
                             "--ddpg-critic-comm false (it reads no features or messages); "
                             f"got --algo {self.algo} --world-frame-actions "
                             f"{self.world_frame_actions} --ddpg-critic-comm "
                             f"{self.ddpg_critic_comm}")
        if self.st_inward_only and not self.straight_through:
            raise ValueError("--st-inward-only true changes how the straight-through clip "
                             "passes its gradient; it needs --straight-through true")
        if self.vc_memory > 1 and self.f_theta_input:
            raise ValueError(f"--vc-memory={self.vc_memory}: f_theta_input turns the newest "
                             "scan bearings per candidate and reads no memory; use one of them")
        if self.fg_lstm_state and (self.algo != "rmaddpg" or "vc" not in
                                   (self.method, self.adv_method)):
            raise ValueError("--fg-lstm-state: f and g read R-MADDPG's LSTM state; it needs "
                             f"--algo rmaddpg and a vc team (got --algo {self.algo} "
                             f"--method {self.method})")
        if self.g_f_candidates > self.n_directions:
            raise ValueError(f"--g-f-candidates={self.g_f_candidates}: at most n_directions "
                             f"= {self.n_directions}")
        if self.g_f_candidates and (self.task != "simple_spread" or self.g_label not in
                                    ("matching", "known_matching")):
            raise ValueError("--g-f-candidates labels each candidate with the matching probe; "
                             "it needs --task simple_spread and --g-label matching or "
                             f"known_matching (got {self.task}, {self.g_label})")
        label_task, what = LABEL_TASKS.get(self.g_label, (self.task, ""))
        if label_task != self.task:
            raise ValueError(f"--g-label={self.g_label} {what} ({label_task}), not for "
                             f"--task={self.task}; use team")
        if self.g_cone_deg is not None and not (isinstance(self.g_cone_deg, (int, float))
                                                and 0 < self.g_cone_deg < 90):
            raise ValueError(f"--g-cone-deg={self.g_cone_deg!r}: must be in (0, 90) deg, or "
                             "unset for eq. 5's delta_r")
        if not 0 < self.gamma < 1:
            raise ValueError(f"--gamma={self.gamma!r}: must be in (0, 1)")
        if self.adv_method is not None and self.adv_method not in METHODS:
            raise ValueError(f"--adv-method={self.adv_method!r}: allowed {', '.join(METHODS)}")
        if not re.fullmatch(r"cpu|cuda(:\d+)?", self.device):
            raise ValueError(f"--device={self.device!r}: allowed cpu, cuda or cuda:N")

    @property
    def run_name(self) -> str:
        if self.name:
            return self.name
        adv = f"_adv{self.adv_method}" if self.adv_method and self.adv_method != self.method else ""
        return f"{self.task}_{self.algo}_{self.comm}_{self.method}{adv}_s{self.seed}"

    def team_method(self, adversary: bool) -> str:
        return (self.adv_method or self.method) if adversary else self.method

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        """From a checkpoint's JSON; a field added since it was written takes the value that
        reproduces it (ADDED_LATER), not today's default.
        """
        return strict_from_dict(cls, {**ADDED_LATER, **d})


# Fields added after checkpoints were written without them, with the value those were
# trained with (network shapes depend on g_scan_bearings; a resumed run's labels on
# g_cone_deg).
ADDED_LATER = {"g_scan_bearings": False, "g_cone_deg": None, "g_theta_input": False,
               "vc_score": "map", "vc_memory": 1, "explore_clipped": False,
               "fg_lstm_state": False, "ppo_value": "shared",
               "ppo_value_norm": False, "ddpg_critic_comm": True,
               "st_inward_only": False, "ddpg_critic_state": False,
               "g_f_candidates": 0}


# Fields that change the shape or meaning of the networks: a checkpoint must match them
# (ppo_value_norm: whether the value head outputs returns or normalised returns).
ARCH_FIELDS = ("task", "algo", "method", "adv_method", "n_agents", "scan_width", "history",
               "conv_layers", "conv_filters", "conv_kernel", "conv_stride", "conv_padding",
               "mlp_layers", "mlp_hidden", "fg_layers", "fg_hidden", "lstm_hidden",
               "attn_heads", "share_team_params", "n_directions", "f_scan_bearings",
               "g_scan_bearings", "g_theta_input",
               "critic_input", "f_theta_input", "history_mask", "world_frame_actions",
               "critic_geometry", "vc_memory", "fg_lstm_state", "ppo_value",
               "ppo_value_norm", "ddpg_critic_comm", "ddpg_critic_state")
