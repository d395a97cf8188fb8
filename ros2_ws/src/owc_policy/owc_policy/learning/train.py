"""Train one configuration (CleanRL style: a dataclass of arguments, one linear main loop).

    python -m owc_policy.learning.train --task simple_spread --algo maddpg --comm owc \
        --method vc --steps 200000 --seed 0            # console script: owc-train

Writes runs/<name>/: metrics.csv (one row every ``log_every`` env steps; the same figures as
TensorBoard scalars in tb/, ``tensorboard --logdir runs``), checkpoint/
(weights + full config JSON + format version + learner state, every ``save_every`` steps and
at the end), summary.json (final figures of a 1000-episode evaluation unless
``--final-eval-episodes 0``). ``--resume`` continues runs/<name>/checkpoint (weights,
targets, optimisers, counters, RNG states; the replay buffer is not saved -- it refills for
min(``learning_starts``, 4 x ``batch_size``) env steps before updates resume); what a killed
run logged past that checkpoint is dropped from metrics.csv and purged from the TensorBoard
curve, since the resumed run logs those steps again.

"Steps" = env transitions summed over the batch of envs (see config.py).
"""
from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path
from typing import Dict, List, Optional

import torch
from tqdm import tqdm

from . import checkpoint as ckpt
from .actions import wrap
from .config import TrainConfig
from .evaluate import env_config, evaluate
from .features import EnvSpec
from .learners import make_learner, record_step
from .policy import Policy
from .tb import ScalarWriter


# metrics.csv columns before the per-team losses
FIXED_COLS = ("env_steps", "episodes", "wall_s", "steps_per_s", "ep_return", "success",
              "noise", "eval_success", "eval_success_r02")


def log_columns(cfg: TrainConfig, n_teams: int) -> List[str]:
    cols = list(FIXED_COLS)
    for ti in range(n_teams):
        keys = ["policy_loss", "value_loss"] if cfg.algo == "marl_trans" else \
            ["critic_loss", "actor_loss", "q"]
        if cfg.team_method(ti == 1) == "vc":
            keys += ["f_loss", "g_loss"]
        cols += [f"{k}{ti}" for k in keys]
    return cols


class ResumeError(ValueError):
    """A run directory that --resume cannot continue (its metrics.csv has no header)."""


def _step_of(row: List[str], n_cols: int, col: int) -> Optional[int]:
    try:
        return int(float(row[col])) if len(row) == n_cols else None
    except ValueError:
        return None


