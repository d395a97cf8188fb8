"""Sim2Real data: the recorded-run format, pairing real scans with the simulator's scan of the
same pose, and a synthetic camera distortion for tests and demos. numpy + owc_sim.core.

Recorded run (.npz, `format` = "owc-run", `version` = 1), one sample per camera row kept:
  config_json   str            EnvConfig options of the world (task, n_agents, fov_deg, ...;
                               scan_width = W); sets entity sizes, order and palette
  agent_pos     [N, A, 2] f32  m, world frame, every robot at the time of the row
  agent_dir     [N, A] f32     rad, every robot's view direction
  landmark_pos  [N, E-A, 2] f32  m, every non-robot entity (landmarks, then obstacles)
  robot         [N] int        whose camera took the row
  scans         [N, W', 3] u8  the real camera row (RGB); W' != W is resampled to W
Pairs (.npz, `format` = "owc-sim2real-pairs", `version` = 1): real, sim [N, W, 3] f32 in
[0, 1], palette [M, 3], config_json.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, Optional

import numpy as np

from owc_common.world import World, world_values

RUN_FORMAT, PAIRS_FORMAT, VERSION = "owc-run", "owc-sim2real-pairs", 1


class DataFormatError(ValueError):
    """A recorded run or pairs file of the wrong kind, version or shape."""


def _check(z, path: Path, fmt: str, keys) -> None:
    got_fmt = str(z["format"]) if "format" in z else None
    if got_fmt != fmt:
        raise DataFormatError(f"{path}: format {got_fmt!r}, expected {fmt!r}")
    if int(z["version"]) != VERSION:
        raise DataFormatError(f"{path}: {fmt} version {int(z['version'])}, this code reads "
                              f"version {VERSION}")
    missing = [k for k in keys if k not in z]
    if missing:
        raise DataFormatError(f"{path}: missing arrays {missing}")


def save_run(path, config: dict, agent_pos, agent_dir, landmark_pos, robot, scans) -> None:
    np.savez_compressed(path, format=RUN_FORMAT, version=VERSION,
                        config_json=json.dumps(config), agent_pos=np.float32(agent_pos),
                        agent_dir=np.float32(agent_dir), landmark_pos=np.float32(landmark_pos),
                        robot=np.int64(robot), scans=np.uint8(scans))


def load_run(path) -> Dict[str, np.ndarray]:
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        _check(z, path, RUN_FORMAT, ("config_json", "agent_pos", "agent_dir", "landmark_pos",
                                     "robot", "scans"))
        run = {k: z[k] for k in z.files}
    n = len(run["robot"])
    for key in ("agent_pos", "agent_dir", "landmark_pos", "scans"):
        if len(run[key]) != n:
            raise DataFormatError(f"{path}: {key} has {len(run[key])} samples, robot has {n}")
    return run


def sim_world(config: dict, batch_size: int):
    from owc_sim.core import EnvConfig, make_env

    return make_env(EnvConfig.from_dict({**config, "batch_size": batch_size}))


def sim_scans(config: dict, agent_pos, agent_dir, landmark_pos, robot,
              chunk: int = 512) -> np.ndarray:
    """The simulator's line scan of each recorded pose: [N, W, 3] float32 in [0, 1]."""
    n = len(robot)
    out = []
    env = None
    for lo in range(0, n, chunk):
        hi = min(n, lo + chunk)
        if env is None or env.batch_size != hi - lo:
            env = sim_world(config, hi - lo)
        obs = env.reset_world_at(agent_pos=agent_pos[lo:hi], agent_dir=agent_dir[lo:hi],
                                 landmark_pos=landmark_pos[lo:hi])
        scans = obs.scans[:, :, -1].numpy()                      # [b, A, W, 3] newest
        out.append(scans[np.arange(hi - lo), np.asarray(robot[lo:hi])])
    return np.concatenate(out).astype(np.float32)


def resample(scans: np.ndarray, width: int) -> np.ndarray:
    """[N, W', 3] -> [N, width, 3] by pixel-centre linear interpolation (a camera row is
    usually wider than the sim's scan).
    """
    scans = np.asarray(scans, np.float32)
    w_in = scans.shape[1]
    if w_in == width:
        return scans
    x_out = (np.arange(width) + 0.5) * (w_in / width) - 0.5
    x_in = np.arange(w_in)
    out = np.empty((scans.shape[0], width, 3), np.float32)
    for c in range(3):
        out[:, :, c] = np.stack([np.interp(x_out, x_in, s) for s in scans[:, :, c]])
    return out


def collect(run_path, out_path=None) -> Dict[str, np.ndarray]:
    """Recorded run -> pairs (real, sim); written to out_path when given."""
    run = load_run(run_path)
    config = json.loads(str(run["config_json"]))
    sim = sim_scans(config, run["agent_pos"], run["agent_dir"], run["landmark_pos"],
                    run["robot"])
    real = resample(run["scans"].astype(np.float32) / 255.0, sim.shape[1])
    palette = sim_world(config, 1).palette.numpy().astype(np.float32)
    pairs = {"real": real, "sim": sim, "palette": palette, "config_json": json.dumps(config)}
    if out_path is not None:
        np.savez_compressed(out_path, format=PAIRS_FORMAT, version=VERSION, **pairs)
    return pairs


def load_pairs(path) -> Dict[str, np.ndarray]:
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        _check(z, path, PAIRS_FORMAT, ("real", "sim", "palette", "config_json"))
        return {k: z[k] for k in ("real", "sim", "palette", "config_json")}


def distort(sim: np.ndarray, seed: int = 0, noise: float = 0.01) -> np.ndarray:
    """A synthetic "real camera": colour cast, blur, vignetting, noise; [N, W, 3] -> same.

    Fixed per seed (one camera), so a CNN can learn to undo it.
    """
    rng = np.random.default_rng(seed)
    mix = np.eye(3) * 0.7 + rng.uniform(0.0, 0.15, (3, 3))          # colour cross-talk
    offset = np.array([0.08, 0.05, 0.10])                            # black is not black
    img = np.clip(sim @ mix.T + offset, 0, 1)
    k = np.array([0.1, 0.2, 0.4, 0.2, 0.1])                          # optics blur
    pad = np.pad(img, ((0, 0), (2, 2), (0, 0)), mode="edge")
    img = sum(k[i] * pad[:, i:i + img.shape[1]] for i in range(5))
    x = np.linspace(-1, 1, img.shape[1])
    img = img * (1.0 - 0.35 * x ** 2)[None, :, None]                 # vignetting
    img = img + rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 1).astype(np.float32)


def synthetic_run(path, n: int, config: Optional[dict] = None, seed: int = 0) -> None:
    """A recorded run whose "real" rows are distort(sim): random placements of the world."""
    config = config or world_values(World())
    env = sim_world(config, n)
    env.generator.manual_seed(seed)
    obs = env.reset()
    w = env.world
    rng = np.random.default_rng(seed)
    robot = rng.integers(0, w.n_agents, n)
    sim = obs.scans[:, :, -1].numpy()[np.arange(n), robot]
    real = np.rint(distort(sim, seed) * 255).astype(np.uint8)
    save_run(path, config, w.agent_pos.numpy(), w.view_dir.numpy(),
             w.pos[:, w.n_agents:].numpy(), robot, real)
