"""Numba kernels of the numba backend (fast.py); ``camera.py`` / ``world.py`` / the scenarios
hold the torch reference (backend.TorchBackend) the tests compare against.

Three layers:

- range helpers (``_sense_range``, ``_owc_range``, ``_contact_envs``, ``_overlap_range``,
  ...): the arithmetic, written once; each does its part for a range of envs of the batch
  arrays;
- separate batched kernels built from them (``sense_kernel``, ``owc_kernel``,
  ``contact_kernel``, ``overlap_kernel``): one stage each, for ``NumbaBackend.owc_links`` and
  for the tests that check each stage alone;
- the fused kernels (``step_kernel``, ``reset_kernel`` and their ``*_par`` versions over numba's
  threads) that do a whole env step or reset in one call.

Their arguments are the NamedTuples below (``Consts``, ``Params``, ``State``, ...): one field
per quantity, named, with its unit. The task's reward is not in this file: each scenario
registers its own small kernel (``reward_envs`` in ``tasks/*.py``, signature ``REWARD_ARGS``)
and the fused step calls it through a function pointer (``TaskKernels``).

The helpers loop over envs themselves and index the batch arrays ([B, ...]) directly, with no
array view or array argument per env: numba counts the references to an array each variable
is bound to with atomic operations, and in functions this size its pruning pass leaves them
in; per env they had cost about a third of a fused step.

Everything the fused kernels compile in lives in this one file on purpose, the NamedTuples
included (compiled code reads their fields by position): numba's on-disk cache notices edits
only in the file of the function it compiled, so a helper (or a field order) edited in another
file would leave stale machine code. A scenario's reward kernel is cached in its own file and
called through a pointer, never compiled into this file's code, so editing it is safe too.

Every kernel works env by env, so an env's result never depends on the batch it sits in.
The camera looks at each entity only over the pixels its angular extent can cover and tests
rays exactly (same quadratic as the torch reference), nearest hit wins (_sense_range).
Float32 state is computed in float32 where the torch reference does (kinematics, rewards), so
the fused step reproduces the torch reference's arithmetic with these kernels' camera, links
and contacts bit for bit (tests/test_sim_fast.py).
"""
from __future__ import annotations

import contextlib
import math
import warnings
from typing import Iterator, NamedTuple

import numpy as np

try:  # optional dependency: the torch reference runs without it
    import numba
    from numba import njit, prange, types
    from numba.experimental import structref
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is in the bench/dev requirements
    numba = types = structref = None
    HAVE_NUMBA = False
    prange = range

    def njit(*_a, **_k):  # type: ignore[misc]
        return lambda f: f


def num_threads() -> int:
    """Threads the ``*_par`` kernels run on (numba.set_num_threads); 1 without numba."""
    return numba.get_num_threads() if HAVE_NUMBA else 1


# comm modes of the fused kernels (Params.comm)
COMM_FULL, COMM_OWC, COMM_NONE = 0, 1, 2
COMM_CODE = {"full": COMM_FULL, "owc": COMM_OWC, "none": COMM_NONE}


# -- kernel arguments ---------------------------------------------------------------------------
# Shapes: B envs, A agents, E entities, W pixels, T history slots, K steps of an output block,
# L = K + T - 1 ring slots. "flat": a 1-D view of a C-contiguous array of that shape.
class Consts(NamedTuple):
    """What an env's entities are (the same every call)."""

    radius: np.ndarray     # [E] float32 m
    pair: np.ndarray       # [A, E] bool, agent i and entity m push each other apart
    push: np.ndarray       # [A, E] float32, share of the overlap i moves by (0.5, 1 vs fixed)
    palette: np.ndarray    # [E + 1, 3] in the scans' dtype; row E: background (black)
    max_dist: np.ndarray   # [A] float32 m, S (longest move of a step)
    can_comm: np.ndarray   # [A] bool, sends and receives OWC frames


class Params(NamedTuple):
    """The env's configuration as the kernels read it (the same every call)."""

    pixel_cos: np.ndarray     # [W] float64, cos of pixel k's angle from the view direction
    pixel_sin: np.ndarray     # [W] float64, sin of it
    comm: int                 # COMM_FULL | COMM_OWC | COMM_NONE
    contact_iterations: int   # Jacobi passes of overlap resolution per step
    max_steps: int            # episode length, steps (done when reached)
    history: int              # T, slots of the observation history
    fov: float                # camera FOV, rad
    rx_cos_half: float        # cos(receiver FOV / 2)
    max_range2: float         # m^2, OWC range squared (inf: unlimited)
    half_size: float          # m, agents' centres are clamped into [-L, L]^2
    cover_threshold: np.float32    # m, landmark covered / target reached
    frame_ok: np.float32           # probability that a frame survives the bit-error rate
    collision_penalty: np.float32  # reward per other agent touched (simple_spread)


