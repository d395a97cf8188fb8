"""The grid's outputs: results/table1.md, results/grid.csv, results/fig6.png and
results/learning_curves.png, from the finished cells under runs/grid (each cell: eval.json of
its final checkpoint, metrics.csv of its training with the evaluation curve).

Used by benchmarks/paper_grid.py (``--report`` rebuilds them alone). Reference rows need no
training: uniform random actions and the scripted observation-only policy
(owc_policy.learning.scripted), evaluated with the same evaluator and episodes.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Dict, List, NamedTuple, Optional, Tuple

from owc_common.stats import mean_ci95

REPO = Path(__file__).resolve().parents[1]
ALGOS = ["maddpg", "ddpg", "rmaddpg", "marl_trans"]
COMMS = ["full", "owc", "none"]
PAPER_N = 3  # the paper's team size: Table I and Fig. 6 cells
SCALE_N = (4, 6)  # team sizes of the scale grid (beyond the paper, which has N = 3 only)
# Table I of the paper (success rate %, +- as printed), simple_spread, N = 3.
PAPER_T1 = {
    "maddpg": [(90, .79), (85, .86), (87, .75), (72, 1.1), (81, .92), (67, 1.1)],
    "ddpg": [(67, 1.2), (34, 1.2), (68, 1.2), (35, 1.1), (46, 1.1), (40, 1.1)],
    "rmaddpg": [(88, .91), (76, .81), (89, .81), (52, 1.2), (81, .99), (49, 1.2)],
    "marl_trans": [(72, 8.6), (53, 3.8), (71, 7.5), (26, 3.5), (58, 7.1), (37, 6.2)],
}
NAMES = {"maddpg": "MADDPG", "ddpg": "DDPG", "rmaddpg": "R-MADDPG", "marl_trans": "MARL-TRANS"}


class Recipe(NamedTuple):
    """A training recipe beside the defaults (ours, beyond the paper). paper_grid.py --recipe
    runs the simple_spread cells (N = 3) of ``algos`` x ``methods`` with it; their rows stay
    apart from the default cells in table1.md."""
    flags: str  # the train flags
    config: Dict  # the config.json values those flags give (check_recipe)
    label: str  # the tables' label, after the method
    algos: Tuple[str, ...]  # the algorithms it applies to
    methods: Tuple[str, ...]  # the methods it applies to

    def scope(self) -> str:
        """'marl_trans x vc/base': what the recipe trains, for messages."""
        return f"{'/'.join(self.algos)} x {'/'.join(self.methods)}"


RECIPES = {"km3": Recipe("--g-label known_matching --vc-memory 3",
                         {"g_label": "known_matching", "vc_memory": 3},
                         "known_matching + memory 3", tuple(ALGOS), ("vc",)),
           "vn": Recipe("--ppo-value-norm true", {"ppo_value_norm": True},
                        "value norm (the default)", ("marl_trans",), ("vc", "base")),
           "nocc": Recipe("--ddpg-critic-comm false", {"ddpg_critic_comm": False},
                          "critic without comm (the default)", ("ddpg",), ("vc", "base")),
           "noccin": Recipe("--ddpg-critic-comm false --st-inward-only true",
                            {"ddpg_critic_comm": False, "st_inward_only": True},
                            "critic without comm + inward clip", ("ddpg",), ("vc", "base")),
           "dst": Recipe("--ddpg-critic-comm false --ddpg-critic-state true",
                         {"ddpg_critic_comm": False, "ddpg_critic_state": True},
                         "critic on the true state", ("ddpg",), ("vc", "base")),
           "gf4": Recipe("--g-f-candidates 4", {"g_f_candidates": 4},
                         "g on f's views of 4 candidates", tuple(ALGOS), ("vc",))}
# The flags the grid's cells without a recipe train with where a default changed after the
# archived cells were trained (config.py's defaults moved on; a cell name keeps meaning the one
# experiment it was): MARL-TRANS's grid5 cells regress raw value targets, ppo_value_norm
# became the default (2026-12-25) when the vn recipe's six cells were measured. ``config``
# and ``label`` as a Recipe's. DDPG's grid5 cells read the messages in their critic,
# ddpg_critic_comm off became the default (2026-12-25) when the nocc recipe's cells were
# measured.
PINNED = {"marl_trans": Recipe("--ppo-value-norm false", {"ppo_value_norm": False},
                               "raw value targets", ("marl_trans",), ("vc", "base")),
          "ddpg": Recipe("--ddpg-critic-comm true", {"ddpg_critic_comm": True},
                         "critic with comm", ("ddpg",), ("vc", "base"))}
EXTRA = [("success_r02", "0.2 m"), ("reached_any", "reached any step"),
         ("all_covered", "all covered")]


def team_size(c: Dict) -> int:
    """N of a cell or an eval row; one without the field (older runs, Table I) is PAPER_N."""
    return c.get("n_agents", PAPER_N)


def is_main(c: Dict) -> bool:
    """The cells the issue's claims are about: MADDPG on simple_spread, the paper's N = 3."""
    return c["task"] == "simple_spread" and c["algo"] == "maddpg" and team_size(c) == PAPER_N


def method_key(r: Dict) -> str:
    """The method of a cell or eval row in the tables' keys: 'vc' / 'base', or 'vc+km3' /
    'base+vn' for a row trained with a RECIPES recipe."""
    return r["method"] + (f"+{r['recipe']}" if r.get("recipe") else "")


def split_method(key: str) -> Tuple[str, Optional[str]]:
    """Inverse of method_key: 'vc+km3' -> ('vc', 'km3'), 'base' -> ('base', None)."""
    method, _, recipe = key.partition("+")
    return method, recipe or None


def recipe_keys(method: str) -> List[str]:
    """The method keys of every recipe that trains ``method`` cells ('vc' -> ['vc+km3', ...])."""
    return [f"{method}+{k}" for k, r in RECIPES.items() if method in r.methods]


def algo_label(algo: str) -> str:
    """The tables' name of an algorithm's cells without a recipe: 'MARL-TRANS, raw value
    targets' where PINNED keeps a default the archived cells predate."""
    return NAMES[algo] + (f", {PINNED[algo].label}" if algo in PINNED else "")


