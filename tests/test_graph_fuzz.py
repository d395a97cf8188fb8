"""Topic-level fuzz (issue 10): every node of the graph in its own process, each under a
namespace of its own so that only the fuzzer talks to it, gets random and adversarial
messages (NaN, inf, huge, empty, wrong sizes, unknown ids, bad stamps) on every input topic
for a few seconds, mixed with valid ones so that the paths behind the checks run too.

Then: every node is alive, nothing it published holds a NaN or inf, and its ``diagnostics``
counted drops on every topic that got bad messages. Prints messages tried / received /
dropped per node. The camera node has no input topics (its frame check is in
test_graph_validate); the MCU bridge runs only where the simavr harness is already built.
"""
import math
import random
import time

import numpy as np
import pytest

from fuzz_helpers import DiagWatch, bad_float, bad_int, nonfinite, stamp, wait_matched
from graph_helpers import make_checkpoint, stop_all
from ros_helpers import REPO, NodeProcess, spin_until

pytestmark = pytest.mark.ros
QOS = 50
FUZZ_S = 8.0
W, M = 64, 6                        # the small checkpoint: simple_spread, 3 agents + 3 landmarks
FOV = math.radians(100.0)           # its camera FOV (LineScan.fov of a good scan, rad)
FW = REPO / "ros2_ws/src/owc_hw/firmware"
HARNESS, FIRMWARE = FW / "sim/build/owc_link_sim", FW / "build/owc_link.elf"


def _maybe(rng, valid, bad, p_bad=0.6):
    return bad(rng) if rng.random() < p_bad else valid


def _stamp(rng):
    if rng.random() < 0.1:
        from builtin_interfaces.msg import Time
        return Time(sec=rng.randrange(1000), nanosec=rng.choice([10**9, 2**32 - 1]))
    return stamp(rng.randrange(10000))


# -- message factories: valid base, one or more fields made bad at random ---------------------
def cmd_msg(rng, robot, cls):
    m = cls(robot_id=_maybe(rng, robot, lambda r: bad_int(r, 3), 0.1),
            theta=_maybe(rng, rng.uniform(-3, 3), bad_float, 0.3),
            distance=_maybe(rng, rng.uniform(0, 0.2), lambda r: r.choice(
                [math.nan, math.inf, -0.5, 1e30, 5.0]), 0.3), stop=rng.random() < 0.03)
    m.header.stamp = _stamp(rng)
    return m


def light_msg(rng, n_slots, cls):
    from owc_hw.link import encode_beacon, frame_chips

    chips = frame_chips(encode_beacon(rng.randrange(3), rng.randrange(65536),
                                      rng.uniform(-1, 1), rng.uniform(-1, 1), 0.5, [1, 0] * 3))
    raw = chips.tobytes()
    kind = rng.randrange(6)
    if kind == 0:
        raw = rng.randbytes(rng.randrange(400))   # noise: chips > 1 too
    n = len(raw) if kind != 1 else len(raw) + rng.choice([1, 10**6])
    m = cls(robot_id=rng.randrange(5), slot=rng.randrange(n_slots) if kind != 2 else
            bad_int(rng, n_slots), chip_rate=16000.0 if kind != 3 else bad_float(rng),
            n_chips=min(n, 2**32 - 1), chips=raw if kind != 4 else b"")
    m.header.stamp = _stamp(rng)
    return m


def scan_msg(rng, cls, k=None):
    width = W if k is not None or rng.random() < 0.5 else rng.choice([0, 1, 10, 63, 65, 10**6])
    n = 3 * W if k is not None else rng.choice([3 * W, 3 * W - 1, 0, 3])
    rgb = np.zeros(n, np.float32) if k is not None else np.asarray(
        [rng.random() for _ in range(n)], np.float32)
    if k is None and n and rng.random() < 0.5:
        rgb[rng.randrange(n)] = rng.choice([math.nan, math.inf, -1.0, 2.0])
    fov = FOV if k is not None or rng.random() < 0.9 else rng.choice([1.7, 0.0, math.nan])
    m = cls(robot_id=0 if k is not None or rng.random() < 0.9 else 7, fov=fov,
            view_direction=0.0, width=min(width, 2**32 - 1), rgb=rgb.tolist())
    m.header.stamp = stamp(k) if k is not None else _stamp(rng)
    return m


