"""Numba kernels for the hot path on CPU. Used when numba imports and the device is CPU;
``camera.py`` / ``world.py`` / ``scenarios.py`` hold the torch reference the tests compare against.

Two layers:

- per-env helpers (``_overlap_env``, ``_contact_env``, ``_sense_env``, ``_owc_env``): the
  arithmetic, written once;
- batched kernels built from them: the separate ones (``sense_kernel``, ``owc_kernel``,
  ``contact_kernel``, ``overlap_kernel``; used by ``World`` and by the env's unfused numba
  path), and the fused ones (``step_kernel``, ``reset_kernel`` and their ``*_par`` versions
  over numba's threads) that do a whole env step or reset in one call (see ``fast.py``).

They share one file on purpose: numba's on-disk cache notices edits only in the file of the
function it compiled, so a helper edited in another file would leave stale machine code.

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
    import numba
    from numba import njit, prange
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is in the bench/dev requirements
    numba = None
    HAVE_NUMBA = False
    prange = range

    def njit(*_a, **_k):  # type: ignore[misc]
        return lambda f: f


def num_threads() -> int:
    """Threads the ``*_par`` kernels run on (numba.set_num_threads); 1 without numba."""
    return numba.get_num_threads() if HAVE_NUMBA else 1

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


@njit(cache=True, inline="always")
def _atan2(y, x):
    """atan2 to within 1.2e-5 rad (Abramowitz & Stegun 4.4.49 on [0, 1], then octants): only
    sets the pixel span a disc may cover, which gets ANGLE_SLACK of margin for it."""
    ax, ay = abs(x), abs(y)
    big, small = max(ax, ay), min(ax, ay)
    if big == 0.0:
        return 0.0
    a = small / big
    s = a * a
    r = a * (0.9998660 + s * (-0.3302995 + s * (0.1801410 + s * (-0.0851330 + s * 0.0208351))))
    if ay > ax:
        r = 0.5 * math.pi - r
    if x < 0.0:
        r = math.pi - r
    return -r if y < 0.0 else r


ANGLE_SLACK = 1e-4  # rad added to a disc's half-angle for _atan2's error (1.2e-5)


@njit(cache=True)
def _sense_env(pos, view_dir, ent_pos, radius, fov, width, co, so, zbuf, hit, topo):
    """One env: pos [>=A,2] agents, view_dir [A], ent_pos [E,2] -> hit [A,W] (E = nothing),
    topo [A,E] (in place); zbuf [W] scratch. The caller paints the scan from hit.

    Each disc is tested only over the pixels its angular extent can cover (plus one pixel
    and ANGLE_SLACK each side), with the torch reference's quadratic: t = t_ca - sqrt(disc)."""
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
            hit[i, k] = n_e
        for m in range(n_e):
            topo[i, m] = 0.0
        overwrote = False
        for m in range(n_e):
            wx, wy = ent_pos[m, 0] - px, ent_pos[m, 1] - py
            d2 = wx * wx + wy * wy
            r = radius[m]
            r2 = r * r
            if d2 <= r2:  # disc under the camera (or the agent itself)
                continue
            fx, fy = cd * wx + sd * wy, cd * wy - sd * wx  # camera frame: forward, left
            if cull and (fy * ce - fx * se > r + 1e-6 or -fy * ce - fx * se > r + 1e-6):
                continue
            rel = _atan2(fy, fx)  # bearing from the view direction, (-pi, pi]
            half = _atan2(r, math.sqrt(d2 - r2)) + ANGLE_SLACK  # asin(r / d) + slack
            wrap = fov / 2 + half + abs(rel) > math.pi  # extent may cross the back
            for si in range(3 if wrap else 1):
                shift = 0.0 if si == 0 else (-2 * math.pi if si == 1 else 2 * math.pi)
                lo = (fov / 2 - (rel + shift) - half) / step - 0.5
                hi = (fov / 2 - (rel + shift) + half) / step - 0.5
                k0 = max(0, int(math.floor(lo)) - 1)
                k1 = min(width - 1, int(math.ceil(hi)) + 1)
                for k in range(k0, k1 + 1):
                    t_ca = (cd * co[k] - sd * so[k]) * wx + (sd * co[k] + cd * so[k]) * wy
                    disc = t_ca * t_ca + (r2 - d2)
                    if disc < 0.0:
                        continue
                    if hit[i, k] < n_e:  # t < z <=> sqrt(disc) > t_ca - z: no sqrt to lose
                        gap = t_ca - zbuf[k]
                        if gap >= 0.0 and disc * (1.0 + 1e-9) <= gap * gap:
                            continue  # (the margin leaves near-ties to the exact test)
                    t = t_ca - math.sqrt(disc)
                    if t > 0.0 and (hit[i, k] == n_e or t < zbuf[k]):
                        overwrote = overwrote or hit[i, k] < n_e
                        zbuf[k] = t
                        hit[i, k] = m
                        topo[i, m] = 1.0
        if overwrote:  # a disc may have lost every pixel it had: count again
            for m in range(n_e):
                topo[i, m] = 0.0
            for k in range(width):
                if hit[i, k] < n_e:
                    topo[i, hit[i, k]] = 1.0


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
                d2, rs = dx * dx + dy * dy, radius[i] + radius[m]
                if d2 > rs * rs * 1.000001:  # clearly apart: skip the sqrt (the margin
                    continue                 # leaves the boundary to the exact test below)
                dist = math.sqrt(d2)
                depth = rs - dist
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


