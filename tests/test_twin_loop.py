"""The sim node's state machine without a node (owc_sim.twin_loop): lockstep rounds and steps,
the start-up resend, a silent robot dropped after cmd_timeout_s and coming back, a lost policy,
episode ends and the episode limit, realtime ticks, reset_world placements."""
import numpy as np
import pytest

from owc_sim.core import EnvConfig
from owc_sim.sim_params import SimParams
from owc_sim.twin import OpticalChannel, SimTwin, Timeouts, stamp_of
from owc_sim.twin_loop import LOCKSTEP_POLL_S, Publish, Round, Summary, TwinLoop

DT = 0.1
CHIPS = np.array([0, 1, 1, 0, 1, 0], np.uint8)


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def make(mode="lockstep", episodes=0, max_steps=20, comm="owc", **timeouts):
    clock = Clock()
    twin = SimTwin(EnvConfig(max_steps=max_steps, comm=comm), seed=1, timeouts=Timeouts(**timeouts),
                   clock=clock)
    loop = TwinLoop(twin, OpticalChannel(twin.n, twin.n), mode, DT, episodes)
    return loop, clock, loop.start()


def kinds(out):
    return [type(a).__name__ for a in out.actions]


def stamp(loop, back=0):
    return stamp_of(loop.twin.state.tick - back, DT)


def beacons(loop, robots):
    return [loop.light(i, i, CHIPS, 1000.0, stamp(loop)) for i in robots]


def commands(loop, robots, s=0.0):
    return [loop.command(i, stamp(loop), 0.0, s, False) for i in robots]


def test_start_publishes_the_first_reset_state():
    loop, _, out = make()
    assert kinds(out) == ["Publish"] and out.actions[0].state.tick == 0
    assert not out.actions[0].repeat and loop.covered == [out.actions[0].state.covered_fraction]
    assert loop.timer_period_s == LOCKSTEP_POLL_S


def test_lockstep_round_then_step():
    loop, _, _ = make()
    first = beacons(loop, [0, 1])
    assert all(o.actions == [] for o in first)            # robot 2's light still missing
    assert loop.light(2, 2, CHIPS, 1000.0, stamp(loop, back=1)).actions == []  # stale tick
    out = beacons(loop, [2])[0]
    assert kinds(out) == ["Round"] and isinstance(out.actions[0], Round)
    lights = out.actions[0].lights
    assert sorted(lights) == [0, 1, 2] and all(len(v) == 3 for v in lights.values())
    again = beacons(loop, [1])[0]                           # a resent beacon: round missed
    assert kinds(again) == ["Round"] and again.actions[0].lights is lights
    assert [o.actions for o in commands(loop, [0, 1])] == [[], []]
    out = commands(loop, [2])[0]
    assert kinds(out) == ["Publish"] and out.actions[0].state.tick == 1
    assert loop.round_sent is None                          # the new tick opens a new round


def test_startup_resend_republishes_the_tick_and_its_round():
    loop, clock, _ = make(resend_s=0.5, cmd_timeout_s=2.0)
    clock.now += 0.3
    assert loop.timer().actions == []                       # not yet
    clock.now += 0.3
    out = loop.timer()                                      # nobody answered: discovery
    assert kinds(out) == ["Publish"] and out.actions[0].repeat
    assert out.actions[0].state.tick == 0 and len(loop.covered) == 1  # not a new step
    beacons(loop, [0, 1, 2])
    clock.now += 0.6
    out = loop.timer()
    assert kinds(out) == ["Publish", "Round"] and out.actions[0].repeat


def test_silent_robot_dropped_after_timeout_then_comes_back():
    loop, clock, _ = make(resend_s=0.5, cmd_timeout_s=2.0)
    beacons(loop, [0, 1, 2])
    commands(loop, [0, 1, 2])                               # started: all answered once
    assert loop.twin.state.tick == 1
    beacons(loop, [0, 2])                                   # robot 1 goes quiet
    commands(loop, [0, 2])
    clock.now += 1.9
    assert loop.timer().actions == []                       # resend is only at start-up
    clock.now += 0.2
    out = loop.timer()
    assert out.diagnostics and out.log == [("warn", "robots [1] silent for more than 2 s: "
                                                    "stopped")]
    assert loop.twin.stopped == {1: "silent"}
    assert kinds(out) == ["Round", "Publish"]               # the round, then the next tick
    assert out.actions[1].state.tick == 2
    # back: its command for the current tick puts it in the wait set again
    beacons(loop, [0, 2])
    assert loop.round_sent is not None                      # the round did not wait for it
    commands(loop, [0])
    assert loop.command(1, stamp(loop), 0.0, 0.0, False).actions == []
    assert 1 in loop.twin.active and not loop.twin.stopped
    out = commands(loop, [2])[0]
    assert kinds(out) == ["Publish"]
    beacons(loop, [0, 2])
    assert loop.round_sent is None                          # now the round waits for robot 1
    assert kinds(beacons(loop, [1])[0]) == ["Round"]


