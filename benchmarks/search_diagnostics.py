"""Where the vc direction search loses: the same trained actor, several ways to pick theta.

    .venv/bin/python benchmarks/search_diagnostics.py --checkpoint runs/NAME/checkpoint

For a simple_spread vc checkpoint, over ``--episodes`` deterministic episodes, the actor's
step length s is kept and theta comes from
- ``search``: Algorithm 2 as shipped (f predicts the view of each of the 36 candidates, g
  scores it),
- ``true_view``: g scores the *true* next topology of each candidate (an entity is in view
  when its disc overlaps the FOV; occlusion ignored): what a perfect f would give,
- ``soft_view``: the shipped search scoring f's probabilities instead of its views binarised
  at 0.5 (TrainConfig.vc_score ``belief``, ``evaluate --vc-score belief``),
- ``sub_bin``: the shipped search, turned by less than a bin: the circular centroid of the
  candidates within ``SUB_BIN_DELTA`` of g's best score and 60 deg of it, weighted by how far
  above that level each is (g's cone label makes a plateau about 60 deg wide, on which the
  argmax falls anywhere), as a continuous angle (the policy's candidate grid is swapped for
  a 0.1 deg one while it runs),
- ``oracle``: the candidate nearest the bearing of the agent's landmark in the best
  one-to-one assignment of agents to landmarks (privileged: an upper bound for the search).
Beside each: the success (0.1 m at step 20), and over agent-steps more than 0.1 m from the
assigned landmark, how often that landmark is in the chosen view and the median angle
between the chosen direction and its bearing. Privileged positions come from the env; the
policy sees only what it always sees. Last stdout line: one JSON object.
"""
from __future__ import annotations

import argparse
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

sys.path.insert(0, str(REPO / "benchmarks"))
from machine import machine_info, machine_line  # noqa: E402
from owc_policy.learning.actions import wrap  # noqa: E402

MODES = ("search", "true_view", "soft_view", "sub_bin", "oracle")
SUB_BIN_DELTA = 0.1  # g probability below its best that still counts to the plateau
SUB_BIN_WINDOW = math.radians(60.0)
FINE_BINS = 3600  # the grid sub_bin's angles are rounded to (0.1 deg)