@njit(cache=True)
def _reward_env(task, pos, contact, n_a, thr, pen, ever, rew):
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
            rew[i] = np.float32(team - pen * np.float32(c))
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


# -- separate batched kernels (World / unfused numba path) ------------------------------------
@njit(cache=True)
def sense_kernel(agent_pos, view_dir, ent_pos, radius, palette, fov, width,
                 hit, scan, topo):
    """agent_pos [B,A,2], view_dir [B,A], ent_pos [B,E,2], radius [E], palette [E,3]
    -> hit [B,A,W] int64 (E = background), scan [B,A,W,3], topo [B,A,E] (outputs, in place)."""
    n_b = view_dir.shape[0]
    n_e = radius.shape[0]
    co = np.empty(width)
    so = np.empty(width)
    pixel_offsets(fov, width, co, so)
    zbuf = np.empty(width)
    for b in range(n_b):
        _sense_env(agent_pos[b], view_dir[b], ent_pos[b], radius, fov, width, co, so, zbuf,
                   hit[b], topo[b])
        for i in range(hit.shape[1]):
            for k in range(width):
                m = hit[b, i, k]
                for c in range(3):
                    scan[b, i, k, c] = palette[m, c] if m < n_e else 0.0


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
# A whole step or reset of every env in one call: kinematics, contacts, rewards/info, camera,
# OWC links and the T-step history of each env, written into caller-owned output blocks
# (outputs.OutputPool). They give the numbers of the unfused numba path bit for bit where no
# trig differs (tests/test_sim_fast.py).
#
# Argument groups (tuples, so the signatures stay readable):
#     st     (pos_i, pos_o, dir_i, dir_o, steps_i, steps_o, cont_i, cont_o, ever_i, ever_o):
#            state in -> state out (may be the same arrays)
#     consts (radius [E], pair [A,E], push [A,E], palette [E+1,3] (row E: background black),
#            max_dist [A], can_comm [A])
#     params (co [W], so [W], ipar int64 [task, comm, iterations, max_steps, T],
#            fpar float64 [fov, cos(rx_fov/2), max_range^2, field half size],
#            f32par float32 [cover threshold, frame success probability,
#                   collision penalty])
#     outs   the history fields (scans, topology, heard, comm_pos, comm_dir) of the output
#            block: flat 1-D views of C-contiguous [L, B, A, ...] ring buffers (L slots)
#     kk     the new observation is slots kk..kk+T-1 of outs (its newest kk+T-1) and index
#            kk of the per-step outputs (now, res)
#     hist   the same five fields of the block holding the previous observation
#     pk     the previous observation is slots pk..pk+T-1 of hist
#     now    (pos [K,B,A,2], view_dir [K,B,A], self_topology [K,B,A,E]) of the new observation
#     res    (reward [K,B,A], done [K,B], info f [K,B], info f2 [K,B], info flag [K,B])
#
# The history is a ring buffer: a step writes one new slot, the older T-1 are the previous
# steps' (copied only at kk = 0, the first step of a block), so a step writes a third of the
# scan bytes that T fresh slots would. The flat buffers are indexed by hand: numba makes an
# array view per slice, and views per agent and field cost more than the copies did.
#
# The ``*_par`` kernels split the envs into chunks of ``CHUNK`` over numba's threads (prange).
# Envs are independent, so every number is the same on any thread count (tests).
PI32 = np.float32(math.pi)
TWO_PI32 = np.float32(2 * math.pi)
CHUNK = 16  # envs per parallel task: enough that handing one to a thread costs little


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
def _copy_state(b, st):
    """State in -> out of env b, for the fields whose out is a new array (fast.py hands the
    same array as in and out where the state is updated in place: nothing to copy)."""
    pos_i, pos_o, dir_i, dir_o, steps_i, steps_o, cont_i, cont_o, ever_i, ever_o = st
    if pos_i.ctypes.data != pos_o.ctypes.data:
        for e in range(pos_i.shape[1]):
            pos_o[b, e, 0] = pos_i[b, e, 0]
            pos_o[b, e, 1] = pos_i[b, e, 1]
    if dir_i.ctypes.data != dir_o.ctypes.data:
        for i in range(dir_i.shape[1]):
            dir_o[b, i] = dir_i[b, i]
    if cont_i.ctypes.data != cont_o.ctypes.data:
        for i in range(cont_i.shape[1]):
            for m in range(cont_i.shape[2]):
                cont_o[b, i, m] = cont_i[b, i, m]
    steps_o[b] = steps_i[b]
    ever_o[b] = ever_i[b]


