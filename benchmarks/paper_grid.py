"""Run the paper's grids and write results/table1.md, results/fig6.png, results/grid.csv.

    .venv/bin/python benchmarks/paper_grid.py --steps 60000 --seeds 0 --jobs 2 --episodes 2000
    .venv/bin/python benchmarks/paper_grid.py --only main --comms owc full --methods vc \
        --steps 800000 --seeds 0 1 2 --episodes 10000 --jobs 2   # the issue-13 MADDPG vc cells

Grids (every cell = one training run + one batched evaluation of its final checkpoint):
- Table I: simple_spread, {maddpg, ddpg, rmaddpg, marl_trans} x {full, owc, none} x {vc, base}.
- Team size (beyond the paper, ``--only scale``): MADDPG + vc on simple_spread, {owc, full} x
  N in ``--n-agents`` (default 4 6), each with the main budget in agent-steps (3 x main / N).
- Fig. 6: {simple_spread, predator_prey, keep_away} x {full, owc, none}, MADDPG; simple_spread
  with {vc, base} (shared with Table I), the adversarial tasks with the paper's two cases:
  both teams with vc ("both vc") and only the adversary with vc ("adv vc": good team base).

``--recipe`` trains the selected simple_spread cells that a recipe of ours applies to
(grid_report.RECIPES: km3 for vc cells, vn = normalised value targets for MARL-TRANS, nocc =
DDPG's critic without the messages, noccin = that and the inward-only straight-through clip,
TrainConfig.st_inward_only, dst = DDPG's critic on the true state, ddpg_critic_state) with
it instead, as cells <cell>_<recipe> with rows of their own in table1.md. Where a default
moved on after the archived cells were trained, the cells without a recipe keep the old flags
(grid_report.PINNED: MARL-TRANS's raw value targets and DDPG's critic with comm, so vn and
nocc are today's defaults):

    .venv/bin/python benchmarks/paper_grid.py --only main --methods vc --recipe km3 \
        --steps 800000 --seeds 0 1 2 --episodes 10000 --jobs 2
    .venv/bin/python benchmarks/paper_grid.py --only table1 --algos marl_trans --methods base \
        --recipe vn --steps 900000 --episodes 10000 --jobs 2

Runs go to runs/grid/<cell>/ (``--runs-dir``; train + eval.json); finished cells are skipped,
so the command can be re-run to resume. ``--jobs`` runs execute at once, one torch thread each.
``--only table1|fig6|main`` (and ``--comms``, ``--methods``) restrict the grid; ``--report``
only rebuilds the outputs (benchmarks/grid_report.py: from every finished cell under
the runs directory, with the random and scripted reference rows).

On Ray (``--ray``; needs .venv-bench from scripts/bench_env.sh): every cell is one task of
1 CPU (and ``--gpus-per-cell``), on a local Ray of ``--jobs`` CPUs or on the cluster at
``--address`` (docs/RAY.md); the same cells are skipped, the same files written:

    .venv-bench/bin/python benchmarks/paper_grid.py --ray --jobs 2 --steps 60000
    .venv-bench/bin/python benchmarks/paper_grid.py --ray --address auto --steps 200000
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Tuple


REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from grid_report import (ALGOS, COMMS, PAPER_N, RECIPES, SCALE_N, cell_recipe,  # noqa: E402
                         is_main, team_size, write_outputs)
from grid_runners import GridProgress, import_ray, ray_init, run_local, run_ray  # noqa: E402
from machine import machine_info, machine_line  # noqa: E402
PY = sys.executable
TASKS = ["simple_spread", "predator_prey", "keep_away"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(REPO / "ros2_ws" / "src" / p)
                                      for p in ("owc_common", "owc_sim", "owc_policy")]
                                     + [os.environ.get("PYTHONPATH", "")])}


def cells(only: str, scale_n: Tuple[int, ...] = SCALE_N) -> List[Dict]:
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
    if only in ("all", "scale"):
        for n in scale_n:
            for comm in ("owc", "full"):
                out.append(dict(task="simple_spread", algo="maddpg", comm=comm, method="vc",
                                adv_method=None, n_agents=n))
    return out


def selected(c: Dict, args: argparse.Namespace) -> bool:
    """Whether a cell of ``cells`` passes the command line's filters (``--only main``,
    ``--tasks``, ``--comms``, ``--methods``, ``--algos``)."""
    return ((args.only != "main" or is_main(c)) and c["task"] in args.tasks
            and c["comm"] in args.comms and c["method"] in args.methods
            and c["algo"] in args.algos)


def cell_steps(c: Dict, args) -> int:
    """Env steps of a cell: the main cells' budget (``--main-steps``) for MADDPG on
    simple_spread, ``--steps`` for the others; a team of N != 3 gets the main budget in
    agent-steps (3 x main steps / N), so N = 6 takes half the env steps of N = 3."""
    n = team_size(c)
    main = args.main_steps or args.steps
    if n != PAPER_N:
        return int(round(main * PAPER_N / n))
    return main if is_main(c) else args.steps


def with_recipe(jobs: List[Dict], recipe: str) -> List[Dict]:
    """``--recipe``: the simple_spread cells of ``jobs`` (N = 3) that grid_report.RECIPES'
    recipe applies to (its algorithms x methods), trained with it; the others are dropped."""
    if recipe not in RECIPES:
        raise ValueError(f"--recipe {recipe!r}: known recipes are {', '.join(RECIPES)}")
    rec = RECIPES[recipe]
    return [{**c, "recipe": recipe} for c in jobs if c["task"] == "simple_spread"
            and c["algo"] in rec.algos and c["method"] in rec.methods
            and team_size(c) == PAPER_N]


def cell_name(c: Dict, seed: int) -> str:
    adv = f"_adv{c['adv_method']}" if c["adv_method"] and c["adv_method"] != c["method"] else ""
    n = team_size(c)  # the paper's N = 3 keeps the names it always had
    team = f"_n{n}" if n != PAPER_N else ""
    recipe = f"_{c['recipe']}" if c.get("recipe") else ""
    return f"{c['task']}{team}_{c['algo']}_{c['comm']}_{c['method']}{recipe}{adv}_s{seed}"


def cell_done(runs: Path, name: str) -> bool:
    """The one test of 'finished' for every runner: eval.json is written last."""
    return (runs / name / "eval.json").exists()


def plan(jobs: List[Tuple[Dict, int]], runs: Path) -> Tuple[List[Tuple[Dict, int]], int]:
    """(the cells still to run, in order; how many are finished already)."""
    todo = [(c, s) for c, s in jobs if not cell_done(runs, cell_name(c, s))]
    return todo, len(jobs) - len(todo)


ARCHIVED = ("eval.json", "eval_belief.json", "metrics.csv", "config.json", "summary.json")


def archive_cells(runs: Path, names: List[str], dest: Path) -> None:
    """Copy the files the report reads (ARCHIVED) of each cell to dest/<cell>/; a cell already
    archived is overwritten, so the archive follows the runs directory."""
    if dest.resolve() == runs.resolve():
        return
    for name in names:
        out = dest / name
        out.mkdir(parents=True, exist_ok=True)
        for f in ARCHIVED:
            if (runs / name / f).exists():
                shutil.copyfile(runs / name / f, out / f)


def belief_evals(runs: Path, names: List[str], episodes: int) -> None:
    """For each finished simple_spread vc cell in ``names`` that has its checkpoint and no
    eval_belief.json yet: the same evaluation with the search scoring f's probabilities
    (``evaluate --vc-score belief``, acting only: same networks, same episodes)."""
    for name in names:
        out, ck = runs / name / "eval_belief.json", runs / name / "checkpoint"
        row = json.loads((runs / name / "eval.json").read_text())
        if row["task"] != "simple_spread" or row["method"] != "vc" or out.exists() \
                or not ck.exists():
            continue
        with open(runs / name / "train.log", "a") as log:
            _run([PY, "-m", "owc_policy.learning.evaluate", "--checkpoint", str(ck),
                  "--episodes", str(episodes), "--vc-score", "belief", "--progress", "false",
                  "--out", str(out)], log, f"{name}: belief evaluation")
        print(f"{name}: belief {json.loads(out.read_text())['success_rate']:.1f}", flush=True)


def _run(cmd: List[str], log, what: str) -> None:
    # The progress line names the cell and its log, not the whole command line.
    rc = subprocess.run(cmd, env=ENV, cwd=REPO, stdout=log, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        raise RuntimeError(f"{what} exited with {rc}, see {log.name}")


def run_cell(c: Dict, seed: int, args) -> Dict:
    """Train one cell (resuming its checkpoint if any), evaluate it, write its eval.json."""
    name = cell_name(c, seed)
    steps = cell_steps(c, args)
    big = is_main(c) or team_size(c) != PAPER_N  # the claims' cells: main episodes
    episodes = args.main_episodes if (big and args.main_episodes) else args.episodes
    runs = Path(args.runs_dir)
    ev = runs / name / "eval.json"
    if cell_done(runs, name):  # finished by another invocation since plan() looked
        return json.loads(ev.read_text())
    cmd = [PY, "-m", "owc_policy.learning.train", "--task", c["task"], "--algo", c["algo"],
           "--comm", c["comm"], "--method", c["method"], "--steps", str(steps),
           "--seed", str(seed), "--name", name, "--runs-dir", str(runs), "--progress",
           "false", "--final-eval-episodes", "0"]
    if c["adv_method"]:
        cmd += ["--adv-method", c["adv_method"]]
    cmd += ["--n-agents", str(team_size(c))]
    applied = cell_recipe(c)  # its recipe, or the flags the archived cells were trained with
    if applied:
        cmd += shlex.split(applied[1].flags)
    cmd += shlex.split(args.train_args)
    if (runs / name / "checkpoint").exists():
        cmd += ["--resume"]
    t0 = time.time()
    (runs / name).mkdir(parents=True, exist_ok=True)
    with open(runs / name / "train.log", "a") as log:
        _run(cmd, log, f"{name}: training")
        train_s = time.time() - t0
        _run([PY, "-m", "owc_policy.learning.evaluate", "--checkpoint",
              str(runs / name / "checkpoint"), "--episodes", str(episodes),
              "--progress", "false", "--out", str(ev)], log, f"{name}: evaluation")
    res = json.loads(ev.read_text())
    summ = runs / name / "summary.json"  # the run's own wall time, summed over resumes
    if summ.exists():
        train_s = json.loads(summ.read_text()).get("train_wall_s", train_s)
    res.update(seed=seed, steps=steps, train_wall_s=round(train_s, 1), name=name,
               n_agents=team_size(c))
    if c.get("recipe"):
        res["recipe"] = c["recipe"]
    ev.write_text(json.dumps(res, sort_keys=True))
    print(f"{name}: {res['success_rate']:.1f} +- {res['ci95']:.1f}  ({train_s:.0f} s)",
          flush=True)
    return res


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--jobs", type=int, default=2,
                   help="cells at once (with --ray and no --address: the local Ray's CPUs)")
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--main-steps", type=int, default=None,
                   help="steps of the 6 MADDPG simple_spread cells (default --steps)")
    p.add_argument("--main-episodes", type=int, default=None,
                   help="evaluation episodes of those cells (default --episodes)")
    p.add_argument("--only", choices=["all", "table1", "fig6", "main", "scale"],
                   default="all", help="main = the 6 MADDPG simple_spread cells; scale = "
                   "OWC + vc and Full + vc with N = --n-agents (3 x main steps / N each)")
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=ALGOS,
                   help="only cells of these algorithms")
    p.add_argument("--n-agents", nargs="+", type=int, default=None,
                   help=f"team sizes of the scale cells (default {' '.join(map(str, SCALE_N))})")
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=TASKS,
                   help="only cells of these tasks (e.g. the Fig. 6 adversarial ones without "
                        "the simple_spread cells that --only fig6 shares with Table I)")
    p.add_argument("--comms", nargs="+", choices=COMMS, default=COMMS,
                   help="only cells of these comm modes")
    p.add_argument("--methods", nargs="+", choices=["vc", "base"], default=["vc", "base"],
                   help="only cells whose good team uses these methods")
    p.add_argument("--ref-episodes", type=int, default=10_000,
                   help="episodes of the random and scripted reference rows")
    p.add_argument("--train-args", default="",
                   help="extra arguments for every cell's owc_policy.learning.train")
    p.add_argument("--report", action="store_true", help="only rebuild the outputs")
    p.add_argument("--no-report", action="store_true",
                   help="only run the cells (no results/ outputs, no reference rows)")
    p.add_argument("--runs-dir", type=Path, default=REPO / "runs" / "grid",
                   help="where the cells' run directories go (default runs/grid)")
    p.add_argument("--results-dir", type=Path, default=REPO / "results",
                   help="where table1.md, grid.csv and the figures go (default results/)")
    p.add_argument("--ray", action="store_true",
                   help="run every cell as a Ray task (needs scripts/bench_env.sh)")
    p.add_argument("--address", default=None,
                   help="with --ray: join this Ray cluster ('auto' = the one started on this "
                        "node by `ray start`) instead of starting a local one")
    p.add_argument("--gpus-per-cell", type=float, default=0.0,
                   help="with --ray: GPUs each cell's task declares (0 = CPU only)")
    p.add_argument("--archive", type=Path, default=None,
                   help=f"also copy every finished cell's small files ({', '.join(ARCHIVED)}) "
                        "to ARCHIVE/<cell>/, e.g. results/runs, so "
                        "the outputs can be rebuilt on a clean clone: --report --runs-dir "
                        "results/runs (checkpoints and TensorBoard files stay in runs/)")
    p.add_argument("--belief-eval", action="store_true",
                   help="before the report, evaluate every finished simple_spread vc cell "
                        "(that has its checkpoint) again with the search scoring f's belief "
                        "(evaluate --vc-score belief; its eval_belief.json), --main-episodes "
                        "episodes")
    p.add_argument("--recipe", choices=sorted(RECIPES), default=None,
                   help="train the selected simple_spread cells (N = 3) that this recipe "
                        "applies to with it instead (grid_report.RECIPES: " +
                        "; ".join(f"{k} = {r.flags} for {r.scope()}"
                                  for k, r in RECIPES.items()) +
                        "); cells named <cell>_<recipe>, rows of their own in table1.md")
    p.add_argument("--command", default=None, help="command line to record in table1.md")
    args = p.parse_args()
    if (args.address or args.gpus_per_cell) and not args.ray:
        p.error("--address and --gpus-per-cell need --ray")
    if args.report and args.no_report:
        p.error("--report and --no-report exclude each other")
    args.runs_dir = args.runs_dir.resolve()  # Ray workers do not share the driver's cwd
    ray = import_ray() if args.ray and not args.report else None
    command = args.command or "python benchmarks/paper_grid.py " + shlex.join(sys.argv[1:])
    pick = "all" if args.only == "main" else args.only
    if args.n_agents is not None:
        if any(n < 2 or n == PAPER_N for n in args.n_agents):
            p.error(f"--n-agents {args.n_agents}: team sizes of the scale cells are >= 2 and "
                    "not 3 (N = 3 is the main grid's)")
    scale_n = tuple(args.n_agents or SCALE_N)
    picked = [c for c in cells(pick, scale_n) if selected(c, args)]
    if args.recipe:
        picked = with_recipe(picked, args.recipe)
        if not picked:
            p.error(f"--recipe {args.recipe}: no simple_spread cell (N = 3) of "
                    f"{RECIPES[args.recipe].scope()} is selected")
    jobs = [(c, s) for s in args.seeds for c in picked]
    jobs.sort(key=lambda j: (not is_main(j[0]), j[1]))  # the claims' cells first
    machine = machine_info(1)
    print(machine_line(1) + " (each cell: one training process, 1 torch and 1 numba thread)",
          flush=True)
    failed: List[str] = []
    t0 = time.time()
    if not args.report:
        todo, skipped = plan(jobs, args.runs_dir)
        slots = args.jobs
        if todo and ray is not None:  # (with nothing left to run, no Ray is started)
            slots = ray_init(ray, args)
        progress = GridProgress(len(jobs), skipped, slots)
        where = f"on {'Ray' if ray else 'local processes'}, {slots} at once"
        print(progress.line(f"{len(todo)} to run {where}" if todo else "nothing to run"),
              flush=True)
        if todo and ray is not None:
            run_ray(todo, args, cell_name, progress, ray)
            ray.shutdown()
        elif todo:
            run_local(todo, args, run_cell, cell_name, progress)
        failed = progress.failed
        for name in failed:
            print(f"cell failed: {name} (log: {args.runs_dir / name / 'train.log'})", flush=True)
    wall_s = round(time.time() - t0, 1)
    if args.no_report:
        print(json.dumps({"cells": len(jobs), "failed": len(failed), "wall_s": wall_s,
                          "machine": machine}))
        raise SystemExit(1 if failed else 0)
    # the outputs always cover every finished cell under runs_dir (all seeds, all runs)
    if args.belief_eval:
        belief_evals(args.runs_dir, [p.parent.name for p in sorted(args.runs_dir.glob(
            "*/eval.json"))], args.main_episodes or args.episodes)
    rows: List[Dict] = []
    for ev in sorted(args.runs_dir.glob("*/eval.json")):
        r = json.loads(ev.read_text())
        if "seed" not in r:
            continue
        if (ev.parent / "eval_belief.json").exists():  # the same checkpoint, belief search
            r["belief"] = json.loads((ev.parent / "eval_belief.json").read_text())
        rows.append(r)
    for r in rows:
        r.setdefault("adv_method", None)
        if r["task"] == "simple_spread":  # no adversary team
            r["adv_method"] = None
    if args.archive is not None:
        archive_cells(args.runs_dir, [r["name"] for r in rows], args.archive)
    write_outputs(rows, args, command, runs=args.runs_dir, res_dir=args.results_dir)
    print(json.dumps({"cells": len(rows), "failed": len(failed), "wall_s": wall_s,
                      "machine": machine}))
    if failed:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
