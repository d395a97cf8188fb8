"""benchmarks/grid_report.py: the learning-curve figures of table1.md from a metrics.csv."""
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from grid_report import curve, last_band, steps_to  # noqa: E402


def test_curve_steps_to_and_last_band(tmp_path):
    rows = ["env_steps,success,eval_success,eval_success_r02",
            "50000,0.1,,", "100000,0.2,40.0,60.0", "150000,0.2,,", "200000,0.3,81.0,90.0",
            "300000,0.3,79.0,88.0", "400000,0.3,86.0,91.0", "500000,0.3,84.0,90.0"]
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    pts = curve(tmp_path)
    assert pts == [(100000, 40.0), (200000, 81.0), (300000, 79.0), (400000, 86.0),
                   (500000, 84.0)]
    assert steps_to(pts, 80) == 200000 and steps_to(pts, 85) == 400000
    assert steps_to(pts, 90) is None
    assert last_band(pts) == 1.0  # last 20 %: 400K and 500K -> (86 - 84) / 2
    assert curve(tmp_path / "missing") == [] and last_band([]) is None


def _row(comm, n, seed, success, steps=800000):
    return {"task": "simple_spread", "algo": "maddpg", "comm": comm, "method": "vc",
            "adv_method": None, "seed": seed, "steps": steps, "success_rate": success,
            "ci95": 0.5, "success_r02": success + 5, "reached_any": 95.0, "all_covered": 50.0,
            "train_wall_s": 3000.0, "n_agents": n,
            "name": f"simple_spread{'' if n == 3 else f'_n{n}'}_maddpg_{comm}_vc_s{seed}"}


def test_team_size_rows_stay_out_of_table_one_and_fill_the_scale_table(tmp_path):
    from grid_report import aggregate, scale_table
    rows = [_row("owc", 3, 0, 85.0), _row("full", 3, 0, 86.0),
            _row("owc", 4, 0, 80.0, 600000), _row("owc", 4, 1, 82.0, 600000),
            _row("full", 4, 0, 84.0, 600000)]
    del rows[0]["n_agents"]  # a row from before the field is the paper's N = 3
    main = aggregate(rows)
    assert main[("simple_spread", "maddpg", "owc", "vc", None)]["mean"] == 85.0  # no N = 4 row
    assert aggregate(rows, 4)[("simple_spread", "maddpg", "owc", "vc", None)]["n"] == 2
    lines = scale_table(rows, tmp_path)
    body = [ln for ln in lines[2:]]
    assert [ln.split(" | ")[0:3] for ln in body] == [["| 3", "owc", "1"], ["| 3", "full", "1"],
                                                     ["| 4", "owc", "2"], ["| 4", "full", "1"]]
    assert body[2].endswith("| +3.0 |") and body[0].endswith("| +1.0 |")  # Full - OWC, per N
    assert "81.0 +- " in body[2] and "| 600000 |" in body[2]
    assert all("N = 6" not in ln and not ln.startswith("| 6") for ln in lines)  # none run


def test_scale_cells_names_and_agent_step_budget():
    import argparse
    import paper_grid
    args = argparse.Namespace(steps=200000, main_steps=900000)
    scale = [c for c in paper_grid.cells("scale", (4, 6))]
    assert {(c["n_agents"], c["comm"]) for c in scale} == {(4, "owc"), (4, "full"),
                                                          (6, "owc"), (6, "full")}
    assert not any(paper_grid.is_main(c) for c in scale)  # Table I keeps N = 3 only
    c6 = next(c for c in scale if c["n_agents"] == 6 and c["comm"] == "owc")
    assert paper_grid.cell_name(c6, 1) == "simple_spread_n6_maddpg_owc_vc_s1"
    assert paper_grid.cell_steps(c6, args) == 450000  # 3 x 900K / 6 agent-steps
    main = next(c for c in paper_grid.cells("table1") if paper_grid.is_main(c))
    assert paper_grid.cell_name(main, 0) == "simple_spread_maddpg_full_vc_s0"
    assert paper_grid.cell_steps(main, args) == 900000
    other = next(c for c in paper_grid.cells("table1") if c["algo"] == "ddpg")
    assert paper_grid.cell_steps(other, args) == 200000


