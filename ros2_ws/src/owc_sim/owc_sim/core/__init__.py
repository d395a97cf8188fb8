"""owc_sim.core: pure batched simulator (no ROS). See docs/ARCHITECTURE.md."""
from .camera import cast_rays, owc_links, pixel_angles, topology_from_scan
from .config import COMM_MODES, TASKS, EnvConfig
from .env import BatchedEnv, make_env
from .observation import Observation, ObservationBuilder
from .scenarios import SCENARIOS, KeepAway, PredatorPrey, SimpleSpread

__all__ = ["BatchedEnv", "COMM_MODES", "EnvConfig", "KeepAway", "Observation",
           "ObservationBuilder", "PredatorPrey", "SCENARIOS", "SimpleSpread", "TASKS",
           "cast_rays", "make_env", "owc_links", "pixel_angles", "topology_from_scan"]
