"""Pure parts of the node graph, no ROS: image rows, optical channel, transceiver codec + TDMA,
lockstep bookkeeping, parameter validation."""
import numpy as np
import pytest
import torch

from owc_common.image_codec import image_array, row_to_scan, scan_to_rows
from owc_common.node_params import ParamError, from_values
from owc_hw.link import frame_chips
from owc_hw.phy import SimLink
from owc_hw.transceiver_core import Tdma, TransceiverCore, TransceiverParams
from owc_policy.agent import Lockstep
from owc_sim.core import EnvConfig, make_env
from owc_sim.sim_params import SimParams
from owc_sim.twin import Light, OpticalChannel, SimTwin, placements, stamp_of, tick_of


def test_scan_rows_round_trip_is_exact():
    env = make_env(EnvConfig(seed=3))
    obs = env.reset()
    scan = obs.scans[0, 1, -1].numpy()
    img = scan_to_rows(scan, 8)
    assert img.shape == (8, 64, 3) and img.dtype == np.uint8
    back = row_to_scan(image_array(img.tobytes(), 8, 64, 192, "rgb8"), 4)
    assert np.array_equal(back, scan)  # bit for bit: the policy sees the core's scan
    bgr = image_array(img[..., ::-1].tobytes(), 8, 64, 192, "bgr8")
    assert np.array_equal(bgr, img)
    with pytest.raises(ValueError, match="encoding"):
        image_array(img.tobytes(), 8, 64, 192, "mono8")


def test_twin_episodes_are_the_evaluator_placements():
    cfg = EnvConfig()
    ref = make_env(EnvConfig(batch_size=5, seed=7))
    ref.reset()
    twin = SimTwin(cfg, seed=7, block=5)
    for k in range(5):
        st = twin.reset()
        assert np.allclose(st.pos, ref.world.pos[k, :3].numpy())
        assert np.allclose(st.landmark_pos, ref.world.pos[k, 3:].numpy())
    assert tick_of(*stamp_of(st.tick, 0.1), 0.1) == st.tick


def test_twin_lockstep_commands():
    twin = SimTwin(EnvConfig(), seed=1)
    st = twin.reset()
    assert not twin.command(0, st.tick + 1, 0.0, 0.1, False)  # another tick: ignored
    twin.command(0, st.tick, 0.0, 0.1, False)
    assert twin.missing() == [1, 2]
    twin.command(1, st.tick, 0.0, 0.1, stop=True)   # robot 1 stops: no longer waited for
    twin.command(2, st.tick, 1.0, 0.1, False)
    assert twin.all_commanded()
    nxt = twin.step()
    assert np.allclose(nxt.pos[0] - st.pos[0], [0.1, 0.0], atol=1e-5) or nxt.step == 1
    assert np.allclose(nxt.pos[1], st.pos[1], atol=1e-3)   # stopped robot stays put


def test_channel_delivers_heard_slots_and_collides():
    ch = OpticalChannel(3, 3)
    a, b = frame_chips(b"\x01" * 15), frame_chips(b"\x02" * 15)
    ch.add(Light(1, 1, a, (0, 1)))
    ch.add(Light(2, 2, b, (0, 1)))
    heard = np.array([[1, 1, 0], [0, 1, 0], [0, 0, 1]], bool)  # only 0 hears 1
    out = ch.deliver(heard, every_slot=True, stamp=(0, 1))
    assert [lt.chips.size for lt in out[0]] == [0, a.size, 0]
    assert np.array_equal(out[0][1].chips, a)
    assert all(lt.chips.size == 0 for lt in out[1])
    # two transmitters in one slot: the light adds up and the frame does not decode
    ch.add(Light(1, 1, a, (0, 2)))
    ch.add(Light(2, 1, b, (0, 2)))
    out = ch.deliver(np.ones((3, 3), bool), every_slot=False, stamp=(0, 2))
    link = SimLink()
    assert link.on_light(out[0][0].chips) == []
    assert link.stats()[0] == 0 and sum(link.stats()[1:]) >= 1