def pose_msg(rng, robot, cls, k=None):
    ok = k is not None
    m = cls(robot_id=robot if ok or rng.random() < 0.9 else bad_int(rng, 4),
            x=rng.uniform(-0.9, 0.9) if ok else _maybe(rng, 0.1, bad_float),
            y=rng.uniform(-0.9, 0.9) if ok else _maybe(rng, 0.1, bad_float),
            heading=0.0, view_direction=0.3 if ok else _maybe(rng, 0.3, bad_float), valid=True)
    m.header.stamp = stamp(k) if ok else _stamp(rng)
    return m


def status_msg(rng, cls, k=None):
    ok = k is not None
    m = cls(task="simple_spread", step=1 if ok else rng.choice([0, 5, 21, 2**32 - 1]),
            max_steps=20, done=False if ok else rng.random() < 0.2,
            reward=[math.nan, math.inf] if not ok else [], covered_fraction=math.nan)
    m.header.stamp = stamp(k) if ok else _stamp(rng)
    return m


def frame_msg(rng, cls):
    m = cls(receiver_id=_maybe(rng, 0, lambda r: bad_int(r, 1), 0.1),
            sender_id=_maybe(rng, rng.choice([1, 2]), lambda r: r.choice([0, 3, 99, 2**32 - 1])),
            x=_maybe(rng, 0.1, bad_float, 0.2), y=0.2, view_direction=_maybe(rng, 0.5, bad_float,
                                                                              0.2),
            topology=[True] * rng.choice([M, M, 0, M - 1, M + 1, 40]), crc_ok=True)
    m.state_stamp = _stamp(rng)
    return m


def round_msg(rng, cls, k=None):
    text = "0" if k is not None else rng.choice(["", "0", "1", "2", "3", "99", "abc", "-1",
                                                 "1e3", " 1", "\u0663", "9" * 40])
    return cls(stamp=stamp(k) if k is not None else _stamp(rng), frame_id=text)


def beacon_msg(rng, robot, cls):
    m = cls(sender_id=_maybe(rng, robot, lambda r: bad_int(r, 3), 0.1),
            x=_maybe(rng, rng.uniform(-1, 1),
                     lambda r: r.choice([math.nan, math.inf, 40.0, -1e30])),
            y=_maybe(rng, 0.0, bad_float, 0.2), view_direction=_maybe(rng, 1.0, bad_float, 0.2),
            topology=[rng.random() < 0.5 for _ in range(rng.choice([0, 4, 6, 32, 33, 100]))])
    m.header.stamp = _stamp(rng)
    return m


def image_msg(rng, cls):
    h, w = rng.choice([1, 8, 0]), rng.choice([64, 1, 0, 5000, 2**31])
    step = rng.choice([3 * w, 3 * w - 1, 0, 3 * w + 4]) % 2**32
    size = rng.choice([step * h, max(step * h - 1, 0), 0, 17]) if step * h < 10**6 else 10
    m = cls(height=h, width=w, encoding=rng.choice(["rgb8", "rgb8", "bgr8", "mono8", ""]),
            is_bigendian=0, step=step, data=rng.randbytes(size))
    m.header.stamp = _stamp(rng)
    return m


def links_msg(rng, cls):
    n = rng.choice([4, 4, 0, 3, 9])
    m = cls(n_robots=rng.choice([2, 2, 2, 0, 3, 2**32 - 1]),
            heard=[rng.choice([0, 1, 1, 2, 255]) for _ in range(n)])
    m.header.stamp = _stamp(rng)
    return m