def drop_rows_after(csv_path: Path, env_steps: int) -> int:
    """Rewrite metrics.csv without its rows past ``env_steps`` (the checkpoint a resume starts
    from): a killed run logged them after its last save and the resumed run logs those steps
    again, so the curve would hold two rows per step. A row cut short by the kill goes too.
    Returns the number of rows dropped.
    """
    with open(csv_path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or "env_steps" not in rows[0]:
        raise ResumeError(f"{csv_path}: no env_steps header; move the file away to resume")
    n, col = len(rows[0]), rows[0].index("env_steps")
    steps = [_step_of(r, n, col) for r in rows[1:]]
    keep = [rows[0]] + [r for r, k in zip(rows[1:], steps) if k is not None and k <= env_steps]
    if len(keep) < len(rows):
        with open(csv_path, "w", newline="") as fh:
            csv.writer(fh).writerows(keep)
    return len(rows) - len(keep)


def train(cfg: TrainConfig, resume: bool = False, final_eval_episodes: int = 1000) -> Dict:
    from owc_sim.core import make_env
    torch.set_num_threads(1)  # one core per run; see also env.parallel below
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    run_dir = Path(cfg.runs_dir) / cfg.run_name
    run_dir.mkdir(parents=True, exist_ok=True)
    env = make_env(env_config(cfg, cfg.num_envs, cfg.seed))
    # The env's parallel kernels and torch would fight over the same cores (issue 13 measured
    # 1.8 s instead of 0.1 s per update): a run steps its env on its own thread.
    env.parallel = False
    spec = EnvSpec.from_env(env)
    dev = resolve_device(cfg.device)
    policy = Policy(cfg, spec).to(dev)  # before the learner: its optimisers hold these params
    learner = make_learner(cfg, spec, policy, gen)
    b = cfg.num_envs
    good = ~env.is_adversary
    env_steps = iteration = episodes = 0
    wall0 = 0.0
    if resume and (run_dir / "checkpoint" / ckpt.FILE).exists():
        _, _, loaded, blob = ckpt.load(run_dir / "checkpoint", expected_cfg=cfg,
                                       expected_spec=spec)
        policy.load_state_dict(loaded.state_dict())
        learner.load_state_dict(blob["learner"])
        pr = blob["progress"]
        env_steps, iteration, episodes = pr["env_steps"], pr["iteration"], pr["episodes"]
        wall0 = pr.get("wall_s", 0.0)
        torch.set_rng_state(pr["torch_rng"])
        gen.set_state(pr["gen_rng"])
        env.generator.set_state(pr["env_rng"])
        cfg.learning_starts = env_steps + min(cfg.learning_starts, 4 * cfg.batch_size)
    cols = log_columns(cfg, len(policy.teams))
    csv_path = run_dir / "metrics.csv"
    resumed = resume and env_steps > 0
    new_file = not (resumed and csv_path.exists())
    if not new_file:
        drop_rows_after(csv_path, env_steps)
    fh = open(csv_path, "w" if new_file else "a", newline="")
    writer = csv.DictWriter(fh, fieldnames=cols)
    if new_file:
        writer.writeheader()
    # the same rows as TensorBoard scalars; a resume supersedes what was logged past the
    # checkpoint, as it does in metrics.csv
    tb = ScalarWriter(run_dir / "tb", purge_step=env_steps + 1 if resumed else None)
    (run_dir / "config.json").write_text(json.dumps(json.loads(cfg.to_json()), indent=2))

    def progress() -> dict:
        return {"env_steps": env_steps, "iteration": iteration, "episodes": episodes,
                "wall_s": wall0 + time.time() - t0, "torch_rng": torch.get_rng_state(),
                "gen_rng": gen.get_state(), "env_rng": env.generator.get_state()}

    t0 = time.time()
    obs = env.reset()
    policy.reset()
    prev_reward = torch.full((b, spec.n_agents), float("nan"))
    ep_ret = torch.zeros(b)
    recent_ret: List[float] = []
    recent_succ: List[float] = []
    losses: Dict[str, List[float]] = {}
    off_policy = cfg.algo != "marl_trans"
    next_log = (env_steps // cfg.log_every + 1) * cfg.log_every
    next_save = (env_steps // cfg.save_every + 1) * cfg.save_every
    next_eval = (env_steps // max(cfg.eval_every, 1) + 1) * cfg.eval_every
    bar = tqdm(total=cfg.steps, initial=env_steps, disable=not cfg.progress, unit="step",
               desc=cfg.run_name, mininterval=2.0)
    state = env.state()
    while env_steps < cfg.steps:
        frac = min(1.0, env_steps / max(1, cfg.steps))
        policy.noise_std = cfg.expl_noise + frac * (cfg.expl_noise_final - cfg.expl_noise)
        if cfg.lr_decay:
            learner.set_lr_scale(1.0 + frac * (cfg.lr_final_frac - 1.0))
        vc_p = cfg.vc_random_prob + frac * (cfg.vc_random_prob_final - cfg.vc_random_prob)
        action, info = policy.act(obs, deterministic=False, vc_random_prob=vc_p,
                                  generator=gen, return_info=True)
        if off_policy and env_steps < cfg.learning_starts:  # uniform random warm-up
            md = policy.max_dist
            k = torch.randint(0, cfg.n_directions, (b, spec.n_agents), generator=gen)
            th_u = (torch.rand(b, spec.n_agents, generator=gen) * 2 - 1) * math.pi
            for ti, team in enumerate(policy.teams):
                sel = team.agents
                if team.method == "vc":
                    info["bins"][:, sel] = k[:, sel]
                    info["theta_rel"][:, sel] = policy.angles[k[:, sel]]
                else:
                    info["theta_rel"][:, sel] = th_u[:, sel]
            info["s"] = torch.rand(b, spec.n_agents, generator=gen).to(dev) * md
            action = torch.stack([wrap(obs.view_dir.to(dev) + info["theta_rel"]), info["s"]],
                                 -1)
        next_obs, reward, done, env_info = env.step(action)
        next_state = env.state()
        record_step(learner, policy, obs, info, reward, prev_reward, done, state, next_obs,
                    next_state)
        prev_reward = reward
        env_steps += b
        iteration += 1
        ep_ret += reward[:, good].mean(-1)
        upd = learner.on_step(iteration, env_steps)
        for k2, v in (upd or {}).items():
            losses.setdefault(k2, []).append(v)
        if bool(done.any()):
            assert bool(done.all()), "envs are stepped in lockstep and reset together"
            episodes += b
            recent_ret.append(float(ep_ret.mean()))
            recent_succ.append(float(env_info["success"].float().mean()))
            obs = env.reset()
            state = env.state()
            policy.reset()
            prev_reward = torch.full_like(prev_reward, float("nan"))
            ep_ret.zero_()
        else:
            obs, state = next_obs, next_state
        bar.update(b)
        if env_steps >= next_log or env_steps >= cfg.steps:
            next_log += cfg.log_every
            wall = wall0 + time.time() - t0
            row = {"env_steps": env_steps, "episodes": episodes, "wall_s": round(wall, 2),
                   "steps_per_s": round(env_steps / max(wall, 1e-6), 1),
                   "ep_return": _mean(recent_ret[-10:]), "success": _mean(recent_succ[-10:]),
                   "noise": round(exploration_std(policy), 4)}
            if cfg.eval_every and env_steps >= next_eval:
                next_eval += cfg.eval_every
                kept = policy.episode_state()  # evaluate resets it; training may be
                ev = evaluate(policy, cfg, cfg.eval_episodes,  # mid-episode
                              batch_size=cfg.eval_episodes, seed=20_000 + cfg.seed)
                policy.set_episode_state(kept)
                row["eval_success"] = round(ev["success_rate"], 3)
                row["eval_success_r02"] = round(ev.get("success_r02", float("nan")), 3)
            for c in cols[len(FIXED_COLS):]:
                row[c] = _mean(losses.get(c, []))
            writer.writerow(row)
            fh.flush()
            tb.add_scalars(env_steps, {k: v for k, v in row.items() if k != "env_steps"})
            losses = {}
            bar.set_postfix(ret=row["ep_return"], succ=row["success"])
        if env_steps >= next_save and env_steps < cfg.steps:
            next_save += cfg.save_every
            ckpt.save(run_dir / "checkpoint", cfg, spec, policy, learner, progress())
    bar.close()
    fh.close()
    tb.close()
    wall = wall0 + time.time() - t0
    ckpt.save(run_dir / "checkpoint", cfg, spec, policy, learner, progress())
    summary = {"run": cfg.run_name, "env_steps": env_steps, "episodes": episodes,
               "train_wall_s": wall, "updates": learner.n_updates}
    if final_eval_episodes > 0:
        summary["eval"] = evaluate(policy, cfg, final_eval_episodes, seed=10_000 + cfg.seed)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def exploration_std(policy: Policy) -> float:
    """metrics.csv's ``noise``: the Gaussian noise std of the off-policy learners'
    exploration (its schedule), or MARL-TRANS's learned policy std (mean over teams and
    action outputs), in [-1, 1] action units.
    """
    if policy.cfg.algo != "marl_trans":
        return float(policy.noise_std)
    stds = [float(t.log_std.detach().exp().mean()) for t in policy.teams]
    return sum(stds) / len(stds)


def resolve_device(name: str) -> torch.device:
    """TrainConfig.device -> torch.device; ValueError (one line for the CLI) when this machine
    has no such device.
    """
    dev = torch.device(name)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"--device={name}: this machine has no CUDA device "
                             "(torch.cuda.is_available() is False); use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"--device={name}: only {torch.cuda.device_count()} CUDA "
                             "device(s) here")
    return dev


def _mean(xs) -> float:
    xs = [x for x in xs if x == x]
    return round(sum(xs) / len(xs), 5) if xs else float("nan")


def main(argv: Optional[List[str]] = None) -> Dict:
    from .cli import fail, parse, user_errors

    def extra(p):
        p.add_argument("--resume", action="store_true", help="continue runs/<name>/checkpoint")
        p.add_argument("--final-eval-episodes", type=int, default=1000,
                       help="episodes of the evaluation written to summary.json (0 = none)")
    cfg, ns = parse(TrainConfig, argv, "Train an owc policy", extra)
    if ns.final_eval_episodes < 0:
        fail("train", f"--final-eval-episodes={ns.final_eval_episodes}: must be >= 0")
    try:
        resolve_device(cfg.device)
    except ValueError as e:
        fail("train", str(e))
    # a bad --resume checkpoint, an unwritable --runs-dir
    with user_errors("train", ckpt.CheckpointError, ResumeError):
        summary = train(cfg, resume=ns.resume, final_eval_episodes=ns.final_eval_episodes)
    print(json.dumps(summary, sort_keys=True))
    return summary


if __name__ == "__main__":
    main()
