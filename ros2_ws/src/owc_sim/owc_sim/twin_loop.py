"""What the sim node does on each of its inputs, pure (no ROS): the lockstep / realtime state
machine around ``SimTwin`` and ``OpticalChannel`` (docs/GRAPH.md, "Lockstep", "Reliability").

The node converts a message into one call here and carries out the ``Out`` it gets back, so
every decision (when a tick's optical round goes out, when the world steps, when a stalled
tick is republished, when a silent robot is dropped, when an episode ends) is testable with a
fake clock and no node (tests/test_twin_loop.py).

Lockstep, per tick: each active robot's transmitter sends its light for the tick's state; once
every active one has (``OpticalChannel.complete``), the round goes out to every receiver, one
``Light`` per slot (dark where nothing reached it, so a receiver knows the round is over).
Each active robot then commands that tick; once all have, the world steps and the next state
is published. A beacon of the current tick arriving after its round went out means some
receiver missed the round: the round is sent again. The timer (``timer``, every
``LOCKSTEP_POLL_S``) asks ``SimTwin.stalled``: at start-up a tick nobody answers is
republished (discovery may still be going on), later a robot silent for ``cmd_timeout_s`` is
dropped from the wait set and the others go on. Any valid command brings a robot back.

Realtime: the timer (every 1 / rate_hz) passes on the light that came since the last tick,
stops robots silent for ``realtime_silent_s`` and steps on the latest commands.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

from .sim_params import SimParams
from .twin import Light, OpticalChannel, Placement, SimTwin, State, Timeouts, stamp_of, tick_of

# Lockstep: how often a waiting tick is checked for resend / drop. Far below resend_s and
# cmd_timeout_s so that either fires within 50 ms of its deadline.
LOCKSTEP_POLL_S = 0.05
Stamp = Tuple[int, int]        # (sec, nanosec) of a message header


@dataclass
class Publish:
    """Publish this state (/clock, episode, owc/links, poses, camera images). repeat: the
    same tick again (a start-up resend): it opens no new optical round and is not counted in
    the episode's coverage curve.
    """

    state: State
    repeat: bool = False


@dataclass
class Round:
    """Send these lights on each receiver's owc/light_in: receiver -> its lights, slot order."""

    lights: Dict[int, List[Light]]


@dataclass
class Summary:
    """One finished episode: a JSON line of the node's summary file."""

    record: Dict[str, Any]


Action = Union[Publish, Round, Summary]


@dataclass
class Out:
    """What the node does after one input: write ``log`` (level "info" | "warn", text),
    publish diagnostics now if ``diagnostics`` (the stopped set changed: who watches must see
    it at once), carry out ``actions`` in order, then exit 0 if ``finished`` (the last of
    ``episodes`` episodes is done).
    """

    actions: List[Action] = field(default_factory=list)
    log: List[Tuple[str, str]] = field(default_factory=list)
    diagnostics: bool = False
    finished: bool = False