@njit(cache=True)
def _slots(out, hist, b, run, mode, n_t, n_b, kk, pk):
    """History slots of env b, time-major: slot s of env b is out[(s*B + b)*run:][:run] (run =
    A * values a slot and agent), so one slot of every env is contiguous. The newest slot of
    out (kk + T - 1) is written already.
    mode 0 (push): at kk = 0 (a fresh block) slots 0..T-2 <- hist slots pk+1..pk+T-1; at
    kk > 0 earlier steps wrote them. 1 (fill): slots kk..kk+T-2 <- the newest.
    2 (keep): slots kk..kk+T-1 <- hist slots pk..pk+T-1."""
    tl = n_t - 1
    if mode == 0:
        if kk > 0:
            return
        for t in range(tl):
            o, h = (t * n_b + b) * run, ((pk + t + 1) * n_b + b) * run
            for q in range(run):
                out[o + q] = hist[h + q]
    elif mode == 1:
        src = ((kk + tl) * n_b + b) * run
        for t in range(tl):
            o = ((kk + t) * n_b + b) * run
            for q in range(run):
                out[o + q] = out[src + q]
    else:
        for t in range(n_t):
            o, h = ((kk + t) * n_b + b) * run, ((pk + t) * n_b + b) * run
            for q in range(run):
                out[o + q] = hist[h + q]


