"""Numba kernels for the hot path on CPU. Used when numba imports and the device is CPU;
``camera.py`` / ``world.py`` / ``scenarios.py`` hold the torch reference the tests compare against.

Two layers:

- per-env helpers (``_overlap_env``, ``_contact_env``, ``_sense_env``, ``_owc_env``): the
  arithmetic, written once;
- batched kernels built from them: the separate ones (``sense_kernel``, ``owc_kernel``,
  ``contact_kernel``, ``overlap_kernel``; used by ``World`` and by the env's unfused numba
  path) and the fused ones (``step_kernel``, ``reset_kernel``) that do a whole env step or
  reset (kinematics, contacts, rewards/info, camera, OWC links, history) in one call, writing
  into caller-owned output arrays (see ``fast.py``).

Every kernel works env by env, so an env's result never depends on the batch it sits in.
The camera paints each entity only over the pixels its angular extent can cover, then tests
those rays exactly (same quadratic as the torch reference), nearest hit wins.
Float32 state is computed in float32 where the torch reference does (kinematics, rewards), so
the fused step reproduces the unfused numba path bit for bit (tests/test_sim_fast.py).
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

# task / comm codes of the fused kernels
TASK_CODE = {"simple_spread": 0, "predator_prey": 1, "keep_away": 2}
COMM_CODE = {"full": 0, "owc": 1, "none": 2}


# -- per-env helpers ------------------------------------------------------------------------
@njit(cache=True)
def pixel_offsets(fov, width, co, so):
    """cos / sin of each pixel's angle offset from the view direction (co, so [W] float64)."""
    step = fov / width
    for k in range(width):
        co[k] = math.cos(fov / 2 - (k + 0.5) * step)
        so[k] = math.sin(fov / 2 - (k + 0.5) * step)


@njit(cache=True)
def _sense_env(pos, view_dir, ent_pos, radius, palette, fov, width, co, so, ux, uy, zbuf,
               hit, scan, topo):
    """One env: pos [>=A,2] agents, view_dir [A], ent_pos [E,2] -> hit [A,W], scan [A,W,3],
    topo [A,E] (in place). ux, uy, zbuf [W] scratch."""
    n_a = view_dir.shape[0]
    n_e = radius.shape[0]
    step = fov / width
    # FOV < 180 deg: every pixel ray lies in the wedge between the two FOV edges, so a disc
    # wholly outside one edge's half-plane (by > 1e-6 m) can hit no pixel: skip its trig.
    cull = fov < math.pi
    ce, se = math.cos(fov / 2), math.sin(fov / 2)
    for i in range(n_a):
        px, py, d = pos[i, 0], pos[i, 1], view_dir[i]
        cd, sd = math.cos(d), math.sin(d)
        for k in range(width):
            ux[k] = cd * co[k] - sd * so[k]
            uy[k] = sd * co[k] + cd * so[k]
            zbuf[k] = np.inf
            hit[i, k] = n_e
        for m in range(n_e):
            topo[i, m] = 0.0
            wx, wy = ent_pos[m, 0] - px, ent_pos[m, 1] - py
            d2 = wx * wx + wy * wy
            r2 = radius[m] * radius[m]
            if d2 <= r2:  # disc under the camera (or the agent itself)
                continue
            if cull:
                fx, fy = cd * wx + sd * wy, cd * wy - sd * wx  # camera frame: forward, left
                if fy * ce - fx * se > radius[m] + 1e-6 or -fy * ce - fx * se > radius[m] + 1e-6:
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
                        hit[i, k] = m
        for k in range(width):
            m = hit[i, k]
            if m < n_e:
                topo[i, m] = 1.0
                for c in range(3):
                    scan[i, k, c] = palette[m, c]
            else:
                for c in range(3):
                    scan[i, k, c] = 0.0


