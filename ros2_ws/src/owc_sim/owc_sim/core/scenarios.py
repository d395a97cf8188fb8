"""The tasks by name: one file each under tasks/ (entities, placement, rewards and metrics,
for the torch reference and the numba kernel side by side; tasks/base.py says what a task
file declares).

Sizes follow MPE's simple_* tasks. S (max step distance) defaults to 0.2 m for good agents,
so any landmark in the 2 m field is reachable in about 10 of the 20 steps; the predator-prey
adversary is faster (0.25 m). Rewards: good agents share the team reward (plus, if configured,
their own collision penalty in simple_spread, MPE's local term); the adversary has its own
reward.

Adding a task: a file under tasks/ with its Scenario subclass, its class in _TASK_CLASSES
below, and its name in owc_common.world.TASKS (what configs accept).
"""
from __future__ import annotations

from typing import Dict, Type

from .config import TASKS
from .tasks.base import Scenario
from .tasks.keep_away import KeepAway
from .tasks.predator_prey import PredatorPrey
from .tasks.simple_spread import SimpleSpread

_TASK_CLASSES = (SimpleSpread, PredatorPrey, KeepAway)
SCENARIOS: Dict[str, Type[Scenario]] = {cls.name: cls for cls in _TASK_CLASSES}
if sorted(SCENARIOS) != sorted(TASKS):  # pragma: no cover - a task added to one list only
    raise ImportError(f"scenarios {sorted(SCENARIOS)} != config TASKS {sorted(TASKS)}")

__all__ = ["KeepAway", "PredatorPrey", "SCENARIOS", "Scenario", "SimpleSpread"]