class State(NamedTuple):
    """The simulation state, in -> out (out may be the same array as in: updated in place)."""

    pos_in: np.ndarray       # [B, E, 2] float32 m
    pos_out: np.ndarray
    dir_in: np.ndarray       # [B, A] float32 rad, view directions
    dir_out: np.ndarray
    steps_in: np.ndarray     # [B] int64, steps since the env's reset
    steps_out: np.ndarray
    contact_in: np.ndarray   # [B, A, E] bool, touched this step
    contact_out: np.ndarray
    ever_in: np.ndarray      # [B] bool, the scenario's episode flag (captured / reached)
    ever_out: np.ndarray


class Ring(NamedTuple):
    """The history fields of an output block: flat [L, B, A, ...] ring buffers, time first."""

    scans: np.ndarray     # flat [L, B, A, W, 3] in the scans' dtype
    topology: np.ndarray  # flat [L, B, A, A, E] float32
    heard: np.ndarray     # flat [L, B, A, A] bool
    comm_pos: np.ndarray  # flat [L, B, A, A, 2] float32 m
    comm_dir: np.ndarray  # flat [L, B, A, A] float32 rad


class Now(NamedTuple):
    """The per-step observation fields of an output block."""

    pos: np.ndarray            # flat [K, B, A, 2] float32 m
    view_dir: np.ndarray       # flat [K, B, A] float32 rad
    self_topology: np.ndarray  # flat [K, B, A, E] float32


class Results(NamedTuple):
    """Reward, done and the scenario's info of an output block (a task fills what it uses:
    Scenario.INFO; the others are dummies).
    """

    reward: np.ndarray   # [K, B, A] float32
    done: np.ndarray     # [K, B] bool
    success: np.ndarray  # [K, B] float32
    metric: np.ndarray   # [K, B] float32, the task's float metric (min_dist_sum)
    flag: np.ndarray     # [K, B] bool, the task's episode flag (captured, adversary_reached)


class Placement(NamedTuple):
    """Random placement: value = low + span * u, u uniform in [0, 1) (Scenario.placement)."""

    low: np.ndarray   # [E + 1] float32: per entity (m, x and y alike), last: view dir (rad)
    span: np.ndarray  # [E + 1] float32, high - low


# -- task kernels -------------------------------------------------------------------------------
# A scenario's reward kernel (REWARD_ARGS) for envs b0..b1-1 of a step:
#     reward_envs(b0, b1, pos, contact, ever, kk, cover_threshold, collision_penalty,
#                 reward, success, metric, flag)
#     b0, b1, kk        int64; kk: index of this step in the output block
#     pos               [B, E, 2] float32 m, after the step's contacts are resolved
#     contact           [B, A, E] bool, touched on the proposed positions
#     ever              [B] bool, the episode flag; the kernel updates it
#     cover_threshold   float32 m; collision_penalty float32 (Params)
#     reward, success, metric, flag: Results' arrays; the kernel writes [kk, b] of them
# Plain arguments, not a NamedTuple of this file: the reward kernel is cached in its own file,
# which must not depend on a field order here.
REWARD_ARGS = ("b0", "b1", "pos", "contact", "ever", "kk", "cover_threshold",
               "collision_penalty", "reward", "success", "metric", "flag")

if HAVE_NUMBA:
    def _arr(dtype, ndim: int):
        return types.Array(dtype, ndim, "C")

    REWARD_SIGNATURE = types.void(
        types.int64, types.int64, _arr(types.float32, 3), _arr(types.boolean, 3),
        _arr(types.boolean, 1), types.int64, types.float32, types.float32,
        _arr(types.float32, 3), _arr(types.float32, 2), _arr(types.float32, 2),
        _arr(types.boolean, 2))

    @structref.register
    class TaskKernelsType(types.StructRef):
        def preprocess_fields(self, fields):
            return tuple((name, types.unliteral(t)) for name, t in fields)

    class TaskKernels(structref.StructRefProxy):
        """The numba side of a scenario: its reward kernel as a first-class function (one
        signature, REWARD_SIGNATURE). The fused kernels call it through its pointer, so they
        compile (and cache) once for every task, and a scenario's kernel never ends up inside
        this file's cached code. Unboxed per call as one pointer (a tuple holding the function
        would be typed anew each call, ~60 us).
        """

        def __new__(cls, reward):
            return structref.StructRefProxy.__new__(cls, reward)

    structref.define_proxy(TaskKernels, TaskKernelsType, ["reward"])

_TASKS: dict = {}


@contextlib.contextmanager
def first_class_functions() -> Iterator[None]:
    """numba warns each time it types a first-class function that the feature is experimental;
    TaskKernels uses one on purpose (and the tests check its numbers), so not on these calls.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "First-class function type feature is experimental")
        yield


def task_kernels(reward) -> "TaskKernels":
    """TaskKernels of a scenario's reward kernel (compiled for REWARD_SIGNATURE, or loaded from
    numba's cache, once per process; no other signature is compiled after that).
    """
    if reward not in _TASKS:
        reward.compile(REWARD_SIGNATURE)
        if len(reward.signatures) != 1:
            raise TypeError(f"{reward.py_func.__name__}: a reward kernel is called with "
                            f"REWARD_SIGNATURE only, got {reward.signatures}")
        reward.disable_compile()  # one overload: numba can type it as a function pointer
        with first_class_functions():
            _TASKS[reward] = TaskKernels(reward)
    return _TASKS[reward]


# -- helpers ---------------------------------------------------------------------------------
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
    sets the pixel span a disc may cover, which gets ANGLE_SLACK of margin for it.
    """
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


