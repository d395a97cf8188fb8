"""Topic level: a robot's policy dies or stops mid-run (issue 10). Its robot stops and the
others carry on within 0.5 s, in lockstep and in real time.

- SIGKILL: no goodbye; the sim sees the policy's ``cmd`` writer lose liveliness (lease
  owc_common.qos.CMD_WATCH_LEASE_S) and stops that robot. Before: the team froze for
  cmd_timeout_s = 5 s.
- SIGTERM: the policy sends ``stop``, which the sim honours whatever tick it is stamped with.
  Before: dropped as stale, and the team froze for 5 s.

Stop latency = kill -> the sim's ``diagnostics`` report the robot stopped (published at once);
freeze = the longest gap between two ``/episode`` states around the kill. Both are printed.
"""
import os
import signal
import time

import pytest

from fuzz_helpers import DiagWatch
from graph_helpers import make_checkpoint, start_graph, stop_all
from host_watch import HostWatch
from ros_helpers import spin_until

pytestmark = pytest.mark.ros
QOS = 50
GOAL_S = 0.5
HOST_STALL_S = 0.3      # a host not scheduled this long voids a realtime measurement
HOST_STALL_RETRIES = 2


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("ckpt_kill") / "small")


class Watch:
    """Arrival times of /episode states and of each robot's view-direction changes."""

    def __init__(self, node, n):
        from owc_msgs.msg import EpisodeStatus, RobotPose

        self.node, self.arrivals, self.turns = node, [], {i: [] for i in range(n)}
        self.last_dir = {}
        node.create_subscription(EpisodeStatus, "/episode",
                                 lambda m: self.arrivals.append(time.monotonic()), QOS)
        for i in range(n):
            node.create_subscription(RobotPose, f"/robot{i}/pose",
                                     lambda m, i=i: self._pose(i, m), QOS)
        self.diag = DiagWatch(node, "/diagnostics")

    def _pose(self, i, m):
        if i in self.last_dir and abs(m.view_direction - self.last_dir[i]) > 1e-4:
            self.turns[i].append(time.monotonic())
        self.last_dir[i] = m.view_direction

    def stopped(self, i):
        return self.diag.of("/sim").get(f"robot{i}.stopped", 0) == 1

    def kill(self, proc, sig, robot, seconds=3.0):
        """Send sig; returns (stop latency s, longest /episode gap s around it)."""
        t_kill = time.monotonic()
        os.killpg(proc.proc.pid, sig)
        assert spin_until(self.node, lambda: self.stopped(robot), timeout=10.0), \
            self.diag.counts
        latency = time.monotonic() - t_kill
        spin_until(self.node, lambda: time.monotonic() - t_kill > seconds, timeout=seconds + 1)
        around = [a for a in self.arrivals if a >= t_kill - 2.0]
        before = [a for a in around if a < t_kill]
        start = before[-1] if before else t_kill
        # the window's end too: a sim silent from some arrival on is frozen until then
        times = [start] + [a for a in around if a >= t_kill] + [time.monotonic()]
        freeze = max(b - a for a, b in zip(times, times[1:]))
        return latency, freeze, t_kill

    def normal_gap(self, seconds=2.0):
        n0 = len(self.arrivals)
        spin_until(self.node, lambda: False, timeout=seconds)
        a = self.arrivals[n0:]
        return max((y - x for x, y in zip(a, a[1:])), default=seconds), len(a)


def _measure_on_a_live_host(name, measure):
    """measure(attempt) -> (timings s, evidence, extra). The timings must hold GOAL_S; a miss
    while the host itself stalled (host_watch saw over HOST_STALL_S of stall or steal)
    measured the host, not the code, and is repeated on a fresh graph, at most
    HOST_STALL_RETRIES times. Returns extra of the last attempt.
    """
    for attempt in range(1 + HOST_STALL_RETRIES):
        timings, evidence, extra = measure(attempt)
        missed = max(timings.values()) > GOAL_S
        host_stalled = max(evidence["host stall s"], evidence["steal s"]) > HOST_STALL_S
        if not (missed and host_stalled):
            break
        print(f"{name}: attempt {attempt} missed while the host stalled; again")
    assert not missed, (timings, evidence)
    return extra


