"""Topic level, one time base (issue 10): the sim publishes ``/clock`` (its tick's stamp), a
node started with use_sim_time:=true stamps from it, and ``/owc/links`` (owc_msgs/OwcLinks,
latched) carries the stamp of the state it describes."""
import pytest

from fuzz_helpers import stamp, wait_matched
from ros_helpers import NodeProcess, spin_until

pytestmark = pytest.mark.ros
QOS = 50


def test_clock_links_stamp_and_use_sim_time(ros_context, tmp_path):
    from owc_hw.link import encode_beacon, frame_chips
    from owc_msgs.msg import EpisodeStatus, OpticalSignal, OwcFrame, OwcLinks
    from rosgraph_msgs.msg import Clock

    from owc_common.qos import latched_qos

    node = ros_context.create_node("time_base")
    sim = NodeProcess("owc_sim", "sim_node", log_dir=tmp_path, namespace="/tm",
                      params={"n_agents": 2})
    tx = NodeProcess("owc_hw", "transceiver_node", log_dir=tmp_path, namespace="/tm_tx/robot0",
                     params={"n_slots": 2, "use_sim_time": True})
    try:
        clock, links, status, frames = [], [], [], []
        node.create_subscription(Clock, "/clock", clock.append, 10)
        node.create_subscription(OwcLinks, "/tm/owc/links", links.append, latched_qos())
        node.create_subscription(EpisodeStatus, "/tm/episode", status.append, QOS)
        node.create_subscription(OwcFrame, "/tm_tx/robot0/owc/rx", frames.append, QOS)
        assert spin_until(node, lambda: clock and links and status, timeout=30.0), \
            sim.output()[-2000:]
        st = status[-1]
        assert clock[-1].clock == st.header.stamp          # sim time = the newest tick's stamp
        assert links[0].n_robots == 2 and len(links[0].heard) == 4
        assert links[0].header.stamp == stamp(0) and links[0].header.frame_id == "world"
        # the sim stands still (lockstep, nobody commands): its clock stays at the tick's time
        light = node.create_publisher(OpticalSignal, "/tm_tx/robot0/owc/light_in", QOS)
        assert wait_matched(node, [light]), tx.output()[-2000:]
        chips = frame_chips(encode_beacon(1, 5, 0.1, 0.2, 0.3, [1, 0, 0, 1]))
        m = OpticalSignal(robot_id=0, slot=1, chip_rate=16e3, n_chips=len(chips),
                          chips=chips.tobytes())
        m.header.stamp = st.header.stamp
        assert spin_until(node, lambda: light.publish(m) or frames, timeout=10.0, period=0.2), \
            tx.output()[-2000:]
        got = frames[0].header.stamp
        assert got.sec < 1000, f"stamped {got.sec} s: wall clock, not the sim's /clock"
        assert (got.sec, got.nanosec) <= (clock[-1].clock.sec, clock[-1].clock.nanosec)
    finally:
        bad = [p.stop() for p in (tx, sim)]
        node.destroy_node()
    assert bad == [0, 0], sim.output()[-2000:] + tx.output()[-2000:]