# A disc whose rays all hit as one run of pixels (see _sense_range): -c >= |w|^2 * REGULAR
# makes t > 0 exactly t_ca > 0 in float64 (c = r^2 - |w|^2 < 0, t = t_ca - sqrt(t_ca^2 + c));
# the other two bounds keep the change of t_ca^2 + c from one pixel to the next (~2 r L step)
# some 1e5 times above its rounding (~1e-15 |w|^2), so rounding can move a run's end pixel
# but never split the run.
REGULAR = 2.0 ** -38


@njit(cache=True, inline="always")
def _tca(cd, sd, cok, sok, wx, wy):
    """t_ca of a pixel ray (view cos / sin cd, sd turned by the pixel offset cok, sok) and a
    disc centre w (camera frame), exactly as the torch reference (camera.cast_rays) forms it.
    """
    return (cd * cok - sd * sok) * wx + (sd * cok + cd * sok) * wy


@njit(cache=True)
def _sense_range(b0, b1, agent_pos, cs, ent_pos, radius, fov, co, so, hits, topo, t_base,
                 scan, s_base, palette):
    """Camera of envs b0..b1-1: agent_pos [B,>=A,2], cs [B,A,2] float32 cos / sin of the view
    directions, ent_pos [B,E,2] -> hits [B,A,W] (E = nothing), S at topo[t_base + (b*A + i)*E
    + m] (1 = seen) and the scan at scan[s_base + ((b*A + i)*W + k)*3 + c] (palette [>=E,3] in
    the scan's dtype; background 0).

    Rays are tested with the torch reference's quadratic (t = t_ca - sqrt(t_ca^2 + c)),
    nearest hit wins, a tie keeps the earlier entity: the hits of a per-pixel loop over all
    discs, bit for bit. Each disc is looked at only over the pixels its angular extent can
    cover (plus one pixel and ANGLE_SLACK each side). For a disc in front of the camera that
    is not degenerate (REGULAR) the pixels it hits are one run: its two ends are found with
    the exact test and the pixels between are taken without one (no sqrt); only where two
    discs claim a pixel are their distances computed and compared. Other discs (the camera
    on a disc's edge, an extent wrapping round the back of a wide FOV) test every pixel.
    """
    n_a = cs.shape[1]
    n_e = radius.shape[0]
    width = hits.shape[2]
    step = fov / width
    step2 = step * step
    # FOV < 180 deg: every pixel ray lies in the wedge between the two FOV edges, so a disc
    # wholly outside one edge's half-plane (by > 1e-6 m) can hit no pixel: skip its trig.
    cull = fov < math.pi
    ce, se = math.cos(fov / 2), math.sin(fov / 2)
    sw = 3 * width
    usw = np.uint64(sw)
    zbuf = np.empty(width)  # distance of each pixel's hit; NaN: not computed (a run pixel)
    ew = np.empty((n_e, 3))  # w (camera frame) and c of each disc in view
    cnt = np.empty(n_e, np.int64)  # pixels each disc holds
    for b in range(b0, b1):
        for i in range(n_a):
            px, py = agent_pos[b, i, 0], agent_pos[b, i, 1]
            cd, sd = cs[b, i, 0], cs[b, i, 1]
            # unsigned flat indices: numba wraps negative signed ones, which keeps these
            # loops from becoming one vector store (or a memset)
            base = np.uint64(s_base + (b * n_a + i) * sw)
            for k in range(width):
                hits[b, i, k] = n_e
            for q in range(usw):
                scan[base + q] = 0
            for m in range(n_e):
                cnt[m] = 0
            for m in range(n_e):
                wx, wy = ent_pos[b, m, 0] - px, ent_pos[b, m, 1] - py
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
                c = r2 - d2
                ew[m, 0], ew[m, 1], ew[m, 2] = wx, wy, c
                wrap = fov / 2 + half + abs(rel) > math.pi  # extent may cross the back
                run = (not wrap) and -c >= d2 * REGULAR and r2 >= 1e-6 * d2 and \
                    r2 * -c * step2 >= 1e-20 * d2 * d2
                p0, p1, p2 = palette[m, 0], palette[m, 1], palette[m, 2]
                for si in range(3 if wrap else 1):
                    shift = 0.0 if si == 0 else (-2 * math.pi if si == 1 else 2 * math.pi)
                    lo = (fov / 2 - (rel + shift) - half) / step - 0.5
                    hi = (fov / 2 - (rel + shift) + half) / step - 0.5
                    k0 = max(0, int(math.floor(lo)) - 1)
                    k1 = min(width - 1, int(math.ceil(hi)) + 1)
                    if run:  # the ends of the run (hit: t_ca^2 + c >= 0 and t_ca > 0)
                        while k0 <= k1:
                            t_ca = _tca(cd, sd, co[k0], so[k0], wx, wy)
                            if t_ca * t_ca + c >= 0.0 and t_ca > 0.0:
                                break
                            k0 += 1
                        while k1 > k0:
                            t_ca = _tca(cd, sd, co[k1], so[k1], wx, wy)
                            if t_ca * t_ca + c >= 0.0 and t_ca > 0.0:
                                break
                            k1 -= 1
                    for k in range(k0, k1 + 1):
                        t = math.nan
                        if not run:
                            t_ca = _tca(cd, sd, co[k], so[k], wx, wy)
                            disc = t_ca * t_ca + c
                            if disc < 0.0:
                                continue
                            t = t_ca - math.sqrt(disc)
                            if not t > 0.0:
                                continue
                        e = hits[b, i, k]
                        if e < n_e:  # taken: the nearer keeps it
                            z = zbuf[k]
                            if math.isnan(z):
                                t_ca = _tca(cd, sd, co[k], so[k], ew[e, 0], ew[e, 1])
                                z = t_ca - math.sqrt(t_ca * t_ca + ew[e, 2])
                            if math.isnan(t):
                                t_ca = _tca(cd, sd, co[k], so[k], wx, wy)
                                t = t_ca - math.sqrt(t_ca * t_ca + c)
                            if not t < z:
                                zbuf[k] = z
                                continue
                            cnt[e] -= 1
                        hits[b, i, k] = m
                        zbuf[k] = t
                        cnt[m] += 1
                        p = base + np.uint64(3 * k)
                        scan[p], scan[p + np.uint64(1)], scan[p + np.uint64(2)] = p0, p1, p2
            t0 = np.uint64(t_base + (b * n_a + i) * n_e)
            for m in range(n_e):
                topo[t0 + np.uint64(m)] = 1.0 if cnt[m] > 0 else 0.0


