"""Input checks of every node of the graph, pure (no ROS; messages are read by attribute, so a
``SimpleNamespace`` stands in for one in tests).

Each ``check_*`` takes a received message and what the node knows (its robot index, sizes)
and returns the values the node uses, or raises ``Invalid`` naming the first field that fails:
finite, in range, sizes that agree, ids the node knows. A node drops a message that fails
(nothing of it is used), counts the drop per field in ``Drops`` and keeps running; the counters
go out on ``diagnostics`` (owc_common.node_io). Only fields a node uses are checked.

Ranges are the ones the message definitions give (owc_msgs, one unit per field) with a little
room where a float32 round trip can land just outside: angles within 2 pi (every user wraps),
positions within what a beacon can carry (+-32.767 m, owc_hw.link.beacon).
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

ANGLE_LIMIT = 2.0 * math.pi + 1e-3   # rad: |angle| above this is not an angle of the graph
POS_LIMIT_M = 32.767                 # m: the beacon's int16 mm range
MAX_CHIPS = 8192                     # chips in one slot: a 64-byte frame is 1,136
MAX_PIXELS = 16384                   # scan / image width, pixels


class Invalid(ValueError):
    """A message field that fails its check; ``field`` is its name in the message."""

    def __init__(self, field: str, value: Any, why: str) -> None:
        self.field = field
        text = repr(value)
        super().__init__(f"{field} = {text[:40] + '...' if len(text) > 40 else text}: {why}")


# -- field checks --------------------------------------------------------------------------
def finite(field: str, value: float, limit: Optional[float] = None, low: Optional[float] = None,
           high: Optional[float] = None) -> float:
    """A finite float, |value| <= limit, low <= value <= high (each bound optional)."""
    v = float(value)
    if not math.isfinite(v):
        raise Invalid(field, value, "not finite")
    if limit is not None and abs(v) > limit:
        raise Invalid(field, value, f"outside +-{limit:g}")
    if (low is not None and v < low) or (high is not None and v > high):
        raise Invalid(field, value, f"outside [{low:g}, {high:g}]")
    return v


def index(field: str, value: int, n: int) -> int:
    """An id in 0..n-1."""
    if not 0 <= int(value) < n:
        raise Invalid(field, value, f"unknown id: allowed 0..{n - 1}")
    return int(value)


def same(field: str, value: int, want: int) -> int:
    if int(value) != want:
        raise Invalid(field, value, f"not this node's robot ({want})")
    return want


def stamp_ns(field: str, t) -> int:
    """builtin_interfaces/Time -> nanoseconds; nanosec must be below 1e9."""
    if not 0 <= t.nanosec < 1_000_000_000:
        raise Invalid(field + ".nanosec", t.nanosec, "not below 1e9")
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def floats(field: str, values, n: Optional[int] = None, low: float = -math.inf,
           high: float = math.inf) -> np.ndarray:
    """A float array of n entries (when given), all finite and within [low, high]."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 1 or (n is not None and a.size != n):
        raise Invalid(field, f"{a.size} entries", f"expected {n}")
    if a.size and not np.isfinite(a).all():
        raise Invalid(field, a[~np.isfinite(a)][0], "not finite")
    if a.size and (a.min() < low or a.max() > high):
        raise Invalid(field, float(a.min() if a.min() < low else a.max()),
                      f"outside [{low:g}, {high:g}]")
    return a


def count_text(field: str, text: str, high: int) -> int:
    """A count written as decimal text (std_msgs/Header.frame_id of owc/round), 0..high."""
    if text == "":
        return 0                                   # an empty marker: no senders
    if not (text.isascii() and text.isdigit()) or int(text) > high:
        raise Invalid(field, text, f"not a count 0..{high}")
    return int(text)


# -- messages --------------------------------------------------------------------------------
def check_command(m, robot: int, max_distance: float) -> Tuple[bool, float, float]:
    """owc_msgs/MoveCommand -> (stop, theta rad, distance m). A stop ignores theta and
    distance (the message's contract), so it is never refused for them.
    """
    same("robot_id", m.robot_id, robot)
    stamp_ns("header.stamp", m.header.stamp)
    if m.stop:
        return True, 0.0, 0.0
    theta = finite("theta", m.theta, ANGLE_LIMIT)
    s = finite("distance", m.distance, low=0.0, high=max_distance * (1 + 1e-6))
    return False, theta, s


def check_pose(m, robot: int) -> Tuple[float, float, float]:
    """owc_msgs/RobotPose -> (x m, y m, view_direction rad)."""
    same("robot_id", m.robot_id, robot)
    stamp_ns("header.stamp", m.header.stamp)
    return (finite("x", m.x, POS_LIMIT_M), finite("y", m.y, POS_LIMIT_M),
            finite("view_direction", m.view_direction, ANGLE_LIMIT))


