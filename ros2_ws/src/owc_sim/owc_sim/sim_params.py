"""The sim node's parameters, pure (no ROS): one dataclass, validated when built (docs/GRAPH.md).

The world fields (task ... history) build the core's EnvConfig; with ``checkpoint`` set, the
node fills them from the checkpoint first (``owc_common.node_params.declare(..., world=True)``),
so the sim runs the world the policy was trained in or does not start.
"""
from __future__ import annotations

from dataclasses import dataclass

from owc_common.node_params import ParamError, check_choice, check_range
from owc_common.world import World, world_values


@dataclass
class SimParams(World):
    # task, n_agents, comm, fov_deg, scan_width, max_steps, history: owc_common.world.World
    rx_fov_deg: float = 0.0            # OWC receiver FOV, deg; 0 = camera FOV
    mode: str = "lockstep"             # lockstep | realtime
    rate_hz: float = 10.0              # realtime step rate; lockstep: sim time per tick 1/rate
    seed: int = 12345                  # placements: block k of episodes uses seed + k
    block: int = 20                    # episodes per placement block (= evaluate batch size)
    episodes: int = 0                  # stop (exit 0) after this many episodes; 0 = never
    image_height: int = 8              # rows of camera/image
    channel_ber: float = 0.0           # chip flip probability on the optical channel
    channel_seed: int = 0
    n_slots: int = 0                   # TDMA slots per round; 0 = one per robot
    resend_s: float = 0.5              # lockstep: republish a stalled tick after this
    cmd_timeout_s: float = 5.0         # lockstep: a robot alive but silent is stopped after this
    summary_path: str = ""             # JSON line per finished episode
    checkpoint: str = ""               # the policy's checkpoint: the world (task, n_agents,
    # fov_deg, scan_width, history; max_steps and comm as defaults) comes from it, and a world
    # parameter set that disagrees is refused at start (owc_common.world); "" = as given

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, ("lockstep", "realtime"))
        check_range("rate_hz", self.rate_hz, 0.0, low_open=True)
        check_range("channel_ber", self.channel_ber, 0.0, 1.0)
        for name in ("resend_s", "cmd_timeout_s"):
            check_range(name, getattr(self, name), 0.0, low_open=True)
        for name in ("image_height", "block"):
            check_range(name, getattr(self, name), 1)
        for name in ("episodes", "n_slots", "seed", "channel_seed"):
            check_range(name, getattr(self, name), 0)
        if self.summary_path:  # refused at start, not when the first episode ends
            try:
                open(self.summary_path, "a").close()
            except OSError as e:
                raise ParamError(f"parameter 'summary_path' = {self.summary_path!r}: cannot "
                                 f"write there ({e.strerror}); allowed a writable file path "
                                 "or '' (none)") from None
        from .core import EnvConfig  # torch: only when the params are built
        self.env = EnvConfig(**world_values(self), rx_fov_deg=self.rx_fov_deg or None)
