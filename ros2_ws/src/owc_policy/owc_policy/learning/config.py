"""Configuration of a training run: one dataclass, one docstring per field (CleanRL style).

Everything that shapes the networks or the algorithm lives here, so a checkpoint that stores
``asdict(TrainConfig)`` as JSON can rebuild the exact policy with nothing else. Values taken
from the paper (Sec. IV-A) are marked *paper*; the others are our choices, each with its reason.

"Steps" everywhere means **environment transitions summed over the batch of environments**:
one batched ``env.step`` on B environments counts B steps (agents are not multiplied in). A
200K-step run with ``num_envs=16`` is therefore 12,500 batched steps = 10,000 episodes of 20
steps.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Optional

from owc_sim.core.config import strict_from_dict

ALGOS = ("maddpg", "ddpg", "rmaddpg", "marl_trans")
METHODS = ("vc", "base")
COMMS = ("full", "owc", "none")
TASKS = ("simple_spread", "predator_prey", "keep_away")


@dataclass
class TrainConfig:
    # ---- experiment -------------------------------------------------------------------
    task: str = "simple_spread"
    """MPE-like task of ``owc_sim.core``: simple_spread | predator_prey | keep_away."""
    algo: str = "maddpg"
    """maddpg (centralised critic) | ddpg (decentralised critic) | rmaddpg (LSTM after the conv
    encoder) | marl_trans (PPO with attention over received messages)."""
    comm: str = "owc"
    """full | owc | none: what the env delivers (the network inputs have the same shape)."""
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
    n_agents: int = 3
    """N good agents (the adversarial tasks add one adversary)."""
    fov_deg: float = 100.0
    """Camera (and OWC receiver) FOV in degrees; *paper* ~100 deg."""
    scan_width: int = 64
    """W, pixels of the 1D RGB scan."""
    max_steps: int = 20
    """Episode length; *paper*: 20 steps per episode."""
    history: int = 3
    """T, stacked past steps; *paper* T = 3."""
    num_envs: int = 16
    """B, environments stepped together. Ours: 16 makes 200K steps 12,500 batched steps with
    one update each. We tried 64 envs with one batch-256 update per batched step (4x fewer,
    larger updates, ~2x faster per env step): at equal wall time it learned clearly less
    (simple_spread OWC+vc: return -38.9 vs -34.1 after ~150 s), because the number of
    gradient steps, not the samples, limits learning from pixels here."""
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
    """*paper*: Adam lr of the critic (and the shared conv encoder, trained by the critic)."""
    lr_fg: float = 5e-4
    """*paper*: Adam lr of f and g."""
    gamma: float = 0.9
    """Ours (paper silent): horizon ~10 steps, the time any landmark of the 2 m field needs at
    S = 0.2 m per step within the 20-step episode. With the MPE value 0.95 and tau 0.01 the
    critic had not even converged after 50K steps of our budget."""
    tau: float = 0.02
    """Ours (paper silent): Polyak rate of target networks (MPE uses 0.01 with far more
    updates; 0.02 propagates values twice as fast over our ~12K updates)."""
    batch_size: int = 64
    """Ours: sampled transitions per update. 64 per batched step of 16 envs replays each
    transition ~4 times; one paper-size update costs ~30 ms on one core here (batch 1024:
    ~0.5 s, which would allow only ~1800 updates in 15 min)."""
    update_every: int = 1
    """Ours: batched env steps between updates (1 = one update every 16 env steps)."""
    buffer_size: int = 100_000
    """Ours: replay capacity in transitions (last 5000 episodes, ~170 MB: scans as uint8)."""
    learning_starts: int = 4_000
    """Ours: env steps of uniform random actions before the first update (250 episodes)."""
    grad_clip: float = 1.0
    """Ours: max grad norm for actor and critic (MADDPG reference uses 0.5)."""
    expl_noise: float = 0.3
    """Ours: std of Gaussian exploration noise on the actor's tanh pre-image outputs, decayed
    linearly to ``expl_noise_final`` over training."""
    expl_noise_final: float = 0.05
    """Ours: final exploration noise std."""
    # ---- visual coordination ---------------------------------------------------------
    n_directions: int = 36
    """*paper*: N_D = 36 candidate view directions, every 2 pi / N_D, relative to the current
    view direction."""
    delta_r: float = 0.001
    """*paper*: y = 1 iff r^{t+1} - r^t > delta_r (eq. 5)."""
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
    # ---- logging / checkpoints -------------------------------------------------------
    log_every: int = 5_000
    """Env steps between CSV log rows."""
    save_every: int = 10_000
    """Env steps between checkpoints (and one at the end)."""
    runs_dir: str = "runs"
    """Parent directory of run directories."""
    progress: bool = True
    """tqdm progress bar."""

    def __post_init__(self) -> None:
        for name, allowed in (("task", TASKS), ("algo", ALGOS), ("comm", COMMS),
                              ("method", METHODS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"TrainConfig.{name}={getattr(self, name)!r}: allowed {allowed}")
        if self.adv_method is not None and self.adv_method not in METHODS:
            raise ValueError(f"TrainConfig.adv_method={self.adv_method!r}: allowed {METHODS}")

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
        return strict_from_dict(cls, d)


# Fields that change the shape or meaning of the networks: a checkpoint must match them.
ARCH_FIELDS = ("task", "algo", "method", "adv_method", "n_agents", "scan_width", "history",
               "conv_layers", "conv_filters", "conv_kernel", "conv_stride", "conv_padding",
               "mlp_layers", "mlp_hidden", "fg_layers", "fg_hidden", "lstm_hidden",
               "attn_heads", "share_team_params", "n_directions", "f_scan_bearings")
