"""SerialLink (owc_hw.phy): the transceiver's Link over the Arduino protocol, against a
fake MCU on the other end of a real pty pair (garbage, truncated packets, counters, a vanished
port), and a Hypothesis fuzz of the host decoder path through an in-memory port."""
from __future__ import annotations

import logging
import os
import struct
import time
import tty
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from owc_hw.link import (PacketDecoder, PacketType, cobs_encode, crc16_bytes, encode_beacon,
                         encode_packet)
from owc_hw.phy import SerialLink, firmware_frame_ms
from owc_common.node_params import ParamError

BEACON = encode_beacon(1, 7, 0.25, -0.1, 1.5, [1, 0, 1])


def rx_frame(payload: bytes, ok=1, crc=0, dec=0, seq=0, t_ms=1000) -> bytes:
    return encode_packet(PacketType.RX_FRAME, seq, struct.pack("<IHHH", t_ms, ok, crc, dec) + payload)


class FakeMcu:
    """The MCU end of a pty pair: decodes host packets, answers like the firmware does."""

    def __init__(self, link_path: Path) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = link_path
        if link_path.is_symlink():
            link_path.unlink()
        link_path.symlink_to(os.ttyname(self.slave))
        self.dec = PacketDecoder()
        self.got = []          # (wall time, Packet)

    def pump(self) -> None:
        try:
            data = os.read(self.master, 4096)
        except BlockingIOError:
            return
        for p in self.dec.feed(data):
            self.got.append((time.time(), p))
            if p.type in (PacketType.PING, PacketType.SET_SLOT, PacketType.TX_BEACON,
                          PacketType.STOP_TX):
                self.write(encode_packet(PacketType.ACK, 0, bytes([p.type, p.seq])))

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def types(self):
        return [p.type for _, p in self.got]

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.path.is_symlink():
            self.path.unlink()


def run(link: SerialLink, mcu: FakeMcu, seconds: float, until=None):
    """Poll the link and pump the fake for `seconds` (or until `until()`); payloads received."""
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        out += link.poll()
        mcu.pump()
        if until is not None and until():
            break
        time.sleep(0.003)
    return out


@pytest.fixture
def mcu(tmp_path):
    m = FakeMcu(tmp_path / "mcu0")
    yield m
    m.close()


def test_start_configures_slot_then_beacon_and_heartbeat(mcu):
    link = SerialLink(str(mcu.path), 1, 3, 200, align=False, heartbeat_s=0.2)
    link.send(BEACON)                      # before SET_SLOT is acked: held, not sent
    run(link, mcu, 2.0, until=lambda: PacketType.TX_BEACON in mcu.types())
    types = mcu.types()
    assert types[0] == PacketType.PING
    slot = [p for _, p in mcu.got if p.type == PacketType.SET_SLOT]
    assert slot and slot[0].body == bytes([1, 3]) + (200).to_bytes(2, "little")
    assert types.index(PacketType.SET_SLOT) < types.index(PacketType.TX_BEACON)
    assert [p.body for _, p in mcu.got if p.type == PacketType.TX_BEACON] == [BEACON]
    n = len(mcu.got)
    run(link, mcu, 0.7)                    # nothing to send: heartbeats keep the dead-man fed
    beats = [p for _, p in mcu.got[n:] if p.type == PacketType.GET_STATS]
    assert len(beats) >= 2
    link.close()
    mcu.pump()
    assert mcu.types()[-1] == PacketType.STOP_TX


