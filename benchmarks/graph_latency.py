"""Scan -> command latency of the node graph, per robot: 3 robots, sim node in realtime mode at
10 Hz, every node its own process (real DDS, LOCALHOST). A probe node subscribes to each
robot's ``scan`` and ``cmd``; latency = time the cmd arrives - time the scan with the same
stamp arrived (both at the probe, so the probe's own delivery cost cancels to first order).
Goal: p99 <= 25 ms.

    . scripts/env.sh && python benchmarks/graph_latency.py [--seconds 30] [--checkpoint DIR]

Checkpoint: --checkpoint, else the shipped simple_spread MADDPG vc owc one, else a paper-size
(5 x 256 actor, 4 x 256 f / g) randomly initialised one: the same inference cost.
Last line: one JSON object of the figures.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from machine import machine_info, machine_line  # noqa: E402


def percentile(xs, q):
    xs = sorted(xs)
    if not xs:
        return float("nan")
    k = min(len(xs) - 1, max(0, int(round(q / 100 * (len(xs) - 1)))))
    return xs[k]


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--checkpoint", default="")
    a = ap.parse_args()
    machine = machine_info()  # before the graph's processes add their load
    from ros_helpers import claim_domain, require_ros_env
    require_ros_env()
    claim_domain()
    import rclpy
    from owc_msgs.msg import LineScan, MoveCommand
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from graph_helpers import make_checkpoint, start_graph, stop_all
    from test_graph_equivalence import _shipped

    tmp = Path(tempfile.mkdtemp(prefix="owc_latency_"))
    ckpt = a.checkpoint or _shipped() or make_checkpoint(tmp / "paper_size", hidden=256)
    cfg = json.loads((Path(ckpt) / "config.json").read_text())["config"]
    rclpy.init()
    node = rclpy.create_node("latency_probe")
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    scans, lat = {}, {i: [] for i in range(a.robots)}
    recording = [False]

    def on_scan(i, m):
        scans[(i, m.header.stamp.sec, m.header.stamp.nanosec)] = time.perf_counter()

    def on_cmd(i, m):
        t0 = scans.pop((i, m.header.stamp.sec, m.header.stamp.nanosec), None)
        if t0 is not None and recording[0]:
            lat[i].append(1000.0 * (time.perf_counter() - t0))

    for i in range(a.robots):
        node.create_subscription(LineScan, f"/robot{i}/scan", lambda m, i=i: on_scan(i, m), qos)
        node.create_subscription(MoveCommand, f"/robot{i}/cmd", lambda m, i=i: on_cmd(i, m), qos)
    procs = start_graph(a.robots, Path(ckpt), tmp, mode="realtime",
                        sim={"rate_hz": a.rate, "max_steps": 20})
    try:
        t_start = time.monotonic()
        while time.monotonic() - t_start < 120 and not all(lat[i] or False for i in lat):
            recording[0] = True
            rclpy.spin_once(node, timeout_sec=0.05)
            if all(lat.values()):
                break
        for v in lat.values():  # warm-up done once every robot has answered
            v.clear()
        t_start = time.monotonic()
        while time.monotonic() - t_start < a.seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        bad = stop_all(procs)
        node.destroy_node()
        rclpy.try_shutdown()
    res = {"machine": machine, "robots": a.robots, "rate_hz": a.rate, "seconds": a.seconds,
           "checkpoint": str(ckpt), "mlp_hidden": cfg["mlp_hidden"], "goal_p99_ms": 25.0}
    print(machine_line() + " (at the start; every node its own process)")
    print(f"scan -> cmd latency, {a.robots} robots, realtime {a.rate:g} Hz, {a.seconds:g} s, "
          f"checkpoint {ckpt}")
    worst = 0.0
    for i, xs in lat.items():
        p50, p99 = percentile(xs, 50), percentile(xs, 99)
        worst = max(worst, p99)
        top = max(xs, default=float("nan"))
        print(f"  robot{i}: n={len(xs)}  p50 {p50:.1f} ms  p99 {p99:.1f} ms  max {top:.1f} ms")
        res[f"robot{i}_n"] = len(xs)
        res[f"robot{i}_p50_ms"] = round(p50, 2)
        res[f"robot{i}_p99_ms"] = round(p99, 2)
    res["worst_p99_ms"] = round(worst, 2)
    res["goal_met"] = worst <= 25.0
    if bad:
        res["node_errors"] = bad
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