@njit(cache=True)
def _owc_env(pos, view_dir, ent_pos, radius, can_comm, cos_half, max_range2, heard):
    """One env: OWC links as camera.owc_links(mode="owc") without BER -> heard [A,A]."""
    n_a = view_dir.shape[0]
    n_e = radius.shape[0]
    for i in range(n_a):
        px, py = pos[i, 0], pos[i, 1]
        hx, hy = math.cos(view_dir[i]), math.sin(view_dir[i])
        for j in range(n_a):
            if i == j:
                heard[i, j] = True
                continue
            heard[i, j] = False
            if not (can_comm[i] and can_comm[j]):
                continue
            sx, sy = pos[j, 0] - px, pos[j, 1] - py
            len2 = sx * sx + sy * sy
            if sx * hx + sy * hy < math.sqrt(len2) * cos_half - 1e-9 or len2 > max_range2:
                continue
            ok = True
            for m in range(n_e):
                r2 = radius[m] * radius[m]
                wx, wy = ent_pos[m, 0] - px, ent_pos[m, 1] - py
                vx, vy = ent_pos[m, 0] - pos[j, 0], ent_pos[m, 1] - pos[j, 1]
                if wx * wx + wy * wy <= r2 or vx * vx + vy * vy <= r2:
                    continue  # under Rx or under Tx
                f = (wx * sx + wy * sy) / max(len2, 1e-12)
                f = min(1.0, max(0.0, f))
                dx, dy = wx - f * sx, wy - f * sy
                if dx * dx + dy * dy < r2:
                    ok = False
                    break
            heard[i, j] = ok


@njit(cache=True)
def _contact_env(pos, n_agents, radius, pair, push, iterations, half_size, shift):
    """One env: Jacobi overlap resolution of agents (pos [E,2] in place), shift [A,2] scratch.
    Agents are clamped into the field after every pass (and once with 0 passes, as the torch
    reference World.resolve_contacts does)."""
    n_e = pos.shape[0]
    for _ in range(iterations):
        for i in range(n_agents):
            sx, sy = 0.0, 0.0
            for m in range(n_e):
                if not pair[i, m]:
                    continue
                dx, dy = pos[i, 0] - pos[m, 0], pos[i, 1] - pos[m, 1]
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
                pos[i, c] = min(half_size, max(-half_size, pos[i, c] + shift[i, c]))
    if iterations == 0:
        for i in range(n_agents):
            for c in range(2):
                pos[i, c] = min(half_size, max(-half_size, pos[i, c]))


@njit(cache=True)
def _overlap_env(pos, n_agents, radius, pair, contact):
    """One env: contact [A,E] bool = agent i overlaps entity m (pair mask applied)."""
    n_e = pos.shape[0]
    for i in range(n_agents):
        for m in range(n_e):
            dx, dy = pos[i, 0] - pos[m, 0], pos[i, 1] - pos[m, 1]
            rs = radius[i] + radius[m]
            contact[i, m] = pair[i, m] and dx * dx + dy * dy < rs * rs


# -- separate batched kernels (World / unfused numba path) ------------------------------------
@njit(cache=True)
def sense_kernel(agent_pos, view_dir, ent_pos, radius, palette, fov, width,
                 hit, scan, topo):
    """agent_pos [B,A,2], view_dir [B,A], ent_pos [B,E,2], radius [E], palette [E,3]
    -> hit [B,A,W] int64 (E = background), scan [B,A,W,3], topo [B,A,E] (outputs, in place)."""
    n_b = view_dir.shape[0]
    co = np.empty(width)
    so = np.empty(width)
    pixel_offsets(fov, width, co, so)
    ux = np.empty(width)
    uy = np.empty(width)
    zbuf = np.empty(width)
    for b in range(n_b):
        _sense_env(agent_pos[b], view_dir[b], ent_pos[b], radius, palette, fov, width, co, so,
                   ux, uy, zbuf, hit[b], scan[b], topo[b])


@njit(cache=True)
def owc_kernel(agent_pos, view_dir, ent_pos, radius, can_comm, cos_half, max_range2, heard):
    """OWC links as camera.owc_links(mode="owc") without BER -> heard [B,A,A] bool in place."""
    for b in range(view_dir.shape[0]):
        _owc_env(agent_pos[b], view_dir[b], ent_pos[b], radius, can_comm, cos_half, max_range2,
                 heard[b])


@njit(cache=True)
def contact_kernel(pos, n_agents, radius, pair, push, iterations, half_size):
    """Jacobi overlap resolution of agents (pos [B,E,2] in place), as World.resolve_contacts."""
    shift = np.empty((n_agents, 2))
    for b in range(pos.shape[0]):
        _contact_env(pos[b], n_agents, radius, pair, push, iterations, half_size, shift)


@njit(cache=True)
def overlap_kernel(pos, n_agents, radius, pair, contact):
    """contact [B,A,E] bool: agent i overlaps entity m (pair mask applied)."""
    for b in range(pos.shape[0]):
        _overlap_env(pos[b], n_agents, radius, pair, contact[b])


# -- fused kernels (fast.py) -------------------------------------------------------------------
PI32 = np.float32(math.pi)
TWO_PI32 = np.float32(2 * math.pi)


