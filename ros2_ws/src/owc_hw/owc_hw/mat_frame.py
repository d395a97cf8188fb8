"""The toio mat frame <-> the world frame, explicit and configurable.

Mat frame (toio spec): integer units, x to the right, y *down* the printed mat, angle in degrees
growing clockwise seen from above (so the frame is left-handed).
World frame (owc): metres, right-handed (x right, y up, angles counter-clockwise, radians in
[-pi, pi)), origin at the centre of the field. The simulator's world is the square
[-L, L]^2 m with L = EnvConfig.field_half_size (1.0 by default); the rig's field is a
90 cm x 60 cm rectangle of mat, so by default world = physical metres and the field occupies
[-0.45, 0.45] x [-0.30, 0.30] m inside the sim's square. Set `world_scale` to stretch it
(uniformly, so angles are kept), e.g. world_scale = 1 / 0.45 maps the long side onto [-1, 1].

  world_x = world_scale * (mat_x - centre_x) / units_per_metre
  world_y = world_scale * (centre_y - mat_y) / units_per_metre        (y flips)
  heading = -radians(mat_angle)                                        (clockwise -> ccw)

units_per_metre: the toio COLLECTION mat is 410 units for 56 cm of print, i.e. about 732 units/m
(1.37 mm per unit); measure yours and set it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

TOIO_UNITS_PER_METRE = 410.0 / 0.56


def wrap_angle(a: float) -> float:
    """Radians into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class MatFrame:
    origin_x: float = 45.0          # mat units: the field's top-left corner on the mat
    origin_y: float = 45.0
    field_width_m: float = 0.90     # physical field, metres
    field_height_m: float = 0.60
    units_per_metre: float = TOIO_UNITS_PER_METRE
    world_scale: float = 1.0        # world metres per physical metre (uniform)

    def __post_init__(self) -> None:
        for name in ("field_width_m", "field_height_m", "units_per_metre", "world_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MatFrame.{name}={value!r} must be a finite number > 0")
        for name in ("origin_x", "origin_y"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"MatFrame.{name} must be finite")
        x1 = self.origin_x + self.field_width_m * self.units_per_metre
        y1 = self.origin_y + self.field_height_m * self.units_per_metre
        if self.origin_x < 0 or self.origin_y < 0 or x1 > 0xFFFF or y1 > 0xFFFF:
            raise ValueError(f"MatFrame: field spans mat ({self.origin_x}, {self.origin_y})-"
                             f"({x1:.0f}, {y1:.0f}), outside the u16 mat coordinates")

    @property
    def centre(self) -> Tuple[float, float]:
        """Mat units of the world origin (the centre of the field)."""
        return (self.origin_x + 0.5 * self.field_width_m * self.units_per_metre,
                self.origin_y + 0.5 * self.field_height_m * self.units_per_metre)

    @property
    def world_half_extent(self) -> Tuple[float, float]:
        """Half width and half height of the field in world metres."""
        return (0.5 * self.field_width_m * self.world_scale,
                0.5 * self.field_height_m * self.world_scale)

    def fits_sim_field(self, field_half_size: float) -> bool:
        """True when the whole field lies in the simulator's [-L, L]^2 world."""
        hx, hy = self.world_half_extent
        return hx <= field_half_size + 1e-9 and hy <= field_half_size + 1e-9

    @property
    def _k(self) -> float:
        return self.world_scale / self.units_per_metre  # world metres per mat unit

    def mat_to_world(self, x: float, y: float, angle_deg: float) -> Tuple[float, float, float]:
        """Mat (units, units, degrees clockwise) -> world (m, m, rad ccw in [-pi, pi))."""
        cx, cy = self.centre
        return ((x - cx) * self._k, (cy - y) * self._k, wrap_angle(-math.radians(angle_deg)))

    def world_to_mat(self, x: float, y: float, heading: float) -> Tuple[float, float, float]:
        """World (m, m, rad) -> mat (units, units, degrees in [0, 360)); not rounded."""
        cx, cy = self.centre
        return (cx + x / self._k, cy - y / self._k, math.degrees(-heading) % 360.0)

    def metres_to_units(self, distance: float) -> float:
        """A world distance (m) as mat units."""
        return distance / self._k

    def contains_world(self, x: float, y: float, margin: float = 0.0) -> bool:
        hx, hy = self.world_half_extent
        return abs(x) <= hx - margin and abs(y) <= hy - margin

    def clamp_world(self, x: float, y: float, margin: float = 0.0) -> Tuple[float, float]:
        """Clip a world point into the field (less margin m): targets never leave the mat."""
        hx, hy = self.world_half_extent
        hx, hy = max(hx - margin, 0.0), max(hy - margin, 0.0)
        return min(max(x, -hx), hx), min(max(y, -hy), hy)
