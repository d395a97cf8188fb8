"""Evaluate a checkpoint: N episodes (default 10,000, the paper's count) run batched.

    python -m owc_policy.learning.evaluate --checkpoint runs/NAME/checkpoint --episodes 10000

Figures (good team's view): success rate = mean of info["success"] at the last step
(simple_spread: fraction of landmarks covered; predator_prey: adversary captured during the
episode; keep_away: adversary kept off the target) with a 95% interval (Student t over the
per-episode values, owc_common.stats: 2.26 standard errors at the demo's 10 episodes, 1.96 at
10,000), mean episode reward (sum over the 20 steps
of the good agents' mean reward), and arrival rate at steps 10 and 20 (simple_spread:
covered fraction at that step, as Table II; other tasks: success at that step). simple_spread
adds, since the paper's radius is unstated: ``success_r02`` (covered at 0.2 m, step 20),
``reached_any`` (landmarks within 0.1 m of an agent at any step) and ``all_covered`` (episodes
with every landmark covered at step 20), all in percent.
Last stdout line: one JSON object.
"""
from __future__ import annotations

import errno
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import torch
from tqdm import tqdm

from owc_common.stats import mean_ci95

from .checkpoint import CheckpointError, load
from .config import COMMS, TrainConfig, VC_AIMS, VC_SCORES
from .policy import Policy


def env_config(cfg: TrainConfig, batch_size: int, seed: int, comm: Optional[str] = None):
    """The env of training and evaluation. Its scans are uint8 (a quarter of the bytes the
    simulator writes; features.scan_input turns them into the same floats).
    """
    from owc_common.world import world_values
    from owc_sim.core import EnvConfig
    world = {**world_values(cfg), "comm": comm or cfg.comm}
    return EnvConfig(**world, batch_size=batch_size, seed=seed, scan_dtype="uint8")


@torch.no_grad()
def evaluate(policy: Policy, cfg: TrainConfig, episodes: int = 10_000, batch_size: int = 2000,
             seed: int = 12345, comm: Optional[str] = None, progress: bool = False) -> dict:
    """Run ``episodes`` episodes of cfg.task with ``policy.act(obs, deterministic=True)``."""
    from owc_sim.core import make_env
    t0 = time.time()
    policy.eval()
    bsz = min(batch_size, episodes)
    env = make_env(env_config(cfg, bsz, seed, comm))
    good = ~env.is_adversary
    succ, rew, arr10, arr20 = [], [], [], []
    spread = {"success_r02": [], "reached_any": [], "all_covered": []}
    metric = "covered_fraction" if cfg.task == "simple_spread" else "success"
    done_eps = 0
    bar = tqdm(total=episodes, desc="eval", disable=not progress, unit="ep")
    while done_eps < episodes:
        obs = env.reset()
        policy.reset()
        ret = torch.zeros(bsz)
        a10 = a20 = None
        info = {}
        reached = None
        for t in range(1, cfg.max_steps + 1):
            obs, r, done, info = env.step(policy.act(obs, deterministic=True))
            ret += r[:, good].mean(-1)
            if cfg.task == "simple_spread":
                d = landmark_distances(env)
                now = d < env.cfg.cover_threshold
                reached = now if reached is None else reached | now
            if t == 10:
                a10 = info[metric].float().clone()
            if t == 20:
                a20 = info[metric].float().clone()
        n = min(bsz, episodes - done_eps)
        succ.append(info["success"].float()[:n])
        rew.append(ret[:n])
        arr10.append((a10 if a10 is not None else info[metric].float())[:n])
        arr20.append((a20 if a20 is not None else info[metric].float())[:n])
        if cfg.task == "simple_spread":
            spread["success_r02"].append((d < 0.2).float().mean(-1)[:n])
            spread["reached_any"].append(reached.float().mean(-1)[:n])
            spread["all_covered"].append(now.all(-1).float()[:n])
        done_eps += n
        bar.update(n)
    bar.close()
    s = torch.cat(succ)
    mean, ci = mean_ci95(s.double().tolist())
    return {"task": cfg.task, "algo": cfg.algo, "comm": comm or cfg.comm,
            "method": cfg.method, "adv_method": cfg.adv_method or cfg.method,
            "vc_aim": cfg.vc_aim, "vc_score": cfg.vc_score,
            "episodes": int(len(s)), "success_rate": 100 * mean, "ci95": 100 * ci,
            "mean_reward": float(torch.cat(rew).mean()),
            "arrival_10": 100 * float(torch.cat(arr10).mean()),
            "arrival_20": 100 * float(torch.cat(arr20).mean()),
            **{k: 100 * float(torch.cat(v).mean()) for k, v in spread.items() if v},
            "wall_s": time.time() - t0}


