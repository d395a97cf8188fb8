"""Run the paper's grids and write results/table1.md, results/fig6.png, results/grid.csv.

    .venv/bin/python benchmarks/paper_grid.py --steps 60000 --seeds 0 --jobs 2 --episodes 2000

Grids (every cell = one training run + one batched evaluation of its final checkpoint):
- Table I: simple_spread, {maddpg, ddpg, rmaddpg, marl_trans} x {full, owc, none} x {vc, base}.
- Fig. 6: {simple_spread, predator_prey, keep_away} x {full, owc, none}, MADDPG; simple_spread
  with {vc, base} (shared with Table I), the adversarial tasks with the paper's two cases:
  both teams with vc ("both vc") and only the adversary with vc ("adv vc": good team base).

Runs go to runs/grid/<cell>/ (train + eval.json); finished cells are skipped, so the command
can be re-run to resume. ``--jobs`` runs execute at once, one torch thread each.
``--only table1|fig6|main`` restricts the grid; ``--report`` only rebuilds the outputs (from
every finished cell of the chosen grid and seeds).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Dict, List

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
ENV = {**os.environ, "OMP_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(REPO / "ros2_ws" / "src" / p)
                                      for p in ("owc_sim", "owc_policy")]
                                     + [os.environ.get("PYTHONPATH", "")])}

ALGOS = ["maddpg", "ddpg", "rmaddpg", "marl_trans"]
COMMS = ["full", "owc", "none"]
# Table I of the paper (success rate %, +- as printed), simple_spread, N = 3.
PAPER_T1 = {
    "maddpg": [(90, .79), (85, .86), (87, .75), (72, 1.1), (81, .92), (67, 1.1)],
    "ddpg": [(67, 1.2), (34, 1.2), (68, 1.2), (35, 1.1), (46, 1.1), (40, 1.1)],
    "rmaddpg": [(88, .91), (76, .81), (89, .81), (52, 1.2), (81, .99), (49, 1.2)],
    "marl_trans": [(72, 8.6), (53, 3.8), (71, 7.5), (26, 3.5), (58, 7.1), (37, 6.2)],
}
NAMES = {"maddpg": "MADDPG", "ddpg": "DDPG", "rmaddpg": "R-MADDPG", "marl_trans": "MARL-TRANS"}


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


def is_main(c: Dict) -> bool:
    """The 6 cells the issue's claims are about: MADDPG on simple_spread."""
    return c["task"] == "simple_spread" and c["algo"] == "maddpg"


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
    res.update(seed=seed, steps=steps, train_wall_s=round(train_s, 1), name=name)
    ev.write_text(json.dumps(res, sort_keys=True))
    print(f"{name}: {res['success_rate']:.1f} +- {res['ci95']:.1f}  ({train_s:.0f} s)",
          flush=True)
    return res


def aggregate(rows: List[Dict]) -> Dict:
    """(task, algo, comm, method, adv_method) -> mean over seeds of success, ci, n."""
    groups: Dict = {}
    for r in rows:
        key = (r["task"], r["algo"], r["comm"], r["method"], r["adv_method"])
        groups.setdefault(key, []).append(r)
    out = {}
    for k, rs in groups.items():
        s = [r["success_rate"] for r in rs]
        mean = sum(s) / len(s)
        if len(s) > 1:  # between-seed 95% interval
            sd = (sum((x - mean) ** 2 for x in s) / (len(s) - 1)) ** 0.5
            ci = 1.96 * sd / len(s) ** 0.5
        else:
            ci = rs[0]["ci95"]
        out[k] = {"mean": mean, "ci": ci, "n": len(s),
                  "arrival_10": sum(r["arrival_10"] for r in rs) / len(rs),
                  "reward": sum(r["mean_reward"] for r in rs) / len(rs)}
    return out


def random_baseline(task: str, episodes: int = 1000, seed: int = 12345) -> float:
    """Success rate (%) of uniform random actions (theta in [-pi, pi), s in [0, S])."""
    import math
    sys.path[:0] = [str(REPO / "ros2_ws" / "src" / "owc_sim")]
    import torch
    from owc_sim.core import EnvConfig, make_env
    torch.set_num_threads(1)
    env = make_env(EnvConfig(task=task, batch_size=episodes, comm="owc", seed=seed))
    env.reset()
    g = torch.Generator().manual_seed(seed)
    info = {}
    for _ in range(env.cfg.max_steps):
        a = env.n_agents
        act = torch.stack([torch.rand(episodes, a, generator=g) * 2 * math.pi - math.pi,
                           torch.rand(episodes, a, generator=g) * env.max_distance], -1)
        _, _, _, info = env.step(act)
    return 100 * float(info["success"].float().mean())


