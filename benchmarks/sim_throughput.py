"""Env-steps/s of owc_sim.core simple_spread (N = 3, OWC, 64-pixel scans over 100 deg for every
agent every step) at B = 1, 64, 1024, 4096, against MPE2 simple_spread_v3 (B = 1) and VMAS
simple_spread (B = 1024, no camera), each with resets every 20 steps. The owc rows use the
default EnvConfig (float32 scans); ``owc_b1024_u8`` is B = 1024 with uint8 scans
(EnvConfig.scan_dtype, the env training and evaluation use).

Two rounds with the same thread count for everyone: 1 thread (torch.set_num_threads and
numba.set_num_threads), then every core of the machine (``--threads``; owc_sim then splits
B >= PARALLEL_MIN_BATCH over numba's threads, VMAS's torch ops use torch's). MPE2 is plain
numpy, one thread, in the first round only. Each figure is the median of --repeats timed runs
of --seconds each (the machine is shared: single runs are noisy). Goals printed: owc_b1 >=
10x mpe2_b1, owc_b1024 >= vmas_b1024 at each thread count. Last line: one JSON object; keys
without a suffix are the 1-thread figures, ``_t<N>`` the N-thread ones.

    .venv-bench/bin/python benchmarks/sim_throughput.py [--seconds 2] [--repeats 3] [--threads N]
        [--markdown results/sim_throughput.md]

The peers live in .venv-bench (scripts/bench_env.sh, run by ``make bench``); under .venv they
print "could not run" with the reason.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numba
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "owc_sim"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine_info, machine_line  # noqa: E402
from owc_sim.core import EnvConfig, kernels, make_env  # noqa: E402


def timed(step, batch: int, seconds: float, warmup: int = 5) -> float:
    for _ in range(warmup):
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return n * batch / (time.perf_counter() - t0)


def bench_owc(batch: int, seconds: float, scan_dtype: str = "float32") -> float:
    env = make_env(EnvConfig(task="simple_spread", batch_size=batch, n_agents=3, comm="owc",
                             fov_deg=100.0, scan_width=64, max_steps=20, seed=0,
                             scan_dtype=scan_dtype))
    env.reset()
    gen = torch.Generator().manual_seed(0)
    acts = torch.rand(16, batch, 3, 2, generator=gen) * torch.tensor([2 * math.pi, 0.2])
    acts[..., 0] -= math.pi
    state = {"k": 0}

    def step():
        k = state["k"] = state["k"] + 1
        _, _, done, _ = env.step(acts[k % 16])
        if k % 20 == 0:  # every env reaches max_steps together
            env.reset()
    return timed(step, batch, seconds)


def bench_mpe2(seconds: float) -> float:
    import numpy as np
    from mpe2 import simple_spread_v3
    env = simple_spread_v3.parallel_env(N=3, max_cycles=20, continuous_actions=True)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [{a: rng.random(5, dtype=np.float32) for a in env.possible_agents} for _ in range(16)]
    state = {"k": 0}

    def step():
        state["k"] += 1
        env.step(acts[state["k"] % 16])
        if not env.agents:
            env.reset()
    return timed(step, 1, seconds)


def bench_vmas(batch: int, seconds: float) -> float:
    import vmas
    env = vmas.make_env("simple_spread", num_envs=batch, device="cpu", continuous_actions=True,
                        seed=0, n_agents=3)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    acts = [[torch.rand(batch, 2, generator=gen) * 2 - 1 for _ in env.agents]
            for _ in range(16)]
    state = {"k": 0}

    def step():
        state["k"] += 1
        env.step(acts[state["k"] % 16])
        if state["k"] % 20 == 0:
            env.reset()
    return timed(step, batch, seconds)


def set_threads(n: int) -> None:
    torch.set_num_threads(n)
    numba.set_num_threads(n)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=2.0, help="length of one timed run")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per figure (median)")
    p.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS,
                   help="threads of the second round (default: every core numba sees)")
    p.add_argument("--markdown", type=Path, default=None,
                   help="also write the figures as a markdown table to this file")
    args = p.parse_args()
    if args.threads < 1 or args.threads > numba.config.NUMBA_NUM_THREADS:
        p.error(f"--threads must be in [1, {numba.config.NUMBA_NUM_THREADS}] (numba's cores)")

    def median(fn) -> int:
        return round(statistics.median(fn() for _ in range(max(1, args.repeats))))

    print(f"torch {torch.__version__}, numba {numba.__version__} "
          f"(up to {args.threads} threads), "
          f"numba kernels: {kernels.HAVE_NUMBA}")
    res: dict = {"machine": machine_info(args.threads)}  # the load before our own runs
    rounds = [1] + ([args.threads] if args.threads > 1 else [])
    for threads in rounds:
        set_threads(threads)
        sfx = "" if threads == 1 else f"_t{threads}"
        print(f"-- {threads} thread(s)")
        print(machine_line(threads))
        for b in (1, 64, 1024, 4096):
            res[f"owc_b{b}{sfx}"] = median(lambda: bench_owc(b, args.seconds))
            print(f"owc_sim simple_spread OWC B={b:5d}: {res[f'owc_b{b}{sfx}']:>10} env-steps/s")
        res[f"owc_b1024_u8{sfx}"] = median(lambda: bench_owc(1024, args.seconds, "uint8"))
        print(f"owc_sim simple_spread OWC B= 1024, uint8 scans: {res[f'owc_b1024_u8{sfx}']:>10} "
              "env-steps/s")
        refs = [("vmas_b1024", lambda: bench_vmas(1024, args.seconds))]
        if threads == 1:
            refs.insert(0, ("mpe2_b1", lambda: bench_mpe2(args.seconds)))
        for key, fn in refs:
            key += sfx
            try:
                res[key] = median(fn)
                print(f"{key:>13}: {res[key]:>10} env-steps/s")
            except Exception as exc:  # report exactly why a reference could not run
                res[key] = None
                res[key + "_error"] = f"{type(exc).__name__}: {exc}"
                print(f"{key}: could not run: {res[key + '_error']}")
        if res.get("vmas_b1024" + sfx):
            for own in ("", "_u8"):
                res[f"ratio_b1024{own}_vs_vmas{sfx}"] = round(
                    res[f"owc_b1024{own}{sfx}"] / res["vmas_b1024" + sfx], 3)
    if res.get("mpe2_b1"):
        res["ratio_b1_vs_mpe2"] = round(res["owc_b1"] / res["mpe2_b1"], 2)
    goals = [("ratio_b1_vs_mpe2", 10.0, "B=1 vs MPE2, 1 thread (goal >= 10x)")]
    goals += [(f"ratio_b1024{own}_vs_vmas" + ("" if t == 1 else f"_t{t}"), 1.0,
               f"B=1024{' uint8 scans' if own else ''} vs VMAS, {t} thread(s) (goal >= 1x)")
              for t in rounds for own in ("", "_u8")]
    lines = []
    for key, goal, text in goals:
        if key in res:
            lines.append(f"{text}: {res[key]}x -> {'met' if res[key] >= goal else 'NOT met'}")
            print(lines[-1])
    if args.markdown:
        write_markdown(args.markdown, res, rounds, lines, args)
    print(json.dumps(res))


def write_markdown(path: Path, res: dict, rounds: list, verdicts: list, args) -> None:
    """The figures as a table: one row per simulator and batch, one column per round."""
    def cell(key: str) -> str:
        return f"{res[key]:,}" if res.get(key) else "-"
    head = "| env-steps/s | " + " | ".join(f"{t} thread{'s' if t > 1 else ''}"
                                          for t in rounds) + " |"
    rows = [head, "|---|" + "---|" * len(rounds)]
    names = [(f"owc_sim simple_spread OWC, B = {b}", f"owc_b{b}") for b in (1, 64, 1024, 4096)]
    names.insert(3, ("owc_sim simple_spread OWC, B = 1024, uint8 scans (training's env)",
                     "owc_b1024_u8"))
    names += [("MPE2 simple_spread_v3, B = 1", "mpe2_b1"),
              ("VMAS simple_spread, B = 1024 (no camera)", "vmas_b1024")]
    for label, key in names:
        cells = [cell(key + ("" if t == 1 else f"_t{t}")) for t in rounds]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    cmd = (f".venv-bench/bin/python benchmarks/sim_throughput.py --seconds {args.seconds:g} "
           f"--repeats {args.repeats} --threads {args.threads} --markdown {path}")
    m = res["machine"]
    text = ["# Simulator throughput", "", f"Made by `{cmd}` on {m['host']} "
            f"({m['cores']} cores, {m['cpu']}; load {m['load_1m']} / {m['load_5m']} / "
            f"{m['load_15m']} at the start); each "
            f"figure the median of {args.repeats} runs of {args.seconds:g} s. simple_spread, "
            "N = 3, OWC links, 64-pixel scans over 100 deg for every agent every step, resets "
            "every 20 steps; owc rows with the default float32 scans unless they say uint8 "
            "(EnvConfig.scan_dtype).", ""] + rows + ["", *[f"- {v}" for v in verdicts], ""]
    path.write_text("\n".join(text))


if __name__ == "__main__":
    main()