def cell_recipe(c: Dict) -> Optional[Tuple[str, Recipe]]:
    """What a cell (a grid job or an eval row) trains with beyond the defaults: its RECIPES
    recipe, else the PINNED flags of its algorithm (simple_spread cells), else None; as
    (a name for messages, the Recipe). paper_grid passes its flags, check_recipe checks them."""
    if c.get("recipe"):
        if c["recipe"] not in RECIPES:
            raise ValueError(f"{c.get('name', 'a cell')}: unknown recipe {c['recipe']!r} "
                             f"(known: {', '.join(RECIPES)})")
        return f"recipe {c['recipe']!r}", RECIPES[c["recipe"]]
    if c.get("algo") in PINNED and c.get("task") == "simple_spread":
        return f"a {c['algo']} cell without a recipe", PINNED[c["algo"]]
    return None


def check_recipe(r: Dict, runs: Path) -> None:
    """Refuse a recipe row whose run's config.json does not hold the recipe's values (or that
    has no config.json), so a table row cannot claim a recipe its run did not use; likewise a
    row without a recipe of a PINNED algorithm and the pinned values. A field the file
    predates counts as config.ADDED_LATER's value, as TrainConfig.from_dict reads it (not
    from_dict itself: the shipped checkpoint's archived config.json has other keys)."""
    from owc_policy.learning.config import ADDED_LATER
    applied = cell_recipe(r)
    if applied is None:
        return
    what, want = applied[0], applied[1].config
    f = runs / r["name"] / "config.json"
    if not f.exists():
        raise ValueError(f"{r['name']}: {what} but no {f} to check it against")
    cfg = {**ADDED_LATER, **json.loads(f.read_text())}
    bad = {k: cfg.get(k) for k, v in want.items() if cfg.get(k) != v}
    if bad:
        raise ValueError(f"{r['name']}: {what} needs {want}, its config.json has {bad}")