def write_outputs(rows: List[Dict], args, command: str) -> None:
    res_dir = REPO / "results"
    res_dir.mkdir(exist_ok=True)
    keys = ["task", "algo", "comm", "method", "adv_method", "seed", "steps", "episodes",
            "success_rate", "ci95", "mean_reward", "arrival_10", "arrival_20", "train_wall_s",
            "name"]
    with open(res_dir / "grid.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in sorted(rows, key=lambda r: r["name"]):
            w.writerow(r)
    agg = aggregate(rows)
    seeds = sorted({r["seed"] for r in rows})
    steps = sorted({r["steps"] for r in rows})
    eps = sorted({r["episodes"] for r in rows})
    lines = ["# Table I: success rate (%) on simple_spread, N = 3", "",
             f"Made by `{command}`.", "",
             f"Ours: env steps per run {_per_cell(rows, 'steps')} (paper: 200K), seeds "
             f"{seeds}, evaluation episodes per run {_per_cell(rows, 'episodes')} (paper: "
             "10K). "
             "Ours +- = 95% interval (one seed: over episodes; several seeds: between seeds). "
             "Paper +- as printed in its Table I.", "",
             "| Algorithm | Full vc (ours / paper) | Full base | OWC vc | OWC base | "
             "w/o vc | w/o base |", "|---|---|---|---|---|---|---|"]
    for algo in ALGOS:
        cellsv = []
        for i, (comm, method) in enumerate([(c, m) for c in COMMS for m in ("vc", "base")]):
            a = agg.get(("simple_spread", algo, comm, method, None))
            p = PAPER_T1[algo][i]
            ours = f"{a['mean']:.1f} +- {a['ci']:.1f}" if a else "n/a"
            cellsv.append(f"{ours} / {p[0]} +- {p[1]}")
        lines.append(f"| {NAMES[algo]} | " + " | ".join(cellsv) + " |")
    rnd = {t: random_baseline(t) for t in ("simple_spread", "predator_prey", "keep_away")}
    lines += ["", "Reference, uniform random actions (1000 episodes): " + ", ".join(
        f"{t} {v:.1f}%" for t, v in rnd.items()) + "."]
    lines += ["", "Fig. 6 cells (MADDPG), success rate % (simple_spread: landmarks covered at "
              "step 20; predator_prey: adversary captured; keep_away: adversary kept off "
              "the target):", "", "| task | case | full | owc | none |", "|---|---|---|---|---|"]
    for task in ("simple_spread", "predator_prey", "keep_away"):
        cases = [("vc", None, "vc"), ("base", None, "base")] if task == "simple_spread" else \
            [("vc", "vc", "both vc"), ("base", "vc", "adv vc (good base)")]
        for method, adv, label in cases:
            vals = []
            for comm in COMMS:
                a = agg.get((task, "maddpg", comm, method, adv))
                vals.append(f"{a['mean']:.1f} +- {a['ci']:.1f}" if a else "n/a")
            lines.append(f"| {task} | {label} | " + " | ".join(vals) + " |")
    long_runs = [json.loads(p.read_text())
                 for p in sorted((REPO / "runs" / "long").glob("*/eval.json"))]
    if long_runs:
        lines += ["", "Full-length runs (paper's 200K env steps, MADDPG, simple_spread, seed 0, "
                  "10K evaluation episodes; `python -m owc_policy.learning.train --comm C "
                  "--method M --steps 200000 --seed 0 --runs-dir runs/long`, the OWC + vc one "
                  "by benchmarks/train_speed.py):", "",
                  "| comm | method | success % | arrival step 10 % | mean reward |",
                  "|---|---|---|---|---|"]
        for r in sorted(long_runs, key=lambda r: (r["comm"], r["method"])):
            lines.append(f"| {r['comm']} | {r['method']} | {r['success_rate']:.1f} +- "
                         f"{r['ci95']:.1f} | {r['arrival_10']:.1f} | {r['mean_reward']:.2f} |")
    (res_dir / "table1.md").write_text("\n".join(lines) + "\n")
    plot_fig6(agg, res_dir / "fig6.png", _per_cell(rows, "steps"), seeds)


def _per_cell(rows: List[Dict], key: str) -> str:
    main = sorted({r[key] for r in rows if is_main(r)})
    rest = sorted({r[key] for r in rows if not is_main(r)})
    out = []
    if main:
        out.append(f"{'/'.join(map(str, main))} for the MADDPG cells")
    if rest:
        out.append(f"{'/'.join(map(str, rest))} for the other algorithms and tasks")
    return ", ".join(out)


def plot_fig6(agg: Dict, path: Path, steps, seeds) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    specs = [("simple_spread", [("vc", None, "vc (ours)", "-"), ("base", None, "base", "--")],
              "landmarks covered (%)"),
             ("predator_prey", [("vc", "vc", "both vc", "-"), ("base", "vc", "adv only vc", "--")],
              "adversary captured (%)"),
             ("keep_away", [("vc", "vc", "both vc", "-"), ("base", "vc", "adv only vc", "--")],
              "landmark defended (%)")]
    for ax, (task, cases, ylabel) in zip(axes, specs):
        for method, adv, label, ls in cases:
            ys, es = [], []
            for comm in COMMS:
                a = agg.get((task, "maddpg", comm, method, adv))
                ys.append(a["mean"] if a else float("nan"))
                es.append(a["ci"] if a else 0.0)
            ax.errorbar(range(3), ys, yerr=es, ls=ls, marker="o", capsize=3, label=label)
        ax.set_xticks(range(3), ["Full comm.", "OWC", "w/o comm."])
        ax.set_title(task)
        ax.set_ylabel(ylabel)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"MADDPG; env steps per run: {steps} (MADDPG cells = simple_spread); "
                 f"seeds {seeds}; 95% intervals", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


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
    p.add_argument("--report", action="store_true", help="only rebuild the outputs")
    p.add_argument("--command", default=None, help="command line to record in table1.md")
    args = p.parse_args()
    command = args.command or "python benchmarks/paper_grid.py " + " ".join(sys.argv[1:])
    pick = "all" if args.only == "main" else args.only
    jobs = [(c, s) for s in args.seeds for c in cells(pick)
            if args.only != "main" or is_main(c)]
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
