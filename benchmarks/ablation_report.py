"""results/ablation.md and results/ablation.png: the evaluation curves of training runs that
differ in one choice at a time, side by side at equal env steps.

    .venv/bin/python benchmarks/ablation_report.py LABEL=RUN_DIR [LABEL=RUN_DIR ...] \\
        [--flags LABEL="train flags" ...]

Each RUN_DIR is a runs/<name> directory of owc_policy.learning.train (its metrics.csv holds
500-episode evaluations, ``eval_success``, every ``eval_every`` env steps). ``--flags`` records
the train flags that made each run, so the table says how to reproduce it. Where a RUN_DIR
holds the final checkpoint's evaluation (eval.json, and eval_belief.json of ``evaluate
--vc-score belief``, as paper_grid.py writes them), the table adds it.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from grid_report import curve  # noqa: E402
from machine import machine_info, machine_line  # noqa: E402


def final_eval(path: Path) -> str:
    """'86.1 +- 0.5 (10000 ep.)' of an evaluate --out file, '' where there is none."""
    if not path.exists():
        return ""
    r = json.loads(path.read_text())
    return f"{r['success_rate']:.1f} +- {r['ci95']:.1f} ({r['episodes']} ep.)"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    p.add_argument("--flags", nargs="*", default=[], help='LABEL="train flags"')
    p.add_argument("--out", default=str(REPO / "results" / "ablation"))
    p.add_argument("--title", default="simple_spread, MADDPG + vc, OWC, seed 0")
    p.add_argument("--metric", default="landmarks covered within 0.1 m at step 20",
                   help="what the runs' success is (their task's; e.g. 'adversary captured "
                        "during the episode' for predator_prey)")
    args = p.parse_args()
    runs = [r.split("=", 1) for r in args.runs]
    flags = dict(f.split("=", 1) for f in args.flags)
    curves = {label: curve(Path(d)) for label, d in runs}
    steps = sorted({s for c in curves.values() for s, _ in c})
    lines = [f"# Ablation: {args.title}", "",
             f"Success ({args.metric}, %) of 500-episode evaluations "
             "during training (+- about 3 points), at equal env steps. Made by `"
             + shlex.join(["python", "benchmarks/ablation_report.py"] + sys.argv[1:]) + "`.", "",
             "| run | train flags | " + " | ".join(f"{s / 1e3:.0f}K" for s in steps)
             + " | final, map | final, belief |",
             "|---|---|" + "---|" * (len(steps) + 2)]
    for label, d in runs:
        got = dict(curves[label])
        lines.append(f"| {label} | `{flags.get(label, '')}` | "
                     + " | ".join(f"{got[s]:.1f}" if s in got else "" for s in steps)
                     + f" | {final_eval(Path(d) / 'eval.json')}"
                     + f" | {final_eval(Path(d) / 'eval_belief.json')} |")
    lines += ["", "'final': the final checkpoint's evaluation where the run directory has one "
              "(eval.json: the search as trained; eval_belief.json: `evaluate --vc-score "
              "belief`), success % +- 95 % interval over its episodes."]
    out = Path(args.out)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    many = len(runs) > 10  # past the default cycle's 10 colours two runs would share one
    fig, ax = plt.subplots(figsize=(11 if many else 7, 4.5 if many else 4))
    colours = plt.get_cmap("tab20" if many else "tab10")
    for i, (label, _) in enumerate(runs):
        c = curves[label]
        ax.plot([s / 1e6 for s, _ in c], [v for _, v in c], marker=".", label=label,
                color=colours(i % colours.N))
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel(f"{args.metric} (%)", fontsize=8)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    if many:
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    else:
        ax.legend(fontsize=7)
    ax.set_title(args.title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    print("\n".join(lines))
    # a report of finished runs: the machine line says where it was made, not what they cost
    print(machine_line())
    print(json.dumps({**{label: (curves[label][-1] if curves[label] else None)
                         for label, _ in runs}, "machine": machine_info()}))


if __name__ == "__main__":
    main()