def test_drop_while_the_round_is_open_uses_the_missing_light():
    loop, clock, _ = make(cmd_timeout_s=2.0)
    beacons(loop, [0, 1, 2])
    commands(loop, [0, 1, 2])
    beacons(loop, [1])                                      # 0 and 2 send no light at all
    clock.now += 2.5
    out = loop.timer()
    assert sorted(loop.twin.stopped) == [0, 2] and "[0, 2]" in out.log[0][1]
    assert kinds(out) == ["Round"]                          # round out; robot 1's cmd missing
    assert kinds(commands(loop, [1])[0]) == ["Publish"]


def test_stop_command_and_lost_policy():
    loop, _, _ = make()
    beacons(loop, [0, 1, 2])
    commands(loop, [0])
    out = loop.command(1, stamp(loop, back=5), 0.0, 0.0, True)   # a stop of any tick holds
    assert out.log == [("info", "robot 1 stopped (its stop command)")] and out.diagnostics
    assert kinds(out) == []                                 # robot 2 still missing
    out = loop.lost(2)
    assert out.diagnostics and "liveliness" in out.log[0][1]
    assert kinds(out) == ["Publish"]                        # robot 0 goes on alone
    assert loop.lost(2).actions == [] and not loop.lost(2).diagnostics  # once


def run_episode(loop):
    outs = []
    while not any(isinstance(a, Summary) for o in outs for a in o.actions):
        beacons(loop, range(loop.n))
        outs += commands(loop, range(loop.n), s=0.05)
    return outs


def test_episode_end_resets_and_summarises():
    loop, _, _ = make(max_steps=3)
    outs = run_episode(loop)
    acts = outs[-1].actions
    assert kinds(outs[-1]) == ["Publish", "Summary", "Publish"]
    assert acts[0].state.done and acts[2].state.step == 0 and acts[2].state.episode == 1
    rec = acts[1].record
    assert rec["episode"] == 0 and len(rec["covered"]) == 4 and rec["stopped"] == []
    assert rec["arrival_10"] == rec["arrival_20"] == rec["covered"][-1]
    assert rec["final_pos"] == acts[0].state.pos.round(5).tolist()
    assert not outs[-1].finished and loop.covered == [acts[2].state.covered_fraction]


def test_episode_limit_finishes_and_ignores_what_comes_after():
    loop, clock, _ = make(max_steps=2, episodes=1)
    out = run_episode(loop)[-1]
    assert kinds(out) == ["Publish", "Summary"] and out.finished and loop.finished
    clock.now += 100.0
    assert loop.timer().actions == [] and commands(loop, [0])[0].actions == []


def test_realtime_ticks_pass_light_and_step():
    loop, clock, _ = make(mode="realtime", comm="full", realtime_silent_s=0.5)
    assert loop.timer_period_s == DT
    loop.command(0, (0, 0), 0.0, 0.1, False)                # stamp does not matter
    assert loop.light(1, 1, CHIPS, 1000.0, (7, 0)).actions == []  # passed on at the tick
    out = loop.timer()
    assert kinds(out) == ["Round", "Publish"]
    lights = out.actions[0].lights
    assert sorted(lights) == [0, 2]                         # not back to its transmitter
    assert [lt.slot for lt in lights[0]] == [1]             # only slots with light in them
    assert lights[0][0].stamp == (7, 0) and np.array_equal(lights[2][0].chips, CHIPS)
    clock.now += 0.6
    out = loop.timer()
    assert out.diagnostics and 0 in loop.twin.stopped       # silent: stopped
    assert kinds(out) == ["Publish"]


def test_reset_world_placement_and_the_cache():
    loop, _, _ = make()
    nxt = loop.twin.placement(1)
    before = nxt.agent_pos.copy()
    pos = np.array([[0.1, 0.2], [0.3, 0.4], [-0.5, 0.0]])
    pl = loop.placement_for(-1, robot_pos=pos)
    assert pl.agent_pos.dtype == np.float32 and np.allclose(pl.agent_pos, pos)
    assert np.array_equal(pl.landmark_pos, nxt.landmark_pos)
    assert np.array_equal(loop.twin.placement(1).agent_pos, before)   # cache untouched
    beacons(loop, [0, 1])                                   # light of the old tick: dropped
    out = loop.reset_world(pl)
    assert kinds(out) == ["Publish"] and loop.twin.episode == 1 and not loop.channel.pending
    assert np.allclose(out.actions[0].state.pos, pos, atol=1e-6)
    seeded = loop.placement_for(5, robot_dir=np.zeros(3))
    assert np.array_equal(seeded.agent_pos, loop.twin.random_placement(5).agent_pos)
    assert np.array_equal(seeded.agent_dir, np.zeros(3, np.float32))


def test_from_params_builds_the_node_objects():
    loop = TwinLoop.from_params(SimParams(n_agents=2, mode="realtime", rate_hz=20.0,
                                          n_slots=4, channel_ber=0.01, cmd_timeout_s=3.0))
    assert loop.n == 2 and not loop.lockstep and loop.dt == pytest.approx(0.05)
    assert loop.channel.n_slots == 4 and loop.channel.ber == 0.01
    assert loop.twin.timeouts.cmd_timeout_s == 3.0 and len(loop.max_distance()) == 2
    assert isinstance(loop.start().actions[0], Publish)
