"""Firmware in the loop for N robots without ROS: three simulated MCUs (owc_link_sim with three
ptys) behind per-pair directional gates, each driven by a SerialLink as the transceiver node
drives it (wall-clock aligned TDMA slots, heartbeats)."""
from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path

import pytest

from owc_hw.link import decode_beacon, encode_beacon
from owc_hw.mcu_bridge import Harness, HarnessError, gates_mask, mask_from_flat, robot_links
from owc_hw.phy import SerialLink

FW = Path(__file__).resolve().parents[1] / "ros2_ws/src/owc_hw/firmware"
HAVE_TOOLS = shutil.which("avr-gcc") and shutil.which("pkg-config") and subprocess.run(
    ["pkg-config", "--exists", "simavr"]).returncode == 0
needs_tools = pytest.mark.skipif(
    not HAVE_TOOLS, reason="avr-gcc/libsimavr-dev missing: apt-get install $(cat scripts/apt-packages.txt)")


@pytest.fixture(scope="module")
def built():
    for d in (FW, FW / "sim"):
        out = subprocess.run(["make", "-s", "-C", str(d)], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr


def test_gates_mask_layout():
    heard = [[1, 1, 0], [0, 1, 1], [1, 0, 1]]          # diagonal ignored
    assert gates_mask(heard) == (1 << 1) | (1 << 5) | (1 << 6)
    assert mask_from_flat(sum(heard, []), 3) == gates_mask(heard)
    with pytest.raises(ValueError):
        mask_from_flat([1, 0, 0], 3)


class Robots:
    def __init__(self, harness: Harness, slot_ms: int = 100):
        n = harness.n
        self.h = harness
        self.links = [SerialLink(str(p), k, n, slot_ms) for k, p in enumerate(harness.links)]
        self.beacons = [encode_beacon(k, 100 + k, 0.1 * k, -0.2, 0.5 * k, [1, 0, k & 1])
                        for k in range(n)]
        self.got = [[] for _ in range(n)]           # per receiver: decoded beacons
        self.next_send = 0.0

    def run(self, seconds: float, until=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            if time.monotonic() >= self.next_send:   # the policy's beacons, 5 Hz
                for link, b in zip(self.links, self.beacons):
                    link.send(b)
                self.next_send = time.monotonic() + 0.2
            for k, link in enumerate(self.links):
                self.got[k] += [decode_beacon(p) for p in link.poll()]
            time.sleep(0.004)

    def senders(self, k: int):
        return sorted({b.sender_id for b in self.got[k]})

    def clear(self) -> None:
        self.got = [[] for _ in self.got]

    def close(self) -> None:
        for link in self.links:
            link.close()


@needs_tools
def test_three_mcus_frames_cross_only_open_gates(built, tmp_path):
    with Harness(robot_links(tmp_path, 3), gates=0) as h:
        r = Robots(h)
        try:
            r.run(1.2)                                   # configured, transmitting, all dark
            assert r.got == [[], [], []]
            # 1 hears 0 only
            h.set_gates(gates_mask([[0, 0, 0], [1, 0, 0], [0, 0, 0]]))
            r.run(8.0, until=lambda: len(r.got[1]) >= 3)
            assert r.senders(1) == [0] and r.got[0] == [] and r.got[2] == []
            assert r.got[1][0] == decode_beacon(r.beacons[0])
            # 2 hears 0 and 1 (their slots apart: no collision), 0 hears 2, 1 hears nobody
            h.set_gates(gates_mask([[0, 0, 1], [0, 0, 0], [1, 1, 0]]))
            r.run(0.4)                                   # a frame on air at the switch
            r.clear()
            r.run(10.0, until=lambda: min(sum(b.sender_id == s for b in r.got[2])
                                          for s in (0, 1)) >= 3 and len(r.got[0]) >= 3)
            assert r.senders(2) == [0, 1] and r.senders(0) == [2] and r.got[1] == []
            assert r.links[2].stats()[1] == 0, "CRC errors at 2: the TDMA slots collided"
            st = h.stats()
            assert st["gates"] == gates_mask([[0, 0, 1], [0, 0, 0], [1, 1, 0]])
            print(f"\nharness: {st}")
        finally:
            r.close()
        with pytest.raises(HarnessError, match="bad gates"):
            h.cmd("gates 0x1000")                        # 13 bits for 3 MCUs
        assert h.cmd("open A C").startswith("ok open A C channel=partial")
