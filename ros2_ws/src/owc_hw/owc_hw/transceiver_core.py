"""OWC transceiver, pure (no ROS): beacon <-> payload <-> Manchester chips <-> frames, TDMA slots.

- ``TransceiverCore``: the robot's outgoing beacon (position, view direction, S_j) -> 15-byte
  payload (owc_hw.link.beacon, sequence numbers); received payloads -> ``Decoded`` beacons;
  counts payloads that pass the CRC but are not valid beacons as decode errors.
- ``Tdma``: slot k of n, each ``slot_s`` long; a transmitter starts only at its own slot's
  start, so two transmitters never overlap (and a frame must fit its slot).
- ``TransceiverParams``: the node's parameters.

The physical layers (``Link``, ``SimLink``, ``SerialLink``) are owc_hw.phy; this module does
not import it, and the node picks one (``transceiver_node.make_link``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Sequence, Tuple

from owc_common.node_params import ParamError, check_choice, check_range

from .link import BEACON_LEN, MAX_ENTITIES, decode_beacon, encode_beacon, frame_duration_s


@dataclass
class TransceiverParams:
    robot_id: int = -1            # -1: K of the namespace /robotK
    link: str = "sim"             # sim (owc/light_out -> sim channel -> owc/light_in) | serial
    mode: str = "lockstep"        # lockstep (send on each beacon, mark each round) | realtime
    n_slots: int = 3              # TDMA slots per round (one per robot)
    slot: int = -1                # own slot; -1 = robot_id
    bit_rate: float = 8000.0      # bit/s on the optical channel (2 chips a bit)
    slot_ms: float = 25.0         # slot length; a frame must fit in it
    serial_port: str = "/dev/ttyUSB0"  # link serial: the Arduino

    def __post_init__(self) -> None:
        check_choice("link", self.link, ("sim", "serial"))
        check_choice("mode", self.mode, ("lockstep", "realtime"))
        check_range("n_slots", self.n_slots, 1, 255)
        check_range("slot", self.slot, -1, self.n_slots - 1)
        check_range("bit_rate", self.bit_rate, 0.0, low_open=True)
        check_range("slot_ms", self.slot_ms, 0.0, low_open=True)
        need = frame_duration_s(BEACON_LEN, self.bit_rate) * 1000.0
        if need > self.slot_ms:
            raise ParamError(f"parameter 'slot_ms' = {self.slot_ms} is invalid: a beacon frame "
                             f"takes {need:.1f} ms at bit_rate {self.bit_rate}; allowed "
                             f"slot_ms >= {need:.1f} (or a higher bit_rate)")


@dataclass
class Decoded:
    sender: int
    seq: int
    x: float
    y: float
    view_dir: float
    topology: Tuple[int, ...]


class TransceiverCore:
    def __init__(self, robot: int) -> None:
        self.robot = robot
        self.seq = 0
        self.beacon_errors = 0  # CRC good but not a valid beacon

    def payload(self, x: float, y: float, view_dir: float, topology: Sequence[bool]) -> bytes:
        topo = [1 if t else 0 for t in topology]
        if len(topo) > MAX_ENTITIES:
            raise ValueError(f"{len(topo)} entities; a beacon carries at most {MAX_ENTITIES}")
        data = encode_beacon(self.robot, self.seq, x, y, view_dir, topo)
        self.seq = (self.seq + 1) % 65536
        return data

    def decode(self, payloads: Sequence[bytes]) -> List[Decoded]:
        out = []
        for data in payloads:
            try:
                b = decode_beacon(data)
            except ValueError:
                self.beacon_errors += 1
                continue
            if b.sender_id == self.robot:
                continue  # own light (cannot happen in the sim channel; possible on a rig)
            out.append(Decoded(b.sender_id, b.seq, b.x, b.y, b.view_dir, b.topology))
        return out


class Tdma:
    def __init__(self, n_slots: int, slot: int, slot_s: float) -> None:
        self.n, self.slot, self.slot_s = n_slots, slot, slot_s
        self.cycle = n_slots * slot_s

    def next_start(self, t: float) -> float:
        """Earliest start of the own slot at or after time t (s, any epoch shared by all)."""
        start = math.floor(t / self.cycle) * self.cycle + self.slot * self.slot_s
        return start if start >= t - 1e-9 else start + self.cycle