def test_belief_table_pairs_each_vc_cell_with_its_belief_evaluation_and_base():
    from grid_report import aggregate, belief_table
    rows = [_row("owc", 3, 0, 85.0), _row("owc", 3, 1, 86.0), _row("full", 3, 0, 86.0)]
    rows[0]["belief"] = {"success_rate": 87.0, "ci95": 0.4}
    rows[1]["belief"] = {"success_rate": 89.0, "ci95": 0.4}
    base = {**_row("owc", 3, 0, 86.5), "method": "base", "name": "b"}
    lines = belief_table(aggregate(rows + [base]))
    assert len(lines) == 3  # header, rule, OWC only: the Full cell has no belief evaluation
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells[:4] == ["MADDPG", "owc", "2", "85.5"]  # map: the mean of the same two seeds
    assert cells[4].startswith("88.0 +- ") and cells[5] == "+2.5"
    assert cells[6].startswith("86.5") and cells[7] == "+1.5"  # belief - base


def test_belief_evals_score_only_finished_vc_cells_once(tmp_path):
    """paper_grid --belief-eval: a vc cell with its checkpoint gets eval_belief.json from
    evaluate --vc-score belief; a base cell and a cell already done are left alone."""
    import json
    import paper_grid
    from owc_policy.learning.train import main as train_main
    train_main(["--steps", "160", "--num-envs", "8", "--learning-starts", "80", "--batch-size",
                "32", "--mlp-hidden", "32", "--fg-hidden", "32", "--conv-filters", "8",
                "--runs-dir", str(tmp_path), "--progress", "false", "--name", "vc",
                "--final-eval-episodes", "0"])
    (tmp_path / "vc" / "eval.json").write_text(json.dumps(_row("owc", 3, 0, 50.0)))
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "eval.json").write_text(json.dumps({**_row("owc", 3, 0, 50.0),
                                                          "method": "base"}))
    paper_grid.belief_evals(tmp_path, ["vc", "b"], episodes=8)
    got = json.loads((tmp_path / "vc" / "eval_belief.json").read_text())
    assert got["vc_score"] == "belief" and got["episodes"] == 8
    assert not (tmp_path / "b" / "eval_belief.json").exists()
    stamp = (tmp_path / "vc" / "eval_belief.json").stat().st_mtime_ns
    paper_grid.belief_evals(tmp_path, ["vc"], episodes=8)  # done: not evaluated again
    assert (tmp_path / "vc" / "eval_belief.json").stat().st_mtime_ns == stamp
    assert "eval_belief.json" in paper_grid.ARCHIVED


def test_ablation_report_adds_the_final_evaluations(tmp_path):
    """benchmarks/ablation_report.py: curves at equal env steps, and where a run directory
    holds them the final checkpoint's eval.json / eval_belief.json (empty cells where not)."""
    import json
    import subprocess
    for name, finals in (("a", {"eval.json": 86.1, "eval_belief.json": 89.8}), ("b", {})):
        d = tmp_path / name
        d.mkdir()
        (d / "metrics.csv").write_text("env_steps,eval_success\n100000,40.0\n200000,60.5\n")
        for f, v in finals.items():
            (d / f).write_text(json.dumps({"success_rate": v, "ci95": 0.46, "episodes": 10000}))
    out = tmp_path / "abl"
    subprocess.run([sys.executable, str(REPO / "benchmarks" / "ablation_report.py"),
                    f"with memory={tmp_path / 'a'}", f"without={tmp_path / 'b'}",
                    "--flags", "with memory=--vc-memory 3", "--out", str(out),
                    "--metric", "adversary captured during the episode"],
                   check=True, capture_output=True)
    md = out.with_suffix(".md").read_text().splitlines()
    assert md[2].startswith("Success (adversary captured during the episode, %) of 500-episode")
    assert "| with memory | `--vc-memory 3` | 40.0 | 60.5 | 86.1 +- 0.5 (10000 ep.) | " \
           "89.8 +- 0.5 (10000 ep.) |" in md
    assert "| without | `` | 40.0 | 60.5 |  |  |" in md
    assert out.with_suffix(".png").stat().st_size > 0