def plateau_centre(q: torch.Tensor, best: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Relative angle [N] rad: the centroid of g's top plateau around candidate ``best`` [N]
    (scores q [N, K] at candidate angles [K])."""
    base = angles[best]
    d = wrap(angles[None] - base[:, None])
    top = q.gather(1, best[:, None]) - SUB_BIN_DELTA
    w = (q - top).clamp_min(0) * (d.abs() <= SUB_BIN_WINDOW)
    return base + torch.atan2((w * torch.sin(d)).sum(1), (w * torch.cos(d)).sum(1))


def assigned_bearing(pos: torch.Tensor, a: int):
    """(bearing [B, A] rad, distance [B, A] m) of each agent's landmark in the best one-to-one
    assignment (agents first in pos [B, E, 2]; the matching of g's label)."""
    from owc_policy.learning.fg_train import best_assignment
    lm = best_assignment(pos[:, :a], pos[:, a:2 * a])                   # [B, A]
    vec = pos[:, a:][torch.arange(pos.shape[0])[:, None], lm] - pos[:, :a]
    return torch.atan2(vec[..., 1], vec[..., 0]), vec.norm(dim=-1)


def true_views(pos, radius, view_dir, angles, fov, a):
    """[B, A, K, E] 1 where entity e's disc overlaps agent i's FOV at candidate k."""
    vec = pos[:, None] - pos[:, :a, None]                               # [B, A, E, 2]
    d = vec.norm(dim=-1).clamp_min(1e-6)
    half = torch.asin((radius[None, None] / d).clamp(max=1.0))          # [B, A, E] rad
    bear = torch.atan2(vec[..., 1], vec[..., 0])
    th = view_dir[..., None] + angles                                   # [B, A, K]
    err = wrap(bear[:, :, None] - th[..., None])
    vis = (err.abs() < fov / 2 + half[:, :, None]).float()
    idx = torch.arange(a)
    vis[:, idx, :, idx] = 0.0                                           # not itself
    return vis


@torch.no_grad()
def run(policy, cfg, mode: str, episodes: int, seed: int) -> dict:
    if mode not in MODES:
        raise ValueError(f"search_diagnostics: mode {mode!r}: allowed {', '.join(MODES)}")
    from owc_policy.learning import policy as policy_mod
    from owc_policy.learning.evaluate import env_config
    from owc_policy.learning.vc import angle_to_bin, arc_centre, candidate_angles, with_theta
    from owc_sim.core import make_env
    env = make_env(env_config(cfg, episodes, seed))
    a, fov = env.n_agents, math.radians(cfg.fov_deg)
    radius = torch.as_tensor(env.world.radius, dtype=torch.float32)
    angles = candidate_angles(cfg.n_directions)
    chosen = {}

    def override(f, g, hist, hist_g, return_scores=False, aim="view", score="map"):
        if mode == "oracle":
            return chosen["bins"].reshape(-1)
        if mode == "soft_view":  # the shipped search with --vc-score belief
            return saved(f, g, hist, hist_g, aim=aim, score="belief")
        if mode == "sub_bin":  # an index into the fine grid policy.angles holds meanwhile
            best, q = saved(f, g, hist, hist_g, return_scores=True, aim=aim, score=score)
            return angle_to_bin(plateau_centre(q, best, angles.to(q.device)), FINE_BINS)
        s = chosen["views"].reshape(hist.shape[0], angles.numel(), -1)  # [N, K, M]
        n, k, m = s.shape
        if g.theta_input:  # this g scores (view, candidate angle): the search's own pairs
            s = with_theta(g, s, angles.to(s.device).expand(n, k))
        q = g(hist_g[:, None].expand(n, k, hist_g.shape[-1]).reshape(n * k, -1),
              s.reshape(n * k, s.shape[-1]))
        return arc_centre(torch.sigmoid(q).reshape(n, k))

    saved, grid = policy_mod.search, policy.angles
    if mode != "search":
        policy_mod.search = override
    if mode == "sub_bin":
        policy.angles = candidate_angles(FINE_BINS).to(grid.device)
    try:
        obs = env.reset()
        policy.reset()
        far = in_view = 0
        errors = []
        for _ in range(cfg.max_steps):
            pos = env.world.pos
            bear, dist = assigned_bearing(pos, a)
            rel = wrap(bear - obs.view_dir)
            chosen["bins"] = angle_to_bin(rel, cfg.n_directions)
            chosen["views"] = true_views(pos, radius, obs.view_dir, angles, fov, a)
            act = policy.act(obs, deterministic=True)
            err = wrap(bear - act[..., 0]).abs()
            sel = dist > env.cfg.cover_threshold
            half = torch.asin((radius[a] / dist.clamp_min(1e-6)).clamp(max=1.0))
            far += int(sel.sum())
            in_view += int((sel & (err < fov / 2 + half)).sum())
            errors.append(err[sel])
            obs, _, _, info = env.step(act)
    finally:
        policy_mod.search, policy.angles = saved, grid
    e = torch.cat(errors) * 180 / math.pi
    return {"success": round(100 * float(info["success"].mean()), 1),
            "landmark_in_view": round(100 * in_view / max(far, 1), 1),
            "median_error_deg": round(float(e.median()), 1) if e.numel() else None}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--seed", type=int, default=777)
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    args = p.parse_args()
    torch.set_num_threads(1)
    from owc_policy.learning.checkpoint import load
    cfg, _, policy, _ = load(args.checkpoint)
    if cfg.task != "simple_spread" or cfg.method != "vc":
        p.error(f"{args.checkpoint}: a simple_spread vc checkpoint is needed, this one is "
                f"{cfg.task} / {cfg.method}")
    print(machine_line(1), flush=True)
    out = {}
    print(f"{'theta from':12s} {'success %':>9s} {'lm in view %':>12s} {'median err deg':>14s}")
    for mode in args.modes:
        out[mode] = run(policy, cfg, mode, args.episodes, args.seed)
        r = out[mode]
        print(f"{mode:12s} {r['success']:9.1f} {r['landmark_in_view']:12.1f} "
              f"{r['median_error_deg']:14.1f}", flush=True)
    print(json.dumps({"checkpoint": args.checkpoint, "episodes": args.episodes,
                      "machine": machine_info(1), **out}, sort_keys=True))


if __name__ == "__main__":
    main()