@njit(cache=True)
def _copy_state(b, pos_i, pos_o, dir_i, dir_o, steps_i, steps_o, cont_i, cont_o, ever_i, ever_o):
    for e in range(pos_i.shape[1]):
        pos_o[b, e, 0] = pos_i[b, e, 0]
        pos_o[b, e, 1] = pos_i[b, e, 1]
    for i in range(dir_i.shape[1]):
        dir_o[b, i] = dir_i[b, i]
        for m in range(cont_i.shape[2]):
            cont_o[b, i, m] = cont_i[b, i, m]
    steps_o[b] = steps_i[b]
    ever_o[b] = ever_i[b]


@njit(cache=True)
def _observe_env(b, mode, pos, vdir, radius, palette, can_comm, co, so, ipar, fpar, f32par,
                 draw, ux, uy, zbuf, hits, h_scans, h_topo, h_heard, h_cpos, h_cdir, pk,
                 o_scans, o_pos, o_dir, o_stopo, o_topo, o_heard, o_cpos, o_cdir, kk):
    """Camera, links, frame and history of env b (pos [E,2], vdir [A] its state).
    mode 0: push (drop the oldest slot of h_*[pk]), 1: fill (T copies of the new frame),
    2: keep (history slots copied unchanged from h_*[pk]; only pos/dir/S are new)."""
    n_a = vdir.shape[0]
    n_e = radius.shape[0]
    n_t = o_scans.shape[3]
    width = o_scans.shape[4]
    tl = n_t - 1
    comm = ipar[1]
    stopo = o_stopo[kk, b]
    _sense_env(pos, vdir, pos, radius, palette, fpar[0], width, co, so, ux, uy, zbuf,
               hits[b], o_scans[kk, b, :, tl], stopo)
    heard = o_heard[kk, b, :, tl]
    if comm == 1:
        _owc_env(pos, vdir, pos, radius, can_comm, fpar[1], fpar[2], heard)
        if draw.shape[0] > 0:
            p_ok = f32par[1]
            for i in range(n_a):
                for j in range(n_a):
                    if i != j:
                        heard[i, j] = heard[i, j] and draw[b, i, j] < p_ok
    else:
        for i in range(n_a):
            for j in range(n_a):
                heard[i, j] = i == j or (comm == 0 and can_comm[i] and can_comm[j])
    one, zero = np.float32(1.0), np.float32(0.0)
    for i in range(n_a):
        o_pos[kk, b, i, 0] = pos[i, 0]
        o_pos[kk, b, i, 1] = pos[i, 1]
        o_dir[kk, b, i] = vdir[i]
        for j in range(n_a):
            h = one if heard[i, j] else zero
            for m in range(n_e):
                o_topo[kk, b, i, tl, j, m] = h * stopo[j, m]
            if i == j:  # own row exact, others as their beacon carried them
                o_cpos[kk, b, i, tl, j, 0] = h * pos[j, 0]
                o_cpos[kk, b, i, tl, j, 1] = h * pos[j, 1]
                o_cdir[kk, b, i, tl, j] = h * vdir[j]
            else:
                o_cpos[kk, b, i, tl, j, 0] = h * _q_mm(pos[j, 0])
                o_cpos[kk, b, i, tl, j, 1] = h * _q_mm(pos[j, 1])
                o_cdir[kk, b, i, tl, j] = h * _q_angle(vdir[j])
    for i in range(n_a):  # history slots as flat runs (slot t of agent i is contiguous)
        for out, hist in ((o_scans[kk, b, i].reshape(-1), h_scans[pk, b, i].reshape(-1)),
                          (o_cpos[kk, b, i].reshape(-1), h_cpos[pk, b, i].reshape(-1))):
            _slots(out, hist, mode, n_t)
        _slots(o_topo[kk, b, i].reshape(-1), h_topo[pk, b, i].reshape(-1), mode, n_t)
        _slots(o_heard[kk, b, i].reshape(-1), h_heard[pk, b, i].reshape(-1), mode, n_t)
        _slots(o_cdir[kk, b, i].reshape(-1), h_cdir[pk, b, i].reshape(-1), mode, n_t)


@njit(cache=True)
def _q_mm(x):
    """observation.quantize_message for one coordinate (float64, round half to even)."""
    return np.float32(round(np.float64(x) * 1000.0) / 1000.0)