def check_view_direction(m, robot: int) -> float:
    """owc_msgs/RobotPose, when only the view direction is used (line scan)."""
    same("robot_id", m.robot_id, robot)
    return finite("view_direction", m.view_direction, ANGLE_LIMIT)


def check_light(m, n_slots: int) -> Tuple[int, np.ndarray, float]:
    """owc_msgs/OpticalSignal -> (slot, chips uint8 0/1, chip_rate chips/s)."""
    stamp_ns("header.stamp", m.header.stamp)
    slot = index("slot", m.slot, n_slots)
    if not 0 <= m.n_chips <= min(len(m.chips), MAX_CHIPS):
        raise Invalid("n_chips", m.n_chips, f"more than the {len(m.chips)} chips given "
                      f"(at most {MAX_CHIPS})")
    chips = np.frombuffer(bytes(m.chips), np.uint8)[:m.n_chips]
    if chips.size and chips.max() > 1:
        raise Invalid("chips", int(chips.max()), "a chip is 0 or 1")
    rate = finite("chip_rate", m.chip_rate, low=0.0, high=1e9)
    return slot, chips.copy(), rate


FOV_TOLERANCE = 1e-4                 # rad: LineScan.fov is float32 (radians(100) is off by 5e-8)


def check_scan(m, robot: int, width: int, fov: Optional[float] = None
               ) -> Tuple[int, np.ndarray]:
    """owc_msgs/LineScan -> (stamp ns, scan [W, 3] float32 in [0, 1]); W and fov (rad, None:
    not checked) are the policy's checkpoint's: a scan of another camera is another world.
    """
    same("robot_id", m.robot_id, robot)
    k = stamp_ns("header.stamp", m.header.stamp)
    if m.width != width:
        raise Invalid("width", m.width, f"the policy reads {width} pixels")
    if fov is not None and not abs(float(m.fov) - fov) <= FOV_TOLERANCE:
        raise Invalid("fov", m.fov, f"the policy's checkpoint sees {math.degrees(fov):g} deg "
                      f"({fov:.4f} rad); this scan {math.degrees(float(m.fov)):g} deg")
    rgb = floats("rgb", m.rgb, 3 * width, 0.0, 1.0)
    return k, rgb.astype(np.float32).reshape(width, 3)


def check_status(m) -> Tuple[int, int, bool]:
    """owc_msgs/EpisodeStatus -> (stamp ns, step, done)."""
    k = stamp_ns("header.stamp", m.header.stamp)
    if m.max_steps and m.step > m.max_steps:
        raise Invalid("step", m.step, f"beyond max_steps {m.max_steps}")
    return k, int(m.step), bool(m.done)


def check_frame(m, robot: int, n_agents: int, n_entities: int) -> Tuple[int, int, tuple]:
    """owc_msgs/OwcFrame -> (state stamp ns, sender, ((x, y), view_dir, S_j [M]))."""
    same("receiver_id", m.receiver_id, robot)
    sender = index("sender_id", m.sender_id, n_agents)
    if sender == robot:
        raise Invalid("sender_id", sender, "this robot's own frame")
    k = stamp_ns("state_stamp", m.state_stamp)
    pos = (finite("x", m.x, POS_LIMIT_M), finite("y", m.y, POS_LIMIT_M))
    vd = finite("view_direction", m.view_direction, ANGLE_LIMIT)
    if len(m.topology) != n_entities:
        raise Invalid("topology", f"{len(m.topology)} entries", f"expected {n_entities}")
    return k, sender, (pos, vd, np.asarray(m.topology, np.float32))


def check_round(m, n_agents: int) -> Tuple[int, int]:
    """std_msgs/Header of owc/round -> (stamp ns, senders decoded, at most n_agents - 1)."""
    k = stamp_ns("stamp", m.stamp)
    return k, count_text("frame_id", m.frame_id, n_agents - 1)


def check_beacon(m, robot: int, max_entities: int) -> Tuple[float, float, float, List[bool]]:
    """owc_msgs/Beacon -> (x m, y m, view_direction rad, S_i) that a beacon payload carries."""
    same("sender_id", m.sender_id, robot)
    stamp_ns("header.stamp", m.header.stamp)
    if len(m.topology) > max_entities:
        raise Invalid("topology", f"{len(m.topology)} entries", f"at most {max_entities}")
    return (finite("x", m.x, POS_LIMIT_M), finite("y", m.y, POS_LIMIT_M),
            finite("view_direction", m.view_direction, ANGLE_LIMIT), list(m.topology))