def test_garbage_and_truncated_bytes_dropped_counted_resynced(mcu):
    link = SerialLink(str(mcu.path), 0, 2, 200, align=False)
    run(link, mcu, 0.3)
    good = [encode_beacon(2, k, 0.1 * k, 0.0, 0.0, [k & 1]) for k in range(4)]
    trunc = rx_frame(good[3], ok=9)[:9]
    stream = (b"\x13\x37garbage\xff\xfe\x00"           # noise, then a delimiter
              + rx_frame(good[0], ok=1)
              + trunc + b"\x00"                          # MCU reset mid-packet
              + rx_frame(good[1], ok=2)
              + bytes(range(1, 256)) * 2                 # over-long run without a 0x00
              + b"\x00" + rx_frame(good[2], ok=3, crc=1)
              + rx_frame(good[3], ok=4, crc=1)[:-3] + b"\x01\x02\x00"   # bad CRC
              + encode_packet(PacketType.RX_FRAME, 0, b"\x01\x02"))     # RX_FRAME too short
    for k in range(0, len(stream), 7):                  # dribbled in small writes
        mcu.write(stream[k:k + 7])
    got = run(link, mcu, 2.0, until=lambda: link.host_stats().bad_rx_frames)
    assert got == good[:3]
    h = link.host_stats()
    assert h.overflows == 1 and h.bad_rx_frames == 1
    assert h.garbage >= 4 and h.bytes_dropped > 500
    assert link.stats() == (3, 1, 0)                    # the MCU's counters of the last frame
    assert link.connected


def test_mcu_counters_wrap_and_restart_on_boot(mcu):
    link = SerialLink(str(mcu.path), 0, 1, 200, align=False)
    run(link, mcu, 0.2)
    for ok in (65534, 65535, 0, 1):
        mcu.write(rx_frame(BEACON, ok=ok, crc=65535))
    run(link, mcu, 1.0, until=lambda: link.stats()[0] == 65537)
    assert link.stats() == (65537, 65535, 0)
    mcu.got.clear()
    mcu.write(b"\x00" + encode_packet(PacketType.BOOT, 0, b"\x08"))   # watchdog reset
    mcu.write(rx_frame(BEACON, ok=1))
    run(link, mcu, 1.5, until=lambda: PacketType.SET_SLOT in mcu.types())
    assert link.stats() == (65538, 65535, 0)
    assert link.host_stats().boots == 1
    assert PacketType.SET_SLOT in mcu.types()            # reconfigured after the reset


def test_port_vanishes_then_reconnects(tmp_path, caplog):
    mcu = FakeMcu(tmp_path / "mcu0")
    link = SerialLink(str(mcu.path), 0, 2, 200, align=False, reconnect_s=0.2,
                      log=logging.getLogger("test_serial"))
    link.send(BEACON)
    run(link, mcu, 2.0, until=lambda: PacketType.TX_BEACON in mcu.types())
    mcu.close()                                          # the USB cable is pulled
    with caplog.at_level(logging.INFO, "test_serial"):
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            assert link.poll() == []
            link.send(BEACON)                            # the node keeps sending: no raise
            time.sleep(0.01)
        assert not link.connected
        assert link.host_stats().port_errors == 1
        assert "lost" in caplog.text
        mcu = FakeMcu(tmp_path / "mcu0")                 # plugged back in
        try:
            run(link, mcu, 3.0, until=lambda: PacketType.TX_BEACON in mcu.types())
            assert link.connected and link.host_stats().reconnects == 1
            assert mcu.types()[:2] == [PacketType.PING, PacketType.SET_SLOT]
            assert PacketType.TX_BEACON in mcu.types()   # the fresh beacon re-armed
            assert "reconnected" in caplog.text
        finally:
            mcu.close()


def test_stale_beacon_is_withdrawn(mcu):
    link = SerialLink(str(mcu.path), 0, 1, 200, align=False, beacon_timeout_s=0.3)
    link.send(BEACON)
    run(link, mcu, 1.5, until=lambda: PacketType.STOP_TX in mcu.types())
    assert PacketType.STOP_TX in mcu.types()
    assert link.host_stats().stale_stops == 1


def test_set_slot_sent_at_wall_clock_cycle_boundary(mcu):
    link = SerialLink(str(mcu.path), 1, 2, 100)            # cycle 0.2 s
    run(link, mcu, 1.5, until=lambda: PacketType.SET_SLOT in mcu.types())
    t = [t for t, p in mcu.got if p.type == PacketType.SET_SLOT][0]
    phase = t % 0.2
    assert min(phase, 0.2 - phase) < 0.04, phase


