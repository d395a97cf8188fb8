"""owc_sim.core: pure batched simulator (no ROS). See docs/ARCHITECTURE.md."""
from .backend import BACKENDS, Backend
from .camera import cast_rays, owc_links, pixel_angles, topology_from_scan
from .config import COMM_MODES, EnvConfig, TASKS
from .env import BatchedEnv, make_env
from .observation import Observation, ObservationBuilder
from .scenarios import KeepAway, PredatorPrey, SCENARIOS, SimpleSpread

__all__ = ["BACKENDS", "Backend", "BatchedEnv", "COMM_MODES", "EnvConfig", "KeepAway",
           "Observation", "ObservationBuilder", "PredatorPrey", "SCENARIOS", "SimpleSpread",
           "TASKS", "cast_rays", "make_env", "owc_links", "pixel_angles", "topology_from_scan"]
