"""EnvConfig: every option of the simulator, validated when it is built.

Unknown or out-of-range options raise ``ValueError`` naming the field and what is allowed, so a
typo in an experiment config fails at once instead of silently running the default.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Optional

from owc_common.world import COMM_MODES, TASKS, World

SCAN_DTYPES = ("float32", "uint8")


def _fail(name: str, value: object, allowed: str) -> None:
    raise ValueError(f"EnvConfig.{name}={value!r} is invalid: allowed {allowed}")


@dataclass
class EnvConfig(World):
    # task, n_agents, comm, fov_deg, scan_width, max_steps, history: owc_common.world.World
    batch_size: int = 1                  # B, number of environments stepped together
    scan_dtype: str = "float32"          # Observation.scans: "float32" RGB in [0, 1], or
    # "uint8" the same colours as 0..255 (exact: palette values are k/255; a quarter of the
    # bytes). The learner converts at its network input (features.scan_input), bit for bit.
    seed: int = 0                        # seeds the generator when make_env gets none
    device: str = "cpu"
    rx_fov_deg: Optional[float] = None   # OWC receiver FOV, degrees; None = camera FOV
    owc_max_range: Optional[float] = None  # m; None = unlimited (paper's simulation)
    owc_ber: float = 0.0                 # bit-error rate; a frame with any bit error is dropped
    owc_frame_bits: int = 128            # frame length used with owc_ber
    max_distance: Optional[float] = None  # S of good agents, m per step; None = task default
    adversary_max_distance: Optional[float] = None  # S of the adversary; None = task default
    n_obstacles: Optional[int] = None    # predator_prey obstacles; None = task default (2)
    n_landmarks: Optional[int] = None    # simple_spread landmarks; None = n_agents
    field_half_size: float = 1.0         # field is [-L, L]^2 m; agent centres are clamped in it
    cover_threshold: float = 0.1         # m, landmark covered / reached (MPE's benchmark value)
    contact_iterations: int = 4          # passes of overlap resolution per step
    collision_penalty: float = 0.0       # simple_spread: reward per other agent touched; 0 =
    # the paper's eq. (1) exactly. MPE's local term is 1.0; judged on the proposed positions it
    # also punishes a standing agent that is bumped and drowned the team signal (issue 13).

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            _fail("task", self.task, f"one of {TASKS}")
        if self.comm not in COMM_MODES:
            _fail("comm", self.comm, f"one of {COMM_MODES}")
        if self.scan_dtype not in SCAN_DTYPES:
            _fail("scan_dtype", self.scan_dtype, f"one of {SCAN_DTYPES}")
        for name in ("batch_size", "n_agents", "scan_width", "max_steps", "history",
                     "owc_frame_bits"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                _fail(name, value, "an integer >= 1")
        if not isinstance(self.contact_iterations, int) or self.contact_iterations < 0:
            _fail("contact_iterations", self.contact_iterations, "an integer >= 0")
        for name in ("n_obstacles", "n_landmarks"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 0):
                _fail(name, value, "None or an integer >= 0")
        self._check_angle("fov_deg", self.fov_deg)
        if self.rx_fov_deg is not None:
            self._check_angle("rx_fov_deg", self.rx_fov_deg)
        for name in ("owc_max_range", "max_distance", "adversary_max_distance"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                _fail(name, value, "None or a finite number > 0")
        if not (math.isfinite(self.collision_penalty) and self.collision_penalty >= 0):
            _fail("collision_penalty", self.collision_penalty, "a finite number >= 0")
        for name in ("field_half_size", "cover_threshold"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                _fail(name, value, "a finite number > 0")
        if not (0.0 <= self.owc_ber <= 1.0):
            _fail("owc_ber", self.owc_ber, "a probability in [0, 1]")

    @staticmethod
    def _check_angle(name: str, value: float) -> None:
        if not (isinstance(value, (int, float)) and 0.0 < value <= 360.0):
            _fail(name, value, "degrees in (0, 360]")

    @classmethod
    def from_dict(cls, options: dict) -> "EnvConfig":
        """Build from a plain dict (YAML/CLI); unknown keys raise instead of being ignored."""
        return strict_from_dict(cls, options)


def strict_from_dict(cls, options: dict):
    """cls(**options) for a dataclass, refusing keys it has no field for (a typo must not be
    silently ignored); the error names them and the allowed ones.
    """
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown option(s) {unknown}; allowed {sorted(known)}")
    return cls(**options)
