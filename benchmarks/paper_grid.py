"""Run the paper's grids and write results/table1.md, results/fig6.png, results/grid.csv.

    .venv/bin/python benchmarks/paper_grid.py --steps 60000 --seeds 0 --jobs 2 --episodes 2000
    .venv/bin/python benchmarks/paper_grid.py --only main --comms owc full --methods vc \
        --steps 1800000 --episodes 10000 --jobs 2      # the issue-13 MADDPG cells

Grids (every cell = one training run + one batched evaluation of its final checkpoint):
- Table I: simple_spread, {maddpg, ddpg, rmaddpg, marl_trans} x {full, owc, none} x {vc, base}.
- Fig. 6: {simple_spread, predator_prey, keep_away} x {full, owc, none}, MADDPG; simple_spread
  with {vc, base} (shared with Table I), the adversarial tasks with the paper's two cases:
  both teams with vc ("both vc") and only the adversary with vc ("adv vc": good team base).

Runs go to runs/grid/<cell>/ (train + eval.json); finished cells are skipped, so the command
can be re-run to resume. ``--jobs`` runs execute at once, one torch thread each.
``--only table1|fig6|main`` (and ``--comms``, ``--methods``) restrict the grid; ``--report``
only rebuilds the outputs (benchmarks/grid_report.py: from every finished cell under
runs/grid, with the random and scripted reference rows).
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Dict, List


REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from grid_report import ALGOS, COMMS, is_main, write_outputs  # noqa: E402
PY = sys.executable
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(REPO / "ros2_ws" / "src" / p)
                                      for p in ("owc_sim", "owc_policy")]
                                     + [os.environ.get("PYTHONPATH", "")])}

def cells(only: str) -> List[Dict]:
    out = []
    if only in ("all", "table1"):
        for algo in ALGOS:
            for comm in COMMS:
                for method in ("vc", "base"):
                    out.append(dict(task="simple_spread", algo=algo, comm=comm, method=method,
                                    adv_method=None))
    if only in ("all", "fig6"):
        for comm in COMMS:
            for method in ("vc", "base"):
                c = dict(task="simple_spread", algo="maddpg", comm=comm, method=method,
                         adv_method=None)
                if c not in out:
                    out.append(c)
        for task in ("predator_prey", "keep_away"):
            for comm in COMMS:
                out.append(dict(task=task, algo="maddpg", comm=comm, method="vc",
                                adv_method="vc"))
                out.append(dict(task=task, algo="maddpg", comm=comm, method="base",
                                adv_method="vc"))
    return out


def cell_name(c: Dict, seed: int) -> str:
    adv = f"_adv{c['adv_method']}" if c["adv_method"] and c["adv_method"] != c["method"] else ""
    return f"{c['task']}_{c['algo']}_{c['comm']}_{c['method']}{adv}_s{seed}"


def run_cell(c: Dict, seed: int, args) -> Dict:
    name = cell_name(c, seed)
    steps = args.main_steps if (is_main(c) and args.main_steps) else args.steps
    episodes = args.main_episodes if (is_main(c) and args.main_episodes) else args.episodes
    runs = REPO / "runs" / "grid"
    ev = runs / name / "eval.json"
    if ev.exists():
        return json.loads(ev.read_text())
    cmd = [PY, "-m", "owc_policy.learning.train", "--task", c["task"], "--algo", c["algo"],
           "--comm", c["comm"], "--method", c["method"], "--steps", str(steps),
           "--seed", str(seed), "--name", name, "--runs-dir", str(runs), "--progress",
           "false", "--final-eval-episodes", "0"]
    if c["adv_method"]:
        cmd += ["--adv-method", c["adv_method"]]
    cmd += shlex.split(args.train_args)
    if (runs / name / "checkpoint").exists():
        cmd += ["--resume"]
    t0 = time.time()
    (runs / name).mkdir(parents=True, exist_ok=True)
    log = open(runs / name / "train.log", "a")
    subprocess.run(cmd, check=True, env=ENV, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    train_s = time.time() - t0
    subprocess.run([PY, "-m", "owc_policy.learning.evaluate", "--checkpoint",
                    str(runs / name / "checkpoint"), "--episodes", str(episodes),
                    "--progress", "false", "--out", str(ev)], check=True, env=ENV, cwd=REPO,
                   stdout=log, stderr=subprocess.STDOUT)
    res = json.loads(ev.read_text())
    summ = runs / name / "summary.json"  # the run's own wall time, summed over resumes
    if summ.exists():
        train_s = json.loads(summ.read_text()).get("train_wall_s", train_s)
    res.update(seed=seed, steps=steps, train_wall_s=round(train_s, 1), name=name)
    ev.write_text(json.dumps(res, sort_keys=True))
    print(f"{name}: {res['success_rate']:.1f} +- {res['ci95']:.1f}  ({train_s:.0f} s)",
          flush=True)
    return res


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--main-steps", type=int, default=None,
                   help="steps of the 6 MADDPG simple_spread cells (default --steps)")
    p.add_argument("--main-episodes", type=int, default=None,
                   help="evaluation episodes of those cells (default --episodes)")
    p.add_argument("--only", choices=["all", "table1", "fig6", "main"], default="all",
                   help="main = the 6 MADDPG simple_spread cells")
    p.add_argument("--comms", nargs="+", choices=COMMS, default=COMMS,
                   help="only cells of these comm modes")
    p.add_argument("--methods", nargs="+", choices=["vc", "base"], default=["vc", "base"],
                   help="only cells whose good team uses these methods")
    p.add_argument("--ref-episodes", type=int, default=10_000,
                   help="episodes of the random and scripted reference rows")
    p.add_argument("--train-args", default="",
                   help="extra arguments for every cell's owc_policy.learning.train")
    p.add_argument("--report", action="store_true", help="only rebuild the outputs")
    p.add_argument("--command", default=None, help="command line to record in table1.md")
    args = p.parse_args()
    command = args.command or "python benchmarks/paper_grid.py " + shlex.join(sys.argv[1:])
    pick = "all" if args.only == "main" else args.only
    jobs = [(c, s) for s in args.seeds for c in cells(pick)
            if (args.only != "main" or is_main(c)) and c["comm"] in args.comms
            and c["method"] in args.methods]
    jobs.sort(key=lambda j: (not is_main(j[0]), j[1]))  # the claims' cells first
    if not args.report:
        with ThreadPoolExecutor(args.jobs) as ex:
            futs = [ex.submit(run_cell, c, s, args) for c, s in jobs]
        failed = [f.exception() for f in futs if f.exception() is not None]
        for e in failed:
            print(f"cell failed: {e}", flush=True)
    # the outputs always cover every finished cell under runs/grid (all seeds, all runs)
    rows: List[Dict] = [json.loads(p.read_text())
                        for p in sorted((REPO / "runs" / "grid").glob("*/eval.json"))]
    rows = [r for r in rows if "seed" in r]
    for r in rows:
        r.setdefault("adv_method", None)
        if r["task"] == "simple_spread" or r.get("adv_method") == r.get("method") and \
                r["task"] == "simple_spread":
            r["adv_method"] = None
    write_outputs(rows, args, command)
    print(json.dumps({"cells": len(rows)}))


if __name__ == "__main__":
    main()
