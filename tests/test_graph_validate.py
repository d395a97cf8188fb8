"""Pure parts of issue 10, no ROS: the nodes' input checks (owc_common.validate), the drop
counters, and the twin's stop / liveliness / timeout policy (owc_sim.twin) on a fake clock.

Messages are SimpleNamespace stand-ins: the checks read fields by attribute only.
"""
import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from owc_common import validate as v
from owc_sim.core import EnvConfig
from owc_sim.twin import SimTwin, Timeouts

NAN, INF = math.nan, math.inf


def t(sec=0, nanosec=0):
    return NS(sec=sec, nanosec=nanosec)


def header(**kw):
    return NS(stamp=t(**kw))


def cmd(**kw):
    base = dict(robot_id=0, header=header(), theta=0.5, distance=0.1, stop=False)
    return NS(**{**base, **kw})


# -- checks ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, field", [
    ({"theta": NAN}, "theta"), ({"theta": INF}, "theta"), ({"theta": 100.0}, "theta"),
    ({"distance": NAN}, "distance"), ({"distance": -0.1}, "distance"),
    ({"distance": 0.5}, "distance"), ({"robot_id": 4}, "robot_id"),
    ({"header": header(nanosec=10**9)}, "header.stamp.nanosec"),
])
def test_command_fields_are_named(kw, field):
    with pytest.raises(v.Invalid) as e:
        v.check_command(cmd(**kw), 0, max_distance=0.2)
    assert e.value.field == field


def test_command_valid_and_stop_ignores_theta():
    assert v.check_command(cmd(), 0, 0.2) == (False, 0.5, pytest.approx(0.1))
    assert v.check_command(cmd(distance=0.2), 0, 0.2)[2] == pytest.approx(0.2)  # = S: fine
    assert v.check_command(cmd(stop=True, theta=NAN, distance=INF), 0, 0.2) == (True, 0.0, 0.0)


def _scan(width=4, rgb=None, robot_id=0):
    rgb = [0.0] * (3 * width) if rgb is None else rgb
    return NS(robot_id=robot_id, header=header(sec=1), width=width, rgb=rgb)


def test_scan_checks_width_size_and_values():
    k, scan = v.check_scan(_scan(), 0, 4)
    assert k == 10**9 and scan.shape == (4, 3) and scan.dtype == np.float32
    for m, field in [(_scan(width=10, rgb=[0.0] * 12), "width"), (_scan(rgb=[0.0] * 11), "rgb"),
                     (_scan(rgb=[0.0] * 11 + [NAN]), "rgb"), (_scan(rgb=[0.0] * 11 + [1.5]), "rgb"),
                     (_scan(robot_id=2), "robot_id")]:
        with pytest.raises(v.Invalid) as e:
            v.check_scan(m, 0, 4)
        assert e.value.field == field


def _frame(**kw):
    base = dict(receiver_id=0, sender_id=1, state_stamp=t(), x=0.1, y=0.2, view_direction=0.3,
                topology=[True] * 6)
    return NS(**{**base, **kw})


@pytest.mark.parametrize("kw, field", [
    ({"sender_id": 99}, "sender_id"), ({"sender_id": 0}, "sender_id"),
    ({"receiver_id": 1}, "receiver_id"), ({"x": NAN}, "x"), ({"y": 1e30}, "y"),
    ({"view_direction": -INF}, "view_direction"), ({"topology": [True] * 5}, "topology"),
])
def test_frame_fields(kw, field):
    with pytest.raises(v.Invalid) as e:
        v.check_frame(_frame(**kw), 0, 3, 6)
    assert e.value.field == field


def test_round_count_text():
    assert v.check_round(NS(stamp=t(), frame_id="2"), 3) == (0, 2)
    assert v.check_round(NS(stamp=t(), frame_id=""), 3) == (0, 0)
    for bad in ("abc", "-1", "3", "1.0", "\u0663"):        # "3": more senders than robots
        with pytest.raises(v.Invalid, match="frame_id"):
            v.check_round(NS(stamp=t(), frame_id=bad), 3)