@njit(cache=True)
def _owc_range(b0, b1, agent_pos, cs, ent_pos, radius, can_comm, cos_half, max_range2,
               heard):
    """OWC links of envs b0..b1-1 as camera.owc_links(mode="owc") without BER -> heard
    [B,A,A]; cs [B,A,2] float32 cos / sin of the view directions.
    """
    n_a = cs.shape[1]
    n_e = radius.shape[0]
    for b in range(b0, b1):
        for i in range(n_a):
            px, py = agent_pos[b, i, 0], agent_pos[b, i, 1]
            hx, hy = cs[b, i, 0], cs[b, i, 1]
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
                    vx, vy = ent_pos[b, m, 0] - agent_pos[b, j, 0], \
                        ent_pos[b, m, 1] - agent_pos[b, j, 1]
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
def _view_cs(b0, b1, view_dir, cs):
    """cs [B,A,2] float32 <- cos / sin of view_dir [B,A] (float32, as the kinematics has them)
    for envs b0..b1-1.
    """
    for b in range(b0, b1):
        for i in range(view_dir.shape[1]):
            cs[b, i, 0], cs[b, i, 1] = math.cos(view_dir[b, i]), math.sin(view_dir[b, i])


@njit(cache=True)
def _contact_envs(envs, pos, n_agents, radius, pair, push, iterations, half_size):
    """Jacobi overlap resolution of the agents of envs [n] (pos [B,E,2] in place). Agents are
    clamped into the field after every pass (and once with 0 passes, as the torch reference
    World.resolve_contacts does). A pass that changes no coordinate leaves every later pass
    the same positions, so those are skipped.
    """
    n_e = pos.shape[1]
    shift = np.empty((n_agents, 2))
    for r in range(envs.shape[0]):
        b = envs[r]
        for _ in range(iterations):
            for i in range(n_agents):
                sx, sy = 0.0, 0.0
                for m in range(n_e):
                    if not pair[i, m]:
                        continue
                    dx, dy = pos[b, i, 0] - pos[b, m, 0], pos[b, i, 1] - pos[b, m, 1]
                    d2, rs = dx * dx + dy * dy, radius[i] + radius[m]
                    if d2 > rs * rs * 1.000001:  # clearly apart: skip the sqrt (the margin
                        continue                 # leaves the boundary to the exact test)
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
            moved = False
            for i in range(n_agents):
                for c in range(2):
                    v = min(half_size, max(-half_size, pos[b, i, c] + shift[i, c]))
                    moved = moved or v != pos[b, i, c]
                    pos[b, i, c] = v
            if not moved:
                break
        if iterations == 0:
            for i in range(n_agents):
                for c in range(2):
                    pos[b, i, c] = min(half_size, max(-half_size, pos[b, i, c]))


