"""The seam between BatchedEnv and the code that simulates: one Backend interface, two
implementations that give the same numbers (tests/test_sim_fast.py, test_sim_kernels.py).

- ``"torch"`` (TorchBackend, below): the reference, batched torch ops; any device.
- ``"numba"`` (fast.NumbaBackend): each step / reset is one fused numba call (kernels.py),
  optionally split over numba's threads (``parallel``); CPU only.

BatchedEnv picks one when it is built (``backend="auto"``: numba on the CPU when numba
imports, torch otherwise) and keeps it: the state lives where the backend keeps it (World /
Scenario StateFields either way, so env.world reads the same on both). A backend owns the
sensing, the history and what step / reset return; BatchedEnv owns validation, env indices
and explicit placement.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Dict, Optional, Tuple

import torch

from . import kernels
from .camera import cast_rays, owc_links, palette_uint8, scans_from_hits, topology_from_hits
from .observation import History, Observation, frame_fields

BACKENDS = ("auto", "numba", "torch")

StepResult = Tuple[Observation, torch.Tensor, torch.Tensor, Dict[str, torch.Tensor]]


class Backend(ABC):
    """What BatchedEnv asks of a simulator. Built with the env (``backend(env)``): it reads
    env.cfg, env.world, env.scenario and env.generator, and writes the state through
    env.world / env.scenario. Returned tensors are never written again by a later call.
    """

    name: str = ""
    parallel: bool = False  # numba: split each call over numba's threads (torch: no effect)

    @abstractmethod
    def reset(self, env_index: Optional[torch.Tensor], place: bool) -> Observation:
        """Reset envs env_index [n] long (None: all) and return the observation of all B.

        place: draw a random placement from env.generator (Scenario.placement, the same
        draws on every backend); else keep the positions and view directions as they are
        (BatchedEnv.reset_world_at set them). Steps, contacts and the episode flag of those
        envs restart; their history becomes T copies of the new frame.
        """

    @abstractmethod
    def step(self, action: torch.Tensor) -> StepResult:
        """action [B, A, 2] float32 (theta rad, s m), checked by the env -> (obs, reward
        [B, A], done [B] bool, info {Scenario.INFO key: [B]}).
        """

    @property
    @abstractmethod
    def hits(self) -> torch.Tensor:
        """[B, A, W] long: entity index each pixel saw at the last step / reset (E:
        background).
        """

    @abstractmethod
    def owc_links(self) -> torch.Tensor:
        """heard [B, A, A] bool for the current state (the ROS sim node's optical channel)."""


def scan_palette(palette: torch.Tensor, scan_dtype: torch.dtype) -> torch.Tensor:
    """The palette [E, 3] in the dtype of Observation.scans (EnvConfig.scan_dtype)."""
    return palette_uint8(palette) if scan_dtype == torch.uint8 else palette


def resolve(name: str, device: torch.device) -> str:
    """The backend a name asks for on this device: "auto" is numba on the CPU when numba
    imports, else torch. An unknown name, or numba where it cannot run, raises ValueError.
    """
    if name not in BACKENDS:
        raise ValueError(f"backend={name!r} is invalid: allowed one of {BACKENDS}")
    numba_ok = kernels.HAVE_NUMBA and device.type == "cpu"
    if name == "auto":
        return "numba" if numba_ok else "torch"
    if name == "numba" and not numba_ok:
        why = "numba does not import" if not kernels.HAVE_NUMBA else f"device is {device}"
        raise ValueError(f"backend='numba' cannot run here ({why}): use 'torch' or 'auto'")
    return name


# -- the torch reference ------------------------------------------------------------------------
# Physics from World (turn, move, contacts), the camera and the OWC channel from camera.py,
# rewards and metrics from the scenario's torch code, the history from observation.History:
# each a few tensor ops over the whole batch, written to be read. The numba backend (fast.py)
# is checked against it (tests/test_sim_fast.py, test_sim_kernels.py); on the CPU it is the
# slower of the two. Every call makes new tensors, so what it returns is never written again.
class TorchBackend(Backend):
    name = "torch"

    def __init__(self, env) -> None:
        self.env, self.cfg = env, env.cfg
        self.world, self.scenario = env.world, env.scenario
        self.palette = scan_palette(env.world.palette, env.scan_dtype)  # [E, 3]
        self.history = History(env.cfg.history)
        self.parallel = False
        self._hit: Optional[torch.Tensor] = None  # [B, A, W] long

    # -- reset / step ---------------------------------------------------------------------
    def reset(self, env_index: Optional[torch.Tensor], place: bool) -> Observation:
        w = self.world
        idx = torch.arange(w.batch_size, device=w.device) if env_index is None else env_index
        if place:
            self.scenario.reset_world_at(w, idx, self.env.generator)
        mask = torch.zeros(w.batch_size, dtype=torch.bool, device=w.device)
        mask[idx] = True
        w.steps = torch.where(mask, torch.zeros_like(w.steps), w.steps)
        w.contact = w.contact & ~mask[:, None, None]
        self.scenario.reset_flags(w, mask)
        frame, now = self._sense()
        self.history.fill(frame, mask)
        return self._observation(now)

    def step(self, action: torch.Tensor) -> StepResult:
        w = self.world
        w.apply_action(action)
        reward = self.scenario.reward(w)  # [B, A]
        info = self.scenario.info(w)
        frame, now = self._sense()
        self.history.push(frame)
        done = w.steps >= self.cfg.max_steps  # [B] bool
        return self._observation(now), reward, done, info

    # -- sensing --------------------------------------------------------------------------
    def camera(self) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(hit [B, A, W] long, scan [B, A, W, 3] in the scans' dtype, S [B, A, E]) of the
        current state.
        """
        w = self.world
        hit = cast_rays(w.agent_pos, w.view_dir, w.pos, w.radius, self.env.fov,
                        self.cfg.scan_width)
        return hit, scans_from_hits(hit, self.palette), topology_from_hits(hit, w.n_entities)

    def owc_links(self) -> torch.Tensor:
        w, c = self.world, self.cfg
        return owc_links(w.agent_pos, w.view_dir, w.pos, w.radius, self.env.can_comm, c.comm,
                         self.env.rx_fov, c.owc_max_range, c.owc_ber, c.owc_frame_bits,
                         self.env.generator)

    def _sense(self):
        """(frame fields of this step, (pos [B, A, 2] m, view_dir [B, A] rad, S [B, A, E]))."""
        w = self.world
        self._hit, scan, s_self = self.camera()
        heard = self.owc_links()  # [B, A, A] bool
        frame = frame_fields(scan, w.agent_pos, w.view_dir, s_self, heard)
        return frame, (w.agent_pos.clone(), w.view_dir.clone(), s_self)

    def _observation(self, now) -> Observation:
        pos, vdir, s_self = now
        b = self.history.buf
        return Observation(scans=b["scans"], pos=pos, view_dir=vdir, self_topology=s_self,
                           topology=b["topology"], heard=b["heard"], comm_pos=b["comm_pos"],
                           comm_dir=b["comm_dir"])

    @property
    def hits(self) -> torch.Tensor:
        return self._hit