def curve(run_dir: Path) -> List[tuple]:
    """[(env_steps, eval_success %)] of a run's metrics.csv (rows with an evaluation)."""
    f = run_dir / "metrics.csv"
    if not f.exists():
        return []
    with open(f) as fh:
        return [(int(r["env_steps"]), float(r["eval_success"])) for r in csv.DictReader(fh)
                if r.get("eval_success") not in (None, "", "nan")]


def steps_to(points: List[tuple], level: float) -> Optional[int]:
    """First env steps whose evaluation reached ``level`` % (None if never)."""
    return next((s for s, v in points if v >= level), None)


def fmt_steps_to(points: List[tuple], level: float) -> str:
    """'500K' (first evaluation at ``level``), 'never' (a curve that did not get there) or '-'
    (no curve: a cell without metrics.csv, e.g. a re-evaluated checkpoint, is not 'never')."""
    if not points:
        return "-"
    s = steps_to(points, level)
    return "never" if s is None else f"{s / 1e3:.0f}K"


def last_band(points: List[tuple], frac: float = 0.2) -> Optional[float]:
    """Half the range (points) of the evaluations in the last ``frac`` of training."""
    if not points:
        return None
    end = points[-1][0]
    tail = [v for s, v in points if s >= (1 - frac) * end]
    return (max(tail) - min(tail)) / 2 if tail else None


def _mean_ci(values: List[float], ci_one: float):
    """(mean, 95 % interval half-width): one value -> its own over-episode interval; several
    (seeds) -> the t interval between them."""
    if len(values) < 2:
        return sum(values) / len(values), ci_one
    return mean_ci95(values)


def aggregate(rows: List[Dict], n_agents: int = PAPER_N) -> Dict:
    """(task, algo, comm, method, adv_method) -> means over seeds, of the runs with a team of
    ``n_agents`` (a row without the field is the paper's N = 3); method is method_key's."""
    groups: Dict = {}
    for r in rows:
        if team_size(r) != n_agents:
            continue
        key = (r["task"], r["algo"], r["comm"], method_key(r), r["adv_method"])
        groups.setdefault(key, []).append(r)
    out = {}
    for k, rs in groups.items():
        mean, ci = _mean_ci([r["success_rate"] for r in rs], rs[0]["ci95"])
        a = {"mean": mean, "ci": ci, "n": len(rs), "rows": rs}
        for key, _ in EXTRA:
            vals = [r[key] for r in rs if key in r]
            a[key] = sum(vals) / len(vals) if vals else float("nan")
        out[k] = a
    return out


def reference_rows(episodes: int, seed: int = 12345) -> Dict[str, Dict[str, dict]]:
    """{'random' | 'scripted': {comm: evaluate() result}} on simple_spread."""
    for pkg in ("owc_common", "owc_sim", "owc_policy"):
        sys.path.insert(0, str(REPO / "ros2_ws" / "src" / pkg))
    import torch
    from owc_policy.learning.config import TrainConfig
    from owc_policy.learning.evaluate import env_config, evaluate
    from owc_policy.learning.scripted import make_scripted
    from owc_sim.core import make_env
    torch.set_num_threads(1)
    out: Dict[str, Dict[str, dict]] = {"random": {}, "scripted": {}}
    for comm in COMMS:
        cfg = TrainConfig(comm=comm)
        env = make_env(env_config(cfg, 1, seed))
        out["scripted"][comm] = evaluate(make_scripted(cfg, env), cfg, episodes, seed=seed)
        if comm == "owc":
            out["random"][comm] = evaluate(RandomActions(env.max_distance, seed), cfg, episodes,
                                           seed=seed)
    return out