@njit(cache=True)
def _observe_env(b, mode, pos, vdir, consts, params, draw, zbuf, lnk, q, hits, hist,
                 pk, outs, now, kk):
    """Camera, links, frame and history of env b (pos [E,2], vdir [A] its new state).
    mode 0: push (drop the oldest slot of hist), 1: fill (T copies of the new frame),
    2: keep (history slots copied unchanged from hist; only pos/dir/S are new).
    Scratch: zbuf [W], lnk [A,A] bool, q [A,3] float32."""
    radius, _, _, palette, _, can_comm = consts
    co, so, ipar, fpar, f32par = params
    o_scans, o_topo, o_heard, o_cpos, o_cdir = outs
    o_pos, o_dir, o_stopo = now
    n_b, n_a = o_dir.shape[1], vdir.shape[0]
    n_e, width = radius.shape[0], hits.shape[2]
    comm, n_t = ipar[1], ipar[4]
    hit, stopo = hits[b], o_stopo[kk, b]
    _sense_env(pos, vdir, pos, radius, fpar[0], width, co, so, zbuf, hit, stopo)
    if comm == 1:
        _owc_env(pos, vdir, pos, radius, can_comm, fpar[1], fpar[2], lnk)
        if draw.shape[0] > 0:
            for i in range(n_a):
                for j in range(n_a):
                    if i != j:
                        lnk[i, j] = lnk[i, j] and draw[b, i, j] < f32par[1]
    else:
        for i in range(n_a):
            for j in range(n_a):
                lnk[i, j] = i == j or (comm == 0 and can_comm[i] and can_comm[j])
    for j in range(n_a):  # what j's beacon carries, for each j another agent hears
        for i in range(n_a):
            if i != j and lnk[i, j]:
                q[j, 0], q[j, 1] = _q_mm(pos[j, 0]), _q_mm(pos[j, 1])
                q[j, 2] = _q_angle(vdir[j])
                break
    sw, one, zero = width * 3, np.float32(1.0), np.float32(0.0)
    for i in range(n_a):
        o_pos[kk, b, i, 0], o_pos[kk, b, i, 1], o_dir[kk, b, i] = pos[i, 0], pos[i, 1], vdir[i]
        slot = ((kk + n_t - 1) * n_b + b) * n_a + i  # (newest slot, env, agent)
        for k in range(width):  # palette row E is the background
            m = hit[i, k]
            p = slot * sw + 3 * k
            o_scans[p], o_scans[p + 1] = palette[m, 0], palette[m, 1]
            o_scans[p + 2] = palette[m, 2]
        for j in range(n_a):
            h = one if lnk[i, j] else zero
            o_heard[slot * n_a + j] = lnk[i, j]
            for m in range(n_e):
                o_topo[(slot * n_a + j) * n_e + m] = h * stopo[j, m]
            pj = (slot * n_a + j) * 2
            if i == j:  # own row exact, others as their beacon carried them
                o_cpos[pj], o_cpos[pj + 1] = h * pos[j, 0], h * pos[j, 1]
                o_cdir[slot * n_a + j] = h * vdir[j]
            elif lnk[i, j]:  # (q[j] is set only for the j someone hears)
                o_cpos[pj], o_cpos[pj + 1] = q[j, 0], q[j, 1]
                o_cdir[slot * n_a + j] = q[j, 2]
            else:
                o_cpos[pj], o_cpos[pj + 1] = zero, zero
                o_cdir[slot * n_a + j] = zero
    h_scans, h_topo, h_heard, h_cpos, h_cdir = hist
    _slots(o_scans, h_scans, b, n_a * sw, mode, n_t, n_b, kk, pk)
    _slots(o_topo, h_topo, b, n_a * n_a * n_e, mode, n_t, n_b, kk, pk)
    _slots(o_heard, h_heard, b, n_a * n_a, mode, n_t, n_b, kk, pk)
    _slots(o_cpos, h_cpos, b, n_a * n_a * 2, mode, n_t, n_b, kk, pk)
    _slots(o_cdir, h_cdir, b, n_a * n_a, mode, n_t, n_b, kk, pk)


@njit(cache=True)
def _step_range(b0, b1, action, st, consts, params, hist, pk, fill_all, outs, now, res, kk,
                hits, draw):
    """BatchedEnv.step of envs b0..b1-1: action [B,A,2] (theta rad, s m)."""
    _, pos_o, _, dir_o, steps_i, steps_o, _, cont_o, _, ever_o = st
    radius, pair, push, _, max_dist, _ = consts
    ipar, fpar, f32par = params[2], params[3], params[4]
    o_rew, o_done, o_f, o_f2, o_b = res
    n_a, width = dir_o.shape[1], hits.shape[2]
    task, iters, max_steps = ipar[0], ipar[2], ipar[3]
    zbuf = np.empty(width)
    shift, lnk = np.empty((n_a, 2)), np.empty((n_a, n_a), np.bool_)
    q = np.empty((n_a, 3), np.float32)
    mode = 1 if fill_all else 0
    for b in range(b0, b1):
        _copy_state(b, st)
        pos = pos_o[b]
        for i in range(n_a):  # turn to theta (wrapped into [-pi, pi)), then move s
            r = np.fmod(action[b, i, 0] + PI32, TWO_PI32)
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
        _contact_env(pos, n_a, radius, pair, push, iters, fpar[3], shift)
        steps_o[b] = steps_i[b] + 1
        ever, f, f2, flag = _reward_env(task, pos, cont_o[b], n_a, f32par[0], f32par[2],
                                        ever_o[b], o_rew[kk, b])
        ever_o[b], o_f[kk, b], o_f2[kk, b], o_b[kk, b] = ever, f, f2, flag
        o_done[kk, b] = steps_o[b] >= max_steps
        _observe_env(b, mode, pos, dir_o[b], consts, params, draw, zbuf, lnk, q, hits,
                     hist, pk, outs, now, kk)