@njit(cache=True)
def _overlap_range(b0, b1, pos, n_agents, radius, pair, contact):
    """contact [B,A,E] bool of envs b0..b1-1: agent i overlaps entity m (pair mask applied)."""
    n_e = pos.shape[1]
    for b in range(b0, b1):
        for i in range(n_agents):
            for m in range(n_e):
                dx, dy = pos[b, i, 0] - pos[b, m, 0], pos[b, i, 1] - pos[b, m, 1]
                rs = radius[i] + radius[m]
                contact[b, i, m] = pair[i, m] and dx * dx + dy * dy < rs * rs


# -- separate batched kernels: one stage each (NumbaBackend.owc_links; the tests check each ----
# stage with them against the torch reference)
@njit(cache=True)
def sense_kernel(agent_pos, view_dir, ent_pos, radius, palette, fov, width,
                 hit, scan, topo):
    """agent_pos [B,A,2], view_dir [B,A] float32, ent_pos [B,E,2], radius [E], palette [E,3]
    -> hit [B,A,W] int64 (E = background), scan [B,A,W,3] (the palette's values, float32 or
    uint8), topo [B,A,E] (outputs, in place).
    """
    n_b, n_a = view_dir.shape
    co = np.empty(width)
    so = np.empty(width)
    pixel_offsets(fov, width, co, so)
    cs = np.empty((n_b, n_a, 2), np.float32)
    _view_cs(0, n_b, view_dir, cs)
    _sense_range(0, n_b, agent_pos, cs, ent_pos, radius, fov, co, so, hit, topo.reshape(-1), 0,
                 scan.reshape(-1), 0, palette)


@njit(cache=True)
def owc_kernel(agent_pos, view_dir, ent_pos, radius, can_comm, cos_half, max_range2, heard):
    """OWC links as camera.owc_links(mode="owc") without BER -> heard [B,A,A] bool in place."""
    n_b, n_a = view_dir.shape
    cs = np.empty((n_b, n_a, 2), np.float32)
    _view_cs(0, n_b, view_dir, cs)
    _owc_range(0, n_b, agent_pos, cs, ent_pos, radius, can_comm, cos_half, max_range2, heard)


@njit(cache=True)
def contact_kernel(pos, n_agents, radius, pair, push, iterations, half_size):
    """Jacobi overlap resolution of agents (pos [B,E,2] in place), as World.resolve_contacts."""
    _contact_envs(np.arange(pos.shape[0]), pos, n_agents, radius, pair, push, iterations,
                  half_size)


@njit(cache=True)
def overlap_kernel(pos, n_agents, radius, pair, contact):
    """contact [B,A,E] bool: agent i overlaps entity m (pair mask applied)."""
    _overlap_range(0, pos.shape[0], pos, n_agents, radius, pair, contact)


# -- fused kernels (fast.py) -------------------------------------------------------------------
# A whole step or reset of every env in one call: kinematics, contacts, rewards/info, camera,
# OWC links and the T-step history of each env, written into caller-owned output blocks
# (outputs.OutputPool). Arguments (NamedTuples above):
#     st      State: in -> out
#     consts  Consts; params Params; task TaskKernels (the scenario's reward)
#     outs    Ring of the output block; the new observation is slots kk..kk+T-1 of it (its
#             newest kk+T-1) and index kk of the per-step outputs (now, res)
#     hist    Ring of the block holding the previous observation, which is its slots
#             pk..pk+T-1
#     now     Now; res Results
#     cs, lnk scratch (_scratch)
#     hits    [B, A, W] int16, entity index each pixel sees (E: background)
#     draw    [B, A, A] float32 uniform draws for the BER of "owc" links ([0, 0, 0]: none)
#
# The history is a ring buffer: a step writes one new slot, the older T-1 are the previous
# steps' (copied only at kk = 0, the first step of a block), so a step writes a third of the
# scan bytes that T fresh slots would. The flat buffers are indexed by hand: numba makes an
# array view per slice, and views per agent and field cost more than the copies did.
#
# The ``*_par`` kernels split the envs into chunks of ``CHUNK`` over numba's threads (prange);
# the serial ones go through the envs in chunks of SERIAL_CHUNK, each stage over a chunk at a
# time (its data stays in cache). Envs are independent, so every number is the same on any
# thread count (tests). Arguments of a prange body must be flat (no tuple inside a tuple).
PI32 = np.float32(math.pi)
TWO_PI32 = np.float32(2 * math.pi)
CHUNK = 16  # envs per parallel task: enough that handing one to a thread costs little
SERIAL_CHUNK = 64


@njit(cache=True, inline="always")
def _q_mm(x):
    """observation.quantize_message for one coordinate (float64, round half to even)."""
    return np.float32(round(np.float64(x) * 1000.0) / 1000.0)


@njit(cache=True, inline="always")
def _q_angle(d):
    """observation.quantize_message for one view direction."""
    unit = math.pi / 32768.0
    wrapped = (np.float64(d) + math.pi) % (2.0 * math.pi) - math.pi
    units = (round(wrapped / unit) + 32768) % 65536 - 32768
    return np.float32(units * unit)