def check_image(m, row: int) -> Tuple[int, int]:
    """sensor_msgs/Image fields the line scan reads (row: the configured row, -1 = middle)
    -> (height, width).
    """
    stamp_ns("header.stamp", m.header.stamp)      # passed on in the scan's header
    if m.encoding not in ("rgb8", "bgr8"):
        raise Invalid("encoding", m.encoding, "the line scan reads rgb8 or bgr8")
    if not 1 <= m.width <= MAX_PIXELS:
        raise Invalid("width", m.width, f"allowed 1..{MAX_PIXELS}")
    if m.height < 1 or row >= m.height:
        raise Invalid("height", m.height, f"has no row {max(row, 0)}")
    if m.step < 3 * m.width:
        raise Invalid("step", m.step, f"less than 3 x width = {3 * m.width}")
    if len(m.data) < m.step * m.height:
        raise Invalid("data", f"{len(m.data)} bytes", f"less than step x height = "
                      f"{m.step * m.height}")
    return int(m.height), int(m.width)


def check_rgb_frame(frame) -> np.ndarray:
    """A camera source's frame: [H, W, 3] uint8, not empty (what camera/image rgb8 holds)."""
    a = np.asarray(frame)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.size == 0:
        raise Invalid("frame", f"{a.dtype} {a.shape}", "expected [H, W, 3] uint8")
    return a


def check_links(m, n: int) -> List[int]:
    """owc_msgs/OwcLinks -> heard[rx, tx] row-major: n robots, n * n entries, each 0 or 1."""
    stamp_ns("header.stamp", m.header.stamp)
    if m.n_robots != n:
        raise Invalid("n_robots", m.n_robots, f"this bridge drives {n} MCUs")
    values = list(m.heard)
    if len(values) != n * n:
        raise Invalid("heard", f"{len(values)} entries", f"expected {n} x {n}")
    if any(v not in (0, 1) for v in values):
        raise Invalid("heard", max(values), "an entry is 0 or 1")
    return values


def check_reset(req, n: int, m: int, half_size: float) -> None:
    """owc_msgs/srv/ResetWorld request: arrays of n (robots) or m (landmarks) entries or
    none, finite, positions inside the field [-L, L].
    """
    for name, size, limit in (("robot_x", n, half_size), ("robot_y", n, half_size),
                              ("robot_view_direction", n, ANGLE_LIMIT),
                              ("landmark_x", m, half_size), ("landmark_y", m, half_size)):
        values = getattr(req, name)
        if len(values):
            floats(name, values, size, -limit, limit)
    if len(req.robot_x) != len(req.robot_y) or len(req.landmark_x) != len(req.landmark_y):
        raise Invalid("robot_y" if len(req.robot_x) != len(req.robot_y) else "landmark_y",
                      "", "give x and y together")
    if req.seed >= 2 ** 31:
        raise Invalid("seed", req.seed, "allowed < 0 (the next episode) or 0..2^31-1")


# -- counting ----------------------------------------------------------------------------------
class Drops:
    """Per-node counters: messages taken in per topic, dropped per topic and field, with one
    warning per topic.field at most every ``warn_every_s`` (a flood must not flood the log).
    """

    def __init__(self, warn_every_s: float = 5.0, clock: Callable[[], float] = time.monotonic
                 ) -> None:
        self.received: Dict[str, int] = {}
        self.dropped: Dict[str, int] = {}
        self.warn_every_s, self.clock = warn_every_s, clock
        self._warned: Dict[str, float] = {}

    def seen(self, topic: str) -> None:
        self.received[topic] = self.received.get(topic, 0) + 1

    def drop(self, topic: str, field: str, text: str) -> Optional[str]:
        """Count a drop; the warning to log now, or None while this key is throttled."""
        key = f"{topic}.{field}"
        n = self.dropped[key] = self.dropped.get(key, 0) + 1
        now = self.clock()
        if now - self._warned.get(key, -math.inf) < self.warn_every_s:
            return None
        self._warned[key] = now
        return f"dropped {topic}: {text} ({n} so far)"

    def take(self, topic: str, check: Callable[..., Any], *args) -> Tuple[bool, Any, Optional[str]]:
        """(ok, check(*args), None), or (False, None, warning) when it raises Invalid."""
        self.seen(topic)
        try:
            return True, check(*args), None
        except Invalid as e:
            return False, None, self.drop(topic, e.field, str(e))

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())

    def values(self) -> List[Tuple[str, str]]:
        """(key, value) pairs for a diagnostic status: received.<topic>, dropped.<topic>.<field>."""
        return ([(f"received.{k}", str(v)) for k, v in sorted(self.received.items())]
                + [(f"dropped.{k}", str(v)) for k, v in sorted(self.dropped.items())])


def all_finite(*values) -> bool:
    """Every number in values (floats or arrays) is finite: the last gate before publishing."""
    return all(bool(np.isfinite(np.asarray(v, dtype=np.float64)).all()) for v in values)