@njit(cache=True)
def step_kernel(action, st, consts, params, hist, pk, fill_all, outs, now, res, kk,
                hits, draw):
    """One step of every env on the calling thread (see _step_range)."""
    _step_range(0, action.shape[0], action, st, consts, params, hist, pk, fill_all, outs,
                now, res, kk, hits, draw)


@njit(cache=True, parallel=True)
def step_kernel_par(action, st, consts, params, hist, pk, fill_all, outs, now, res,
                    kk, hits, draw):
    """step_kernel with the envs split over numba's threads."""
    n_b = action.shape[0]
    for c in prange((n_b + CHUNK - 1) // CHUNK):
        _step_range(c * CHUNK, min(n_b, (c + 1) * CHUNK), action, st, consts, params, hist,
                    pk, fill_all, outs, now, res, kk, hits, draw)


@njit(cache=True)
def _reset_place(place, idx, u, lo, scale, st, consts, params):
    """Copy the state, then (place) put envs idx [n] where the uniform draws u say (the
    scenario's order: agents [n,A,2], each fixed entity [n,2], view directions [n,A]; value
    lo + scale * u, lo/scale [E + 1], last = view direction) and run their contact passes."""
    pos_o, dir_o = st[1], st[3]
    radius, pair, push = consts[0], consts[1], consts[2]
    ipar, fpar = params[2], params[3]
    n_b, n_a = dir_o.shape
    n_e = pos_o.shape[1]
    for b in range(n_b):
        _copy_state(b, st)
    if not place:
        return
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
        _contact_env(pos_o[idx[r]], n_a, radius, pair, push, ipar[2], fpar[3], shift)


@njit(cache=True)
def _reset_range(b0, b1, st, consts, params, mask, fill_all, hist, pk, outs, now, kk,
                 hits, draw):
    """Observation of envs b0..b1-1 after a reset of the envs in mask [B] bool."""
    pos_o, dir_o, steps_o, cont_o, ever_o = st[1], st[3], st[5], st[7], st[9]
    n_a, width = dir_o.shape[1], hits.shape[2]
    zbuf = np.empty(width)
    lnk, q = np.empty((n_a, n_a), np.bool_), np.empty((n_a, 3), np.float32)
    for b in range(b0, b1):
        if mask[b]:
            steps_o[b] = 0
            ever_o[b] = False
            cont_o[b] = False
        mode = 1 if (fill_all or mask[b]) else 2
        _observe_env(b, mode, pos_o[b], dir_o[b], consts, params, draw, zbuf, lnk, q,
                     hits, hist, pk, outs, now, kk)


@njit(cache=True)
def reset_kernel(place, idx, u, lo, scale, st, consts, params, mask, fill_all, hist, pk,
                 outs, now, kk, hits, draw):
    """Reset of the envs in mask (BatchedEnv.reset / _after_reset on the numba path)."""
    _reset_place(place, idx, u, lo, scale, st, consts, params)
    _reset_range(0, mask.shape[0], st, consts, params, mask, fill_all, hist, pk, outs, now,
                 kk, hits, draw)


@njit(cache=True, parallel=True)
def reset_kernel_par(place, idx, u, lo, scale, st, consts, params, mask, fill_all, hist, pk,
                     outs, now, kk, hits, draw):
    """reset_kernel with the observations split over numba's threads."""
    _reset_place(place, idx, u, lo, scale, st, consts, params)
    n_b = mask.shape[0]
    for c in prange((n_b + CHUNK - 1) // CHUNK):
        _reset_range(c * CHUNK, min(n_b, (c + 1) * CHUNK), st, consts, params, mask, fill_all,
                     hist, pk, outs, now, kk, hits, draw)