# -- the graph under fuzz ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def nodes(ros_context, tmp_path_factory):
    log = tmp_path_factory.mktemp("fuzz_logs")
    ckpt = make_checkpoint(log / "small")
    procs = {
        "sim": NodeProcess("owc_sim", "sim_node", log_dir=log, namespace="/fz_sim",
                           params={"n_agents": 2, "mode": "realtime", "rate_hz": 20.0,
                                   "max_steps": 1000}),
        "policy": NodeProcess("owc_policy", "policy_node", log_dir=log, namespace="/fz_pol/robot0",
                              params={"checkpoint": str(ckpt)}),
        "transceiver": NodeProcess("owc_hw", "transceiver_node", log_dir=log,
                                   namespace="/fz_tx/robot0", params={"n_slots": 3}),
        "linescan": NodeProcess("owc_hw", "linescan_node", log_dir=log,
                                namespace="/fz_ls/robot0"),
        "toio": NodeProcess("owc_hw", "toio_node", log_dir=log, namespace="/fz_toio/robot3",
                            params={"backend": "fake", "estop_topic": "/fz_estop",
                                    "tuning_rx_topics": "/fz_toio_rx"}),
    }
    if HARNESS.is_file() and FIRMWARE.is_file():
        procs["bridge"] = NodeProcess("owc_hw", "mcu_bridge_node", log_dir=log,
                                      namespace="/fz_br",
                                      params={"n_robots": 2, "links_dir": str(log / "mcu"),
                                              "links_topic": "/fz_links"})
    yield procs
    bad = stop_all(procs)
    assert not bad, bad


