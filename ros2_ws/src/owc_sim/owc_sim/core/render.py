"""Picture of an episode: field, FOV cones, delivered OWC links, each agent's line scan.

CLI: python -m owc_sim.core.render --task simple_spread --comm owc --seed 0 \
         --out results/episode_simple_spread_owc.gif
Actions are random (uniform theta, s) from the seeded generator. .png writes the last frame.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import List

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from PIL import Image  # noqa: E402
from matplotlib.patches import Circle, Wedge  # noqa: E402

from .config import COMM_MODES, EnvConfig, TASKS  # noqa: E402
from .env import BatchedEnv, make_env  # noqa: E402


def draw_frame(env: BatchedEnv, obs, step: int, b: int = 0) -> np.ndarray:
    """RGB image [H, W, 3] uint8 of env b now."""
    w, a = env.world, env.n_agents
    pos, radius = w.pos[b].numpy(), w.radius.numpy()
    pal = env.palette.numpy()
    lim = env.cfg.field_half_size
    fig = plt.figure(figsize=(5, 5 + 0.35 * a), dpi=80)
    ax = fig.add_axes([0.1, 0.04 + 0.055 * a, 0.8, 0.9 - 0.055 * a])
    ax.set_facecolor("black")
    ax.set_xlim(-lim, lim), ax.set_ylim(-lim, lim), ax.set_aspect("equal")
    fov = math.degrees(env.fov)
    for i in range(a):  # FOV cones
        d = math.degrees(float(w.view_dir[b, i]))
        ax.add_patch(Wedge(pos[i], 0.6, d - fov / 2, d + fov / 2, color=pal[i], alpha=0.15))
    for m in range(env.n_entities):
        ax.add_patch(Circle(pos[m], radius[m], color=pal[m], ec="white" if m < a else None,
                            lw=0.5))
    heard = obs.heard[b, :, -1].numpy()
    for i in range(a):  # delivered links, Tx j -> Rx i
        for j in range(a):
            if i != j and heard[i, j]:
                arrow = {"arrowstyle": "->", "color": "w", "lw": 0.8, "ls": "--"}
                ax.annotate("", pos[i], pos[j], arrowprops=arrow)
    ax.set_title(f"{env.cfg.task} / {env.cfg.comm}  step {step}", fontsize=9)
    ax.tick_params(labelsize=7)
    scans = obs.scans[b, :, -1].numpy()  # [A, W, 3]
    for i in range(a):
        sax = fig.add_axes([0.2, 0.01 + 0.055 * (a - 1 - i), 0.7, 0.04])
        sax.imshow(scans[i][None], aspect="auto", interpolation="nearest")
        sax.set_xticks([]), sax.set_yticks([])
        sax.text(-0.02, 0.5, env.entity_names[i], color=pal[i] * 0.8, fontsize=7,
                 transform=sax.transAxes, ha="right", va="center")
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def run_episode(task: str, comm: str, seed: int, steps: int) -> List[np.ndarray]:
    env = make_env(EnvConfig(task=task, comm=comm, seed=seed, max_steps=steps))
    gen = torch.Generator().manual_seed(seed + 1)
    obs = env.reset()
    frames = [draw_frame(env, obs, 0)]
    for k in range(steps):
        theta = torch.rand(1, env.n_agents, generator=gen) * 2 * math.pi - math.pi
        s = torch.rand(1, env.n_agents, generator=gen) * env.max_distance
        obs, _, _, _ = env.step(torch.stack([theta, s], -1))
        frames.append(draw_frame(env, obs, k + 1))
    return frames


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", choices=TASKS, default="simple_spread")
    p.add_argument("--comm", choices=COMM_MODES, default="owc")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    if args.out.suffix.lower() not in (".gif", ".png"):
        p.error("--out must end in .gif or .png")
    if args.steps < 1:
        p.error(f"--steps={args.steps}: must be an integer >= 1")
    try:  # an unwritable --out is refused before the episode runs
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.open("ab").close()
    except OSError as e:
        p.error(f"--out={args.out}: cannot write there ({e.strerror})")
    frames = run_episode(args.task, args.comm, args.seed, args.steps)
    images = [Image.fromarray(f) for f in frames]
    if args.out.suffix.lower() == ".gif":
        images[0].save(args.out, save_all=True, append_images=images[1:], duration=400, loop=0)
    else:
        images[-1].save(args.out)
    print(f"wrote {args.out} ({len(frames)} frames)")


if __name__ == "__main__":
    main()