@njit(cache=True)
def _copy_range(b0, b1, st):
    """State in -> out of envs b0..b1-1, for the fields whose out is a new array (fast.py
    hands the same array as in and out where the state is updated in place).
    """
    pos_i, pos_o, dir_i, dir_o = st.pos_in, st.pos_out, st.dir_in, st.dir_out
    steps_i, steps_o, cont_i, cont_o = st.steps_in, st.steps_out, st.contact_in, st.contact_out
    ever_i, ever_o = st.ever_in, st.ever_out
    for b in range(b0, b1):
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
def _slots_range(b0, b1, out, hist, run, modes, n_t, n_b, kk, pk):
    """History slots of envs b0..b1-1, time-major: slot s of env b is out[(s*B + b)*run:]
    [:run] (run = A * values a slot and agent), so one slot of every env is contiguous. The
    newest slot of out (kk + T - 1) is written already. modes [B] per env:
    0 (push): at kk = 0 (a fresh block) slots 0..T-2 <- hist slots pk+1..pk+T-1; at kk > 0
    earlier steps wrote them. 1 (fill): slots kk..kk+T-2 <- the newest.
    2 (keep): slots kk..kk+T-1 <- hist slots pk..pk+T-1.
    """
    tl = n_t - 1
    urun = np.uint64(run)  # unsigned flat indices (see _sense_range): a copy is a memcpy
    for b in range(b0, b1):
        mode = modes[b]
        if mode == 0:
            if kk > 0:
                continue
            for t in range(tl):
                o = np.uint64((t * n_b + b) * run)
                h = np.uint64(((pk + t + 1) * n_b + b) * run)
                for q in range(urun):
                    out[o + q] = hist[h + q]
        elif mode == 1:
            src = np.uint64(((kk + tl) * n_b + b) * run)
            for t in range(tl):
                o = np.uint64(((kk + t) * n_b + b) * run)
                for q in range(urun):
                    out[o + q] = out[src + q]
        else:
            for t in range(n_t):
                o = np.uint64(((kk + t) * n_b + b) * run)
                h = np.uint64(((pk + t) * n_b + b) * run)
                for q in range(urun):
                    out[o + q] = hist[h + q]


@njit(cache=True)
def _frame_range(b0, b1, pos, vdir, lnk, comm, can_comm, draw, p_ok, o_stopo, outs, now, kk,
                 n_t):
    """Links (comm "full" / "none", or the BER of "owc": lnk [B,A,A] holds the OWC links
    then), then the frame of envs b0..b1-1 (pos [B,E,2], vdir [B,A]; outs Ring, now Now,
    o_stopo = now.self_topology, p_ok Params.frame_ok) in the newest slot:
    heard, V (own row S_i, rows of agents heard S_j, zero rows else), comm_pos / comm_dir
    (own row exact, others as their beacon carried them), and pos / view_dir now.
    """
    o_topo, o_heard, o_cpos, o_cdir = outs.topology, outs.heard, outs.comm_pos, outs.comm_dir
    o_pos, o_dir = now.pos, now.view_dir
    n_b, n_a = vdir.shape
    n_e = pos.shape[1]
    zero = np.float32(0.0)
    one, two, ua, ue = np.uint64(1), np.uint64(2), np.uint64(n_a), np.uint64(n_e)
    qx, qy, qd = np.empty(n_a, np.float32), np.empty(n_a, np.float32), \
        np.empty(n_a, np.float32)
    for b in range(b0, b1):
        if comm == COMM_OWC:
            if draw.shape[0] > 0:
                for i in range(n_a):
                    for j in range(n_a):
                        if i != j:
                            lnk[b, i, j] = lnk[b, i, j] and draw[b, i, j] < p_ok
        else:
            for i in range(n_a):
                for j in range(n_a):
                    lnk[b, i, j] = i == j or (comm == COMM_FULL and can_comm[i]
                                              and can_comm[j])
        for j in range(n_a):  # what j's beacon carries, for each j another agent hears
            for i in range(n_a):
                if i != j and lnk[b, i, j]:
                    qx[j], qy[j] = _q_mm(pos[b, j, 0]), _q_mm(pos[b, j, 1])
                    qd[j] = _q_angle(vdir[b, j])
                    break
        # flat indices unsigned (see _sense_range)
        now0 = np.uint64((kk * n_b + b) * n_a)
        env = np.uint64(((kk + n_t - 1) * n_b + b) * n_a)  # (newest slot, env)
        for i in range(n_a):
            ui = np.uint64(i)
            o_pos[(now0 + ui) * two], o_pos[(now0 + ui) * two + one] = pos[b, i, 0], pos[b, i, 1]
            o_dir[now0 + ui] = vdir[b, i]
            slot = env + ui  # (newest slot, env, agent)
            for j in range(n_a):
                sj = slot * ua + np.uint64(j)
                h = lnk[b, i, j]
                o_heard[sj] = h
                pj, tj = sj * two, sj * ue
                if h:
                    sr = (now0 + np.uint64(j)) * ue
                    for m in range(ue):
                        o_topo[tj + m] = o_stopo[sr + m]
                    if i == j:
                        o_cpos[pj], o_cpos[pj + one] = pos[b, j, 0], pos[b, j, 1]
                        o_cdir[sj] = vdir[b, j]
                    else:  # (q[j] is set only for the j someone hears)
                        o_cpos[pj], o_cpos[pj + one] = qx[j], qy[j]
                        o_cdir[sj] = qd[j]
                else:
                    for m in range(ue):
                        o_topo[tj + m] = zero
                    o_cpos[pj], o_cpos[pj + one] = zero, zero
                    o_cdir[sj] = zero


