"""Training and evaluation speed of owc_policy.learning on this machine (CPU, 1 torch thread).

    .venv/bin/python benchmarks/train_speed.py                 # the full figures (~15 min)
    .venv/bin/python benchmarks/train_speed.py --steps 20000   # quicker, extrapolated

Measures (simple_spread, N = 3, OWC, MADDPG + vc, paper-size networks, 64-pixel scans):
1. wall time of one MADDPG update at batch 256 (our default) and 1024 (the MPE default),
2. wall time of a ``--steps`` training run (default 200K env steps; targets: <= 15 min),
3. wall time of a ``--episodes`` evaluation (default 10K episodes; target: <= 60 s) of the
   trained policy, and its success rate.
Last stdout line: one JSON object of the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for pkg in ("owc_sim", "owc_policy"):
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / pkg))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

from owc_policy.learning.config import TrainConfig  # noqa: E402
from owc_policy.learning.evaluate import evaluate  # noqa: E402
from owc_policy.learning.train import train  # noqa: E402


def update_cost(batch: int, repeats: int = 5) -> float:
    """Seconds per MADDPG+vc update at this batch size (buffer of random-policy data)."""
    from owc_sim.core import make_env
    from owc_policy.learning.evaluate import env_config
    from owc_policy.learning.features import EnvSpec
    from owc_policy.learning.learners import make_learner
    from owc_policy.learning.policy import Policy
    cfg = TrainConfig(batch_size=batch, fg_batch_size=256, num_envs=64)
    env = make_env(env_config(cfg, cfg.num_envs, 0))
    spec = EnvSpec.from_env(env)
    pol = Policy(cfg, spec)
    lrn = make_learner(cfg, spec, pol)
    obs = env.reset()
    prev = torch.full((64, 3), float("nan"))
    for _ in range(20):
        a, info = pol.act(obs, deterministic=False, vc_random_prob=1.0, return_info=True)
        nxt, r, d, _ = env.step(a)
        lrn.record(obs, info, r, prev, d)
        obs, prev = nxt, r
    lrn.update()
    t = time.time()
    for _ in range(repeats):
        lrn.update()
    return (time.time() - t) / repeats


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--runs-dir", default=str(REPO / "runs"))
    p.add_argument("--name", default="bench_train_speed")
    args = p.parse_args()
    torch.set_num_threads(1)
    u256, u1024 = update_cost(256), update_cost(1024, 2)
    print(f"update: batch 256 {u256:.3f} s, batch 1024 {u1024:.3f} s", flush=True)
    cfg = TrainConfig(task="simple_spread", algo="maddpg", comm="owc", method="vc",
                      steps=args.steps, seed=0, name=args.name, runs_dir=args.runs_dir,
                      progress=False)
    t0 = time.time()
    summary = train(cfg, final_eval_episodes=0)
    train_s = time.time() - t0
    print(f"train: {summary['env_steps']} env steps in {train_s:.1f} s", flush=True)
    from owc_policy.learning.checkpoint import load_policy
    pol = load_policy(Path(args.runs_dir) / args.name / "checkpoint")
    t0 = time.time()
    res = evaluate(pol, cfg, episodes=args.episodes, batch_size=2000, seed=12345)
    eval_s = time.time() - t0
    print(f"eval: {args.episodes} episodes in {eval_s:.1f} s, success {res['success_rate']:.1f}%",
          flush=True)
    # extrapolation of a shorter run: the warm-up (no updates) is counted at the update rate,
    # so the 200K figure is an upper bound
    warm = min(cfg.learning_starts, summary["env_steps"] - 1)
    scale = (200_000 - warm) / (summary["env_steps"] - warm)
    out = {"update_s_batch256": round(u256, 4), "update_s_batch1024": round(u1024, 4),
           "train_env_steps": summary["env_steps"], "train_wall_s": round(train_s, 1),
           "train_wall_s_per_200k": round(train_s * scale, 1),
           "train_200k_within_15min": train_s * scale <= 900.0,
           "eval_episodes": args.episodes, "eval_wall_s": round(eval_s, 1),
           "eval_10k_within_60s": eval_s * 10_000 / args.episodes <= 60.0,
           "success_rate": round(res["success_rate"], 2), "ci95": round(res["ci95"], 2),
           "torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
           "load_avg_1min_at_end": round(os.getloadavg()[0], 2)}
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
