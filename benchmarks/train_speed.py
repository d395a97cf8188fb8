"""One full MADDPG + vc OWC training run on this machine (CPU, 1 torch thread): wall time,
env steps, final success, and the env steps its evaluations needed to reach 80 and 85 %.

    .venv/bin/python benchmarks/train_speed.py                   # the full run (~55 min here)
    .venv/bin/python benchmarks/train_speed.py --steps 100000    # a shorter run, same figures
    .venv/bin/python benchmarks/train_speed.py --run runs/grid/simple_spread_maddpg_owc_vc_s0
                                  # the figures of a finished run (no training)

Measures (simple_spread, N = 3, OWC, MADDPG + vc, paper-size networks, 64-pixel scans, the
TrainConfig defaults = the issue-13 recipe):
1. the wall time of one update and of one acting step (benchmarks/update_cost.py has parts),
2. the training run: wall time, env steps, its 500-episode evaluations every 100K steps
   (metrics.csv), the first env steps at 80 % and 85 % (targets: <= 3,600 s, >= 85 %),
3. the final checkpoint's ``--episodes`` evaluation (default 10K episodes) and its wall time.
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
for pkg in ("owc_common", "owc_sim", "owc_policy"):
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / pkg))
sys.path.insert(0, str(REPO / "benchmarks"))
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402

from grid_report import curve, last_band, steps_to  # noqa: E402
from machine import machine_info, machine_line  # noqa: E402
from owc_policy.learning.config import TrainConfig  # noqa: E402
from owc_policy.learning.evaluate import evaluate  # noqa: E402
from owc_policy.learning.train import train  # noqa: E402
from update_cost import filled_learner  # noqa: E402

RECIPE_STEPS = 800_000  # the issue-13 vc runs (results/table1.md, runs/grid5)


def step_costs(repeats: int = 10) -> dict:
    """Median seconds of one update (batch 256) and one acting step (64 envs)."""
    cfg = TrainConfig(progress=False)
    env, pol, lrn, obs = filled_learner(cfg)
    out = {}
    for name, fn in (("update_s", lrn.update),
                     ("act_s", lambda: pol.act(obs, deterministic=False, return_info=True))):
        fn()
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        out[name] = round(sorted(ts)[len(ts) // 2], 4)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=RECIPE_STEPS)
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--runs-dir", default=str(REPO / "runs"))
    p.add_argument("--name", default="bench_train_speed")
    p.add_argument("--run", default=None,
                   help="report this finished run directory instead of training one")
    args = p.parse_args()
    torch.set_num_threads(1)
    machine = machine_info(1)  # the load before this run adds its own
    print(machine_line(1) + f", torch {torch.__version__}", flush=True)
    costs = step_costs()
    print(f"update {costs['update_s'] * 1e3:.1f} ms, act {costs['act_s'] * 1e3:.1f} ms",
          flush=True)
    if args.run:
        run_dir = Path(args.run)
        summary = json.loads((run_dir / "summary.json").read_text())
        cfg = TrainConfig.from_dict(json.loads((run_dir / "config.json").read_text()))
    else:
        cfg = TrainConfig(comm="owc", method="vc", steps=args.steps, seed=0, name=args.name,
                          runs_dir=args.runs_dir, progress=False)
        summary = train(cfg, final_eval_episodes=0)
        run_dir = Path(args.runs_dir) / args.name
    print(f"train: {summary['env_steps']} env steps in {summary['train_wall_s']:.0f} s",
          flush=True)
    from owc_policy.learning.checkpoint import load_policy
    pol = load_policy(run_dir / "checkpoint")
    t0 = time.time()
    res = evaluate(pol, cfg, episodes=args.episodes, batch_size=2000, seed=12345)
    eval_s = time.time() - t0
    pts = curve(run_dir)
    print(f"eval: {args.episodes} episodes in {eval_s:.1f} s, success {res['success_rate']:.1f}%"
          f" (0.2 m {res['success_r02']:.1f}%)", flush=True)
    out = {**costs, "machine": machine, "run": str(run_dir),
           "train_env_steps": summary["env_steps"],
           "train_wall_s": round(summary["train_wall_s"], 1),
           "train_within_3600s": summary["train_wall_s"] <= 3600.0,
           "success_rate": round(res["success_rate"], 2), "ci95": round(res["ci95"], 2),
           "success_r02": round(res["success_r02"], 2),
           "success_at_least_85": res["success_rate"] >= 85.0,
           "env_steps_to_80": steps_to(pts, 80), "env_steps_to_85": steps_to(pts, 85),
           "last20_band": last_band(pts),
           "eval_episodes": args.episodes, "eval_wall_s": round(eval_s, 1),
           "torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
           "load_avg_1min_at_end": round(os.getloadavg()[0], 2)}
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