def test_recipe_cells_have_their_own_names_rows_and_a_checked_config(tmp_path, monkeypatch):
    """paper_grid --recipe km3: only the simple_spread vc cells, named <cell>_km3, with the
    recipe's train flags; their rows stay apart from the default vc cells in table1.md, and a
    row whose config.json lacks the recipe's values is refused."""
    import argparse
    import json
    import paper_grid
    import pytest
    from grid_report import aggregate, check_recipe, main_table
    km = paper_grid.with_recipe(paper_grid.cells("all"), "km3")
    assert km and all(c["task"] == "simple_spread" and c["method"] == "vc" and
                      paper_grid.team_size(c) == 3 for c in km)
    main = next(c for c in km if paper_grid.is_main(c) and c["comm"] == "none")
    assert paper_grid.cell_name(main, 1) == "simple_spread_maddpg_none_vc_km3_s1"
    with pytest.raises(ValueError, match="known recipes are km3"):
        paper_grid.with_recipe(km, "nope")
    args = argparse.Namespace(steps=100, main_steps=None, main_episodes=None, episodes=4,
                              runs_dir=str(tmp_path), train_args="")
    main_name, seen = paper_grid.cell_name(main, 1), _record_runs(monkeypatch)
    res = paper_grid.run_cell(main, 1, args)
    flags = " ".join(seen[0])
    assert "--g-label known_matching --vc-memory 3" in flags and "--name " + main_name in flags
    assert res["recipe"] == "km3"
    plain = _row("none", 3, 0, 66.0)
    rec = {**_row("none", 3, 1, 86.0), "recipe": "km3", "name": main_name}
    agg = aggregate([plain, rec])
    assert agg[("simple_spread", "maddpg", "none", "vc", None)]["mean"] == 66.0
    assert agg[("simple_spread", "maddpg", "none", "vc+km3", None)]["mean"] == 86.0
    none_rows = [ln for ln in main_table(agg, _refs(), tmp_path)
                 if ln.startswith("| none |") and "(reference)" not in ln]
    assert [ln.split(" | ")[1] for ln in none_rows] == \
        ["vc", "vc, known_matching + memory 3", "base"]
    assert "86.0 +- " in none_rows[1] and "not run" in none_rows[2]
    with pytest.raises(ValueError, match="no .*config.json"):
        check_recipe(rec, tmp_path)
    (tmp_path / main_name / "config.json").write_text(json.dumps({"g_label": "matching",
                                                                  "vc_memory": 3}))
    with pytest.raises(ValueError, match="'g_label': 'matching'"):
        check_recipe(rec, tmp_path)
    (tmp_path / main_name / "config.json").write_text(json.dumps({"g_label": "known_matching",
                                                                  "vc_memory": 3}))
    check_recipe(rec, tmp_path)
    check_recipe(plain, tmp_path)  # no recipe: nothing to check


def test_value_norm_recipe_covers_marl_trans_cells_of_both_methods_in_a_row_of_its_own():
    """paper_grid --recipe vn: the MARL-TRANS simple_spread cells (vc and base), nothing else;
    table1's all-algorithms table gives them a row of their own after MARL-TRANS's, and a
    recipe row of MADDPG shows '-' where its recipe (km3: vc only) does not apply."""
    import paper_grid
    from grid_report import aggregate, algo_rows, belief_table
    vn = paper_grid.with_recipe(paper_grid.cells("all"), "vn")
    assert {(c["algo"], c["method"]) for c in vn} == {("marl_trans", "vc"),
                                                      ("marl_trans", "base")}
    assert len({c["comm"] for c in vn}) == 3 and all(c["task"] == "simple_spread" for c in vn)
    base = next(c for c in vn if c["comm"] == "full" and c["method"] == "base")
    assert paper_grid.cell_name(base, 0) == "simple_spread_marl_trans_full_base_vn_s0"
    rows = [{**_row("full", 3, 0, 3.2), "algo": "marl_trans", "method": "base"},
            {**_row("full", 3, 0, 47.7), "algo": "marl_trans", "method": "base",
             "recipe": "vn"},
            {**_row("owc", 3, 0, 84.0), "recipe": "km3"}]
    agg = aggregate(rows)
    mt = algo_rows(agg, "marl_trans")
    assert len(mt) == 2 and mt[0].startswith("| MARL-TRANS, raw value targets | not run / 72 "
                                             "+- 8.6 | 3.2 +- ")
    assert mt[1].startswith("| MARL-TRANS, value norm (the default) | not run | 47.7 +- ")
    assert mt[1].count("not run") == 5
    md = algo_rows(agg, "maddpg")
    assert md[1].startswith("| MADDPG, known_matching + memory 3 | not run | - | 84.0 +- ")
    assert md[1].endswith("| not run | - |")
    assert algo_rows(agg, "ddpg")[1:] == []  # no recipe cell: no extra row
    vc_vn = {**_row("full", 3, 0, 59.5), "algo": "marl_trans", "recipe": "vn",
             "belief": {"success_rate": 64.0, "ci95": 0.6}}
    km = {**_row("owc", 3, 0, 84.0), "recipe": "km3",
          "belief": {"success_rate": 88.0, "ci95": 0.5}}
    plain_base = {**_row("owc", 3, 0, 86.0), "method": "base"}
    lines = belief_table(aggregate(rows[:2] + [vc_vn, km, plain_base]))
    assert lines[2].startswith("| MADDPG, vc, known_matching + memory 3 | owc | 1 | 84.0 | 88.0")
    assert lines[2].endswith("| 86.0 +- 0.5 | +2.0 |")  # km3 has no base cells: the default's
    assert lines[3].startswith("| MARL-TRANS, vc, value norm (the default) | full | 1 | 59.5 | "
                               "64.0")
    assert lines[3].endswith("| 47.7 +- 0.5 | +16.3 |")  # vn's own base cell, not the 3.2


