"""Checkpoint format (a directory) and ``load_policy``.

    <dir>/checkpoint.pt   torch.save of {"format_version", "config" (JSON string of
                          TrainConfig), "spec" (EnvSpec dict), "policy" (state dict),
                          "learner" (targets + optimisers, optional), "progress" (optional)}
    <dir>/config.json     the same config + spec + format_version, human-readable

``save(..., policy_only=True)`` drops the critics and the learner state (shipped checkpoints:
what acting needs -- encoder, LSTM / attention, actor, f, g). Loading refuses, with the
reason, a different format version, a config that differs from an expected one in a field
that shapes the networks, an env spec that differs, or tensors whose shapes differ.
"""
from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path
from typing import Optional, Tuple, Union

import torch

from owc_common.safe_torch import TorchFileError, load_data

from .config import ARCH_FIELDS, TrainConfig, VC_AIMS, VC_SCORES
from .features import EnvSpec
from .policy import Policy

FORMAT_VERSION = 2  # 2: actor outputs are clipped, not tanh'ed (issue 13)
FILE = "checkpoint.pt"


class CheckpointError(ValueError):
    """The checkpoint cannot be used here; the message says why."""


def _file(path: Union[str, Path]) -> Path:
    p = Path(path)
    return p / FILE if p.is_dir() or p.suffix != ".pt" else p


