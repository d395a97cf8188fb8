"""The paper's OWC tuning period (Sec. V) as a pure state machine.

"During the tuning period, the Tx side rotates by 20 degrees at regular intervals and the Rx
side prepares to receive." The transmitter starts at its current heading, waits `dwell_s` for a
receiver to report a decoded frame, and otherwise turns another `step_deg`; after a full turn
with no report it gives up (FAILED). A report at any time locks it (LOCKED) where it stands.

No clock, no I/O: the caller passes `now` (s) and whether the last turn finished, and carries
out the returned action. The toio node runs it as its tuning mode (docs/RIG.md).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional


class TuningState(str, enum.Enum):
    IDLE = "idle"
    DWELL = "dwell"        # holding a heading, listening for the Rx's report
    TURNING = "turning"    # turning to the next heading
    LOCKED = "locked"      # an Rx reported a signal: stay here
    FAILED = "failed"      # a full turn without any report


@dataclass(frozen=True)
class TuningConfig:
    step_deg: float = 20.0      # the paper's step
    dwell_s: float = 0.5        # s listening at each heading (>= one TDMA round of the link)
    turn_timeout_s: float = 2.0  # s after which a turn counts as done even without a reply
    max_steps: Optional[int] = None  # None: one full turn (360 / step_deg steps)

    def __post_init__(self) -> None:
        if not 0.0 < self.step_deg <= 180.0:
            raise ValueError(f"TuningConfig.step_deg={self.step_deg} must be in (0, 180]")
        if not (self.dwell_s > 0 and self.turn_timeout_s > 0):
            raise ValueError("TuningConfig.dwell_s and turn_timeout_s must be > 0")

    @property
    def steps(self) -> int:
        if self.max_steps is not None:
            return self.max_steps
        return int(math.ceil(360.0 / self.step_deg - 1e-9))


@dataclass(frozen=True)
class TuningAction:
    """What the caller must do now: turn to `turn_to` (rad, world), or stop, or nothing."""

    turn_to: Optional[float] = None
    stop: bool = False


class TxTuning:
    def __init__(self, cfg: TuningConfig = TuningConfig()) -> None:
        self.cfg = cfg
        self.state = TuningState.IDLE
        self.start_heading = 0.0
        self.step = 0               # headings tried so far beyond the start
        self.locked_heading: Optional[float] = None
        self._since = 0.0

    @property
    def active(self) -> bool:
        return self.state in (TuningState.DWELL, TuningState.TURNING)

    def heading_of(self, step: int) -> float:
        """World heading (rad, [-pi, pi)) of the step-th try."""
        a = self.start_heading + math.radians(self.cfg.step_deg) * step
        return (a + math.pi) % (2.0 * math.pi) - math.pi

    def start(self, now: float, heading: float) -> TuningAction:
        """Begin at the current heading: listen there first."""
        self.state, self.start_heading, self.step = TuningState.DWELL, heading, 0
        self.locked_heading, self._since = None, now
        return TuningAction()

    def abort(self) -> TuningAction:
        was_active = self.active
        self.state = TuningState.IDLE
        return TuningAction(stop=was_active)

    def on_signal(self, now: float) -> TuningAction:
        """An Rx reported a frame from us: lock at the heading being held (or reached)."""
        if not self.active:
            return TuningAction()
        self.state, self._since = TuningState.LOCKED, now
        self.locked_heading = self.heading_of(self.step)
        return TuningAction(stop=True)

    def update(self, now: float, turn_done: bool) -> TuningAction:
        """Advance on time: dwell over -> next turn (or FAILED); turn over -> dwell."""
        if self.state is TuningState.TURNING:
            if turn_done or now - self._since >= self.cfg.turn_timeout_s:
                self.state, self._since = TuningState.DWELL, now
            return TuningAction()
        if self.state is TuningState.DWELL and now - self._since >= self.cfg.dwell_s:
            if self.step + 1 >= self.cfg.steps:
                self.state = TuningState.FAILED
                return TuningAction(stop=True)
            self.step += 1
            self.state, self._since = TuningState.TURNING, now
            return TuningAction(turn_to=self.heading_of(self.step))
        return TuningAction()

    def describe(self) -> str:
        """One line for the tuning/state topic."""
        deg = math.degrees(self.heading_of(self.step))
        if self.state is TuningState.LOCKED:
            return f"locked step={self.step} heading_deg={deg:.0f}"
        return f"{self.state.value} step={self.step}/{self.cfg.steps} heading_deg={deg:.0f}"