@njit(cache=True)
def _observe_range(b0, b1, modes, pos, vdir, consts, params, draw, hits, hist, pk, outs, now,
                   kk, cs, lnk):
    """Camera, links, frame and history of envs b0..b1-1 (pos [B,E,2], vdir [B,A] their new
    state, cs their cos / sin). modes [B]: 0 push (drop the oldest slot of hist),
    1 fill (T copies of the new frame), 2 keep (history slots copied unchanged from hist;
    only pos / dir / S are new).
    """
    radius, palette, can_comm = consts.radius, consts.palette, consts.can_comm
    n_b, n_a = vdir.shape
    n_e, width = radius.shape[0], hits.shape[2]
    comm, n_t = params.comm, params.history
    sw = width * 3
    _sense_range(b0, b1, pos, cs, pos, radius, params.fov, params.pixel_cos, params.pixel_sin,
                 hits, now.self_topology, kk * n_b * n_a * n_e, outs.scans,
                 (kk + n_t - 1) * n_b * n_a * sw, palette)
    if comm == COMM_OWC:
        _owc_range(b0, b1, pos, cs, pos, radius, can_comm, params.rx_cos_half,
                   params.max_range2, lnk)
    _frame_range(b0, b1, pos, vdir, lnk, comm, can_comm, draw, params.frame_ok,
                 now.self_topology, outs, now, kk, n_t)
    aa = n_a * n_a
    _slots_range(b0, b1, outs.scans, hist.scans, n_a * sw, modes, n_t, n_b, kk, pk)
    _slots_range(b0, b1, outs.topology, hist.topology, aa * n_e, modes, n_t, n_b, kk, pk)
    _slots_range(b0, b1, outs.heard, hist.heard, aa, modes, n_t, n_b, kk, pk)
    _slots_range(b0, b1, outs.comm_pos, hist.comm_pos, aa * 2, modes, n_t, n_b, kk, pk)
    _slots_range(b0, b1, outs.comm_dir, hist.comm_dir, aa, modes, n_t, n_b, kk, pk)


@njit(cache=True)
def _step_range(b0, b1, action, st, consts, params, task, hist, pk, modes, outs, now, res, kk,
                hits, draw, cs, lnk):
    """BatchedEnv.step of envs b0..b1-1: action [B,A,2] (theta rad, s m)."""
    pos_o, dir_o, steps_i, steps_o = st.pos_out, st.dir_out, st.steps_in, st.steps_out
    cont_o, ever_o = st.contact_out, st.ever_out
    radius, pair, push, max_dist = consts.radius, consts.pair, consts.push, consts.max_dist
    o_done = res.done
    n_a = dir_o.shape[1]
    iters, max_steps = params.contact_iterations, params.max_steps
    _copy_range(b0, b1, st)
    for b in range(b0, b1):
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
            cs[b, i, 0], cs[b, i, 1] = math.cos(theta), math.sin(theta)  # float32
            pos_o[b, i, 0] = pos_o[b, i, 0] + np.float32(cs[b, i, 0] * s)
            pos_o[b, i, 1] = pos_o[b, i, 1] + np.float32(cs[b, i, 1] * s)
        steps_o[b] = steps_i[b] + 1
        o_done[kk, b] = steps_o[b] >= max_steps
    _overlap_range(b0, b1, pos_o, n_a, radius, pair, cont_o)
    _contact_envs(np.arange(b0, b1), pos_o, n_a, radius, pair, push, iters, params.half_size)
    task.reward(np.int64(b0), np.int64(b1), pos_o, cont_o, ever_o, np.int64(kk),
                params.cover_threshold, params.collision_penalty, res.reward, res.success,
                res.metric, res.flag)
    _observe_range(b0, b1, modes, pos_o, dir_o, consts, params, draw, hits, hist, pk, outs,
                   now, kk, cs, lnk)


@njit(cache=True)
def _scratch(n_b, n_a):
    """The fused kernels' per-env scratch: cs [B,A,2] float32 (cos / sin of the view
    directions) and lnk [B,A,A] bool (OWC links before the frame).
    """
    return np.empty((n_b, n_a, 2), np.float32), np.empty((n_b, n_a, n_a), np.bool_)


@njit(cache=True)
def _step_modes(n_b, fill_all):
    """modes [B] of a step: 1 (fill) where there is no previous observation, else 0 (push)."""
    return np.full(n_b, 1 if fill_all else 0, np.int64)


