"""Sim2Real: a four-layer 1D CNN maps a real camera row to the scan the simulator would render
(paper Sec. V: "a four-layer one-dimensional convolutional neural network ... 3,000 samples").

  python -m owc_hw.sim2real synth   --out run.npz --n 3000          # a synthetic recorded run
  python -m owc_hw.sim2real collect --run run.npz --out pairs.npz   # (real, sim) of each pose
  python -m owc_hw.sim2real train   --pairs pairs.npz --out s2r.pt
  python -m owc_hw.sim2real eval    --model s2r.pt --pairs pairs.npz  # last line: JSON

The line-scan node calls `load_sim2real(path)` -> f(scan [W, 3] float in [0, 1]) -> [W, 3].
Pixels are fed with their normalised image position as a fourth channel, so position-dependent
effects (vignetting) can be undone; a row of another width is resampled to the trained width
and back. With snap=True (default) each output pixel becomes the nearest palette colour (or
black), so `topology_from_scan` on the output works as in the simulator.

Model file (torch.save of plain tensors and strings, loaded with weights_only=True):
  {"format": "owc-sim2real", "format_version": 1, "config_json": "...", "state_dict": {...}}
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Dict, Optional

import numpy as np
import torch
from torch import nn

from owc_common.safe_torch import TorchFileError, load_data

from .sim2real_data import collect, load_pairs, resample, synthetic_run

MODEL_FORMAT, MODEL_VERSION = "owc-sim2real", 1


class Sim2RealFormatError(ValueError):
    """A model file that is not a Sim2Real model of this format version."""


@dataclass
class ModelConfig:
    width: int = 64           # W the model was trained at
    channels: int = 32
    kernel: int = 5
    palette: Optional[list] = None   # [M, 3] sim colours (for snapping), black added on use


class Sim2RealNet(nn.Module):
    """4 x Conv1d (3+1 -> C -> C -> C -> 3), residual on the input colours."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        c, k = cfg.channels, cfg.kernel
        pad = {"padding": k // 2, "padding_mode": "replicate"}
        self.net = nn.Sequential(nn.Conv1d(4, c, k, **pad), nn.ReLU(),
                                 nn.Conv1d(c, c, k, **pad), nn.ReLU(),
                                 nn.Conv1d(c, c, k, **pad), nn.ReLU(),
                                 nn.Conv1d(c, 3, k, **pad))

    def forward(self, scan: torch.Tensor) -> torch.Tensor:
        """scan [B, W, 3] in [0, 1] -> [B, W, 3] sim-like."""
        x = scan.transpose(1, 2)                                         # [B, 3, W]
        pos = torch.linspace(-1.0, 1.0, x.shape[-1], device=x.device)
        x4 = torch.cat([x, pos.expand(x.shape[0], 1, -1)], 1)
        return (x + self.net(x4)).transpose(1, 2)


@dataclass
class TrainConfig:
    epochs: int = 60
    batch_size: int = 64
    lr: float = 3e-3
    holdout: float = 0.1      # fraction of samples kept out for evaluation
    seed: int = 0
    channels: int = 32
    kernel: int = 5


def split(n: int, holdout: float, seed: int):
    perm = np.random.default_rng(seed).permutation(n)
    k = int(round(n * holdout))
    return perm[k:], perm[:k]                                           # train, held out


def train(real: np.ndarray, sim: np.ndarray, cfg: TrainConfig = TrainConfig(),
          palette: Optional[np.ndarray] = None, log: Callable[[str], None] = print):
    """Fit on the training split; returns (model, ModelConfig, held-out indices)."""
    torch.manual_seed(cfg.seed)
    tr, ho = split(len(real), cfg.holdout, cfg.seed)
    mcfg = ModelConfig(width=real.shape[1], channels=cfg.channels, kernel=cfg.kernel,
                       palette=None if palette is None else np.asarray(palette).tolist())
    model = Sim2RealNet(mcfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.epochs)
    x, y = torch.as_tensor(real[tr]), torch.as_tensor(sim[tr])
    gen = torch.Generator().manual_seed(cfg.seed)
    for epoch in range(cfg.epochs):
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for lo in range(0, len(x), cfg.batch_size):
            idx = perm[lo:lo + cfg.batch_size]
            loss = torch.mean((model(x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        if epoch % 10 == 9 or epoch == cfg.epochs - 1:
            log(f"epoch {epoch + 1}/{cfg.epochs} train mse {total / len(x):.5f}")
    return model.eval(), mcfg, ho


def save_model(path, model: Sim2RealNet, cfg: ModelConfig) -> None:
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    torch.save({"format": MODEL_FORMAT, "format_version": MODEL_VERSION,
                "config_json": json.dumps(asdict(cfg)), "state_dict": state}, str(path))


def load_net(path):
    """(model, ModelConfig) of a model file; Sim2RealFormatError names what is wrong."""
    path = Path(path)
    try:
        blob = load_data(path, "Sim2Real model file")
    except TorchFileError as e:
        raise Sim2RealFormatError(str(e)) from None
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise Sim2RealFormatError(f"{path}: format {got!r}, expected {MODEL_FORMAT!r}")
    if blob.get("format_version") != MODEL_VERSION:
        raise Sim2RealFormatError(f"{path}: Sim2Real format version "
                                  f"{blob.get('format_version')!r}, this code reads "
                                  f"{MODEL_VERSION}: retrain or use a matching owc")
    try:
        cfg = ModelConfig(**json.loads(blob["config_json"]))
        model = Sim2RealNet(cfg)
        model.load_state_dict(blob["state_dict"])
    except (KeyError, TypeError, RuntimeError, json.JSONDecodeError) as e:
        raise Sim2RealFormatError(f"{path}: config and weights do not match: {e}") from None
    return model.eval(), cfg


def snap_to_palette(scan: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """Each pixel -> the nearest of palette + black (exact sim colours)."""
    colours = np.concatenate([np.asarray(palette, np.float32), np.zeros((1, 3), np.float32)])
    d = ((scan[..., None, :] - colours) ** 2).sum(-1)
    return colours[d.argmin(-1)]


def apply(model: Sim2RealNet, cfg: ModelConfig, scans: np.ndarray,
          snap: bool = False) -> np.ndarray:
    """[N, W, 3] or [W, 3] real -> sim-like, same shape, float32 in [0, 1]."""
    scans = np.asarray(scans, np.float32)
    single = scans.ndim == 2
    batch = scans[None] if single else scans
    if batch.ndim != 3 or batch.shape[-1] != 3:
        raise ValueError(f"Sim2Real: scan must be [W, 3] or [N, W, 3], got {scans.shape}")
    width = batch.shape[1]
    with torch.no_grad():
        out = model(torch.as_tensor(resample(batch, cfg.width))).numpy()
    out = np.clip(resample(out, width), 0.0, 1.0)
    if snap and cfg.palette is not None:
        out = snap_to_palette(out, np.asarray(cfg.palette))
    return out[0] if single else out


def load_sim2real(path, snap: bool = True) -> Callable[[np.ndarray], np.ndarray]:
    """What the line-scan node calls: f(scan [W, 3] float in [0, 1]) -> [W, 3] sim-like."""
    model, cfg = load_net(path)
    torch.set_num_threads(1)  # one scan at a time; don't fight the node's other threads
    return lambda scan: apply(model, cfg, scan, snap=snap)


load_model = load_sim2real


def evaluate(model: Sim2RealNet, cfg: ModelConfig, real: np.ndarray,
             sim: np.ndarray) -> Dict[str, float]:
    out = apply(model, cfg, real)
    res = {"n": int(len(real)), "mse_before": float(np.mean((real - sim) ** 2)),
           "mse_after": float(np.mean((out - sim) ** 2))}
    res["ratio"] = res["mse_after"] / max(res["mse_before"], 1e-12)
    if cfg.palette is not None:
        snapped = snap_to_palette(out, np.asarray(cfg.palette))
        res["pixel_exact_after_snap"] = float(np.all(snapped == sim, -1).mean())
        raw = snap_to_palette(real, np.asarray(cfg.palette))
        res["pixel_exact_snap_only"] = float(np.all(raw == sim, -1).mean())
    return res


def _cli(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m owc_hw.sim2real", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("synth", help="write a synthetic recorded run (sim + distortion)")
    s.add_argument("--out", required=True)
    s.add_argument("--n", type=int, default=3000)
    s.add_argument("--seed", type=int, default=0)
    c = sub.add_parser("collect", help="recorded run -> (real, sim) pairs")
    c.add_argument("--run", required=True)
    c.add_argument("--out", required=True)
    t = sub.add_parser("train", help="pairs -> model file")
    t.add_argument("--pairs", required=True)
    t.add_argument("--out", required=True)
    for name, default in asdict(TrainConfig()).items():
        t.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    e = sub.add_parser("eval", help="model + pairs -> errors (JSON last line)")
    e.add_argument("--model", required=True)
    e.add_argument("--pairs", required=True)
    a = ap.parse_args(argv)
    if a.cmd == "synth":
        synthetic_run(a.out, a.n, seed=a.seed)
        print(json.dumps({"run": a.out, "n": a.n}))
    elif a.cmd == "collect":
        pairs = collect(a.run, a.out)
        print(json.dumps({"pairs": a.out, "n": int(len(pairs["real"]))}))
    elif a.cmd == "train":
        p = load_pairs(a.pairs)
        tcfg = TrainConfig(**{k: getattr(a, k) for k in asdict(TrainConfig())})
        model, mcfg, ho = train(p["real"], p["sim"], tcfg, p["palette"])
        save_model(a.out, model, mcfg)
        res = evaluate(model, mcfg, p["real"][ho], p["sim"][ho]) if len(ho) else {}
        print(json.dumps({"model": a.out, "held_out": res}))
    else:
        model, mcfg = load_net(a.model)
        p = load_pairs(a.pairs)
        print(json.dumps(evaluate(model, mcfg, p["real"], p["sim"])))
    return 0


def main(argv=None) -> int:
    try:
        return _cli(argv)
    except (ValueError, OSError) as e:  # format errors, missing files: one clear line
        print(f"sim2real: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
