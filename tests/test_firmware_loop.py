"""Firmware in the loop: two simulated ATmega328P (simavr) running the real firmware, hosts on
their UART ptys, LED -> phototransistor wired through a channel the test opens and closes."""
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from owc_hw.link import (
    VERSION_BYTE, FrameReceiver, McuLink, PacketType, cobs_encode, crc16_bytes, decode_beacon,
    encode_beacon, encode_packet, frame_chips, parse_rx_frame, parse_stats,
)

FW = Path(__file__).resolve().parents[1] / "ros2_ws/src/owc_hw/firmware"
HAVE_TOOLS = shutil.which("avr-gcc") and shutil.which("pkg-config") and subprocess.run(
    ["pkg-config", "--exists", "simavr"]).returncode == 0
pytestmark = pytest.mark.skipif(
    not HAVE_TOOLS, reason="avr-gcc/libsimavr-dev missing: apt-get install $(cat scripts/apt-packages.txt)")
CYCLES_PER_CHIP = 16_000_000 // 4000


@pytest.fixture(scope="module")
def binaries():
    for d in (FW, FW / "sim"):
        out = subprocess.run(["make", "-s", "-C", str(d)], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
    return FW / "sim/build/owc_link_sim", FW / "build/owc_link.elf"


class Rig:
    """The harness process plus a McuLink on each pty."""

    def __init__(self, binaries, tmp: Path):
        sim, elf = binaries
        self.proc = subprocess.Popen([str(sim), str(elf), str(tmp / "uartA"), str(tmp / "uartB"),
                                      "--paused"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        while (line := self.proc.stdout.readline()) and line.strip() != "ready":
            assert not line.startswith("crashed"), line
        self.a = McuLink(serial.Serial(str(tmp / "uartA"), 115200, timeout=0.02))
        self.b = McuLink(serial.Serial(str(tmp / "uartB"), 115200, timeout=0.02))
        self.cmd("start")  # power up only now, so the BOOT packets are not lost
        for link in (self.a, self.b):
            boot, _ = link.wait_for(PacketType.BOOT, 5.0)
            assert boot is not None and boot.body == b"\x01"  # power-on reset

    def cmd(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        while not (reply := self.proc.stdout.readline()).startswith(("ok", "error")):
            assert reply, "harness exited"
        return reply.strip()

    def stats(self, link: McuLink):
        link.send(PacketType.GET_STATS)
        pkt, _ = link.wait_for(PacketType.STATS, 3.0)
        assert pkt is not None
        return parse_stats(pkt)

    def sim_s(self) -> float:
        """Simulated seconds so far (asks the harness, not the MCUs: feeds no dead-man)."""
        return float(self.cmd("stats").split("sim_s=")[1].split()[0])

    def collect(self, rx: McuLink, seconds: float, keepalive=(), until: int | None = None) -> list:
        """RX_FRAMEs arriving at `rx` for `seconds` of wall time (or until `until` frames came),
        pinging `keepalive` links every 0.5 s. Frame counts are asserted with `until` and a
        generous timeout, because on a loaded machine the simulation may lag real time."""
        frames, end, next_ping = [], time.monotonic() + seconds, 0.0
        while time.monotonic() < end and (until is None or len(frames) < until):
            if time.monotonic() >= next_ping:
                for k in keepalive:
                    k.ping()
                next_ping = time.monotonic() + 0.5
            frames += [parse_rx_frame(p) for p in rx.poll() if p.type == PacketType.RX_FRAME]
            for k in keepalive:
                if k is not rx:
                    k.poll()
        return frames

    def collect_sim(self, rx: McuLink, sim_seconds: float, keepalive=()) -> list:
        """RX_FRAMEs at `rx` while `sim_seconds` of simulated time pass (lag-proof windows)."""
        frames, end, deadline = [], self.sim_s() + sim_seconds, time.monotonic() + 30
        while self.sim_s() < end:
            assert time.monotonic() < deadline, "simulation stalled"
            frames += self.collect(rx, 0.2, keepalive)
        return frames

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.write("quit\n")
            self.proc.stdin.flush()
            try:
                self.proc.wait(2)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        for link in (self.a, self.b):
            link.port.close()


@pytest.fixture
def rig(binaries, tmp_path):
    r = Rig(binaries, tmp_path)
    yield r
    r.close()


BEACON = encode_beacon(1, 42, 0.25, -0.1, 1.5, [1, 0, 0, 1, 1, 0])


def test_beacon_crosses_only_while_channel_open(rig):
    t0 = time.monotonic()
    rig.a.tx_beacon(BEACON)
    ack, _ = rig.a.wait_for(PacketType.ACK, 3.0)
    assert ack is not None and ack.body == bytes([PacketType.TX_BEACON, 0])
    first, _ = rig.b.wait_for(PacketType.RX_FRAME, 5.0)
    latency = time.monotonic() - t0
    assert first is not None, "no frame crossed A -> B"
    assert decode_beacon(parse_rx_frame(first).payload) == decode_beacon(BEACON)
    print(f"\nTX_BEACON -> RX_FRAME latency {latency * 1000:.0f} ms (includes up to one 200 ms slot)")
    assert latency < 3.0  # wall time; on an idle machine ~0.1-0.3 s
    open_frames = rig.collect(rig.b, 4.0, keepalive=[rig.a], until=4)
    assert len(open_frames) == 4 and all(f.payload == BEACON for f in open_frames)
    # The firmware sends one frame at each slot start: 200 ms apart on the MCU clock.
    assert set(np.diff([f.t_ms for f in open_frames]).tolist()) <= {200}

    edges_before = rig.cmd("close")
    closed = rig.collect_sim(rig.b, 1.2, keepalive=[rig.a])
    edges_after = rig.cmd("stats")
    assert len(closed) <= 1, "frames crossed a closed channel"  # one may have been in flight
    assert int(edges_after.split("edges_a=")[1].split()[0]) > \
        int(edges_before.split("edges_a=")[1].split()[0]) + 500, "A stopped transmitting"

    rig.cmd("open")
    assert len(rig.collect(rig.b, 4.0, keepalive=[rig.a], until=2)) == 2
    st = rig.stats(rig.b)
    assert st.crc_errors == 0 and st.frames_ok >= 6
    print(f"B link stats: {st}")


def test_tdma_both_directions(rig):
    rig.a.set_slot(0, 2, 150)
    rig.b.set_slot(1, 2, 150)
    beacon_b = encode_beacon(2, 7, -0.3, 0.2, -2.0, [0, 1])
    rig.a.tx_beacon(BEACON)
    rig.b.tx_beacon(beacon_b)
    got_a, got_b = [], []
    end = time.monotonic() + 5.0
    while time.monotonic() < end and min(len(got_a), len(got_b)) < 4:
        got_a += [parse_rx_frame(p) for p in rig.a.poll() if p.type == PacketType.RX_FRAME]
        got_b += [parse_rx_frame(p) for p in rig.b.poll() if p.type == PacketType.RX_FRAME]
    assert len(got_a) >= 3 and len(got_b) >= 3
    assert {f.payload for f in got_a} == {beacon_b} and {f.payload for f in got_b} == {BEACON}
    assert set(np.diff([f.t_ms for f in got_b]).tolist()) == {300}  # one frame per 2 x 150 ms
    assert rig.stats(rig.a).slot_index == 0 and rig.stats(rig.b).slot_index == 1


def test_bad_requests_nacked_and_short_slot_skips(rig):
    rig.a.send(0x42)
    nack, _ = rig.a.wait_for(PacketType.NACK, 3.0)
    assert nack.body[0] == 0x42 and nack.body[2] == 3  # unknown type
    rig.a.send(PacketType.SET_SLOT, b"\x05\x02\x10\x00")  # index 5 of 2
    nack, _ = rig.a.wait_for(PacketType.NACK, 3.0)
    assert nack.body[2] == 2
    rig.a.set_slot(0, 1, 50)                   # 50 ms cannot hold an 88 ms frame
    rig.a.tx_beacon(BEACON)
    assert rig.collect_sim(rig.b, 0.6, keepalive=[rig.a]) == []
    st = rig.stats(rig.a)
    assert st.tx_frames == 0 and st.tx_skipped >= 10


def test_garbage_on_serial_is_survived(rig):
    rng = np.random.default_rng(3)
    rig.a.port.write(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    rig.a.port.write(bytes(range(1, 200)) * 3)  # a long run without delimiter: overflow path
    rig.a.port.write(b"\x00")
    time.sleep(0.6)
    rig.a.poll()                                # whatever garbage may have provoked
    rig.a.ping()
    ack, _ = rig.a.wait_for(PacketType.ACK, 3.0)
    assert ack is not None, "MCU stopped answering after garbage"
    st = rig.stats(rig.a)
    assert st.serial_errors > 0 and st.reset_flags == 1  # no watchdog reset happened
    rig.a.tx_beacon(BEACON)
    frames = rig.collect(rig.b, 4.0, keepalive=[rig.a], until=1)
    assert frames and frames[0].payload == BEACON


def test_firmware_refuses_v1_and_packets_a_byte_short_or_long(rig):
    """Protocol v2 in the firmware itself: a v1 host's packets, and v2 packets with one byte lost
    or added on the line (the cases v1's CRC let through), get no answer and are counted."""
    before = rig.stats(rig.a)
    v1_ping = cobs_encode(b"\x01\x07" + crc16_bytes(b"\x01\x07")) + b"\x00"
    # a PING whose CRC ends in 0x00, so its COBS form ends in an empty block (code 01)
    ptype, seq = next((t, q) for t in (PacketType.PING, PacketType.GET_STATS, PacketType.STOP_TX)
                      for q in range(256) if crc16_bytes(bytes([VERSION_BYTE, 0, 0, t, q]))[1] == 0)
    wire = encode_packet(ptype, seq)
    assert wire[-2:] == b"\x01\x00"
    beacon = encode_packet(PacketType.TX_BEACON, 77, BEACON)
    bad = [v1_ping, v1_ping,
           wire[:-2] + b"\x00",                   # last COBS code lost: one 0x00 short
           wire[:-1] + b"\x01\x00",               # stray 0x01: one 0x00 long
           beacon[:8] + beacon[9:],               # a byte lost mid-packet
           beacon[:8] + b"\x55" + beacon[8:]]     # a byte added mid-packet
    rig.a.port.write(b"".join(bad))
    after = rig.stats(rig.a)
    assert after.serial_errors - before.serial_errors == len(bad)
    assert after.version_errors - before.version_errors == 2          # the v1 ones, by name
    assert after.serial_ok - before.serial_ok == 1                    # only our GET_STATS
    assert not after.tx_armed
    rig.a.port.write(wire)                                            # the same PING, whole
    answer = PacketType.STATS if ptype == PacketType.GET_STATS else PacketType.ACK
    pkt, others = rig.a.wait_for(answer, 3.0)
    assert pkt is not None and not [p for p in others if p.type == PacketType.NACK]


def test_tx_beacon_of_wrong_length_or_version_is_nacked_and_never_sent(rig):
    for body, reason in ((BEACON[:-1], 1), (BEACON + b"\x00", 1), (bytes([1]) * 64, 1),
                         (b"\x02" + BEACON[1:], 2)):
        seq = rig.a.send(PacketType.TX_BEACON, body)
        nack, _ = rig.a.wait_for(PacketType.NACK, 3.0)
        assert nack is not None and nack.body == bytes([PacketType.TX_BEACON, seq, reason]), body
    assert rig.collect_sim(rig.b, 0.6, keepalive=[rig.a]) == []
    st = rig.stats(rig.a)
    assert st.tx_frames == 0 and not st.tx_armed
    rig.a.tx_beacon(BEACON)                                           # the right one goes out
    frames = rig.collect(rig.b, 4.0, keepalive=[rig.a], until=1)
    assert frames and frames[0].payload == BEACON


def test_deadman_stops_tx_when_host_quiet(rig):
    rig.a.tx_beacon(BEACON)
    assert len(rig.collect(rig.b, 4.0, keepalive=[rig.a], until=3)) == 3
    frames = rig.collect_sim(rig.b, 2.5)       # host A quiet: dead-man 2 s + a frame in flight
    assert 5 <= len(frames) <= 12, "Tx stopped too early or not at all"
    late = rig.collect_sim(rig.b, 3.0)
    assert late == [], "Tx went on after the dead-man time"
    st = rig.stats(rig.a)
    assert st.deadman_trips == 1 and not st.tx_armed
    # Alive again is not enough: the beacon must be re-sent.
    assert rig.collect_sim(rig.b, 0.6, keepalive=[rig.a]) == []


def test_python_and_firmware_frames_interoperate(rig):
    # Firmware encoder -> Python decoder: trace A's LED edges, rebuild chips, decode.
    rig.cmd("close")
    rig.cmd("trace on")
    rig.a.tx_beacon(BEACON)
    edges = []
    while True:  # one whole frame: up to the first gap longer than 10 chips
        line = rig.proc.stdout.readline()
        assert line, "harness exited"
        if line.startswith("edge A"):
            _, _, cyc, lvl = line.split()
            if edges and int(cyc) - edges[-1][0] > 10 * CYCLES_PER_CHIP:
                break
            edges.append((int(cyc), int(lvl)))
    rig.cmd("trace off")
    t0 = edges[0][0]
    chips = np.zeros((edges[-1][0] - t0) // CYCLES_PER_CHIP + 20, dtype=np.uint8)
    for (c, lvl), (c_next, _) in zip(edges, edges[1:] + [(edges[-1][0] + 2 * CYCLES_PER_CHIP, 0)]):
        chips[(c - t0 + CYCLES_PER_CHIP // 2) // CYCLES_PER_CHIP:
              (c_next - t0 + CYCLES_PER_CHIP // 2) // CYCLES_PER_CHIP] = lvl
    assert FrameReceiver().feed(chips)[0] == BEACON
    # Python encoder -> firmware decoder, with the Tx clock 2 % fast (robots' crystals differ).
    payload = b"from python " + bytes(range(20))
    chips = "".join(map(str, frame_chips(payload).tolist()))
    rig.cmd(f"inject B {int(CYCLES_PER_CHIP * 0.98)} {chips}")
    pkt, _ = rig.b.wait_for(PacketType.RX_FRAME, 3.0)
    assert pkt is not None and parse_rx_frame(pkt).payload == payload
