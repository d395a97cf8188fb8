"""Is the host itself live? Evidence for real-time tests that measure sub-second latencies.

A real-time check (a robot stopped within 0.5 s of its policy's death) measures the code and the
host together. CI once saw a 3.1 s stop latency with the sim silent 1.7 s *before* the kill;
here 14 of 14 runs stayed at 0.24-0.31 s, alone, beside three busy loops and with every graph
process paged out. A test then needs to tell "the host stalled" from "the code was slow".

Two witnesses that share nothing with the graph under test:
- a thread of the test process sleeping ``period_s`` at a time, recording every wake-up that
  came more than ``late_s`` late (not a graph process, so a stall of the sim's process alone
  does not show here);
- the host's steal time (/proc/stat): time the hypervisor ran something else on our CPUs.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Dict, List, Tuple


def steal_s() -> float:
    """Total steal time of all CPUs since boot, s (0 where /proc/stat has no steal column)."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()
    return int(fields[8]) / 100.0 if len(fields) > 8 else 0.0   # USER_HZ = 100 on Linux


class HostWatch:
    """A background thread that records late wake-ups: (monotonic time of the wake-up s,
    lateness s) for each one over ``late_s``.
    """

    def __init__(self, period_s: float = 0.01, late_s: float = 0.1) -> None:
        self.period_s, self.late_s = period_s, late_s
        self.late: List[Tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="host_watch", daemon=True)
        self._mark = (time.monotonic(), steal_s())   # (monotonic s, steal s) of mark()

    def __enter__(self) -> "HostWatch":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)

    def _run(self) -> None:
        due = time.monotonic() + self.period_s
        while not self._stop.is_set():
            time.sleep(max(due - time.monotonic(), 0.0))
            now = time.monotonic()
            if now - due > self.late_s:
                self.late.append((now, now - due))
            due = now + self.period_s

    def longest_stall(self, t0: float, t1: float) -> float:
        """The longest late wake-up between monotonic times t0 and t1 (s; 0 if none)."""
        return max((lag for t, lag in self.late if t >= t0 and t - lag <= t1), default=0.0)

    def mark(self) -> None:
        """Open the measured window now (just before the event whose latency is measured)."""
        self._mark = (time.monotonic(), steal_s())

    def report(self, lead_s: float = 1.0) -> Dict[str, float]:
        """Since mark() (stalls from ``lead_s`` before it, which a latency may land in):
        {"host stall s": the longest late wake-up, "steal s": the steal time}.
        """
        t0, steal0 = self._mark
        return {"host stall s": round(self.longest_stall(t0 - lead_s, time.monotonic()), 3),
                "steal s": round(steal_s() - steal0, 2)}