def test_light_chips_slot_and_size():
    ok = NS(header=header(), slot=1, n_chips=4, chips=bytes([0, 1, 1, 0, 7]), chip_rate=16e3)
    slot, chips, rate = v.check_light(ok, 2)
    assert slot == 1 and chips.tolist() == [0, 1, 1, 0] and rate == 16e3  # beyond n_chips: unused
    for kw, field in [({"chips": bytes([0, 2, 1, 0])}, "chips"), ({"slot": 2}, "slot"),
                      ({"n_chips": 9}, "n_chips"), ({"chip_rate": NAN}, "chip_rate")]:
        with pytest.raises(v.Invalid) as e:
            v.check_light(NS(**{**vars(ok), **kw}), 2)
        assert e.value.field == field


def test_pose_beacon_image_links_reset():
    pose = NS(robot_id=0, header=header(), x=0.1, y=0.2, view_direction=3.0)
    assert v.check_pose(pose, 0) == (0.1, 0.2, 3.0)
    with pytest.raises(v.Invalid, match="^x"):
        v.check_pose(NS(**{**vars(pose), "x": NAN}), 0)
    b = NS(sender_id=1, header=header(), x=0.5, y=0.0, view_direction=1.0, topology=[True] * 4)
    assert v.check_beacon(b, 1, 32)[:3] == (0.5, 0.0, 1.0)
    with pytest.raises(v.Invalid, match="topology"):
        v.check_beacon(NS(**{**vars(b), "topology": [True] * 33}), 1, 32)
    with pytest.raises(v.Invalid, match="x"):
        v.check_beacon(NS(**{**vars(b), "x": 40.0}), 1, 32)     # beyond the beacon's mm range
    img = NS(header=header(), encoding="rgb8", width=4, height=2, step=12, data=bytes(24))
    assert v.check_image(img, -1) == (2, 4)
    for kw, field in [({"encoding": "mono8"}, "encoding"), ({"width": 0}, "width"),
                      ({"data": bytes(23)}, "data"), ({"step": 11}, "step")]:
        with pytest.raises(v.Invalid) as e:
            v.check_image(NS(**{**vars(img), **kw}), -1)
        assert e.value.field == field
    with pytest.raises(v.Invalid, match="height"):
        v.check_image(img, 5)                                   # the configured row is missing
    links = NS(header=header(), n_robots=2, heard=[0, 1, 1, 0])
    assert v.check_links(links, 2) == [0, 1, 1, 0]
    for kw, field in [({"heard": [0, 2, 1, 0]}, "heard"), ({"heard": [0, 1, 1]}, "heard"),
                      ({"n_robots": 3}, "n_robots")]:
        with pytest.raises(v.Invalid) as e:
            v.check_links(NS(**{**vars(links), **kw}), 2)
        assert e.value.field == field
    req = NS(robot_x=[0.1, 0.2], robot_y=[0.0, 0.0], robot_view_direction=[], landmark_x=[],
             landmark_y=[], seed=-1)
    v.check_reset(req, 2, 2, 1.0)
    with pytest.raises(v.Invalid, match="robot_x"):
        v.check_reset(NS(**{**vars(req), "robot_x": [NAN, 0.0]}), 2, 2, 1.0)
    with pytest.raises(v.Invalid, match="robot_y"):
        v.check_reset(NS(**{**vars(req), "robot_y": [0.0]}), 2, 2, 1.0)


def test_drops_count_per_field_and_throttle_warnings():
    now = [0.0]
    d = v.Drops(warn_every_s=5.0, clock=lambda: now[0])
    ok, val, warn = d.take("cmd", v.check_command, cmd(), 0, 0.2)
    assert ok and warn is None and d.received == {"cmd": 1}
    warnings = [d.take("cmd", v.check_command, cmd(theta=NAN), 0, 0.2)[2] for _ in range(3)]
    assert "theta" in warnings[0] and warnings[1:] == [None, None]   # one warning per 5 s
    now[0] = 6.0
    assert d.take("cmd", v.check_command, cmd(theta=NAN), 0, 0.2)[2] is not None
    assert d.dropped == {"cmd.theta": 4} and d.total_dropped == 4
    assert ("dropped.cmd.theta", "4") in d.values() and ("received.cmd", "5") in d.values()


