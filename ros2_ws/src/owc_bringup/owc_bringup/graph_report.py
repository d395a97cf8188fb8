"""Figures of a graph run, no ROS needed: arrival rates from the sim node's episode summary
(JSON lines) and a PNG of the trajectories from the run's MCAP file.

    python -m owc_bringup.graph_report --summary run.jsonl [--mcap run.mcap --png run.png]
        [--label owc]   # prints one Markdown table row + a JSON line
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Dict, List

from owc_common.stats import mean_ci95


def arrival(summary: str) -> Dict[str, float]:
    rows = [json.loads(line) for line in Path(summary).read_text().splitlines() if line.strip()]
    n = len(rows)
    out = {"episodes": n}
    for k in ("arrival_10", "arrival_20"):
        mean, half = mean_ci95([r[k] for r in rows])
        out[k], out[k + "_ci95"] = 100 * mean, 100 * half
    return out


def trajectories(mcap_path: str) -> List[dict]:
    """Per episode: {'robots': {k: [(x, y), ...]}, 'landmarks': [(x, y), ...]} from the MCAP."""
    from mcap_ros2.reader import read_ros2_messages

    episodes: List[dict] = []
    tick_ep: Dict[int, int] = {}
    poses = []
    for m in read_ros2_messages(mcap_path):
        topic, msg = m.channel.topic, m.ros_msg
        if not hasattr(msg, "header"):
            continue  # /rosout, /owc/links: not part of the trajectories
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if topic == "/episode":
            if msg.step == 0 and (not episodes or episodes[-1]["id"] != msg.episode):
                episodes.append({"id": msg.episode, "robots": {},
                                 "landmarks": list(zip(msg.landmark_x, msg.landmark_y))})
            if episodes:
                tick_ep[stamp] = len(episodes) - 1
        elif topic.endswith("/pose"):
            poses.append((stamp, int(topic.split("/")[1][5:]), msg.x, msg.y))
    for stamp, robot, x, y in sorted(poses):
        e = tick_ep.get(stamp)
        if e is None:
            continue
        path = episodes[e]["robots"].setdefault(robot, [])
        if not path or path[-1] != (x, y):
            path.append((x, y))
    return episodes


def plot(episodes: List[dict], png: str, title: str = "", most: int = 6) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = episodes[:most] or [{"id": 0, "robots": {}, "landmarks": []}]
    cols = min(3, len(shown))
    rows = math.ceil(len(shown) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.flat:
        ax.set_visible(False)
    for ax, ep in zip(axes.flat, shown):
        ax.set_visible(True)
        for (lx, ly) in ep["landmarks"]:
            ax.plot(lx, ly, "kx", ms=8)
        for k, path in sorted(ep["robots"].items()):
            xs, ys = zip(*path)
            line, = ax.plot(xs, ys, "-", lw=1.2, label=f"robot{k}")
            ax.plot(xs[0], ys[0], "o", color=line.get_color(), ms=4)
            ax.plot(xs[-1], ys[-1], "s", color=line.get_color(), ms=5)
        ax.set_xlim(-1.05, 1.05)
        ax.set_ylim(-1.05, 1.05)
        ax.set_aspect("equal")
        ax.set_title(f"episode {ep['id']}", fontsize=9)
        ax.tick_params(labelsize=7)
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(title + "  (o start, s end, x landmark)", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--summary", required=True)
    ap.add_argument("--mcap")
    ap.add_argument("--png")
    ap.add_argument("--label", default="")
    a = ap.parse_args(argv)
    res = arrival(a.summary)
    res["label"] = a.label
    if a.mcap and a.png:
        plot(trajectories(a.mcap), a.png, a.label)
        res["png"] = a.png
    print(f"| {a.label} | {res['arrival_20']:.1f} +- {res['arrival_20_ci95']:.1f} | "
          f"{res['arrival_10']:.1f} +- {res['arrival_10_ci95']:.1f} | {res['episodes']} |")
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