@njit(cache=True)
def _q_angle(d):
    """observation.quantize_message for one view direction."""
    unit = math.pi / 32768.0
    wrapped = (np.float64(d) + math.pi) % (2.0 * math.pi) - math.pi
    units = (round(wrapped / unit) + 32768) % 65536 - 32768
    return np.float32(units * unit)


@njit(cache=True)
def _slots(out, hist, mode, n_t):
    """out, hist: T slots of one agent, flat. The newest slot of out is written already.
    mode 0: slots 0..T-2 <- hist slots 1..T-1; 1: every slot <- out's newest; 2: out <- hist."""
    n = out.shape[0] // n_t
    tl = n_t - 1
    if mode == 0:
        for q in range(tl * n):
            out[q] = hist[n + q]
    elif mode == 1:
        for t in range(tl):
            for q in range(n):
                out[t * n + q] = out[tl * n + q]
    else:
        for q in range(n_t * n):
            out[q] = hist[q]


@njit(cache=True)
def _reward_env(task, pos, contact, n_a, thr, ever, rew):
    """Reward [A] of the step just taken and the info of env b -> (ever, f, f2, flag)."""
    n_e = pos.shape[0]
    if task == 0:  # simple_spread: eq. (1) shared, minus own contacts with other agents
        dsum = np.float32(0.0)
        cnt = 0
        for m in range(n_a, n_e):
            best = np.float32(np.inf)
            for i in range(n_a):
                dx, dy = pos[m, 0] - pos[i, 0], pos[m, 1] - pos[i, 1]
                d = np.float32(math.sqrt(np.float32(dx * dx + dy * dy)))
                if d < best:
                    best = d
            dsum = np.float32(dsum + best)
            if best < thr:
                cnt += 1
        team = -dsum
        for i in range(n_a):
            c = 0
            for j in range(n_a):
                if contact[i, j]:
                    c += 1
            rew[i] = team - np.float32(c)
        n_l = n_e - n_a
        cov = np.float32(cnt) / np.float32(n_l) if n_l > 0 else np.float32(np.nan)
        return ever, cov, dsum, False
    n = n_a - 1
    if task == 1:  # predator_prey: +-10 per good agent touching the adversary
        c = 0
        for i in range(n):
            if contact[i, n]:
                c += 1
        catches = np.float32(10.0) * np.float32(c)
        for i in range(n):
            rew[i] = catches
        rew[n] = -catches
        ever = ever or c > 0
        return ever, np.float32(1.0) if ever else np.float32(0.0), np.float32(0.0), ever
    # keep_away: target is entity n + 1
    good = np.float32(np.inf)
    adv = np.float32(0.0)
    for i in range(n + 1):
        dx, dy = pos[i, 0] - pos[n + 1, 0], pos[i, 1] - pos[n + 1, 1]
        d = np.float32(math.sqrt(np.float32(dx * dx + dy * dy)))
        if i < n:
            if d < good:
                good = d
        else:
            adv = d
    team = adv - good
    for i in range(n):
        rew[i] = team
    rew[n] = -adv
    ever = ever or adv < thr
    return ever, np.float32(0.0) if ever else np.float32(1.0), np.float32(0.0), ever


