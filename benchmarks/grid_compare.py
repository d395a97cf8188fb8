"""The same tiny grid through both runners of benchmarks/paper_grid.py: local processes and a
local Ray, wall times side by side (what Ray's scheduling costs on one machine; its gain is
on a cluster, docs/RAY.md).

    .venv-bench/bin/python benchmarks/grid_compare.py [--steps 320] [--jobs 2] [--repeats 1]

Each run is a whole ``paper_grid.py --no-report`` command (2 cells: MADDPG + vc on
simple_spread, OWC and full, tiny networks) into a fresh temporary runs directory, so nothing
is skipped and runs/grid is never touched. ``wall_s``: the command from start to exit;
``grid_s``: paper_grid's own figure (Ray start included, interpreter start not). With
``--repeats`` > 1 the runners alternate (local, ray, local, ...) and medians are reported.
Needs .venv-bench (scripts/bench_env.sh). Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, List

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from machine import machine_info, machine_line  # noqa: E402

# Small enough that a cell is mostly process start, import and evaluation: the runners'
# own overheads are what differs between them.
TINY_TRAIN = ("--num-envs 8 --learning-starts 80 --batch-size 32 --fg-batch-size 32 "
              "--mlp-hidden 32 --fg-hidden 32 --conv-filters 8 --eval-every 0 "
              "--log-every 160 --save-every 320 --buffer-size 2000")


def grid_command(runs_dir: Path, steps: int, episodes: int, jobs: int, ray: bool,
                 python: str = sys.executable) -> List[str]:
    """The paper_grid.py command line of the tiny 2-cell grid (used by tests/test_grid_ray.py)."""
    cmd = [python, str(REPO / "benchmarks" / "paper_grid.py"), "--only", "main", "--comms",
           "owc", "full", "--methods", "vc", "--steps", str(steps), "--episodes",
           str(episodes), "--jobs", str(jobs), "--no-report", "--runs-dir", str(runs_dir),
           "--train-args", TINY_TRAIN]
    return cmd + (["--ray"] if ray else [])


def run_once(ray: bool, args: argparse.Namespace) -> Dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="owc_grid_compare_") as tmp:
        cmd = grid_command(Path(tmp) / "runs", args.steps, args.episodes, args.jobs, ray)
        t0 = time.perf_counter()
        out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True,
                             env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
        wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"grid_compare.py: the {'ray' if ray else 'local'} run failed "
                         f"(exit {out.returncode}):\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
    last = json.loads(out.stdout.strip().splitlines()[-1])
    return {"wall_s": round(wall, 1), "grid_s": last["wall_s"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=320, help="env steps of each cell")
    p.add_argument("--episodes", type=int, default=16, help="evaluation episodes of each cell")
    p.add_argument("--jobs", type=int, default=2, help="cells at once, both runners")
    p.add_argument("--repeats", type=int, default=1, help="runs of each runner (median)")
    args = p.parse_args()
    try:
        import ray  # noqa: F401
    except ImportError:
        p.exit(2, "grid_compare.py: error: needs Ray: run scripts/bench_env.sh, then use "
                  ".venv-bench/bin/python\n")
    print(machine_line(1) + f" (2 cells, {args.jobs} at once, 1 thread each)", flush=True)
    res: Dict = {"machine": machine_info(1), "steps": args.steps, "episodes": args.episodes,
                 "jobs": args.jobs, "repeats": args.repeats}
    got: Dict[str, List[Dict[str, float]]] = {"local": [], "ray": []}
    for _ in range(max(1, args.repeats)):
        for name in ("local", "ray"):
            got[name].append(run_once(name == "ray", args))
            print(f"{name:>5}: {got[name][-1]['wall_s']:6.1f} s wall "
                  f"(grid {got[name][-1]['grid_s']:.1f} s)", flush=True)
    for name, runs in got.items():
        for key in ("wall_s", "grid_s"):
            res[f"{name}_{key}"] = round(statistics.median(r[key] for r in runs), 1)
    res["ray_minus_local_s"] = round(res["ray_wall_s"] - res["local_wall_s"], 1)
    print(f"ray - local: {res['ray_minus_local_s']:+.1f} s (median wall, same 2 cells)")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
