"""What a simple_spread policy does wrong: direction choice, stopping, idling.

    .venv/bin/python benchmarks/policy_diagnostics.py --checkpoint runs/NAME/checkpoint
    .venv/bin/python benchmarks/policy_diagnostics.py --scripted owc     # the reference

Over ``--episodes`` deterministic episodes (privileged view, positions from the env), per
agent-step:
- ``facing``: the chosen direction is within +-10 deg of a landmark no agent covers yet
  (for vc: the quality of the f / g search; for base: of the actor's theta),
- ``idle_far``: s < 0.02 m while more than 0.1 m from every landmark,
- ``stay_on``: s < 0.02 m while within 0.05 m of a landmark (inside its disc: out of sight),
- ``s_on_m`` / ``s_far_m``: the median step length (m) within 0.05 m of a landmark / farther
  than 0.1 m from every one (a policy that cannot stop keeps s_on_m near s_far_m),
- ``pinned_full`` / ``pinned_stop`` (learned policies): the share of agent-steps whose
  actor output for s lies past +1 / below -1 (clipped: full speed S / standing still),
- ``u_s_q10`` / ``u_s_q50`` / ``u_s_q90`` (learned policies): quantiles of that raw output
  (how far past an end it sits: exploration noise of std sigma brings an output at 1 + x
  back inside the range on a share Phi(-x / sigma) of the steps),
- the success at step 20 and "reached at any step".
Last stdout line: one JSON object.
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


@torch.no_grad()
def diagnose(policy, cfg, episodes: int, seed: int) -> dict:
    from owc_policy.learning.evaluate import env_config, landmark_distances
    from owc_policy.learning.actions import s_slot
    from owc_sim.core import make_env
    env = make_env(env_config(cfg, episodes, seed))
    obs = env.reset()
    policy.reset()
    a = env.n_agents
    n = {"facing": [0, 0], "idle_far": [0, 0], "stay_on": [0, 0]}
    learned = hasattr(policy, "teams")          # a trained Policy (the scripted one has no u)
    if learned:
        n.update(pinned_full=[0, 0], pinned_stop=[0, 0])
    slot = s_slot(cfg.method)
    reached, s_by_place = None, {"s_on_m": [], "s_far_m": []}
    u_values = []
    for _ in range(cfg.max_steps):
        pos = env.world.pos
        d_al = torch.cdist(pos[:, :a], pos[:, a:])                     # [B, A, L] m
        d = d_al.min(-1).values
        if learned:
            act, info = policy.act(obs, deterministic=True, return_info=True)
            u_s = info["u"][..., slot]                                  # [B, A] s pre-clip
            u_values.append(u_s.flatten())
            for key, hit in (("pinned_full", u_s > 1), ("pinned_stop", u_s < -1)):
                n[key][0] += int(hit.sum())
                n[key][1] += u_s.numel()
        else:
            act = policy.act(obs, deterministic=True)
        vec = pos[:, None, a:] - pos[:, :a, None]                       # [B, A, L, 2]
        err = torch.remainder(torch.atan2(vec[..., 1], vec[..., 0]) - act[..., 0, None]
                              + math.pi, 2 * math.pi) - math.pi
        free = d_al.min(1).values >= env.cfg.cover_threshold            # [B, L]
        facing = ((err.abs() < math.radians(10)) & free[:, None]).any(-1)
        s = act[..., 1]
        far, on = d > 0.1, d < 0.05
        for key, sel, hit in (("facing", far, facing), ("idle_far", far, s < 0.02),
                              ("stay_on", on, s < 0.02)):
            n[key][0] += int((sel & hit).sum())
            n[key][1] += int(sel.sum())
        s_by_place["s_on_m"].append(s[on])
        s_by_place["s_far_m"].append(s[far])
        obs, _, _, info = env.step(act)
        now = landmark_distances(env) < env.cfg.cover_threshold
        reached = now if reached is None else reached | now
    out = {k: round(100 * v[0] / max(v[1], 1), 1) for k, v in n.items()}
    for key, parts in s_by_place.items():
        values = torch.cat(parts)
        out[key] = round(float(values.median()), 4) if len(values) else float("nan")
    if u_values:
        u_all = torch.cat(u_values)
        for q in (10, 50, 90):
            out[f"u_s_q{q}"] = round(float(torch.quantile(u_all, q / 100)), 3)
    out.update(success=round(100 * float(info["success"].mean()), 1),
               reached_any=round(100 * float(reached.float().mean()), 1))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--scripted", choices=["full", "owc", "none"], default=None,
                   help="diagnose the scripted reference policy with this comm instead")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=777)
    args = p.parse_args()
    torch.set_num_threads(1)
    if (args.checkpoint is None) == (args.scripted is None):
        p.error("give exactly one of --checkpoint DIR and --scripted COMM")
    if args.scripted:
        from owc_policy.learning.config import TrainConfig
        from owc_policy.learning.evaluate import env_config
        from owc_policy.learning.scripted import make_scripted
        from owc_sim.core import make_env
        cfg = TrainConfig(comm=args.scripted)
        policy = make_scripted(cfg, make_env(env_config(cfg, 1, args.seed)))
    else:
        from owc_policy.learning.checkpoint import load
        cfg, _, policy, _ = load(args.checkpoint)
    print(machine_line(1), flush=True)
    machine = machine_info(1)
    out = diagnose(policy, cfg, args.episodes, args.seed)
    for k, v in out.items():
        unit = " m" if k.endswith("_m") else ("" if k.startswith("u_s_") else " %")
        print(f"{k:12s} {v:6.3f}{unit}" if unit != " %" else f"{k:12s} {v:6.1f} %")
    print(json.dumps({"checkpoint": args.checkpoint or f"scripted/{args.scripted}",
                      "machine": machine, **out},
                     sort_keys=True))


if __name__ == "__main__":
    main()