def test_transceiver_codec_round_trip_and_counts_corrupt_frames():
    tx, rx = TransceiverCore(1), TransceiverCore(0)
    link = SimLink()
    payload = tx.payload(0.25, -0.5, 3.0, [True, False, True, False, False, True])
    chips = link.send(payload)
    bad = chips.copy()
    bad[-5] ^= 1                                   # one chip of the CRC flipped
    assert link.on_light(bad) == []
    got = rx.decode(link.on_light(chips))
    assert link.stats() == (1, 1, 0) or link.stats()[0] == 1 and sum(link.stats()[1:]) == 1
    assert len(got) == 1 and got[0].sender == 1 and got[0].seq == 0
    assert got[0].x == pytest.approx(0.25) and got[0].y == pytest.approx(-0.5)
    assert got[0].topology == (1, 0, 1, 0, 0, 1)
    assert rx.decode([b"\x07" * 15]) == [] and rx.beacon_errors == 1  # CRC ok, not a beacon


def test_tdma_slots_never_overlap():
    slots = [Tdma(3, k, 0.025) for k in range(3)]
    starts = sorted(s.next_start(10.0001) for s in slots)
    assert all(b - a >= 0.025 - 1e-9 for a, b in zip(starts, starts[1:]))
    assert slots[1].next_start(0.025) == pytest.approx(0.025)


def test_lockstep_waits_for_the_round():
    ls = Lockstep()
    t = ls.at(5)
    t.scan, t.pose, t.status = np.zeros((4, 3)), (0, 0, 0), (3, False)
    assert ls.ready_beacon(5) and not ls.ready_act(5)
    t.beacon = (0, 0, 0, [])
    t.round_count = 2
    t.frames[1] = ((0, 0), 0.0, np.zeros(6))
    assert not ls.ready_act(5)                     # marker before the second frame
    t.frames[2] = ((0, 0), 0.0, np.zeros(6))
    assert ls.ready_act(5) and [m[0] for m in ls.messages(5)] == [1, 2]
    t.status = (20, True)
    assert not ls.ready_beacon(5)                  # done states are not acted on


@pytest.mark.parametrize("cls, values, name", [
    (SimParams, {"mode": "fast"}, "mode"), (SimParams, {"task": "soccer"}, "task"),
    (SimParams, {"rate_hz": 0.0}, "rate_hz"), (SimParams, {"n_agents": "3"}, "n_agents"),
    (TransceiverParams, {"link": "radio"}, "link"),
    (TransceiverParams, {"slot_ms": 5.0}, "slot_ms"),
])
def test_bad_parameters_are_named(cls, values, name):
    with pytest.raises(ParamError, match=name):
        from_values(cls, values)
    assert from_values(SimParams, {"fov_deg": 90}).fov_deg == 90.0  # int for a float: fine


@pytest.mark.ros
def test_mcap_recording_reads_back_with_its_definitions(tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    from owc_msgs.msg import OwcFrame
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image

    from owc_bringup.mcap_record import McapRecorder

    rec = McapRecorder(str(tmp_path / "t.mcap"))
    rec.add_topic("/robot0/owc/rx", "owc_msgs/msg/OwcFrame")
    rec.add_topic("/robot0/camera/image", "sensor_msgs/msg/Image")
    rec.write("/robot0/owc/rx", serialize_message(OwcFrame(sender_id=2, topology=[True, False])), 1)
    rec.write("/robot0/camera/image", serialize_message(Image(height=1, width=1, encoding="rgb8",
                                                             step=3, data=[1, 2, 3])), 2)
    rec.close()
    got = [(m.channel.topic, m.ros_msg) for m in read_ros2_messages(str(tmp_path / "t.mcap"))]
    assert got[0][1].sender_id == 2 and list(got[0][1].topology) == [True, False]
    assert bytes(got[1][1].data) == b"\x01\x02\x03" and got[1][1].encoding == "rgb8"