# -- twin: commands, stops, timeouts ------------------------------------------------------------
class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _twin(**timeouts):
    clock = Clock()
    twin = SimTwin(EnvConfig(), seed=1, timeouts=Timeouts(**timeouts), clock=clock)
    return twin, clock, twin.reset()


def test_nan_command_never_reaches_the_world():
    # before: accepted, and the NaN spread through the contacts to every robot (x = -1.0)
    twin, _, st = _twin()
    assert not twin.command(0, st.tick, NAN, 0.1, False)
    assert not twin.command(0, st.tick, 0.0, INF, False)
    for i in range(3):
        assert twin.command(i, st.tick, 0.0, 0.0, False)
    nxt = twin.step()
    assert np.isfinite(nxt.pos).all() and np.allclose(nxt.pos, st.pos, atol=1e-6)


def test_stop_holds_whatever_its_tick():
    # before: a stop stamped with an older tick was dropped and the team waited cmd_timeout_s
    twin, _, st = _twin()
    twin.command(0, st.tick, 0.0, 0.1, False)
    twin.command(2, st.tick, 0.0, 0.1, False)
    assert twin.command(1, st.tick - 5, 0.0, 0.0, stop=True)
    assert twin.all_commanded() and twin.stopped == {1: "stop"}
    twin.step()
    st = twin.state
    assert not twin.command(1, st.tick - 1, 0.0, 0.1, False)     # a stale move: ignored
    assert twin.command(1, st.tick, 0.0, 0.1, False) and 1 in twin.active  # back


def test_lost_policy_stops_its_robot_the_others_go_on():
    twin, _, st = _twin()
    twin.command(0, st.tick, 0.0, 0.1, False)
    twin.command(2, st.tick, 0.0, 0.1, False)
    assert not twin.all_commanded()
    assert twin.stop(1, "liveliness") and not twin.stop(1, "liveliness")  # once
    assert twin.all_commanded()
    nxt = twin.step()
    assert np.allclose(nxt.pos[1], st.pos[1], atol=1e-3)     # stays put


def test_stalled_resends_at_start_then_drops_the_silent():
    twin, clock, st = _twin(resend_s=0.5, cmd_timeout_s=2.0)
    clock.now += 0.3
    assert twin.stalled({0, 1, 2}) == ("wait", [])
    clock.now += 0.3
    assert twin.stalled(set()) == ("resend", [])           # nobody commanded yet: discovery
    for i in range(3):
        twin.command(i, st.tick, 0.0, 0.0, False)
    st = twin.step()
    assert twin.started
    twin.command(0, st.tick, 0.0, 0.0, False)
    clock.now += 1.9
    assert twin.stalled(None) == ("wait", [])
    clock.now += 0.2
    assert twin.stalled(None) == ("drop", [1, 2])          # round out, commands missing
    assert twin.all_commanded() and twin.stopped == {1: "silent", 2: "silent"}
    st = twin.step()
    twin.command(1, st.tick, 0.0, 0.0, False)
    clock.now += 2.5                                       # robot 0's beacon never came
    assert twin.stalled({1}) == ("drop", [0])


def test_realtime_commands_stop_and_silence():
    twin, clock, _ = _twin(realtime_silent_s=0.5)
    assert not twin.command_realtime(0, NAN, 0.1, False)
    twin.command_realtime(0, 0.0, 0.1, False)
    twin.command_realtime(1, 0.0, 0.1, False)
    assert twin.command_realtime(1, 0.0, 0.0, stop=True) and 1 not in twin.commands
    clock.now += 0.6
    assert twin.realtime_silent() == [0]                   # 1 stopped already, 2 never moved
    assert twin.stopped == {0: "silent", 1: "stop"}
