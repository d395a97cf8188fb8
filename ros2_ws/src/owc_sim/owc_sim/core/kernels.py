"""Numba kernels for the hot path on CPU (measured: ~30x faster than the torch reference at
B = 1024, and far less per-call overhead at B = 1). Used when numba imports and the device is
CPU; ``camera.py`` / ``world.py`` hold the torch reference the tests compare against.

Every kernel works env by env, so an env's result never depends on the batch it sits in.
The camera paints each entity only over the pixels its angular extent can cover, then tests
those rays exactly (same quadratic as the torch reference), nearest hit wins.
"""
from __future__ import annotations

import math

import numpy as np

try:  # optional dependency: the torch reference runs without it
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is in the bench/dev requirements
    HAVE_NUMBA = False

    def njit(*_a, **_k):  # type: ignore[misc]
        return lambda f: f


@njit(cache=True, fastmath=False)
def sense_kernel(agent_pos, view_dir, ent_pos, radius, palette, fov, width,
                 hit, scan, topo):
    """agent_pos [B,A,2], view_dir [B,A], ent_pos [B,E,2], radius [E], palette [E,3]
    -> hit [B,A,W] int64 (E = background), scan [B,A,W,3], topo [B,A,E] (outputs, in place)."""
    n_b, n_a = view_dir.shape
    n_e = radius.shape[0]
    step = fov / width
    # Pixel rays by rotating fixed offsets: 4 flops per pixel instead of two trig calls.
    co = np.empty(width)
    so = np.empty(width)
    for k in range(width):
        co[k] = math.cos(fov / 2 - (k + 0.5) * step)
        so[k] = math.sin(fov / 2 - (k + 0.5) * step)
    ux = np.empty(width)
    uy = np.empty(width)
    zbuf = np.empty(width)
    for b in range(n_b):
        for i in range(n_a):
            px, py, d = agent_pos[b, i, 0], agent_pos[b, i, 1], view_dir[b, i]
            cd, sd = math.cos(d), math.sin(d)
            for k in range(width):
                ux[k] = cd * co[k] - sd * so[k]
                uy[k] = sd * co[k] + cd * so[k]
                zbuf[k] = np.inf
                hit[b, i, k] = n_e
            for m in range(n_e):
                topo[b, i, m] = 0.0
                wx, wy = ent_pos[b, m, 0] - px, ent_pos[b, m, 1] - py
                d2 = wx * wx + wy * wy
                r2 = radius[m] * radius[m]
                if d2 <= r2:  # disc under the camera (or the agent itself)
                    continue
                rel = math.atan2(wy, wx) - d
                rel = (rel + math.pi) % (2 * math.pi) - math.pi
                half = math.asin(min(1.0, radius[m] / math.sqrt(d2)))
                wrap = fov / 2 + half + abs(rel) > math.pi  # extent may cross the back
                for shift in (0.0, -2 * math.pi, 2 * math.pi):
                    if shift != 0.0 and not wrap:
                        break
                    lo = (fov / 2 - (rel + shift) - half) / step - 0.5
                    hi = (fov / 2 - (rel + shift) + half) / step - 0.5
                    k0 = max(0, int(math.floor(lo)) - 1)
                    k1 = min(width - 1, int(math.ceil(hi)) + 1)
                    for k in range(k0, k1 + 1):
                        t_ca = ux[k] * wx + uy[k] * wy
                        disc = t_ca * t_ca + (r2 - d2)
                        if disc < 0.0:
                            continue
                        t = t_ca - math.sqrt(disc)
                        if t > 0.0 and t < zbuf[k]:
                            zbuf[k] = t
                            hit[b, i, k] = m
            for k in range(width):
                m = hit[b, i, k]
                if m < n_e:
                    topo[b, i, m] = 1.0
                    for c in range(3):
                        scan[b, i, k, c] = palette[m, c]
                else:
                    for c in range(3):
                        scan[b, i, k, c] = 0.0


@njit(cache=True)
def owc_kernel(agent_pos, view_dir, ent_pos, radius, can_comm, cos_half, max_range2, heard):
    """OWC links as camera.owc_links(mode="owc") without BER -> heard [B,A,A] bool in place."""
    n_b, n_a = view_dir.shape
    n_e = radius.shape[0]
    for b in range(n_b):
        for i in range(n_a):
            px, py = agent_pos[b, i, 0], agent_pos[b, i, 1]
            hx, hy = math.cos(view_dir[b, i]), math.sin(view_dir[b, i])
            for j in range(n_a):
                if i == j:
                    heard[b, i, j] = True
                    continue
                heard[b, i, j] = False
                if not (can_comm[i] and can_comm[j]):
                    continue
                sx, sy = agent_pos[b, j, 0] - px, agent_pos[b, j, 1] - py
                len2 = sx * sx + sy * sy
                if sx * hx + sy * hy < math.sqrt(len2) * cos_half - 1e-9 or len2 > max_range2:
                    continue
                ok = True
                for m in range(n_e):
                    r2 = radius[m] * radius[m]
                    wx, wy = ent_pos[b, m, 0] - px, ent_pos[b, m, 1] - py
                    vx, vy = ent_pos[b, m, 0] - agent_pos[b, j, 0], ent_pos[b, m, 1] - agent_pos[b, j, 1]
                    if wx * wx + wy * wy <= r2 or vx * vx + vy * vy <= r2:
                        continue  # under Rx or under Tx
                    f = (wx * sx + wy * sy) / max(len2, 1e-12)
                    f = min(1.0, max(0.0, f))
                    dx, dy = wx - f * sx, wy - f * sy
                    if dx * dx + dy * dy < r2:
                        ok = False
                        break
                heard[b, i, j] = ok


@njit(cache=True)
def contact_kernel(pos, n_agents, radius, pair, push, iterations, half_size):
    """Jacobi overlap resolution of agents (pos [B,E,2] in place), as World.resolve_contacts."""
    n_b, n_e = pos.shape[0], pos.shape[1]
    shift = np.empty((n_agents, 2))
    for b in range(n_b):
        for _ in range(iterations):
            for i in range(n_agents):
                sx, sy = 0.0, 0.0
                for m in range(n_e):
                    if not pair[i, m]:
                        continue
                    dx, dy = pos[b, i, 0] - pos[b, m, 0], pos[b, i, 1] - pos[b, m, 1]
                    dist = math.sqrt(dx * dx + dy * dy)
                    depth = radius[i] + radius[m] - dist
                    if depth <= 0.0:
                        continue
                    if dist > 1e-9:
                        sx += push[i, m] * depth * dx / dist
                        sy += push[i, m] * depth * dy / dist
                    else:
                        sx += push[i, m] * depth
                shift[i, 0], shift[i, 1] = sx, sy
            for i in range(n_agents):
                for c in range(2):
                    pos[b, i, c] = min(half_size, max(-half_size, pos[b, i, c] + shift[i, c]))


@njit(cache=True)
def overlap_kernel(pos, n_agents, radius, pair, contact):
    """contact [B,A,E] bool: agent i overlaps entity m (pair mask applied)."""
    n_b, n_e = pos.shape[0], pos.shape[1]
    for b in range(n_b):
        for i in range(n_agents):
            for m in range(n_e):
                dx, dy = pos[b, i, 0] - pos[b, m, 0], pos[b, i, 1] - pos[b, m, 1]
                rs = radius[i] + radius[m]
                contact[b, i, m] = pair[i, m] and dx * dx + dy * dy < rs * rs