# A default that moved on after runs/grid5 was trained (grid_report.PINNED): algo, the cell,
# the field, its new default, the flag a cell without a recipe gets, the recipe that trains
# with the default, its flag, the table label of the cells without a recipe
PINNED_CASES = [
    ("marl_trans", "owc", "base", "ppo_value_norm", True, "--ppo-value-norm false", "vn",
     "--ppo-value-norm true", "MARL-TRANS, raw value targets"),
    ("ddpg", "full", "vc", "ddpg_critic_comm", False, "--ddpg-critic-comm true", "nocc",
     "--ddpg-critic-comm false", "DDPG, critic with comm")]


@pytest.mark.parametrize("algo,comm,method,field,default,pinned_flag,recipe,recipe_flag,label",
                         PINNED_CASES, ids=[c[0] for c in PINNED_CASES])
def test_cells_without_a_recipe_keep_the_flag_they_were_trained_with(
        tmp_path, monkeypatch, algo, comm, method, field, default, pinned_flag, recipe,
        recipe_flag, label):
    """ppo_value_norm is on and ddpg_critic_comm off by default, runs/grid5's MARL-TRANS and
    DDPG cells were trained the other way: paper_grid trains a cell without a recipe with the
    pinned flag, so its name keeps meaning that experiment, the recipe's cells with the
    default, and the report refuses such a row whose config.json says otherwise."""
    import argparse
    import json
    import paper_grid
    from grid_report import algo_label, check_recipe
    from owc_policy.learning.config import TrainConfig
    assert getattr(TrainConfig(), field) is default
    assert algo_label(algo) == label
    cell = next(c for c in paper_grid.cells("table1") if c["algo"] == algo
                and c["comm"] == comm and c["method"] == method)
    name, seen = paper_grid.cell_name(cell, 0), _record_runs(monkeypatch)
    assert name == f"simple_spread_{algo}_{comm}_{method}_s0"
    args = argparse.Namespace(steps=100, main_steps=None, main_episodes=None, episodes=4,
                              runs_dir=str(tmp_path), train_args="")
    paper_grid.run_cell(cell, 0, args)
    assert pinned_flag in " ".join(seen[0])
    seen.clear()
    paper_grid.run_cell({**cell, "recipe": recipe}, 0, args)
    assert recipe_flag in " ".join(seen[0])
    assert pinned_flag not in " ".join(seen[0])
    row = {**_row(comm, 3, 0, 12.7), "algo": algo, "method": method, "name": name}
    with pytest.raises(ValueError, match="no .*config.json"):
        check_recipe(row, tmp_path)
    (tmp_path / name / "config.json").write_text(json.dumps({field: default}))
    with pytest.raises(ValueError, match=f"'{field}': {default}"):
        check_recipe(row, tmp_path)
    (tmp_path / name / "config.json").write_text(json.dumps({"algo": algo}))
    check_recipe(row, tmp_path)  # written before the field: ADDED_LATER's old value


def _record_runs(monkeypatch) -> list:
    """paper_grid's subprocesses replaced: the training commands are recorded in the list
    returned, an evaluation writes its eval.json."""
    import json
    import paper_grid
    seen = []

    def fake_run(cmd, log, what):
        if "--name" in cmd:
            seen.append(cmd)
            return
        Path(cmd[cmd.index("--out") + 1]).write_text(json.dumps({"success_rate": 1.0,
                                                                 "ci95": 0.1}))
    monkeypatch.setattr(paper_grid, "_run", fake_run)
    return seen


def _refs():
    one = {"success_rate": 1.0, "ci95": 0.1, "success_r02": 2.0, "reached_any": 3.0,
           "all_covered": 0.0}
    return {"scripted": {c: one for c in ("full", "owc", "none")}, "random": {"owc": one}}