def landmark_distances(env) -> torch.Tensor:
    """simple_spread: [B, L] m, each landmark's distance to the nearest agent centre."""
    from owc_sim.core.scenarios import SimpleSpread
    pos, a = env.world.pos, env.n_agents
    return SimpleSpread.landmark_min_dists(pos[:, :a], pos[:, a:])


@dataclass
class EvalArgs:
    checkpoint: str = ""
    """Checkpoint directory (or its checkpoint.pt)."""
    episodes: int = 10_000
    """Episodes to run (the paper benchmarks 10K episodes of 20 steps)."""
    batch_size: int = 2000
    """Envs stepped together."""
    seed: int = 12345
    """Env seed of the evaluation (differs from training seeds)."""
    comm: Optional[str] = None
    """Override the checkpoint's comm mode (full | owc | none)."""
    vc_aim: Optional[str] = None
    """Override where the vc search turns (view | entity; TrainConfig.vc_aim): acting only."""
    vc_score: Optional[str] = None
    """Override what g scores per candidate (map | belief; TrainConfig.vc_score): acting only."""
    progress: bool = True
    """tqdm progress bar."""
    out: Optional[str] = None
    """Also write the JSON result to this file."""

    def __post_init__(self) -> None:  # errors in the flags' words (cli.parse -> exit 2)
        if not self.checkpoint:
            raise ValueError("--checkpoint is required: a checkpoint directory (holding "
                             "checkpoint.pt) or a .pt file")
        for name in ("episodes", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"--{name.replace('_', '-')}={v!r}: must be an integer >= 1")
        if self.comm is not None and self.comm not in COMMS:
            raise ValueError(f"--comm={self.comm!r}: must be one of {', '.join(COMMS)}")
        if self.vc_aim is not None and self.vc_aim not in VC_AIMS:
            raise ValueError(f"--vc-aim={self.vc_aim!r}: must be one of {', '.join(VC_AIMS)}")
        if self.vc_score is not None and self.vc_score not in VC_SCORES:
            raise ValueError(f"--vc-score={self.vc_score!r}: must be one of "
                             f"{', '.join(VC_SCORES)}")


def check_writable(path: str) -> None:
    """OSError (naming ``path``) unless ``path`` can be written; creates nothing."""
    p = Path(path)
    target = p if p.exists() else p.parent
    if not target.is_dir() and not p.exists():
        raise FileNotFoundError(errno.ENOENT, "its directory does not exist", str(p))
    if not os.access(target, os.W_OK):
        raise PermissionError(errno.EACCES, "not writable", str(target))


def main(argv=None) -> dict:
    from .cli import parse, user_errors
    args = parse(EvalArgs, argv, "Evaluate an owc checkpoint")
    torch.set_num_threads(1)
    with user_errors("evaluate", CheckpointError):
        cfg, _, policy, _ = load(args.checkpoint)
        if args.vc_aim is not None:  # policy.cfg is cfg: the policy reads it at every act
            cfg.vc_aim = args.vc_aim
        if args.vc_score is not None:
            cfg.vc_score = args.vc_score
        if args.out:  # refuse an unwritable --out before the (long) evaluation, not after;
            check_writable(args.out)  # nothing is created: a file here means "done" to a grid
        res = evaluate(policy, cfg, args.episodes, args.batch_size, args.seed, args.comm,
                       args.progress)
        res["checkpoint"] = args.checkpoint
        line = json.dumps(res, sort_keys=True)
        if args.out:
            with open(args.out, "w") as fh:
                fh.write(line + "\n")
    print(line)
    return res


if __name__ == "__main__":
    main()
