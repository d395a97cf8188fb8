"""Camera (1D RGB line scan by ray casting), visibility and the OWC optical channel.

All functions are pure and batched: entities are circles, agents are entities 0..A-1.
Hot path is elementwise over [B, A, W, E]; there is no Python loop over batch or entities.
Elementwise arithmetic (not matmul) is used on purpose: each env's numbers are then identical
whether it is stepped alone or inside a batch (a test checks this bit for bit).
"""
from __future__ import annotations

import math
from typing import Optional

import torch

BACKGROUND = (0.0, 0.0, 0.0)  # black


def pixel_angles(view_dir: torch.Tensor, fov: float, width: int) -> torch.Tensor:
    """Ray angle of every pixel, rad: d + fov/2 - (k + 0.5) fov / W (k = 0 is leftmost).

    view_dir: [B, A] rad -> [B, A, W] rad.
    """
    k = torch.arange(width, dtype=view_dir.dtype, device=view_dir.device)
    offsets = fov / 2 - (k + 0.5) * (fov / width)  # [W] rad
    return view_dir[..., None] + offsets


def inside_mask(agent_pos: torch.Tensor, ent_pos: torch.Tensor,
                radius: torch.Tensor) -> torch.Tensor:
    """[B, A, E] bool: agent i's centre lies in entity m's disc (always true for m == i).

    Such an entity is "under" the camera (a robot parked on a landmark) and neither shows in
    the scan nor blocks light; this also removes the agent itself.
    """
    w = ent_pos[:, None, :, :] - agent_pos[:, :, None, :]  # [B, A, E, 2] m
    return (w * w).sum(-1) <= radius * radius


def cast_rays(agent_pos: torch.Tensor, view_dir: torch.Tensor, ent_pos: torch.Tensor,
              radius: torch.Tensor, fov: float, width: int) -> torch.Tensor:
    """Index of the nearest entity each pixel's ray hits, E for background.

    agent_pos [B, A, 2] m, view_dir [B, A] rad, ent_pos [B, E, 2] m, radius [E] m
    -> hit [B, A, W] long.
    """
    n_ent = ent_pos.shape[1]
    ang = pixel_angles(view_dir, fov, width)  # [B, A, W]
    ux, uy = torch.cos(ang)[..., None], torch.sin(ang)[..., None]  # [B, A, W, 1]
    w = ent_pos[:, None, :, :] - agent_pos[:, :, None, :]  # [B, A, E, 2] m
    dist2 = (w * w).sum(-1)  # [B, A, E] m^2
    r2 = radius * radius
    # r^2 - |w|^2, or -inf for discs containing the camera: no real root, so never hit.
    c = torch.where(dist2 <= r2, torch.full_like(dist2, -math.inf), r2 - dist2)
    t_ca = ux * w[:, :, None, :, 0] + uy * w[:, :, None, :, 1]  # [B, A, W, E] m along ray
    t = t_ca - torch.sqrt(t_ca * t_ca + c[:, :, None, :])  # NaN where the ray misses
    t = torch.where(t > 0, t, torch.full_like(t, math.inf))  # behind camera or miss
    tmin, idx = t.min(-1)  # [B, A, W]
    return torch.where(torch.isinf(tmin), torch.full_like(idx, n_ent), idx)


def scans_from_hits(hit: torch.Tensor, palette: torch.Tensor) -> torch.Tensor:
    """hit [B, A, W] long, palette [E, 3] -> scan [B, A, W, 3] RGB in [0, 1] (a uint8 palette,
    ``palette_uint8``, gives a uint8 scan in 0..255).
    """
    ext = torch.cat([palette, palette.new_tensor([BACKGROUND])], 0)  # [E + 1, 3]
    return ext[hit]


def palette_uint8(palette: torch.Tensor) -> torch.Tensor:
    """The palette [E, 3] in [0, 1] as uint8 0..255 (exact: every colour is k/255)."""
    return torch.round(palette * 255).to(torch.uint8)


def topology_from_hits(hit: torch.Tensor, n_ent: int) -> torch.Tensor:
    """S_i from pixel hits: [B, A, W] long -> [B, A, E] float (1 = at least one pixel)."""
    out = torch.zeros(*hit.shape[:-1], n_ent + 1, dtype=torch.float32, device=hit.device)
    out.scatter_(-1, hit, 1.0)
    return out[..., :n_ent]