@njit(cache=True)
def step_kernel(action, pos_i, pos_o, dir_i, dir_o, steps_i, steps_o, cont_i, cont_o,
                ever_i, ever_o, radius, pair, push, palette, max_dist, can_comm, co, so,
                ipar, fpar, f32par, h_scans, h_topo, h_heard, h_cpos, h_cdir, pk, fill_all,
                o_scans, o_pos, o_dir, o_stopo, o_topo, o_heard, o_cpos, o_cdir, o_rew,
                o_done, o_f, o_f2, o_b, kk, hits, draw):
    """One env step of every env (BatchedEnv.step on the unfused numba path, fused):
    action [B,A,2]; state *_i -> *_o (may be the same arrays); outputs at index kk of the
    o_* blocks; history from h_*[pk] (fill_all: no history yet, T copies)."""
    n_b, n_a = dir_i.shape
    width = o_scans.shape[4]
    task, iters, max_steps = ipar[0], ipar[2], ipar[3]
    half, thr = fpar[3], f32par[0]
    ux = np.empty(width)
    uy = np.empty(width)
    zbuf = np.empty(width)
    shift = np.empty((n_a, 2))
    mode = 1 if fill_all else 0
    for b in range(n_b):
        _copy_state(b, pos_i, pos_o, dir_i, dir_o, steps_i, steps_o, cont_i, cont_o, ever_i,
                    ever_o)
        pos = pos_o[b]
        for i in range(n_a):  # turn to theta (wrapped into [-pi, pi)), then move s
            x = action[b, i, 0] + PI32
            r = np.fmod(x, TWO_PI32)
            if r < 0:
                r += TWO_PI32
            theta = np.float32(r - PI32)
            s = action[b, i, 1]
            if s < 0:
                s = np.float32(0.0)
            if s > max_dist[i]:
                s = max_dist[i]
            dir_o[b, i] = theta
            pos[i, 0] = pos[i, 0] + np.float32(np.float32(math.cos(theta)) * s)
            pos[i, 1] = pos[i, 1] + np.float32(np.float32(math.sin(theta)) * s)
        _overlap_env(pos, n_a, radius, pair, cont_o[b])
        _contact_env(pos, n_a, radius, pair, push, iters, half, shift)
        steps_o[b] = steps_i[b] + 1
        ever, f, f2, flag = _reward_env(task, pos, cont_o[b], n_a, thr, ever_o[b],
                                        o_rew[kk, b])
        ever_o[b] = ever
        o_f[kk, b] = f
        o_f2[kk, b] = f2
        o_b[kk, b] = flag
        o_done[kk, b] = steps_o[b] >= max_steps
        _observe_env(b, mode, pos, dir_o[b], radius, palette, can_comm, co, so, ipar, fpar,
                     f32par, draw, ux, uy, zbuf, hits, h_scans, h_topo, h_heard, h_cpos,
                     h_cdir, pk, o_scans, o_pos, o_dir, o_stopo, o_topo, o_heard, o_cpos,
                     o_cdir, kk)


@njit(cache=True)
def reset_kernel(place, idx, u, lo, scale, pos_i, pos_o, dir_i, dir_o, steps_i, steps_o,
                 cont_i, cont_o, ever_i, ever_o, radius, pair, push, palette, can_comm, co, so,
                 ipar, fpar, f32par, mask, fill_all, h_scans, h_topo, h_heard, h_cpos, h_cdir,
                 pk, o_scans, o_pos, o_dir, o_stopo, o_topo, o_heard, o_cpos, o_cdir, kk, hits,
                 draw):
    """Reset of the envs in mask (BatchedEnv.reset / _after_reset on the numba path, fused).
    place: random placement of envs idx [n] from the uniform draws u (the scenario's order:
    agents [n,A,2], each fixed entity [n,2], view directions [n,A]; value lo + scale * u per
    entity, lo/scale [E + 1], last = view direction), then contact passes over those envs."""
    n_b, n_a = dir_i.shape
    n_e = pos_i.shape[1]
    width = o_scans.shape[4]
    iters, half = ipar[2], fpar[3]
    for b in range(n_b):
        _copy_state(b, pos_i, pos_o, dir_i, dir_o, steps_i, steps_o, cont_i, cont_o, ever_i,
                    ever_o)
    if place:
        n = idx.shape[0]
        for r in range(n):
            for i in range(n_a):
                for c in range(2):
                    pos_o[idx[r], i, c] = lo[i] + scale[i] * u[(r * n_a + i) * 2 + c]
        off = n * n_a * 2
        for m in range(n_a, n_e):
            for r in range(n):
                for c in range(2):
                    pos_o[idx[r], m, c] = lo[m] + scale[m] * u[off + r * 2 + c]
            off += n * 2
        for r in range(n):
            for i in range(n_a):
                dir_o[idx[r], i] = lo[n_e] + scale[n_e] * u[off + r * n_a + i]
        shift = np.empty((n_a, 2))
        for r in range(n):  # only the envs placed anew: the others must not move
            _contact_env(pos_o[idx[r]], n_a, radius, pair, push, iters, half, shift)
    ux = np.empty(width)
    uy = np.empty(width)
    zbuf = np.empty(width)
    for b in range(n_b):
        if mask[b]:
            steps_o[b] = 0
            ever_o[b] = False
            for i in range(n_a):
                for m in range(n_e):
                    cont_o[b, i, m] = False
        mode = 1 if (fill_all or mask[b]) else 2
        _observe_env(b, mode, pos_o[b], dir_o[b], radius, palette, can_comm, co, so, ipar,
                     fpar, f32par, draw, ux, uy, zbuf, hits, h_scans, h_topo, h_heard, h_cpos,
                     h_cdir, pk, o_scans, o_pos, o_dir, o_stopo, o_topo, o_heard, o_cpos,
                     o_cdir, kk)