@njit(cache=True)
def step_kernel(action, st, consts, params, task, hist, pk, fill_all, outs, now, res, kk,
                hits, draw):
    """One step of every env on the calling thread (see _step_range)."""
    n_b, n_a = action.shape[0], action.shape[1]
    (cs, lnk), modes = _scratch(n_b, n_a), _step_modes(n_b, fill_all)
    for c in range((n_b + SERIAL_CHUNK - 1) // SERIAL_CHUNK):
        _step_range(c * SERIAL_CHUNK, min(n_b, (c + 1) * SERIAL_CHUNK), action, st, consts,
                    params, task, hist, pk, modes, outs, now, res, kk, hits, draw, cs, lnk)


@njit(cache=True, parallel=True)
def step_kernel_par(action, st, consts, params, task, hist, pk, fill_all, outs, now, res, kk,
                    hits, draw):
    """step_kernel with the envs split over numba's threads."""
    n_b, n_a = action.shape[0], action.shape[1]
    (cs, lnk), modes = _scratch(n_b, n_a), _step_modes(n_b, fill_all)
    for c in prange((n_b + CHUNK - 1) // CHUNK):
        _step_range(c * CHUNK, min(n_b, (c + 1) * CHUNK), action, st, consts, params, task,
                    hist, pk, modes, outs, now, res, kk, hits, draw, cs, lnk)


@njit(cache=True)
def _reset_place(place, idx, u, placement, st, consts, params):
    """Copy the state, then (place) put envs idx [n] where the uniform draws u say (the
    scenario's order: agents [n,A,2], each fixed entity [n,2], view directions [n,A]; value
    low + span * u from the Placement) and run their contact passes.
    """
    pos_o, dir_o = st.pos_out, st.dir_out
    lo, scale = placement.low, placement.span
    n_b, n_a = dir_o.shape
    n_e = pos_o.shape[1]
    _copy_range(0, n_b, st)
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
    # only the envs placed anew: the others must not move
    _contact_envs(idx, pos_o, n_a, consts.radius, consts.pair, consts.push,
                  params.contact_iterations, params.half_size)


@njit(cache=True)
def _reset_range(b0, b1, st, consts, params, modes, mask, hist, pk, outs, now, kk, hits,
                 draw, cs, lnk):
    """Observation of envs b0..b1-1 after a reset of the envs in mask [B] bool."""
    dir_o, steps_o, cont_o, ever_o = st.dir_out, st.steps_out, st.contact_out, st.ever_out
    for b in range(b0, b1):
        if mask[b]:
            steps_o[b] = 0
            ever_o[b] = False
            for i in range(cont_o.shape[1]):
                for m in range(cont_o.shape[2]):
                    cont_o[b, i, m] = False
    _view_cs(b0, b1, dir_o, cs)
    _observe_range(b0, b1, modes, st.pos_out, dir_o, consts, params, draw, hits, hist, pk,
                   outs, now, kk, cs, lnk)


@njit(cache=True)
def _reset_modes(mask, fill_all):
    """modes [B] of a reset: 1 (fill) for the envs reset (or all, with no previous
    observation), else 2 (keep).
    """
    modes = np.empty(mask.shape[0], np.int64)
    for b in range(mask.shape[0]):
        modes[b] = 1 if (fill_all or mask[b]) else 2
    return modes


@njit(cache=True)
def reset_kernel(place, idx, u, placement, st, consts, params, mask, fill_all, hist, pk,
                 outs, now, kk, hits, draw):
    """Reset of the envs in mask (BatchedEnv.reset / reset_world_at on the numba backend):
    place, idx [n] int64, u [n * draws] float32 as in _reset_place.
    """
    _reset_place(place, idx, u, placement, st, consts, params)
    n_b = mask.shape[0]
    (cs, lnk), modes = _scratch(n_b, st.dir_out.shape[1]), _reset_modes(mask, fill_all)
    for c in range((n_b + SERIAL_CHUNK - 1) // SERIAL_CHUNK):
        _reset_range(c * SERIAL_CHUNK, min(n_b, (c + 1) * SERIAL_CHUNK), st, consts, params,
                     modes, mask, hist, pk, outs, now, kk, hits, draw, cs, lnk)


@njit(cache=True, parallel=True)
def reset_kernel_par(place, idx, u, placement, st, consts, params, mask, fill_all, hist, pk,
                     outs, now, kk, hits, draw):
    """reset_kernel with the observations split over numba's threads."""
    _reset_place(place, idx, u, placement, st, consts, params)
    n_b = mask.shape[0]
    (cs, lnk), modes = _scratch(n_b, st.dir_out.shape[1]), _reset_modes(mask, fill_all)
    for c in prange((n_b + CHUNK - 1) // CHUNK):
        _reset_range(c * CHUNK, min(n_b, (c + 1) * CHUNK), st, consts, params, modes, mask,
                     hist, pk, outs, now, kk, hits, draw, cs, lnk)
