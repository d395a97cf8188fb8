"""The sim twin, pure (no ROS): one env of the core world driven by per-robot commands, the
episode schedule, and the optical channel between the robots' transceivers.

The sim node is a thin adapter around ``owc_sim.twin_loop.TwinLoop``, which drives ``SimTwin``
and ``OpticalChannel`` on the node's inputs (lockstep rounds, resends, drops, episode ends).

Episodes: episode k starts from placement k of ``placements(cfg, n, seed)``, i.e. env k of a
batched core env of n envs with that seed after its first ``reset()``: exactly the episodes
``owc_policy.learning.evaluate.evaluate(..., episodes=n, batch_size=n, seed=seed)`` runs, so the
graph and the core evaluator can be compared episode by episode. Beyond n episodes the next
block of n uses seed + 1, and so on.

Ticks: every state the twin publishes has a tick number (global, never reused: reset states
and step states alike); nodes stamp their messages with it (``stamp_of(tick)``), which is how the
lockstep protocol knows which state a command, a beacon or a light signal belongs to.

Robots that stop or die (docs/GRAPH.md, "Reliability"): a ``stop`` command takes the robot out
of the lockstep's wait set at once, whatever tick it is stamped with (a stopping policy may not
have seen the newest tick); so does ``stop(robot, why)``, which the node calls when a policy's
liveliness is lost (a killed process). A robot that is alive but silent for
``Timeouts.cmd_timeout_s`` is stopped by ``stalled()``; any valid command brings a robot back.
Commands that are not finite never reach the world (NaN would spread through the contacts
to every robot).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable, Dict, List, Optional, Sequence, Set, Tuple

import numpy as np
import torch

from owc_common.optical_channel import combine, dark

from .core import EnvConfig, make_env


@dataclass
class Placement:
    agent_pos: np.ndarray      # [A, 2] m
    agent_dir: np.ndarray      # [A] rad
    landmark_pos: np.ndarray   # [E - A, 2] m (landmarks, then obstacles)


def placements(cfg: EnvConfig, n: int, seed: int) -> List[Placement]:
    """The initial states of the n envs of a batched core env seeded with ``seed``."""
    env = make_env(replace(cfg, batch_size=n, seed=seed))
    env.reset()
    w, a = env.world, env.n_agents
    return [Placement(w.pos[k, :a].numpy().copy(), w.view_dir[k].numpy().copy(),
                      w.pos[k, a:].numpy().copy()) for k in range(n)]


@dataclass
class State:
    """What the sim node publishes for one tick."""

    tick: int
    episode: int
    step: int
    done: bool
    pos: np.ndarray            # [A, 2] m
    view_dir: np.ndarray       # [A] rad
    scans: np.ndarray          # [A, W, 3] RGB in [0, 1]
    landmark_pos: np.ndarray   # [E - A, 2] m
    reward: np.ndarray         # [A] (zeros at reset)
    covered_fraction: float
    success: bool
    heard: np.ndarray          # [A, A] bool, heard[i, j]: i receives j in this state


@dataclass
class Timeouts:
    resend_s: float = 0.5          # lockstep, start-up: republish a stalled tick after this
    cmd_timeout_s: float = 5.0     # lockstep: a robot alive but silent this long is stopped
    realtime_silent_s: float = 0.5  # realtime: no command this long counts as stopped


class SimTwin:
    """One env (B = 1) of the core world stepped on robot commands."""

    def __init__(self, cfg: EnvConfig, seed: int = 0, block: int = 20,
                 timeouts: Optional[Timeouts] = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.cfg = replace(cfg, batch_size=1, owc_ber=0.0)  # chip errors are the channel's
        self.env = make_env(self.cfg)
        self.n = self.env.n_agents
        self.seed, self.block = seed, max(1, block)
        self._placements: Dict[int, List[Placement]] = {}
        self.tick = -1
        self.episode = -1
        self.state: Optional[State] = None
        self.commands: Dict[int, Tuple[float, float]] = {}
        self.active = set(range(self.n))   # robots the lockstep waits for
        self.stopped: Dict[int, str] = {}  # robot -> why it is not waited for
        self.timeouts, self.clock = timeouts or Timeouts(), clock
        self.started = False               # every robot has commanded (or stopped) once
        self.published_at = clock()        # real time of the newest state (or its resend)
        self.last_command: Dict[int, float] = {}

    # -- episodes -----------------------------------------------------------------------
    def placement(self, episode: int) -> Placement:
        blk = episode // self.block
        if blk not in self._placements:
            self._placements = {blk: placements(self.cfg, self.block, self.seed + blk)}
        return self._placements[blk][episode % self.block]

    def reset(self, placement: Optional[Placement] = None, episode: Optional[int] = None) -> State:
        """Start the next episode (or ``episode``) from its placement or the one given."""
        self.episode = self.episode + 1 if episode is None else episode
        p = placement if placement is not None else self.placement(self.episode)
        obs = self.env.reset_world_at(agent_pos=p.agent_pos[None], agent_dir=p.agent_dir[None],
                                      landmark_pos=p.landmark_pos[None])
        self.commands = {}
        info = self.env.scenario.info(self.env.world)
        return self._publishable(obs, np.zeros(self.n, np.float32), info, step=0, done=False)

    def random_placement(self, seed: int) -> Placement:
        return placements(self.cfg, 1, seed)[0]

    # -- commands and stepping ------------------------------------------------------------
    def command(self, robot: int, tick: int, theta: float, distance: float, stop: bool) -> bool:
        """Lockstep: record robot's command for the current tick; False (ignored) for another
        tick or a non-finite value. A stop holds at once, whatever its tick.
        """
        if not 0 <= robot < self.n:
            return False
        if stop:
            self.stop(robot, "stop")
            return True
        if self.state is None or tick != self.state.tick:
            return False
        return self._record(robot, theta, distance)

    def command_realtime(self, robot: int, theta: float, distance: float, stop: bool) -> bool:
        """Realtime: the command for the next step (a later one replaces it)."""
        if not 0 <= robot < self.n:
            return False
        if stop:
            self.stop(robot, "stop")
            return True
        return self._record(robot, theta, distance)

    def _record(self, robot: int, theta: float, distance: float) -> bool:
        if not (math.isfinite(theta) and math.isfinite(distance)):
            return False
        self.active.add(robot)
        self.stopped.pop(robot, None)
        self.commands[robot] = (float(theta), float(distance))
        self.last_command[robot] = self.clock()
        self.started = self.started or len(set(self.last_command) | set(self.stopped)) >= self.n
        return True

    def stop(self, robot: int, why: str) -> bool:
        """Stop robot (stays put, not waited for) until its next command; True if it was
        active. why: "stop" (its command), "liveliness" (its policy is gone), "silent".
        """
        was = robot in self.active
        self.active.discard(robot)
        self.commands.pop(robot, None)
        self.stopped[robot] = why
        self.started = self.started or len(set(self.last_command) | set(self.stopped)) >= self.n
        return was

    def stalled(self, beacons: Optional[Set[int]]) -> Tuple[str, List[int]]:
        """Lockstep, called periodically while the current tick waits. beacons: robots whose
        light of this tick is in, or None once its optical round went out. Returns
        ("resend", []) at start-up (republish the tick: discovery), ("drop", robots) when
        those stayed silent for cmd_timeout_s (now stopped), else ("wait", []).
        """
        waited = self.clock() - self.published_at
        if self.started and waited > self.timeouts.cmd_timeout_s:
            silent = sorted(self.active - beacons) if beacons is not None else self.missing()
            for robot in silent:
                self.stop(robot, "silent")
            self.published_at = self.clock()
            return "drop", silent
        if not self.started and waited > self.timeouts.resend_s:
            self.published_at = self.clock()
            return "resend", []
        return "wait", []

    def realtime_silent(self) -> List[int]:
        """Realtime: robots without a command for realtime_silent_s, now counted as stopped
        (each step applies only the commands that came since the last one anyway).
        """
        now, limit = self.clock(), self.timeouts.realtime_silent_s
        quiet = sorted(r for r in self.active
                       if now - self.last_command.get(r, now) > limit)
        for robot in quiet:
            self.stop(robot, "silent")
        return quiet

    def all_commanded(self) -> bool:
        return self.active.issubset(self.commands)

    def missing(self) -> List[int]:
        return sorted(self.active - set(self.commands))

    def step(self) -> State:
        """Apply the recorded commands; a robot without one stays put (s = 0, same view)."""
        vd = self.env.world.view_dir[0]
        action = torch.stack([vd.clone(), torch.zeros(self.n)], -1)
        for i, (theta, s) in self.commands.items():
            action[i, 0], action[i, 1] = theta, s
        obs, reward, done, info = self.env.step(action[None])
        self.commands = {}
        return self._publishable(obs, reward[0].numpy(), info, step=int(self.env.world.steps[0]),
                                 done=bool(done[0]))

    def _publishable(self, obs, reward, info, step: int, done: bool) -> State:
        env, a = self.env, self.n
        self.tick += 1
        self.published_at = self.clock()
        obs_scans = obs.scans[0, :, -1]  # [A, W, 3] newest
        metric = info.get("covered_fraction", info["success"])
        self.state = State(
            tick=self.tick, episode=self.episode, step=step, done=done,
            pos=env.world.pos[0, :a].numpy().copy(), view_dir=env.world.view_dir[0].numpy().copy(),
            scans=obs_scans.numpy().copy(), landmark_pos=env.world.pos[0, a:].numpy().copy(),
            reward=np.asarray(reward, np.float32), covered_fraction=float(metric[0]),
            success=bool(info["success"][0] > 0.5), heard=obs.heard[0, :, -1].numpy().copy())
        return self.state


def stamp_of(tick: int, dt: float) -> Tuple[int, int]:
    """(sec, nanosec) of a tick: tick * dt seconds of sim time (lockstep)."""
    ns = int(round(tick * dt * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def tick_of(sec: int, nanosec: int, dt: float) -> int:
    return int(round((sec * 1_000_000_000 + nanosec) / (dt * 1e9)))


# -- optical channel ------------------------------------------------------------------------
@dataclass
class Light:
    """Chips on the channel: a transmitter's slot (light_out) or what a receiver saw (light_in)."""

    robot: int
    slot: int
    chips: np.ndarray          # uint8 0/1
    stamp: Tuple[int, int]     # (sec, nanosec) of the state the beacon describes
    chip_rate: float = 0.0


