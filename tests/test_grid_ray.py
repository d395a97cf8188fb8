"""benchmarks/paper_grid.py's runners: which cells run, progress and ETA, the error without Ray,
and a tiny 2-cell grid through a local Ray (then rerun: nothing left to run); the benchmark
env of scripts/bench_env.sh (idempotent; MPE2 and VMAS step on the project's torch).

Ray is optional (not in .venv): the Ray grid runs under .venv-bench's Python
(scripts/bench_env.sh) in a subprocess, and is skipped when .venv-bench does not exist. Every
run here writes into a temporary runs directory, never runs/grid.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import paper_grid  # noqa: E402
from grid_compare import grid_command  # noqa: E402
from grid_runners import GridProgress, _write_back  # noqa: E402

BENCH_PY = REPO / ".venv-bench" / "bin" / "python"
CELLS = ["simple_spread_maddpg_full_vc_s0", "simple_spread_maddpg_owc_vc_s0"]


def _main_jobs():
    return [(c, 0) for c in paper_grid.cells("all") if paper_grid.is_main(c)
            and c["comm"] in ("owc", "full") and c["method"] == "vc"]


def test_plan_skips_cells_with_an_eval_json(tmp_path):
    jobs = _main_jobs()
    assert sorted(paper_grid.cell_name(c, s) for c, s in jobs) == CELLS
    (tmp_path / CELLS[1]).mkdir()
    (tmp_path / CELLS[1] / "eval.json").write_text("{}")
    (tmp_path / CELLS[0] / "checkpoint").mkdir(parents=True)  # half-trained: still to run
    todo, skipped = paper_grid.plan(jobs, tmp_path)
    assert skipped == 1 and [paper_grid.cell_name(c, s) for c, s in todo] == [CELLS[0]]


def test_tasks_filter_picks_the_adversarial_fig6_cells_only():
    args = argparse.Namespace(only="fig6", tasks=["predator_prey", "keep_away"],
                              comms=["owc", "full"], methods=["vc", "base"], algos=["maddpg"])
    names = sorted(paper_grid.cell_name(c, 0) for c in paper_grid.cells("fig6")
                   if paper_grid.selected(c, args))
    assert names == sorted(f"{t}_maddpg_{c}_{case}_s0" for t in ("predator_prey", "keep_away")
                           for c in ("owc", "full") for case in ("vc", "base_advvc"))
    args.tasks = ["simple_spread"]   # and the default keeps the simple_spread cells
    assert {paper_grid.cell_name(c, 0) for c in paper_grid.cells("fig6")
            if paper_grid.selected(c, args)} == {
        f"simple_spread_maddpg_{c}_{m}_s0" for c in ("owc", "full") for m in ("vc", "base")}


def test_archive_copies_what_the_report_reads(tmp_path):
    runs, dest = tmp_path / "runs", tmp_path / "archive"
    cell = runs / CELLS[0]
    (cell / "checkpoint").mkdir(parents=True)
    (cell / "checkpoint" / "checkpoint.pt").write_bytes(b"weights")
    for f in ("eval.json", "metrics.csv", "config.json"):
        (cell / f).write_text(f)
    paper_grid.archive_cells(runs, [CELLS[0]], dest)
    got = sorted(p.name for p in (dest / CELLS[0]).iterdir())
    assert got == ["config.json", "eval.json", "metrics.csv"]  # no checkpoint, no summary
    assert (dest / CELLS[0] / "metrics.csv").read_text() == "metrics.csv"
    (cell / "metrics.csv").write_text("newer")                  # the archive follows runs/
    paper_grid.archive_cells(runs, [CELLS[0]], dest)
    assert (dest / CELLS[0] / "metrics.csv").read_text() == "newer"
    paper_grid.archive_cells(runs, [CELLS[0]], runs)            # onto itself: a no-op
    assert (cell / "eval.json").read_text() == "eval.json"


def test_steps_to_reads_dash_without_a_curve_and_never_below_the_level(tmp_path):
    """A cell with no metrics.csv (no curve) has no 'steps to 80 %': '-', not 'never'."""
    from grid_report import curve, fmt_steps_to
    assert curve(tmp_path) == [] and fmt_steps_to(curve(tmp_path), 80) == "-"
    (tmp_path / "metrics.csv").write_text("env_steps,eval_success\n20000,\n100032,70.5\n"
                                          "200000,81.0\n")
    pts = curve(tmp_path)
    assert pts == [(100032, 70.5), (200000, 81.0)]
    assert fmt_steps_to(pts, 80) == "200K" and fmt_steps_to(pts, 85) == "never"


def test_between_seed_interval_is_a_t_interval():
    """Three seeds 86 / 85 / 84 (sd 1): +- 4.303 / sqrt(3) = 2.48, not the normal 1.13; one
    seed keeps its over-episode interval."""
    from grid_report import _mean_ci
    from owc_common.stats import t95
    mean, ci = _mean_ci([86.0, 85.0, 84.0], 0.5)
    assert mean == pytest.approx(85.0) and ci == pytest.approx(4.303 / 3 ** 0.5)
    assert _mean_ci([86.0], 0.5) == (86.0, 0.5)
    assert t95(1) > t95(10) > t95(100) > 1.96
    with pytest.raises(ValueError, match="df"):
        t95(0)


def test_progress_counts_and_eta():
    lines = []
    pr = GridProgress(total=5, skipped=1, slots=2, out=lines.append)
    assert pr.eta_s() is None and pr.pending == 4  # nothing finished: no figure yet
    pr.start("a", t=0.0)
    pr.start("b", t=100.0)
    pr.finish("a", True, t=100.0)  # a 100 s cell
    # 2 pending x 100 s, plus the 50 s "b" still needs, over 2 slots
    assert pr.eta_s(now=150.0) == pytest.approx((2 * 100 + 50) / 2)
    pr.finish("b", False, "RuntimeError: boom")
    assert pr.failed == ["b"] and pr.done == 2 and "FAILED b: RuntimeError: boom" in lines[-1]
    assert "2/5 done (1 already), 0 running, 1 failed, 2 pending" in lines[-1]


def test_write_back_puts_eval_json_last(tmp_path):
    order = []
    files = {"eval.json": b"{}", "checkpoint/checkpoint.pt": b"x", "train.log": b"log"}
    real = Path.replace

    def spy(self, target):
        order.append(Path(target).name)
        return real(self, target)

    try:
        Path.replace = spy
        _write_back(tmp_path, "cell", files)
    finally:
        Path.replace = real
    assert order[-1] == "eval.json" and len(order) == 3
    assert (tmp_path / "cell" / "checkpoint" / "checkpoint.pt").read_bytes() == b"x"
    assert not list(tmp_path.rglob("*.part"))


def test_ray_flag_without_ray_is_one_line_and_exit_2(tmp_path):
    try:
        import ray  # noqa: F401
        pytest.skip("ray is importable in this Python: the error path cannot be reached")
    except ImportError:
        pass
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "paper_grid.py"), "--ray",
                          "--no-report", "--runs-dir", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and "scripts/bench_env.sh" in err[0], out.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_failed_cell_is_reported_and_exits_1(tmp_path):
    cmd = grid_command(tmp_path, steps=160, episodes=8, jobs=2, ray=False)
    cmd[cmd.index("--train-args") + 1] += " --no-such-flag 1"
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=240)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "0/2 done (0 already), 0 running, 2 failed, 0 pending" in out.stdout
    assert "training exited with 2" in out.stdout
    assert json.loads(out.stdout.strip().splitlines()[-1])["failed"] == 2


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.skipif(not BENCH_PY.exists(),
                    reason="no .venv-bench (Ray is optional): run scripts/bench_env.sh")
def test_tiny_grid_on_local_ray_then_rerun_skips(tmp_path):
    runs, results = tmp_path / "runs", tmp_path / "results"
    cmd = grid_command(runs, steps=320, episodes=16, jobs=2, ray=True, python=str(BENCH_PY))
    report = [a for a in cmd if a != "--no-report"] + ["--results-dir", str(results),
                                                       "--ref-episodes", "16"]
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    out = subprocess.run(report, cwd=REPO, capture_output=True, text=True, timeout=540, env=env)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "2 to run on Ray, 2 at once" in out.stdout
    assert "2/2 done (0 already), 0 running, 0 failed, 0 pending" in out.stdout
    for name in CELLS:  # the local runner's layout: train files + eval.json with the grid keys
        ev = json.loads((runs / name / "eval.json").read_text())
        assert ev["name"] == name and ev["steps"] == 320 and ev["episodes"] == 16
        assert (runs / name / "checkpoint").is_dir() and (runs / name / "train.log").exists()
    assert json.loads(out.stdout.strip().splitlines()[-1])["cells"] == 2
    table = (results / "table1.md").read_text()  # the report step, unchanged, into tmp
    assert "| owc | vc | 1 | 320 |" in table and (results / "fig6.png").exists()

    mtimes = {p: p.stat().st_mtime for p in runs.rglob("*") if p.is_file()}
    again = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120, env=env)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "2/2 done (2 already)" in again.stdout and "nothing to run" in again.stdout
    assert "Started a local Ray" not in again.stderr  # no Ray for a finished grid
    assert mtimes == {p: p.stat().st_mtime for p in runs.rglob("*") if p.is_file()}


@pytest.mark.skipif(not BENCH_PY.exists(),
                    reason="no .venv-bench (optional): run scripts/bench_env.sh")
def test_bench_env_second_run_is_a_noop():
    reqs = b"".join((REPO / "benchmarks" / f).read_bytes()
                    for f in ("requirements-bench.txt", "requirements-ray.txt"))
    stamp = REPO / ".venv-bench" / ".owc-bench-sha256"
    if not stamp.exists() or stamp.read_text().strip() != hashlib.sha256(reqs).hexdigest():
        pytest.skip(".venv-bench is older than the requirement files: run scripts/bench_env.sh")
    out = subprocess.run(["bash", str(REPO / "scripts" / "bench_env.sh")], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "up to date" in out.stdout and "installing" not in out.stdout


@pytest.mark.slow
@pytest.mark.skipif(not BENCH_PY.exists(),
                    reason="no .venv-bench (optional): run scripts/bench_env.sh")
def test_bench_env_steps_the_peers_on_the_projects_torch():
    probe = (
        "import numpy as np, torch, vmas\n"
        "from mpe2 import simple_spread_v3\n"
        "assert '.venv-bench' not in torch.__file__, torch.__file__\n"
        "env = vmas.make_env('simple_spread', num_envs=4, device='cpu', seed=0, n_agents=3,\n"
        "                    continuous_actions=True)\n"
        "env.reset(); env.step([torch.zeros(4, 2) for _ in env.agents])\n"
        "m = simple_spread_v3.parallel_env(N=3, max_cycles=5, continuous_actions=True)\n"
        "m.reset(seed=0); m.step({a: np.zeros(5, np.float32) for a in m.possible_agents})\n"
        "print('peers ok')\n")
    out = subprocess.run([str(BENCH_PY), "-c", probe], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and "peers ok" in out.stdout, out.stderr[-2000:]