def test_bad_parameters_name_themselves(tmp_path):
    with pytest.raises(ParamError, match="'serial_port' = '/nonexistent/ttyOWC'"):
        SerialLink("/nonexistent/ttyOWC", 0, 1, 200)
    with pytest.raises(ParamError, match="'slot_ms' = 25"):
        SerialLink("loop://", 0, 3, 25.0)
    assert firmware_frame_ms() == 88                      # docs/LINK.md: 88.0 ms on air


def test_mcu_with_v1_firmware_is_refused_by_name(caplog):
    """Old firmware answers in protocol v1: nothing of it is taken, it is counted, and one error
    says what to do. A payload that is not a beacon is refused before it reaches the port."""
    port = MemPort()
    link = SerialLink("mem", 0, 1, 200, align=False, opener=lambda _: port,
                      log=logging.getLogger("v1"))
    v1 = [b"\x85\x00\x01", b"\x81\x00\x01\x00"]                 # BOOT, ACK(PING) in v1
    port.chunks = [b"\x00" + b"".join(cobs_encode(r + crc16_bytes(r)) + b"\x00" for r in v1) * 3]
    with caplog.at_level(logging.ERROR, logger="v1"):
        assert link.poll() + link.poll() == []
    h = link.host_stats()
    assert (h.v1_packets, h.version_errors, h.packets_ok) == (6, 6, 0)
    errors = [r.getMessage() for r in caplog.records if r.levelno == logging.ERROR]
    assert len(errors) == 1 and "serial protocol v1" in errors[0] and "flash" in errors[0]
    with pytest.raises(ValueError, match="exactly 15"):
        link.send(BEACON[:-1])
    assert link.connected


# ---- fuzz: the host decoder path ---------------------------------------------------------

class MemPort:
    def __init__(self) -> None:
        self.chunks, self.written = [], bytearray()

    def write(self, data: bytes) -> int:
        self.written += data
        return len(data)

    def read(self, size: int = 1) -> bytes:
        return self.chunks.pop(0) if self.chunks else b""

    def close(self) -> None:
        pass


def _link(port: MemPort) -> SerialLink:
    return SerialLink("mem", 0, 1, 200, align=False, opener=lambda _: port,
                      log=logging.getLogger("fuzz"))


payloads = st.binary(min_size=1, max_size=64)
segment = st.one_of(
    st.tuples(st.just("frame"), payloads),
    st.tuples(st.just("garbage"), st.binary(max_size=400)),
    st.tuples(st.just("truncated"), payloads, st.integers(1, 80)),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment, max_size=12), st.lists(st.integers(1, 64), min_size=1, max_size=8))
def test_fuzz_host_decoder_delivers_every_delimited_frame(segments, cuts):
    stream, want = bytearray(), []
    for seg in segments:
        if seg[0] == "frame":
            stream += rx_frame(seg[1])
            want.append(seg[1])
        elif seg[0] == "garbage":
            assume(not PacketDecoder().feed(seg[1] + b"\x00"))   # noise that is a valid packet
            stream += seg[1] + b"\x00"
        else:
            enc = rx_frame(seg[1])
            stream += enc[:seg[2]] + b"\x00"                     # cut short, then a reset
            if seg[2] >= len(enc) - 1:
                want.append(seg[1])                               # the cut kept it whole
    port = MemPort()
    link = _link(port)
    k = i = 0
    while k < len(stream):                                        # arbitrary chunking
        port.chunks.append(bytes(stream[k:k + cuts[i % len(cuts)]]))
        k += cuts[i % len(cuts)]
        i += 1
    got = []
    for _ in range(len(port.chunks) + 1):
        got += link.poll()
    assert got == want
    assert link.connected


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=2000))
def test_fuzz_noise_never_raises(noise):
    port = MemPort()
    link = _link(port)
    port.chunks = [noise[k:k + 97] for k in range(0, len(noise), 97)]
    for _ in range(len(port.chunks) + 1):
        for p in link.poll():
            assert 1 <= len(p)
    h = link.host_stats()
    assert h.bytes_dropped <= len(noise)
    assert all(v >= 0 for v in link.stats())
