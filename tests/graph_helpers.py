"""Helpers of the graph tests: a small checkpoint made with the learning package's own save(),
and the graph's node processes started the way scripts/run_graph.sh starts them."""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List

from ros_helpers import NodeProcess


def make_checkpoint(path: Path, comm: str = "owc", seed: int = 0, hidden: int = 32) -> Path:
    """A randomly initialised MADDPG vc simple_spread policy (small networks), saved."""
    import torch

    from owc_policy.learning.checkpoint import save
    from owc_policy.learning.config import TrainConfig
    from owc_policy.learning.evaluate import env_config
    from owc_policy.learning.features import EnvSpec
    from owc_policy.learning.policy import Policy
    from owc_sim.core import make_env

    cfg = TrainConfig(task="simple_spread", algo="maddpg", comm=comm, method="vc",
                      mlp_hidden=hidden, fg_hidden=hidden, conv_filters=16, seed=seed)
    spec = EnvSpec.from_env(make_env(env_config(cfg, 1, 0)))
    torch.manual_seed(seed)
    policy = Policy(cfg, spec)
    return save(path, cfg, spec, policy, policy_only=True)


def start_graph(n: int, checkpoint: Path, log_dir: Path, sim: Dict | None = None,
                policy: bool = True, mode: str = "lockstep") -> Dict[str, NodeProcess]:
    """Sim node + per robot line scan, transceiver (and policy) nodes under /robotK."""
    procs: Dict[str, NodeProcess] = {}
    params = {"n_agents": n, "mode": mode, **(sim or {})}
    procs["sim"] = NodeProcess("owc_sim", "sim_node", log_dir=log_dir, params=params)
    for i in range(n):
        ns = f"/robot{i}"
        procs[f"linescan{i}"] = NodeProcess("owc_hw", "linescan_node", log_dir=log_dir,
                                            namespace=ns)
        procs[f"transceiver{i}"] = NodeProcess("owc_hw", "transceiver_node", log_dir=log_dir,
                                               namespace=ns, params={"n_slots": n, "mode": mode})
        if policy:
            procs[f"policy{i}"] = NodeProcess("owc_policy", "policy_node", log_dir=log_dir,
                                              namespace=ns,
                                              params={"checkpoint": str(checkpoint),
                                                      "mode": mode})
    return procs


def stop_all(procs: Dict[str, NodeProcess]) -> List[str]:
    """Stop every node (SIGINT); returns 'name rc' for those that did not exit 0."""
    bad = []
    for name, proc in procs.items():
        rc = proc.stop()
        if rc not in (0, None):
            bad.append(f"{name} rc={rc}\n{proc.output()[-1500:]}")
    return bad
