"""Timing figures of the firmware-in-the-loop rig (docs/LINK.md quotes them).

    .venv/bin/python ros2_ws/src/owc_hw/firmware/sim/measure_link.py [trials]

Builds nothing: run `make -C ros2_ws/src/owc_hw/firmware all sim` first. Prints one JSON line:
harness CPU share, lag behind real time, frame time on air (from the LED trace), and latency
from the host's TX_BEACON to the RX_FRAME at the other host (includes the wait for the slot).
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import serial

REPO = Path(__file__).resolve().parents[5]
sys.path.insert(0, str(REPO / "ros2_ws/src/owc_hw"))
from owc_hw.link import McuLink, PacketType, encode_beacon  # noqa: E402

FW = REPO / "ros2_ws/src/owc_hw/firmware"


def cpu_s(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def main(trials: int) -> None:
    tmp = Path(tempfile.mkdtemp())
    proc = subprocess.Popen([str(FW / "sim/build/owc_link_sim"), str(FW / "build/owc_link.elf"),
                             str(tmp / "a"), str(tmp / "b")], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    while proc.stdout.readline().strip() != "ready":
        pass
    a = McuLink(serial.Serial(str(tmp / "a"), timeout=0.005))
    b = McuLink(serial.Serial(str(tmp / "b"), timeout=0.005))
    time.sleep(0.3)
    t_wall, t_cpu = time.monotonic(), cpu_s(proc.pid)
    lat = []
    for i in range(trials):
        a.send(PacketType.STOP_TX)
        time.sleep(0.25)
        b.poll()
        t0 = time.monotonic()
        a.tx_beacon(encode_beacon(1, i, 0.1, 0.2, 0.3, [1, 0, 1]))
        pkt, _ = b.wait_for(PacketType.RX_FRAME, 2.0)
        if pkt is not None:
            lat.append(time.monotonic() - t0)
    cpu_share = (cpu_s(proc.pid) - t_cpu) / (time.monotonic() - t_wall)
    proc.stdin.write("trace on\n")
    proc.stdin.flush()
    edges = []
    while len(edges) < 2 or int(edges[-1]) - int(edges[-2]) < 40_000:
        line = proc.stdout.readline()
        if line.startswith("edge A"):
            edges.append(line.split()[2])
    air_ms = (int(edges[-2]) - int(edges[0])) / 16e3  # first to last edge of one frame
    proc.stdin.write("trace off\nstats\n")
    proc.stdin.flush()
    while not (line := proc.stdout.readline()).startswith("ok stats"):
        pass
    lag = float(line.split("lag_s=")[1].split()[0])
    proc.stdin.write("quit\n")
    proc.stdin.flush()
    proc.wait(2)
    print(json.dumps({"trials": trials, "received": len(lat),
                      "latency_ms_median": round(1000 * float(np.median(lat)), 1),
                      "latency_ms_max": round(1000 * max(lat), 1),
                      "frame_on_air_ms": round(air_ms, 2), "harness_cpu_share": round(cpu_share, 3),
                      "sim_lag_s": lag}))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