def topology_from_scan(scan: torch.Tensor, palette: torch.Tensor) -> torch.Tensor:
    """S from a scan alone: scan [..., W, 3] in [0, 1] (or uint8 0..255), palette [M, 3] in
    [0, 1] -> [..., M] float.

    Colours are compared after rounding to uint8 so that a scan that went through an 8-bit
    image (ROS sensor_msgs/Image) gives the same answer as the float scan. Numpy input works.
    """
    scan = torch.as_tensor(scan)
    palette = torch.as_tensor(palette, dtype=torch.float32, device=scan.device)
    if scan.dtype == torch.uint8:
        s8 = scan.to(torch.int64)
    else:
        s8 = torch.round(scan.to(torch.float32) * 255).to(torch.int64)  # [..., W, 3]
    p8 = torch.round(palette * 255).to(torch.int64)  # [M, 3]
    code_s = (s8[..., 0] * 256 + s8[..., 1]) * 256 + s8[..., 2]  # [..., W]
    code_p = (p8[:, 0] * 256 + p8[:, 1]) * 256 + p8[:, 2]  # [M]
    return (code_s[..., :, None] == code_p).any(-2).to(torch.float32)


def owc_links(agent_pos: torch.Tensor, view_dir: torch.Tensor, ent_pos: torch.Tensor,
              radius: torch.Tensor, can_comm: torch.Tensor, mode: str, rx_fov: float,
              max_range: Optional[float] = None, ber: float = 0.0, frame_bits: int = 128,
              generator: Optional[torch.Generator] = None) -> torch.Tensor:
    """heard [B, A, A] bool: heard[b, i, j] = i receives j's frame this step (diagonal True).

    "full": every communicating pair; "none": diagonal only; "owc": j inside i's receiver FOV
    and the segment i -> j crosses no other entity (discs under either end are ignored), then
    optionally within max_range (m) and surviving the bit-error rate (any bit error drops it).
    can_comm [A] bool: adversaries neither send nor receive.
    """
    n_b, n_a = agent_pos.shape[:2]
    eye = torch.eye(n_a, dtype=torch.bool, device=agent_pos.device)
    pair = can_comm[:, None] & can_comm[None, :]  # [A, A]
    if mode == "none":
        return eye.expand(n_b, n_a, n_a).clone()
    if mode == "full":
        return (pair | eye).expand(n_b, n_a, n_a).clone()
    w = ent_pos[:, None, :, :] - agent_pos[:, :, None, :]  # [B, A(i), E, 2] m, i -> entity
    seg = w[:, :, :n_a, :]  # [B, A(i), A(j), 2] m, i -> j
    len2 = (seg * seg).sum(-1)  # [B, A, A] m^2
    heading = torch.stack([torch.cos(view_dir), torch.sin(view_dir)], -1)  # [B, A, 2]
    along = (seg * heading[:, :, None, :]).sum(-1)  # [B, A, A] m, projection on i's axis
    in_fov = along >= torch.sqrt(len2) * math.cos(rx_fov / 2) - 1e-9
    # Closest point of segment i->j to each entity centre: blocked if inside that disc.
    proj = (w[:, :, None, :, 0] * seg[..., None, 0] + w[:, :, None, :, 1] * seg[..., None, 1])
    frac = (proj / len2.clamp_min(1e-12)[..., None]).clamp(0.0, 1.0)  # [B, A, A, E]
    dx = w[:, :, None, :, 0] - frac * seg[..., None, 0]
    dy = w[:, :, None, :, 1] - frac * seg[..., None, 1]
    inside = (w * w).sum(-1) <= radius * radius  # [B, A, E]
    ignore = inside[:, :, None, :] | inside[:, None, :, :]  # under Rx or under Tx
    blocked = ((dx * dx + dy * dy < radius * radius) & ~ignore).any(-1)  # [B, A, A]
    heard = in_fov & ~blocked & pair
    if max_range is not None:
        heard &= len2 <= max_range * max_range
    if ber > 0.0:
        p_ok = (1.0 - ber) ** frame_bits
        draw = torch.rand(n_b, n_a, n_a, generator=generator, device=agent_pos.device)
        heard &= draw < p_ok
    return heard | eye