class RandomActions:
    """Uniform random actions (theta in [-pi, pi), s in [0, S]) through evaluate()."""

    def __init__(self, max_distance, seed: int) -> None:
        import torch
        self.md = max_distance
        self.gen = torch.Generator().manual_seed(seed)

    def eval(self):
        return self

    def reset(self, env_mask=None) -> None:
        pass

    def act(self, obs, **_):
        import torch
        b, a = obs.pos.shape[:2]
        th = torch.rand(b, a, generator=self.gen) * 2 * math.pi - math.pi
        return torch.stack([th, torch.rand(b, a, generator=self.gen) * self.md], -1)


def _fmt(a: Optional[Dict]) -> str:
    return f"{a['mean']:.1f} +- {a['ci']:.1f}" if a else "not run"


def _run_columns(a: Dict, runs: Path) -> Dict[str, str]:
    """The table cells of an aggregate that come from its runs: the EXTRA metrics, and per
    seed (joined by '/') the steps to 80 / 85 %, the last-20 % band and the train minutes."""
    pts = [curve(runs / r["name"]) for r in a["rows"]]
    return {"extra": " | ".join(f"{a[k]:.1f}" for k, _ in EXTRA),
            "s80": "/".join(fmt_steps_to(p, 80) for p in pts),
            "s85": "/".join(fmt_steps_to(p, 85) for p in pts),
            "band": "/".join("-" if b is None else f"{b:.1f}" for b in map(last_band, pts)),
            "mins": "/".join(f"{r.get('train_wall_s', float('nan')) / 60:.0f}"
                             for r in a["rows"])}


def method_label(method: str) -> str:
    """'vc' / 'base' as they are; 'vc+km3' -> 'vc, ' + RECIPES' label of km3."""
    method, recipe = split_method(method)
    return f"{method}, {RECIPES[recipe].label}" if recipe else method


def main_table(agg: Dict, refs: Dict, runs: Path) -> List[str]:
    """The MADDPG simple_spread rows with every metric, the curves' figures, the references."""
    lines = ["| comm | method | seeds | steps | success 0.1 m % | 0.2 m % | reached any step % | "
             "all covered % | steps to 80 % | steps to 85 % | last-20 % band +- | train min |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    trained = {key[3] for key in agg if key[1] == "maddpg"}
    methods = [k for m in ("vc", "base") for k in [m] + recipe_keys(m) if k == m or k in trained]
    for comm in COMMS:
        for method in methods:
            a = agg.get(("simple_spread", "maddpg", comm, method, None))
            label = method_label(method)
            if not a:
                lines.append(f"| {comm} | {label} | - | - | not run | | | | | | | |")
                continue
            c = _run_columns(a, runs)
            lines.append(f"| {comm} | {label} | {a['n']} | {a['rows'][0]['steps']} | {_fmt(a)} | "
                         f"{c['extra']} | {c['s80']} | {c['s85']} | {c['band']} | {c['mins']} |")
    for name, comms in (("scripted", COMMS), ("random", ["owc"])):
        for comm in comms:  # random actions ignore what is heard: one row
            r = refs[name][comm]
            label = comm if name == "scripted" else "any"
            lines.append(f"| {label} | {name} (reference) | - | 0 | {r['success_rate']:.1f} +- "
                         f"{r['ci95']:.1f} | " + " | ".join(f"{r[k]:.1f}" for k, _ in EXTRA)
                         + " | - | - | - | 0 |")
    return lines


def scale_table(rows: List[Dict], runs: Path) -> List[str]:
    """MADDPG + vc on simple_spread, OWC vs Full, for every team size with a finished run."""
    lines = ["| N | comm | seeds | env steps | success 0.1 m % | 0.2 m % | reached any step % | "
             "all covered % | steps to 80 % | steps to 85 % | train min | Full - OWC |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in sorted({team_size(r) for r in rows}):
        agg = aggregate(rows, n)
        got = {c: agg.get(("simple_spread", "maddpg", c, "vc", None)) for c in ("owc", "full")}
        if n != PAPER_N and not any(got.values()):
            continue
        gap = f"{got['full']['mean'] - got['owc']['mean']:+.1f}" if all(got.values()) else "-"
        for comm, a in got.items():
            if not a:
                lines.append(f"| {n} | {comm} | - | - | not run | | | | | | | {gap} |")
                continue
            c = _run_columns(a, runs)
            lines.append(f"| {n} | {comm} | {a['n']} | {a['rows'][0]['steps']} | {_fmt(a)} | "
                         f"{c['extra']} | {c['s80']} | {c['s85']} | {c['mins']} | {gap} |")
    return lines


def belief_table(agg: Dict) -> List[str]:
    """Every simple_spread vc aggregate (N = 3) whose runs were also evaluated with the search
    scoring f's belief (eval_belief.json): map vs belief on the same checkpoints and episodes,
    and the base cell beside (the recipe's own where the recipe trains base cells too)."""
    lines = ["| algorithm | comm | seeds | vc, map % | vc, belief % | belief - map | base % | "
             "belief - base |", "|---|---|---|---|---|---|---|---|"]
    for algo, comm, method in [(al, c, m) for al in ALGOS
                               for m in ["vc"] + recipe_keys("vc") for c in COMMS]:
        a = agg.get(("simple_spread", algo, comm, method, None))
        rs = [r for r in (a["rows"] if a else []) if "belief" in r]
        if not rs:
            continue
        name = algo_label(algo) if method == "vc" else f"{NAMES[algo]}, {method_label(method)}"
        vals = [r["belief"]["success_rate"] for r in rs]
        mean, ci = _mean_ci(vals, rs[0]["belief"]["ci95"])
        m_map = sum(r["success_rate"] for r in rs) / len(rs)
        recipe = split_method(method)[1]
        base = f"base+{recipe}" if recipe and "base" in RECIPES[recipe].methods else "base"
        b = agg.get(("simple_spread", algo, comm, base, None))  # the same recipe's base cell
        gap = f"{mean - b['mean']:+.1f}" if b else "-"
        lines.append(f"| {name} | {comm} | {len(rs)} | {m_map:.1f} | {mean:.1f} +- "
                     f"{ci:.1f} | {mean - m_map:+.1f} | {_fmt(b)} | {gap} |")
    return lines


def algo_rows(agg: Dict, algo: str) -> List[str]:
    """The all-algorithms table's row of ``algo`` (ours / paper in every cell), then one row
    per RECIPES recipe of ``algo`` that has a finished cell ('-' where it does not apply)."""
    order = [(c, m) for c in COMMS for m in ("vc", "base")]
    cells = [f"{_fmt(agg.get(('simple_spread', algo, c, m, None)))} / {p[0]} +- {p[1]}"
             for (c, m), p in zip(order, PAPER_T1[algo])]
    lines = [f"| {algo_label(algo)} | " + " | ".join(cells) + " |"]
    for k, rec in RECIPES.items():
        keys = [("simple_spread", algo, c, f"{m}+{k}", None) for c, m in order]
        if algo not in rec.algos or not any(key in agg for key in keys):
            continue
        cells = [_fmt(agg.get(key)) if m in rec.methods else "-"
                 for key, (_, m) in zip(keys, order)]
        lines.append(f"| {NAMES[algo]}, {rec.label} | " + " | ".join(cells) + " |")
    return lines


def write_csv(rows: List[Dict], path: Path) -> None:
    keys = ["task", "n_agents", "algo", "comm", "method", "recipe", "adv_method", "seed", "steps",
            "episodes", "success_rate", "ci95", "success_r02", "reached_any", "all_covered",
            "mean_reward", "arrival_10", "arrival_20", "success_belief", "train_wall_s", "name"]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in sorted(rows, key=lambda r: r["name"]):
            belief = r.get("belief", {}).get("success_rate")  # vc cells: --vc-score belief
            w.writerow({**r, "n_agents": team_size(r), "success_belief": belief})


def write_outputs(rows: List[Dict], args, command: str, runs: Optional[Path] = None,
                  res_dir: Optional[Path] = None) -> None:
    """table1.md, grid.csv, fig6.png, learning_curves.png into ``res_dir`` (default results/)
    from the cells of ``runs`` (default runs/grid)."""
    runs = runs or REPO / "runs" / "grid"
    res_dir = res_dir or REPO / "results"
    res_dir.mkdir(parents=True, exist_ok=True)
    for r in rows:
        check_recipe(r, runs)
    write_csv(rows, res_dir / "grid.csv")
    agg = aggregate(rows)
    ref_eps = getattr(args, "ref_episodes", 10_000)
    refs = reference_rows(ref_eps)
    lines = ["# Table I: success rate (%) on simple_spread, N = 3", "",
             f"Made by `{command}`.", "",
             "Success = fraction of landmarks with an agent centre within 0.1 m at step 20 "
             "(MPE's occupied test; the paper's radius is unstated, so 0.2 m, 'reached at any "
             "step' and 'all covered' are beside it). Ours +- = 95% interval (one seed: over "
             "episodes; several seeds: a t interval between seeds); paper +- as printed. The "
             "final checkpoint of every run is scored (no picking of the best evaluation).", "",
             "## MADDPG (the issue's claims)", ""]
    lines += main_table(agg, refs, runs)
    lines += ["", f"References: {ref_eps} episodes each, no training. 'steps to 80 / 85 %': "
              "first evaluation (500 episodes, every 100K env steps) at that level; 'last-20 % "
              "band': half the range of the evaluations in the last 20 % of training.", "",
              "## All algorithms, ours / paper", "",
              "| Algorithm | Full vc | Full base | OWC vc | OWC base | w/o vc | w/o base |",
              "|---|---|---|---|---|---|---|"]
    for algo in ALGOS:
        lines += algo_rows(agg, algo)
    lines += ["", "## Fig. 6 cells (MADDPG)", "", "| task | case | full | owc | none |",
              "|---|---|---|---|---|"]
    for task in ("simple_spread", "predator_prey", "keep_away"):
        cases = [("vc", None, "vc"), ("base", None, "base")] if task == "simple_spread" else \
            [("vc", "vc", "both vc"), ("base", "vc", "adv vc (good base)")]
        for method, adv, label in cases:
            vals = [_fmt(agg.get((task, "maddpg", comm, method, adv))) for comm in COMMS]
            lines.append(f"| {task} | {label} | " + " | ".join(vals) + " |")
    lines += ["", "## Team size (beyond the paper): MADDPG + vc, simple_spread", "",
              "Every team gets the N = 3 budget in agent-steps (env steps x N), so N = 6 has "
              "half the env steps; success is still the fraction of landmarks (N of them) "
              "covered at step 20.", ""]
    lines += scale_table(rows, runs)
    belief = belief_table(agg)
    if len(belief) > 2:
        lines += ["", "## Search scoring f's belief (ours, acting only)", "",
                  "The same final checkpoints and evaluation episodes, with g scoring f's "
                  "probabilities instead of its views binarised at 0.5 (`evaluate --vc-score "
                  "belief`, TrainConfig.vc_score; `paper_grid.py --belief-eval`). 'vc, map' is "
                  "the tables' number above (mean over the same seeds).", ""] + belief
    (res_dir / "table1.md").write_text("\n".join(lines) + "\n")
    from grid_plots import plot_curves, plot_fig6  # it imports this module's helpers
    plot_fig6(agg, res_dir / "fig6.png")
    plot_curves(agg, runs, res_dir / "learning_curves.png", rows)