def test_every_node_survives_fuzz(nodes, ros_node):
    from owc_msgs.msg import (Beacon, EpisodeStatus, LineScan, MoveCommand, OpticalSignal,
                              OwcFrame, RobotPose)
    from owc_msgs.srv import ResetWorld
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image
    from owc_msgs.msg import OwcLinks
    from std_msgs.msg import Header

    from owc_common.qos import latched_qos

    import rclpy

    rng = random.Random(10)
    n = ros_node
    pub = lambda cls, topic: n.create_publisher(cls, topic, QOS)  # noqa: E731
    # (node, topic as the node counts it) -> (publisher, factory)
    inputs = {
        ("sim", "robot0/cmd"): (pub(MoveCommand, "/fz_sim/robot0/cmd"),
                                lambda: cmd_msg(rng, 0, MoveCommand)),
        ("sim", "robot1/owc/light_out"): (pub(OpticalSignal, "/fz_sim/robot1/owc/light_out"),
                                          lambda: light_msg(rng, 2, OpticalSignal)),
        ("policy", "scan"): (pub(LineScan, "/fz_pol/robot0/scan"), lambda: scan_msg(rng, LineScan)),
        ("policy", "pose"): (pub(RobotPose, "/fz_pol/robot0/pose"),
                             lambda: pose_msg(rng, 0, RobotPose)),
        ("policy", "/episode"): (pub(EpisodeStatus, "/episode"),
                                 lambda: status_msg(rng, EpisodeStatus)),
        ("policy", "owc/rx"): (pub(OwcFrame, "/fz_pol/robot0/owc/rx"),
                               lambda: frame_msg(rng, OwcFrame)),
        ("policy", "owc/round"): (pub(Header, "/fz_pol/robot0/owc/round"),
                                  lambda: round_msg(rng, Header)),
        ("transceiver", "beacon"): (pub(Beacon, "/fz_tx/robot0/beacon"),
                                    lambda: beacon_msg(rng, 0, Beacon)),
        ("transceiver", "owc/light_in"): (pub(OpticalSignal, "/fz_tx/robot0/owc/light_in"),
                                          lambda: light_msg(rng, 3, OpticalSignal)),
        ("linescan", "camera/image"): (pub(Image, "/fz_ls/robot0/camera/image"),
                                       lambda: image_msg(rng, Image)),
        ("linescan", "pose"): (pub(RobotPose, "/fz_ls/robot0/pose"),
                               lambda: pose_msg(rng, 0, RobotPose)),
        ("toio", "cmd"): (pub(MoveCommand, "/fz_toio/robot3/cmd"),
                          lambda: cmd_msg(rng, 3, MoveCommand)),
    }
    if "bridge" in nodes:
        inputs[("bridge", "/fz_links")] = (
            n.create_publisher(OwcLinks, "/fz_links", latched_qos()),
            lambda: links_msg(rng, OwcLinks))
    ns = {"sim": "/fz_sim", "policy": "/fz_pol/robot0", "transceiver": "/fz_tx/robot0",
          "linescan": "/fz_ls/robot0", "toio": "/fz_toio/robot3", "bridge": "/fz_br"}
    diag = {k: DiagWatch(n, f"{ns[k]}/diagnostics") for k in nodes}
    outputs, bad_out = {}, []

    def listen(cls, topic):
        def on(m):
            outputs[topic] = outputs.get(topic, 0) + 1
            if nonfinite(m):
                bad_out.append((topic, nonfinite(m)))
        n.create_subscription(cls, topic, on, QOS)

    for cls, topic in [(RobotPose, "/fz_sim/robot0/pose"), (EpisodeStatus, "/fz_sim/episode"),
                       (OpticalSignal, "/fz_sim/robot0/owc/light_in"), (Clock, "/clock"),
                       (Beacon, "/fz_pol/robot0/beacon"), (MoveCommand, "/fz_pol/robot0/cmd"),
                       (OwcFrame, "/fz_tx/robot0/owc/rx"),
                       (OpticalSignal, "/fz_tx/robot0/owc/light_out"),
                       (LineScan, "/fz_ls/robot0/scan"), (RobotPose, "/fz_toio/robot3/pose")]:
        listen(cls, topic)
    assert wait_matched(n, [p for p, _ in inputs.values()], timeout=90.0), \
        {k: p.output()[-1500:] for k, p in nodes.items()}
    reset = n.create_client(ResetWorld, "/fz_sim/reset_world")
    assert reset.wait_for_service(timeout_sec=30.0)

    tried = {key: 0 for key in inputs}
    valid_ticks, t0, k = 0, time.monotonic(), 10**6
    while time.monotonic() - t0 < FUZZ_S:
        for key, (p, make) in inputs.items():
            p.publish(make())
            tried[key] += 1
        if rng.random() < 0.15:             # a whole valid tick for the policy: it acts on it
            k += 1
            valid_ticks += 1
            for t in ("scan", "pose", "/episode", "owc/round"):
                tried[("policy", t)] += 1
            inputs[("policy", "scan")][0].publish(scan_msg(rng, LineScan, k))
            inputs[("policy", "pose")][0].publish(pose_msg(rng, 0, RobotPose, k))
            inputs[("policy", "/episode")][0].publish(status_msg(rng, EpisodeStatus, k))
            inputs[("policy", "owc/round")][0].publish(round_msg(rng, Header, k))
        if rng.random() < 0.05:
            reset.call_async(ResetWorld.Request(seed=rng.choice([-1, 3, 2**40]),
                                                robot_x=rng.choice([[], [0.1, math.nan], [5.0, 0.0],
                                                                    [0.1]]), robot_y=[0.0, 0.0]))
        rclpy.spin_once(n, timeout_sec=0.01)
    spin_until(n, lambda: False, timeout=2.5)   # last counters (diagnostics at 1 Hz)

    def counts(name, topic):
        got = diag[name].of(name if name != "bridge" else "mcu_bridge")
        return got, got.get(f"received.{topic}", 0), sum(
            v for c, v in got.items() if c.startswith(f"dropped.{topic}."))

    print(f"\nfuzz {FUZZ_S:.0f} s, {valid_ticks} valid policy ticks; outputs {outputs}")
    for name in nodes:
        print(f"  {name}: " + ", ".join(
            f"{t}: tried {tried[(name, t)]} received {counts(name, t)[1]} dropped "
            f"{counts(name, t)[2]}" for node_name, t in inputs if node_name == name))
    for name, proc in nodes.items():
        assert proc.alive(), (name, proc.output()[-3000:])
    assert not bad_out, bad_out[:10]
    for name, topic in inputs:
        got, _, dropped = counts(name, topic)
        assert dropped > 0, (name, topic, got)
        assert not any(c.endswith(".unexpected") for c in got), (name, got)
    assert outputs.get("/fz_pol/robot0/cmd", 0) > 0, "the policy never acted on a valid tick"
    assert outputs.get("/fz_sim/robot0/pose", 0) > 0 and outputs.get("/fz_tx/robot0/owc/light_out")