def save(path: Union[str, Path], cfg: TrainConfig, spec: EnvSpec, policy: Policy,
         learner=None, progress: Optional[dict] = None, policy_only: bool = False) -> Path:
    d = Path(path)
    d.mkdir(parents=True, exist_ok=True)
    state = policy.state_dict()
    if policy_only:
        state = {k: v for k, v in state.items() if ".critic." not in k}
    blob = {"format_version": FORMAT_VERSION, "config": cfg.to_json(), "spec": asdict(spec),
            "policy": state, "policy_only": policy_only,
            "learner": None if (policy_only or learner is None) else learner.state_dict(),
            "progress": progress or {}}
    tmp = d / (FILE + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(d / FILE)
    (d / "config.json").write_text(json.dumps(
        {"format_version": FORMAT_VERSION, "config": asdict(cfg), "spec": asdict(spec),
         "policy_only": policy_only,
         "progress": {k: v for k, v in (progress or {}).items()
                      if isinstance(v, (int, float, str))}}, indent=2, sort_keys=True))
    return d


def read(path: Union[str, Path]) -> dict:
    f = _file(path)
    if not str(path):
        raise CheckpointError("no checkpoint given: pass a checkpoint directory (holding "
                              f"{FILE}) or a .pt file")
    if not f.exists():
        raise CheckpointError(f"no checkpoint at {f}")
    try:
        blob = load_data(f, "owc checkpoint")
    except TorchFileError as e:
        raise CheckpointError(f"{e}; re-export it or point at another file") from None
    if not isinstance(blob, dict) or "format_version" not in blob:
        raise CheckpointError(f"{f} is not an owc checkpoint (no format_version)")
    if blob["format_version"] != FORMAT_VERSION:
        raise CheckpointError(f"{f}: format_version {blob['format_version']} but this code "
                              f"reads version {FORMAT_VERSION}")
    return blob


# ARCH_FIELDS that shape only one algorithm's networks (a MADDPG run written before
# ppo_value existed resumes under today's default)
ALGO_ONLY_FIELDS = {"ppo_value": "marl_trans", "ppo_value_norm": "marl_trans",
                    "ddpg_critic_comm": "ddpg"}


def check_config(saved: TrainConfig, expected: TrainConfig) -> None:
    diff = [f"{k}: checkpoint {getattr(saved, k)!r} != requested {getattr(expected, k)!r}"
            for k in ARCH_FIELDS if getattr(saved, k) != getattr(expected, k)
            and ALGO_ONLY_FIELDS.get(k, saved.algo) == saved.algo]
    if diff:
        raise CheckpointError("checkpoint config does not match: " + "; ".join(diff))


def check_spec(saved: EnvSpec, expected: EnvSpec) -> None:
    a, b = asdict(saved), asdict(expected)
    diff = [f"{k}: checkpoint {a[k]!r} != env {b[k]!r}" for k in a
            if a[k] != b[k] and not (k == "palette" and a[k] is None)]
    if diff:
        raise CheckpointError("checkpoint was trained on a different env: " + "; ".join(diff))


def load_state(policy: Policy, state: dict, policy_only: bool) -> None:
    own = policy.state_dict()
    missing = [k for k in own if k not in state and not (policy_only and ".critic." in k)]
    unexpected = [k for k in state if k not in own]
    shapes = [f"{k}: checkpoint {tuple(v.shape)} != model {tuple(own[k].shape)}"
              for k, v in state.items() if k in own and tuple(v.shape) != tuple(own[k].shape)]
    if missing or unexpected or shapes:
        raise CheckpointError("checkpoint tensors do not fit the network built from its "
                              f"config: missing {missing[:5]}, unexpected {unexpected[:5]}, "
                              f"shape mismatches {shapes[:5]}")
    policy.load_state_dict(state, strict=not policy_only)


def load(path: Union[str, Path], expected_cfg: Optional[TrainConfig] = None,
         expected_spec: Optional[EnvSpec] = None) -> Tuple[TrainConfig, EnvSpec, Policy, dict]:
    """-> (config, spec, policy, raw blob). Raises CheckpointError with the reason."""
    blob = read(path)
    try:
        cfg = TrainConfig.from_dict(json.loads(blob["config"]))
        spec = EnvSpec(**blob["spec"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{_file(path)}: config cannot be read by this code: {e}") from e
    if expected_cfg is not None:
        check_config(cfg, expected_cfg)
    if expected_spec is not None:
        check_spec(spec, expected_spec)
    policy = Policy(cfg, spec)
    load_state(policy, blob["policy"], bool(blob.get("policy_only")))
    policy.eval()
    return cfg, spec, policy, blob


def load_policy(path: Union[str, Path], expected_spec: Optional[EnvSpec] = None) -> Policy:
    """The acting policy of a checkpoint (directory or .pt file), rebuilt from its config.
    ``policy.act(obs, deterministic=True)`` -> action [B, A, 2] (theta abs rad, s m).
    """
    return load(path, expected_spec=expected_spec)[2]


def config_fields() -> Tuple[str, ...]:
    return tuple(f.name for f in fields(TrainConfig))


def export(src: Union[str, Path], dst: Union[str, Path], note: Optional[dict] = None,
           vc_aim: Optional[str] = None, vc_score: Optional[str] = None) -> Path:
    """Policy-only copy of a training checkpoint (what the ROS graph and the demo load).
    ``vc_aim`` / ``vc_score`` set where the copy's vc search turns and what its g scores
    (TrainConfig.vc_aim / vc_score, acting only; the networks are unchanged), noted in its
    progress as ``vc_aim_trained`` / ``vc_score_trained``.
    """
    cfg, spec, policy, blob = load(src)
    progress = {k: v for k, v in blob.get("progress", {}).items()
                if isinstance(v, (int, float, str))}
    progress.update(note or {})
    for name, value in (("vc_aim", vc_aim), ("vc_score", vc_score)):
        if value is not None and value != getattr(cfg, name):
            progress[f"{name}_trained"] = getattr(cfg, name)
            TrainConfig.from_dict({**asdict(cfg), name: value})  # refuses a bad value
            setattr(cfg, name, value)                            # policy.cfg is cfg
    return save(dst, cfg, spec, policy, progress=progress, policy_only=True)


def main(argv=None) -> None:
    import argparse
    p = argparse.ArgumentParser(description="python -m owc_policy.learning.checkpoint "
                                            "export SRC DST: policy-only copy of SRC")
    p.add_argument("cmd", choices=["export", "info"])
    p.add_argument("src")
    p.add_argument("dst", nargs="?")
    p.add_argument("--vc-aim", default=None, choices=VC_AIMS,
                   help="export: set where the copy's vc search turns (view | entity; "
                        "acting only)")
    p.add_argument("--vc-score", default=None, choices=VC_SCORES,
                   help="export: set what the copy's g scores per candidate (map | belief; "
                        "acting only)")
    a = p.parse_args(argv)
    from .cli import user_errors  # cli is the CLI layer: imported here, not at the top
    with user_errors(p.prog, CheckpointError):
        _run(p, a)


def _run(p, a) -> None:
    if a.cmd == "export":
        if not a.dst:
            p.error("export needs DST")
        print(export(a.src, a.dst, vc_aim=a.vc_aim, vc_score=a.vc_score))
    else:
        blob = read(a.src)
        print(json.dumps({"format_version": blob["format_version"],
                          "config": json.loads(blob["config"]), "spec": blob["spec"],
                          "policy_only": blob.get("policy_only", False)}, indent=2))


if __name__ == "__main__":
    main()