class TwinLoop:
    """The sim node's state machine: one call per input, each returning an ``Out``."""

    def __init__(self, twin: SimTwin, channel: OpticalChannel, mode: str, dt: float,
                 episodes: int = 0) -> None:
        self.twin, self.channel, self.dt = twin, channel, dt
        self.lockstep = mode == "lockstep"
        self.episodes = episodes                 # stop after this many; 0 = never
        self.round_sent: Optional[Dict[int, List[Light]]] = None  # this tick's round, once out
        self.covered: List[float] = []           # covered fraction per step of this episode
        self.finished = False

    @classmethod
    def from_params(cls, p: SimParams) -> "TwinLoop":
        twin = SimTwin(p.env, seed=p.seed, block=p.block,
                       timeouts=Timeouts(p.resend_s, p.cmd_timeout_s))
        channel = OpticalChannel(twin.n, p.n_slots or twin.n, p.channel_ber, p.channel_seed)
        return cls(twin, channel, p.mode, 1.0 / p.rate_hz, p.episodes)

    @property
    def n(self) -> int:
        return self.twin.n

    @property
    def timer_period_s(self) -> float:
        return LOCKSTEP_POLL_S if self.lockstep else self.dt

    def max_distance(self) -> List[float]:
        """S per robot (m): the bound of a valid command's distance."""
        return [float(s) for s in self.twin.env.max_distance.tolist()]

    # -- inputs ---------------------------------------------------------------------------
    def start(self) -> Out:
        """The first episode's reset state."""
        out = Out()
        self._publish(out, self.twin.reset())
        return out

    def command(self, robot: int, stamp: Stamp, theta: float, distance: float,
                stop: bool) -> Out:
        """A checked ``robotK/cmd``: lockstep records it for the tick of its stamp (another
        tick is ignored, a stop holds whatever its tick), realtime for the next step.
        """
        out = Out()
        if self.finished:
            return out
        was_active = robot in self.twin.active
        if not self.lockstep:
            self.twin.command_realtime(robot, theta, distance, stop)
        elif self.twin.command(robot, tick_of(*stamp, self.dt), theta, distance, stop):
            self._go_on(out)
        if stop and was_active:
            out.log.append(("info", f"robot {robot} stopped (its stop command)"))
            out.diagnostics = True
        return out

    def lost(self, robot: int) -> Out:
        """robot's policy is gone (its cmd writer lost liveliness): stop it, the others go on."""
        out = Out()
        if self.finished or not self.twin.stop(robot, "liveliness"):
            return out
        out.log.append(("warn", f"robot {robot} silent (its policy's liveliness lost): "
                                "stopped; the others go on"))
        out.diagnostics = True
        if self.lockstep:
            self._go_on(out)
        return out

    def light(self, robot: int, slot: int, chips: np.ndarray, chip_rate: float,
              stamp: Stamp) -> Out:
        """A checked ``robotK/owc/light_out``: robot's transmitter in ``slot``."""
        out = Out()
        if self.finished:
            return out
        if self.lockstep:
            tick = tick_of(*stamp, self.dt)
            if tick != self.twin.state.tick or self.round_sent is not None:
                if tick == self.twin.state.tick and self.round_sent is not None:
                    out.actions.append(Round(self.round_sent))  # resent beacon: round missed
                return out        # another tick's light: stale (or early), not this round's
        self.channel.add(Light(robot, slot, chips, stamp, chip_rate))
        self._maybe_deliver(out)
        return out

    def timer(self) -> Out:
        """Every ``timer_period_s`` of real time."""
        out = Out()
        if self.finished:
            return out
        if not self.lockstep:
            st = self.twin.state
            if self.channel.pending:
                out.actions.append(Round(self.channel.deliver(
                    st.heard, False, stamp_of(st.tick, self.dt))))
            if self.twin.realtime_silent():
                out.diagnostics = True
            self._advance(out, self.twin.step())
            return out
        # the round out: commands are missing; still open: light of the silent is missing too
        beacons = None if self.round_sent is not None else set(self.channel.pending)
        action, silent = self.twin.stalled(beacons)
        if action == "drop":
            out.log.append(("warn", f"robots {silent} silent for more than "
                                    f"{self.twin.timeouts.cmd_timeout_s:g} s: stopped"))
            out.diagnostics = True
            self._go_on(out)
        elif action == "resend":
            self._publish(out, self.twin.state, repeat=True)   # same tick again (start-up)
            if self.round_sent is not None:
                out.actions.append(Round(self.round_sent))
        return out

    def placement_for(self, seed: int, robot_pos: Optional[np.ndarray] = None,
                      robot_dir: Optional[np.ndarray] = None,
                      landmark_pos: Optional[np.ndarray] = None) -> Placement:
        """The placement a ``reset_world`` request asks for (checked by the node): seed >= 0 a
        random one of that seed, else the next episode's; any of the arrays given replaces
        its part ([A, 2] m, [A] rad, [E - A, 2] m).
        """
        tw = self.twin
        pl = tw.random_placement(seed) if seed >= 0 else tw.placement(tw.episode + 1)
        parts = {"agent_pos": robot_pos, "agent_dir": robot_dir, "landmark_pos": landmark_pos}
        # replace(): the placement cache keeps the evaluator's placement for that episode
        return replace(pl, **{k: np.asarray(a, np.float32) for k, a in parts.items()
                              if a is not None})

    def reset_world(self, placement: Placement) -> Out:
        """Start the next episode at ``placement``; the light of the old tick is dropped."""
        out = Out()
        self.channel.pending = {}
        self._publish(out, self.twin.reset(placement))
        return out

    # -- internals ------------------------------------------------------------------------
    def _publish(self, out: Out, st: State, repeat: bool = False) -> None:
        if not repeat:
            self.round_sent = None
            self.covered = [] if st.step == 0 else self.covered
            self.covered.append(st.covered_fraction)
        out.actions.append(Publish(st, repeat))

    def _go_on(self, out: Out) -> None:
        """After a command or a stop: deliver the round / step if nobody is missing."""
        if self.round_sent is None:
            self._maybe_deliver(out)
        if self.twin.all_commanded():
            self._advance(out, self.twin.step())

    def _maybe_deliver(self, out: Out) -> None:
        st = self.twin.state
        if self.lockstep and self.channel.complete(self.twin.active):
            self.round_sent = self.channel.deliver(st.heard, True, stamp_of(st.tick, self.dt))
            out.actions.append(Round(self.round_sent))

    def _advance(self, out: Out, st: State) -> None:
        if st.done:
            self._publish(out, st)
            out.actions.append(Summary(self._record(st)))
            if self.episodes and st.episode + 1 >= self.episodes:
                self.finished = out.finished = True
                return
            st = self.twin.reset()
        self._publish(out, st)

    def _record(self, st: State) -> Dict[str, Any]:
        c = list(self.covered)
        return {"episode": st.episode, "covered": c, "arrival_10": c[min(10, len(c) - 1)],
                "arrival_20": c[min(20, len(c) - 1)],
                "stopped": sorted(set(range(self.n)) - self.twin.active),
                "final_pos": st.pos.round(5).tolist()}