def _lockstep_once(ros_context, checkpoint, tmp_path, attempt):
    """One 3-robot lockstep graph: SIGKILL policy1, then SIGTERM policy2. Returns the timings
    (s) and what to show on a miss; asserts what does not depend on timing (robot 0 goes on,
    robot 1 does not, the sim said why).
    """
    node = ros_context.create_node(f"kill_lockstep{attempt}")
    procs = start_graph(3, checkpoint, tmp_path / f"attempt{attempt}", sim={"max_steps": 1000})
    try:
        with HostWatch() as host:
            w = Watch(node, 3)
            assert spin_until(node, lambda: len(w.arrivals) >= 10, timeout=120.0), \
                procs["sim"].output()[-2000:]
            gap, ticks = w.normal_gap()
            host.mark()
            lat_kill, freeze_kill, t_kill = w.kill(procs["policy1"], signal.SIGKILL, 1)
            procs.pop("policy1").wait_exit(5.0)
            lat_term, freeze_term, _ = w.kill(procs["policy2"], signal.SIGTERM, 2)
            evidence = host.report()
            assert procs.pop("policy2").wait_exit(5.0) == 0
        print(f"\nlockstep: normal tick gap max {gap:.3f} s ({ticks} ticks in 2 s); SIGKILL "
              f"policy1: stop latency {lat_kill:.3f} s, longest freeze {freeze_kill:.3f} s; "
              f"SIGTERM policy2: stop latency {lat_term:.3f} s, longest freeze "
              f"{freeze_term:.3f} s; host stall {evidence['host stall s']} s, steal "
              f"{evidence['steal s']} s")
        # robot 0 still turns; robot 1 no longer does (one command may have been in flight)
        assert [x for x in w.turns[0] if x > t_kill + 1.0], w.turns
        assert not [x for x in w.turns[1] if x > t_kill + 1.0], w.turns
        assert "silent" in procs["sim"].output()
        # the sim logs every liveliness event of the cmd writers: shown when one is missed
        evidence["sim log"] = procs["sim"].output()[-3000:]
        timings = {"kill latency": lat_kill, "kill freeze": freeze_kill,
                   "term latency": lat_term, "term freeze": freeze_term}
    finally:
        bad = stop_all(procs)
        node.destroy_node()
    assert not bad, bad
    return timings, evidence, None


def test_lockstep_killed_or_stopped_policy(ros_context, checkpoint, tmp_path):
    _measure_on_a_live_host("lockstep", lambda attempt: _lockstep_once(
        ros_context, checkpoint, tmp_path, attempt))


def _realtime_kill_once(ros_context, checkpoint, tmp_path, attempt):
    """One 2-robot realtime graph, one SIGKILL of policy1 once the graph runs steadily.
    Returns the timings (s), what to show on a miss and robot 0's turns from 1 s after the
    kill.
    """
    node = ros_context.create_node(f"kill_realtime{attempt}")
    procs = start_graph(2, checkpoint, tmp_path / f"attempt{attempt}", sim={"max_steps": 1000},
                        mode="realtime")
    try:
        with HostWatch() as host:
            w = Watch(node, 2)
            assert spin_until(node, lambda: all(len(w.turns[i]) >= 3 for i in range(2)),
                              timeout=120.0), procs["sim"].output()[-2000:]
            # kill in steady state: 1 s of /episode at the sim's 10 Hz, so that a stall before
            # the kill (CI once saw the sim silent 1.7 s before it) is not counted as its cost
            assert spin_until(node, lambda: _steady(w.arrivals), timeout=30.0), \
                ("never 1 s of steady /episode", _gaps(w.arrivals, time.monotonic() - 5.0))
            host.mark()
            lat, freeze, t_kill = w.kill(procs["policy1"], signal.SIGKILL, 1)
            evidence = host.report()
            procs.pop("policy1").wait_exit(5.0)
        last_turn = max([x for x in w.turns[1]], default=t_kill) - t_kill
        print(f"\nrealtime: SIGKILL policy1: reported stopped after {lat:.3f} s, last turn "
              f"{max(last_turn, 0.0):.3f} s after the kill, longest /episode gap "
              f"{freeze:.3f} s; host stall {evidence['host stall s']} s, steal "
              f"{evidence['steal s']} s")
        # on a miss: the /episode gaps around the kill, the host's own stalls and the sim's log,
        # to tell a sim that stalled from a host that was not scheduled
        evidence.update({"gaps": _gaps(w.arrivals, t_kill - 2.0),
                         "sim log": procs["sim"].output()[-3000:]})
        timings = {"stop latency": lat, "freeze": freeze, "last turn": last_turn}
        robot0_turns = [x for x in w.turns[0] if x > t_kill + 1.0]
    finally:
        bad = stop_all(procs)
        node.destroy_node()
    assert not bad, bad
    return timings, evidence, robot0_turns


def _steady(arrivals, window_s=1.0):
    recent = [a for a in arrivals if a >= time.monotonic() - window_s]
    return len(recent) >= 8 and max(_gaps(recent, 0.0), default=window_s) <= 0.2


def _gaps(arrivals, since):
    return [round(b - a, 3) for a, b in zip(arrivals, arrivals[1:]) if b >= since]


def test_realtime_killed_policy(ros_context, checkpoint, tmp_path):
    robot0_turns = _measure_on_a_live_host("realtime", lambda attempt: _realtime_kill_once(
        ros_context, checkpoint, tmp_path, attempt))
    assert robot0_turns, "robot 0 no longer turns after robot 1's policy died"
