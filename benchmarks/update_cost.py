"""Where one MADDPG + vc update's time goes, and what cuts it (CPU, 1 torch thread).

    .venv/bin/python benchmarks/update_cost.py            # ~2 min
    .venv/bin/python benchmarks/update_cost.py --repeats 40 --batch 256 1024
    .venv/bin/python benchmarks/update_cost.py --devices cpu cuda   # GPU rows where there is one

For each variant (float32; bf16 autocast of the encoder and actor passes, TrainConfig.amp_bf16)
and batch size: median milliseconds of one update and of its parts (sampling the replay, the
critic target, the critic step, the actor step, the f / g step) and of one ``Policy.act``
with the 36-angle search on 64 envs, the acting cost between updates. Peers side by side in
the same run. Last stdout line: one JSON object of the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for pkg in ("owc_common", "owc_sim", "owc_policy"):
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / pkg))
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402

sys.path.insert(0, str(REPO / "benchmarks"))
from machine import machine_info, machine_line  # noqa: E402
from owc_policy.learning.config import TrainConfig  # noqa: E402


def filled_learner(cfg: TrainConfig, episodes: int = 3):
    """A learner whose replay holds ``episodes`` random-search episodes of every env."""
    from owc_sim.core import make_env
    from owc_policy.learning.evaluate import env_config
    from owc_policy.learning.features import EnvSpec
    from owc_policy.learning.learners import make_learner, record_step
    from owc_policy.learning.policy import Policy
    env = make_env(env_config(cfg, cfg.num_envs, 0))
    env.parallel = False
    spec = EnvSpec.from_env(env)
    pol = Policy(cfg, spec).to(cfg.device)  # TrainConfig.device, as train.py does
    lrn = make_learner(cfg, spec, pol, torch.Generator().manual_seed(0))
    for _ in range(episodes):
        obs, state = env.reset(), env.state()
        pol.reset()
        prev = torch.full((cfg.num_envs, env.n_agents), float("nan"))
        for _ in range(cfg.max_steps):
            a, info = pol.act(obs, deterministic=False, vc_random_prob=1.0, return_info=True)
            nxt, r, d, _ = env.step(a)
            nstate = env.state()
            record_step(lrn, pol, obs, info, r, prev, d, state, nxt, nstate)
            obs, state, prev = nxt, nstate, r
    return env, pol, lrn, obs


_SYNC = {"fn": lambda: None}  # torch.cuda.synchronize on a GPU: time the work, not the launch


def _ms(fn, repeats: int) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        _SYNC["fn"]()
        t = time.perf_counter()
        fn()
        _SYNC["fn"]()
        ts.append(time.perf_counter() - t)
    return 1000 * statistics.median(ts)


def parts(lrn, repeats: int) -> dict:
    """Median ms of each part of OffPolicyLearner.update (team 0, as update runs them)."""
    team = lrn.policy.teams[0]
    bt = lrn.sample(lrn.cfg.batch_size)

    def critic():
        x = None
        if not lrn.state_critic:  # the state critic reads no scans
            with lrn._amp():
                x = team.features(*bt["x_in"])[0].float()
        q = lrn._q(team, lrn._critic_in(team, x, bt["ws"], bt["act"]))
        loss = ((q - lrn.td_target(0, bt)) ** 2).mean()
        lrn.critic_opts[0].zero_grad()
        loss.backward()
        lrn.critic_opts[0].step()

    def actor():
        with lrn._amp():
            x = team.features(*bt["x_in"])[0].float()
        lrn._actor_step(0, team, x, bt)

    return {"sample": _ms(lambda: lrn.sample(lrn.cfg.batch_size), repeats),
            "td_target": _ms(lambda: lrn.td_target(0, bt), repeats),
            "critic_step": _ms(critic, repeats),
            "actor_step": _ms(actor, repeats),
            "fg_step": _ms(lambda: lrn.fg.update(lrn.buffer), repeats),
            "update": _ms(lrn.update, repeats)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--batch", type=int, nargs="+", default=[256])
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--devices", nargs="+", default=None,
                   help="torch devices to time (default: cpu, and cuda where available)")
    args = p.parse_args()
    devices = args.devices or (["cpu"] + (["cuda"] if torch.cuda.is_available() else []))
    if any(d.startswith("cuda") for d in devices) and not torch.cuda.is_available():
        p.error("--devices cuda: this machine has no CUDA device")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    print(machine_line(1) + f", torch {torch.__version__}", flush=True)
    out: dict = {"machine": machine_info(1)}
    rows = []
    for dev, batch, amp in [(d, b, a) for d in devices for b in args.batch
                            for a in (False, True)]:
        _SYNC["fn"] = torch.cuda.synchronize if dev.startswith("cuda") else (lambda: None)
        cfg = TrainConfig(batch_size=batch, num_envs=args.num_envs, amp_bf16=amp,
                          progress=False, device=dev)
        env, pol, lrn, obs = filled_learner(cfg)
        res = parts(lrn, args.repeats)
        res["act"] = _ms(lambda: pol.act(obs, deterministic=False, return_info=True),
                         args.repeats)
        res["updates_per_s"] = 1000.0 / res["update"]
        tag = ("" if dev == "cpu" else dev.replace(":", "") + "_") + \
            f"b{batch}_{'bf16' if amp else 'fp32'}"
        rows.append((tag, res))
        out.update({f"{tag}_{k}" + ("" if k == "updates_per_s" else "_ms"): round(v, 2)
                    for k, v in res.items()})
    keys = list(rows[0][1])
    print("| variant | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for tag, res in rows:
        print(f"| {tag} | " + " | ".join(f"{res[k]:.1f}" for k in keys) + " |")
    out["load_avg_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
