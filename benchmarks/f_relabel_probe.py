"""Does an f trained on *every* candidate's true view close the vc search's gap?

    .venv/bin/python benchmarks/f_relabel_probe.py --checkpoint runs/NAME/checkpoint

search_diagnostics.py shows that g scoring the true view of each of the 36 candidates (a
perfect f) lifts a simple_spread vc checkpoint well above its own search. In training, f only
learns the view of the candidate taken (eq. 3). This probe asks whether privileged labels
for all 36 candidates, which the simulator can give during training (each entity's disc
against each candidate's FOV, search_diagnostics.true_views), make a better f for the search:
1. roll the checkpoint's policy out (exploring: its noise and 30 % random candidates) for
   ``--episodes`` episodes, recording f's input and every candidate's true view;
2. fine-tune a copy of f on them (eq. 3's squared error over all candidates, Adam at lr_fg);
3. score the search with the old and the new f on the same evaluation episodes.
Prints the per-bit agreement of each f with the true views (held-out episodes), both
successes (0.1 m at step 20) and, last, one JSON line. The checkpoint is not changed.
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for pkg in ("owc_common", "owc_sim", "owc_policy"):
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / pkg))
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402
from tqdm import trange  # noqa: E402

sys.path.insert(0, str(REPO / "benchmarks"))
from machine import machine_info, machine_line  # noqa: E402
from search_diagnostics import true_views  # noqa: E402


@torch.no_grad()
def collect(policy, cfg, episodes: int, seed: int):
    """(f inputs [N, D], true views of every candidate [N, K, E]) over agent-steps."""
    from owc_policy.learning import policy as policy_mod
    from owc_policy.learning.evaluate import env_config
    from owc_policy.learning.vc import candidate_angles
    from owc_sim.core import make_env
    env = make_env(env_config(cfg, episodes, seed))
    radius = torch.as_tensor(env.world.radius, dtype=torch.float32)
    angles, fov = candidate_angles(cfg.n_directions), math.radians(cfg.fov_deg)
    seen, xs, ys = {}, [], []
    search = policy_mod.search

    def spy(f, g, hist, hist_g, **kw):  # the search as shipped; keep what f was given
        seen["hist"] = hist.clone()
        return search(f, g, hist, hist_g, **kw)

    policy_mod.search = spy
    gen = torch.Generator().manual_seed(seed)
    try:
        obs = env.reset()
        policy.reset()
        for _ in range(cfg.max_steps):
            views = true_views(env.world.pos, radius, obs.view_dir, angles, fov, env.n_agents)
            act = policy.act(obs, deterministic=False, vc_random_prob=0.3, generator=gen)
            xs.append(seen["hist"])
            ys.append(views.reshape(-1, *views.shape[2:]))
            obs, _, _, _ = env.step(act)
    finally:
        policy_mod.search = search
    return torch.cat(xs), torch.cat(ys)


@torch.no_grad()
def agreement(f, x, y) -> float:
    return float(((torch.sigmoid(f(x)) > 0.5) == (y > 0.5)).float().mean())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--episodes", type=int, default=3000, help="training rollouts")
    p.add_argument("--updates", type=int, default=4000, help="f fine-tuning steps, batch 256")
    p.add_argument("--eval-episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=777)
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    from owc_policy.learning.checkpoint import load
    from owc_policy.learning.evaluate import evaluate
    cfg, _, policy, _ = load(args.checkpoint)
    if cfg.task != "simple_spread" or cfg.method != "vc" or cfg.f_theta_input:
        p.error(f"{args.checkpoint}: a simple_spread vc checkpoint with the per-candidate f "
                f"(f_theta_input false) is needed; this one is {cfg.task} / {cfg.method}, "
                f"f_theta_input {cfg.f_theta_input}")
    policy.eval()
    print(machine_line(1), flush=True)
    x, y = collect(policy, cfg, args.episodes, args.seed + 1)
    xv, yv = collect(policy, cfg, 500, args.seed + 2)
    team = policy.teams[0]
    f_old, f_new = team.f, copy.deepcopy(team.f)
    opt = torch.optim.Adam(f_new.parameters(), lr=cfg.lr_fg)
    gen = torch.Generator().manual_seed(args.seed)
    with torch.enable_grad():
        for _ in trange(args.updates, desc="f on every candidate", mininterval=5):
            idx = torch.randint(0, x.shape[0], (256,), generator=gen)
            loss = ((torch.sigmoid(f_new(x[idx])) - y[idx]) ** 2).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    out = {"agent_steps": int(x.shape[0]), "agree_old": round(agreement(f_old, xv, yv), 4),
           "agree_new": round(agreement(f_new, xv, yv), 4)}
    for name, f in (("old", f_old), ("new", f_new)):
        team.f = f
        out[f"success_{name}"] = round(evaluate(policy, cfg, args.eval_episodes,
                                                seed=args.seed)["success_rate"], 1)
    team.f = f_old
    print(f"per-bit agreement with the true views: old f {out['agree_old']:.3f}, new f "
          f"{out['agree_new']:.3f}; search success: old f {out['success_old']:.1f} %, new f "
          f"{out['success_new']:.1f} %", flush=True)
    print(json.dumps({"checkpoint": args.checkpoint, "episodes": args.episodes,
                      "updates": args.updates, "eval_episodes": args.eval_episodes,
                      "machine": machine_info(1), **out}, sort_keys=True))


if __name__ == "__main__":
    main()
