"""Firmware in the loop for N robots, pure (no ROS): the simavr harness process
(firmware/sim/owc_link_sim: N simulated ATmega328P running the real firmware, UARTs on ptys,
LED -> phototransistor through a directional gate per pair) and the sim twin's heard matrix
turned into its gate mask.

The bridge node (mcu_bridge_node) starts a ``Harness`` with one pty per robot and sets its gates
from the sim node's ``/owc/links`` (heard[rx, tx]); each robot's transceiver node runs
``link:=serial serial_port:=<links_dir>/robotK``. See docs/RIG.md "Firmware in the loop with the
sim twin".
"""
from __future__ import annotations

import os
import select
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from owc_common.node_params import ParamError, check_range

FW_DIR = Path("ros2_ws/src/owc_hw/firmware")
MAX_MCUS = 4


def repo_root() -> Path:
    """OWC_ROOT (scripts/env.sh), else the source tree this file is in (tests, no install)."""
    if os.environ.get("OWC_ROOT"):
        return Path(os.environ["OWC_ROOT"])
    return Path(__file__).resolve().parents[4]


def default_harness() -> Path:
    return repo_root() / FW_DIR / "sim/build/owc_link_sim"


def default_firmware() -> Path:
    return repo_root() / FW_DIR / "build/owc_link.elf"


def gates_mask(heard: Sequence[Sequence[int]]) -> int:
    """heard[rx][tx] (diagonal ignored) -> the harness's mask: bit rx * N + tx."""
    n = len(heard)
    mask = 0
    for rx in range(n):
        if len(heard[rx]) != n:
            raise ValueError(f"heard must be N x N, row {rx} has {len(heard[rx])} entries")
        for tx in range(n):
            if rx != tx and heard[rx][tx]:
                mask |= 1 << (rx * n + tx)
    return mask


def mask_from_flat(data: Sequence[int], n: int) -> int:
    """The sim node's owc/links data (row-major [rx, tx], n * n entries) -> mask."""
    if len(data) != n * n:
        raise ValueError(f"owc/links has {len(data)} entries, expected {n} x {n}")
    return gates_mask([list(data[r * n:(r + 1) * n]) for r in range(n)])


class HarnessError(RuntimeError):
    pass


class Harness:
    """One owc_link_sim process with ``n`` MCUs; ptys symlinked at ``links``."""

    def __init__(self, links: Sequence[Path], harness: Optional[Path] = None,
                 firmware: Optional[Path] = None, paused: bool = False,
                 gates: Optional[int] = 0, timeout_s: float = 10.0) -> None:
        self.links = [Path(p) for p in links]
        if not 2 <= len(self.links) <= MAX_MCUS:
            raise ValueError(f"{len(self.links)} MCUs: the harness runs 2..{MAX_MCUS}")
        self.n = len(self.links)
        self.harness = Path(harness or default_harness())
        self.firmware = Path(firmware or default_firmware())
        for what, path in (("harness", self.harness), ("firmware", self.firmware)):
            if not path.is_file():
                raise FileNotFoundError(f"{what} {path} not found: build it with "
                                        "`make -C ros2_ws/src/owc_hw/firmware all sim`")
        for p in self.links:
            p.parent.mkdir(parents=True, exist_ok=True)
        self.timeout_s = timeout_s
        self._buf = b""
        self.mask: Optional[int] = None
        self.ptys: Dict[str, str] = {}
        cmd = [str(self.harness), str(self.firmware), *map(str, self.links)]
        if paused:
            cmd.append("--paused")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     bufsize=0)
        while (line := self._line()) != "ready":
            if line.startswith("pty "):
                _, name, path = line.split()
                self.ptys[name] = path
        if paused:
            self.cmd("start", want="ok start")
        if gates is not None:
            self.set_gates(gates)

    # -- stdin/stdout ----------------------------------------------------------------------
    def _line(self) -> str:
        deadline = time.monotonic() + self.timeout_s
        fd = self.proc.stdout.fileno()
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise HarnessError(f"harness {self.harness.name}: no answer in {self.timeout_s} s")
            if select.select([fd], [], [], left)[0]:
                chunk = os.read(fd, 4096)
                if not chunk:
                    raise HarnessError(f"harness {self.harness.name} exited "
                                       f"(rc {self.proc.poll()})")
                self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        text = line.decode(errors="replace").strip()
        if text.startswith("crashed"):
            raise HarnessError(f"harness: simulated MCU {text}")
        return text

    def cmd(self, line: str, want: str = "ok") -> str:
        """Send one command line; its 'ok ...' reply (HarnessError on 'error ...')."""
        if self.proc.poll() is not None:
            raise HarnessError(f"harness exited (rc {self.proc.returncode})")
        try:
            self.proc.stdin.write((line + "\n").encode())
        except BrokenPipeError as e:
            raise HarnessError("harness exited") from e
        while True:
            reply = self._line()
            if reply.startswith("error"):
                raise HarnessError(f"harness refused {line!r}: {reply}")
            if reply.startswith(want):
                return reply

    def set_gates(self, mask: int) -> bool:
        """All gates at once (bit rx * N + tx); False when nothing changed."""
        if mask == self.mask:
            return False
        self.cmd(f"gates 0x{mask:x}")
        self.mask = mask
        return True

    def stats(self) -> Dict[str, float]:
        """channel, gates, sim_s, lag_s, edges_a.. as numbers where they are numbers."""
        out: Dict[str, float] = {}
        for kv in self.cmd("stats").split()[2:]:
            k, v = kv.split("=", 1)
            try:
                out[k] = float(int(v, 0)) if v.startswith("0x") else float(v)
            except ValueError:
                out[k] = v  # type: ignore[assignment]
        return out

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(b"quit\n")
                self.proc.wait(3)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(3)
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except OSError:
                pass

    def __enter__(self) -> "Harness":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def robot_links(links_dir: Path, n: int) -> List[Path]:
    """The pty symlinks of robots 0..n-1: <links_dir>/robotK."""
    return [Path(links_dir) / f"robot{k}" for k in range(n)]


@dataclass
class BridgeParams:
    n_robots: int = 3                # MCUs, one per robot (2..4)
    links_dir: str = "/tmp/owc_mcu"  # pty symlinks <links_dir>/robotK
    # "" = $OWC_ROOT/ros2_ws/src/owc_hw/firmware/sim/build/owc_link_sim
    harness: str = ""
    firmware: str = ""               # "" = $OWC_ROOT/ros2_ws/src/owc_hw/firmware/build/owc_link.elf
    links_topic: str = "/owc/links"
    stats_period_s: float = 5.0

    def __post_init__(self) -> None:
        check_range("n_robots", self.n_robots, 2, 4)
        check_range("stats_period_s", self.stats_period_s, 0.0, low_open=True)
        for name in ("harness", "firmware"):
            path = getattr(self, name)
            if path and not os.path.isfile(path):
                raise ParamError(f"parameter '{name}' = {path!r} is invalid: no such file "
                                 "(build: make -C ros2_ws/src/owc_hw/firmware all sim)")