class OpticalChannel:
    """Light between transceivers, from the simulator's geometry.

    ``heard[i, j]`` (the core's ``owc_links``: Tx j inside Rx i's FOV with line of sight, or
    every pair for comm full, none for comm none) decides what reaches receiver i. What it
    sees is ``owc_common.optical_channel.combine``, the model the link layer is tested with:
    signals in the same slot add up (OR), so two transmitters configured into one slot collide
    and the receiver's CRC / Manchester check drops the result; ``ber`` flips chips
    independently (numpy Generator seeded with ``seed``: reproducible).
    """

    def __init__(self, n_robots: int, n_slots: int, ber: float = 0.0, seed: int = 0) -> None:
        self.n, self.n_slots, self.ber = n_robots, n_slots, ber
        self.rng = np.random.default_rng(seed)
        self.pending: Dict[int, Light] = {}   # transmitter -> its signal of the open round

    def add(self, light: Light) -> None:
        self.pending[light.robot] = light

    def complete(self, transmitters: Sequence[int]) -> bool:
        return all(j in self.pending for j in transmitters)

    def deliver(self, heard: np.ndarray, every_slot: bool, stamp: Tuple[int, int]
                ) -> Dict[int, List[Light]]:
        """receiver -> its lights of the round, slot order; clears the round.

        every_slot: one Light per slot 0..n_slots-1 for every receiver, dark (0 chips) where
        nothing reached it (lockstep: the receiver then knows the round is over); otherwise only
        the slots in which light reached it.
        """
        out: Dict[int, List[Light]] = {}
        by_slot: Dict[int, List[Light]] = {}
        for light in self.pending.values():
            by_slot.setdefault(light.slot, []).append(light)
        slots = range(self.n_slots) if every_slot else sorted(by_slot)
        for i in range(self.n):
            lights = []
            for s in slots:
                seen = [lt for lt in by_slot.get(s, []) if lt.robot != i and heard[i, lt.robot]]
                if not seen:
                    if every_slot:
                        lights.append(Light(i, s, dark(0), stamp))
                    continue
                # the link layer's model: OR of the light in view, then chip errors
                chips = combine([lt.chips for lt in seen], ber=self.ber, rng=self.rng)
                st = seen[0].stamp if len(seen) == 1 else stamp
                lights.append(Light(i, s, chips, st, seen[0].chip_rate))
            if lights:
                out[i] = lights
        self.pending = {}
        return out


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi
