"""The grid's figures: results/learning_curves.png (every MADDPG simple_spread run's
evaluation curve; by team size beside it) and results/fig6.png (the paper's Fig. 6 cells),
from grid_report.aggregate's cells. Called by grid_report.write_outputs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

from grid_report import COMMS, PAPER_N, aggregate, curve, team_size


def plot_curves(agg: Dict, runs: Path, path: Path, rows: Optional[List[Dict]] = None) -> None:
    """Evaluation success (0.1 m at step 20) vs env steps, every MADDPG simple_spread run; with
    team-size runs among ``rows``, a second panel: OWC / Full + vc at every N vs agent-steps."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sizes = sorted({team_size(r) for r in rows or []} - {PAPER_N})
    fig, axes = plt.subplots(1, 2 if sizes else 1, figsize=(12 if sizes else 7, 4),
                             squeeze=False)
    ax = axes[0, 0]
    for ci, comm in enumerate(COMMS):
        for method, ls in (("vc", "-"), ("base", "--")):
            _plot_runs(ax, agg.get(("simple_spread", "maddpg", comm, method, None)), runs, 1,
                       f"{comm} {method}", ls=ls, color=f"C{ci}")
    ax.set_xlabel("env steps (M)")
    ax.set_title("MADDPG simple_spread: 500-episode evaluations during training", fontsize=9)
    if sizes:
        ax2 = axes[0, 1]
        for ni, n in enumerate([PAPER_N] + sizes):
            agg_n = aggregate(rows, n)
            for comm, ls in (("owc", "-"), ("full", "--")):
                _plot_runs(ax2, agg_n.get(("simple_spread", "maddpg", comm, "vc", None)), runs,
                           n, f"N={n} {comm} vc", ls=ls, color=f"C{ni + 3}")
        ax2.set_xlabel("agent-steps (M) = env steps x N")
        ax2.set_title("MADDPG + vc by team size (same agent-step budget)", fontsize=9)
    for ax in axes[0]:
        ax.axhline(85, color="grey", lw=0.8, ls=":")
        ax.set_ylabel("landmarks covered at step 20 (%)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _plot_runs(ax, a: Optional[Dict], runs: Path, x_per_step: int, label: str, **style) -> None:
    """One curve per seed of aggregate ``a`` (x = env steps x ``x_per_step``, in M); one
    marker per seed, the colour and line style from ``style``."""
    for r in (a["rows"] if a else []):
        pts = curve(runs / r["name"])
        if pts:
            ax.plot([s * x_per_step / 1e6 for s, _ in pts], [v for _, v in pts], ms=4,
                    marker="o^s"[r["seed"] % 3], label=f"{label} s{r['seed']}", **style)


def plot_fig6(agg: Dict, path: Path) -> None:
    """The paper's Fig. 6 layout: one panel per task, success by comm mode, vc against base
    (for predator_prey / keep_away: both teams vc against the adversary alone), 95 % bars."""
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
            got = [agg.get((task, "maddpg", comm, method, adv)) for comm in COMMS]
            ax.errorbar(range(3), [a["mean"] if a else float("nan") for a in got],
                        yerr=[a["ci"] if a else 0.0 for a in got], ls=ls, marker="o",
                        capsize=3, label=label)
        ax.set_xticks(range(3), ["Full comm.", "OWC", "w/o comm."])
        ax.set_title(task)
        ax.set_ylabel(ylabel)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    steps = sorted({r["steps"] for a in agg.values() for r in a["rows"]})
    fig.suptitle(f"MADDPG; env steps per run: {steps}; 95% intervals; missing = not run",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
