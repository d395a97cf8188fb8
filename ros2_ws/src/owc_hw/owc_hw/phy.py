"""The transceiver's physical layers, pure (no ROS): the ``Link`` interface and both of its
implementations, so that nothing imports back into transceiver_core (issue 11: the circle
transceiver_core.make_link -> serial_link -> transceiver_core is gone; the factory is in
transceiver_node).

- ``Link``: ``send(payload)`` puts a frame on the air (sim: returns the chips the node publishes
  on owc/light_out; serial: hands it to the Arduino and returns None); ``on_light(chips)``
  (sim: chips the sim channel delivered) and ``poll()`` (serial: frames the Arduino decoded)
  return good payloads; ``stats()`` the receiver's counters.
- ``SimLink``: the frame codec and ``FrameReceiver`` of owc_hw.link in software.
- ``SerialLink``: the Arduino over pyserial (owc_hw.link.serial_proto.McuLink); pyserial is
  imported only when a port is opened.

SerialLink (``link:=serial``; tests drive it against a pty with a fake MCU in Python, or
against the real firmware in simavr, firmware/sim/owc_link_sim). What it does (docs/LINK.md
for the packets, docs/RIG.md "Firmware in the loop" for the rig):

- start: open ``port`` (a device path or any pyserial URL: ``loop://``, ``socket://h:p``) at
  115200, PING; then SET_SLOT(slot, n_slots, slot_ms) sent at a wall-clock cycle boundary
  (``time.time()`` a multiple of n_slots * slot_ms), so robots whose hosts share a clock (one
  machine, or NTP) get aligned TDMA epochs. SET_SLOT is re-sent at a boundary every
  ``realign_s`` (MCU oscillators drift), after a BOOT (the MCU reset) and after a reconnect;
  until an ACK arrives it is retried at the next boundary.
- ``send(payload)`` -> TX_BEACON (the MCU repeats it once per own slot; returns None).
- heartbeat: GET_STATS every ``heartbeat_s`` (0.5 s, well inside the firmware's 2 s dead-man);
  it also refreshes the MCU's optical counters. A beacon older than ``beacon_timeout_s`` (the
  policy went quiet) is withdrawn with STOP_TX: the robot does not shout a stale position.
- ``poll()`` -> payloads of RX_FRAME packets; ``stats()`` -> the MCU's (frames_ok, crc_errors,
  decode_errors) accumulated since this link started (u16 wrap and MCU resets handled).
  Host-side garbage on the line (bad COBS, bad CRC, a length field that disagrees with the bytes
  received, truncated or over-long packets, short RX_FRAMEs) is dropped and counted in
  ``host_stats()``; the decoder resyncs at the next 0x00. Packets of serial protocol v1 (old
  firmware) are refused and counted as ``version_errors``/``v1_packets``, with an error that
  says to reflash the firmware.
- the port vanishes (USB unplugged, harness gone): the error is logged once, the link retries
  every ``reconnect_s`` and logs the reconnection; nothing raises out of ``poll``/``send``.
- a port that cannot be opened at start raises ``ParamError`` naming ``serial_port`` (the node
  exits 2 with that message); a ``slot_ms`` the firmware cannot use raises one naming it.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, List, Optional, Tuple

import numpy as np

from owc_common.node_params import ParamError

from .link import (BEACON_LEN, DEADMAN_MS, FrameReceiver, McuLink, OVERHEAD, PROTOCOL_VERSION,
                   PacketDecoder, PacketType, check_beacon_payload, frame_chips,
                   parse_rx_frame, parse_stats)

GUARD_CHIPS = 32  # dark chips between slots: ends any frame a slot cut off
BAUD = 115200
FIRMWARE_BIT_RATE = 2000          # firmware/config.h BIT_RATE (fixed in the firmware)


class Link:
    """What the transceiver node needs from a physical layer (see module doc)."""

    def send(self, payload: bytes) -> Optional[np.ndarray]:
        raise NotImplementedError

    def on_light(self, chips: np.ndarray) -> List[bytes]:
        return []

    def poll(self) -> List[bytes]:
        return []

    def stats(self) -> Tuple[int, int, int]:
        """(frames_ok, crc_errors, decode_errors) since start."""
        raise NotImplementedError

    def close(self) -> None:
        pass


class SimLink(Link):
    def __init__(self) -> None:
        self.rx = FrameReceiver()

    def send(self, payload: bytes) -> np.ndarray:
        return frame_chips(payload)

    def on_light(self, chips: np.ndarray) -> List[bytes]:
        out = self.rx.feed(np.asarray(chips, np.uint8))
        return out + self.rx.feed(np.zeros(GUARD_CHIPS, np.uint8))  # dark until next slot

    def stats(self) -> Tuple[int, int, int]:
        s = self.rx.stats
        return s.frames_ok, s.crc_errors, s.decode_errors


def firmware_frame_ms(payload_len: int = BEACON_LEN) -> int:
    """firmware/config.h FRAME_MS(n): ms on air; the firmware skips a frame longer than a slot."""
    return -(-(OVERHEAD + payload_len) * 8000 // FIRMWARE_BIT_RATE)  # ceil


def open_serial(port: str):
    """pyserial port, non-blocking reads; a path or any pyserial URL."""
    import serial

    return serial.serial_for_url(port, baudrate=BAUD, timeout=0, write_timeout=1.0)


@dataclass
class HostStats:
    """What the host saw on the serial line (the decoder's counters plus packet-level ones)."""

    packets_ok: int = 0
    crc_errors: int = 0        # packet CRC (serial line), not the optical CRC
    cobs_errors: int = 0
    length_errors: int = 0
    version_errors: int = 0    # not protocol v2 (includes v1_packets)
    v1_packets: int = 0        # well-formed protocol v1 packets: the MCU runs old firmware
    overflows: int = 0
    bytes_dropped: int = 0
    bad_rx_frames: int = 0     # RX_FRAME / STATS packets too short to parse
    nacks: int = 0
    boots: int = 0
    port_errors: int = 0       # times the port vanished
    reconnects: int = 0
    tx_beacons: int = 0
    stale_stops: int = 0       # STOP_TX because the beacon was older than beacon_timeout_s

    @property
    def garbage(self) -> int:
        return (self.crc_errors + self.cobs_errors + self.length_errors + self.version_errors
                + self.overflows)


def check_slot_ms(slot_ms: float, n_slots: int) -> int:
    """The whole-ms slot the firmware can use, or ParamError naming 'slot_ms' (the rule that
    the launchers' shared parameters, scripts/node_params.sh, are tested against).
    """
    ms = int(round(slot_ms))
    need = firmware_frame_ms()
    if ms < need or abs(ms - slot_ms) > 1e-6:
        raise ParamError(f"parameter 'slot_ms' = {slot_ms} is invalid for link serial: the "
                         f"firmware sends at {FIRMWARE_BIT_RATE} bit/s, a beacon frame takes "
                         f"{need} ms; allowed: whole ms >= {need} (e.g. 200)")
    if n_slots * ms > 0xFFFF:
        raise ParamError(f"parameter 'slot_ms' = {slot_ms} is invalid: n_slots * slot_ms = "
                         f"{n_slots * ms} ms exceeds the firmware's 65535 ms cycle")
    return ms


class SerialLink(Link):
    def __init__(self, port: str, slot: int, n_slots: int, slot_ms: float, *,
                 log=None, heartbeat_s: float = 0.5, beacon_timeout_s: float = 2.0,
                 reconnect_s: float = 1.0, realign_s: float = 10.0, align: bool = True,
                 opener: Callable[[str], object] = open_serial,
                 clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time) -> None:
        ms = check_slot_ms(slot_ms, n_slots)
        if not heartbeat_s * 1000 < DEADMAN_MS:
            raise ValueError(f"heartbeat_s {heartbeat_s} must be shorter than the dead-man "
                             f"({DEADMAN_MS} ms)")
        self.port_name, self.slot, self.n_slots, self.slot_ms = port, slot, n_slots, ms
        self.cycle_s = n_slots * ms / 1000.0
        self.log = log or logging.getLogger("owc_hw.phy")
        self.heartbeat_s, self.beacon_timeout_s = heartbeat_s, beacon_timeout_s
        self.reconnect_s, self.realign_s, self.align = reconnect_s, realign_s, align
        self.opener, self.clock, self.wall = opener, clock, wall
        self.decoder = PacketDecoder()
        self.host = HostStats()
        self.mcu: Optional[McuLink] = None
        self.beacon: Optional[bytes] = None
        self.beacon_t = 0.0
        self.mcu_stats = None              # last McuStats (GET_STATS answer)
        self._totals = [0, 0, 0]           # frames_ok, crc_errors, decode_errors since start
        self._last = None                  # MCU's last counters (u16), None until first seen
        self._slot_acked = False
        self._slot_seq: Optional[int] = None
        self._next_align = 0.0             # monotonic: earliest time for the next SET_SLOT
        self._last_sent = 0.0
        self._last_heard = 0.0
        self._next_reconnect = 0.0
        self._warned_silent = False
        self._last_host_report = (0, 0)
        try:
            self._connect()
        except Exception as e:  # noqa: BLE001 - any failure to open is a bad parameter here
            raise ParamError(f"parameter 'serial_port' = {port!r}: cannot open the Arduino's "
                             f"serial port ({e}); give the device (e.g. /dev/ttyACM0, "
                             "/dev/serial/by-id/...) or a pty of firmware/sim/owc_link_sim") from e
        self._info(f"serial {port}: open, slot {slot}/{n_slots} of {ms} ms")

    # -- logging (rclpy logger or logging.Logger) ------------------------------------------
    def _info(self, msg: str) -> None:
        self.log.info(msg)

    def _warn(self, msg: str) -> None:
        self.log.warning(msg)

    def _error(self, msg: str) -> None:
        self.log.error(msg)

    # -- connection ----------------------------------------------------------------------
    def _connect(self) -> None:
        port = self.opener(self.port_name)
        self.mcu = McuLink(port, decoder=self.decoder)
        now = self.clock()
        self._slot_acked, self._slot_seq = False, None
        self._next_align = now
        self._last_heard = now
        self._warned_silent = False
        self._write(lambda m: m.ping())   # the beacon follows once SET_SLOT is acked

    def _lost(self, err: Exception) -> None:
        if self.mcu is None:
            return
        self.host.port_errors += 1
        self._error(f"serial port {self.port_name!r} lost ({err}); retrying every "
                    f"{self.reconnect_s:g} s")
        try:
            self.mcu.port.close()
        except Exception:  # noqa: BLE001 - already gone
            pass
        self.mcu = None
        self._last = None                  # the MCU may come back reset
        self._next_reconnect = self.clock() + self.reconnect_s

    def _try_reconnect(self) -> None:
        if self.clock() < self._next_reconnect:
            return
        self._next_reconnect = self.clock() + self.reconnect_s
        try:
            self._connect()
        except Exception:  # noqa: BLE001 - still gone; retry later, quietly
            self.mcu = None
            return
        self.host.reconnects += 1
        self._info(f"serial port {self.port_name!r} reconnected")

    def _write(self, fn) -> Optional[int]:
        if self.mcu is None:
            return None
        try:
            seq = fn(self.mcu)
        except Exception as e:  # noqa: BLE001 - SerialException, OSError, write timeout
            self._lost(e)
            return None
        self._last_sent = self.clock()
        return seq

    @property
    def connected(self) -> bool:
        return self.mcu is not None

    # -- Link ----------------------------------------------------------------------------
    def send(self, payload: bytes) -> None:
        check_beacon_payload(payload)   # ValueError here, not a "port lost" inside _write
        self.beacon, self.beacon_t = bytes(payload), self.clock()
        if self._slot_acked:        # never in a wrong slot: held until SET_SLOT is acked
            self._send_beacon()
        return None

    def _send_beacon(self) -> None:
        if self.beacon is None or self.clock() - self.beacon_t > self.beacon_timeout_s:
            return
        if self._write(lambda m: m.tx_beacon(self.beacon)) is not None:
            self.host.tx_beacons += 1

    def poll(self) -> List[bytes]:
        if self.mcu is None:
            self._try_reconnect()
            if self.mcu is None:
                return []
        out: List[bytes] = []
        try:
            pkts = self.mcu.poll()
        except Exception as e:  # noqa: BLE001 - the port vanished
            self._lost(e)
            return out
        for pkt in pkts:
            self._last_heard = self.clock()
            out += self._on_packet(pkt)
        self._sync_host_stats()
        self._housekeeping()
        return out

    def stats(self) -> Tuple[int, int, int]:
        return tuple(self._totals)

    def host_stats(self) -> HostStats:
        self._sync_host_stats()
        return self.host

    def close(self) -> None:
        if self.mcu is not None:
            self._write(lambda m: m.send(PacketType.STOP_TX))
            try:
                self.mcu.port.close()
            except Exception:  # noqa: BLE001
                pass
            self.mcu = None

    # -- internals -----------------------------------------------------------------------
    def _on_packet(self, pkt) -> List[bytes]:
        t = pkt.type
        if t == PacketType.RX_FRAME:
            try:
                f = parse_rx_frame(pkt)
            except ValueError:
                self.host.bad_rx_frames += 1
                return []
            self._counters(f.frames_ok, f.crc_errors, f.decode_errors)
            return [f.payload]
        if t == PacketType.STATS:
            try:
                s = parse_stats(pkt)
            except ValueError:
                self.host.bad_rx_frames += 1
                return []
            self.mcu_stats = s
            self._counters(s.frames_ok, s.crc_errors, s.decode_errors)
        elif t == PacketType.ACK:
            if len(pkt.body) >= 2 and pkt.body[0] == PacketType.SET_SLOT \
                    and pkt.body[1] == self._slot_seq:
                first = not self._slot_acked
                self._slot_acked = True
                self._next_align = self.clock() + self.realign_s
                if first:
                    self._send_beacon()
        elif t == PacketType.NACK:
            self.host.nacks += 1
            self._warn(f"serial {self.port_name}: MCU refused packet {pkt.body.hex()} "
                       "(type, seq, reason)")
        elif t == PacketType.BOOT:
            self.host.boots += 1
            flags = pkt.body[0] if pkt.body else 0
            if self.host.boots > 1 or flags & 0x08:
                self._warn(f"serial {self.port_name}: MCU reset (reset flags 0x{flags:02x}"
                           f"{', watchdog' if flags & 0x08 else ''}): configuring it again")
            self._last = (0, 0, 0)            # its counters restart from zero
            self._slot_acked, self._slot_seq = False, None
            self._next_align = self.clock()
        return []

    def _counters(self, ok: int, crc: int, dec: int) -> None:
        now = (ok, crc, dec)
        if self._last is not None:
            for k in range(3):
                self._totals[k] += (now[k] - self._last[k]) & 0xFFFF
        elif not any(self._totals):
            # first contact: the MCU's counts since its own start; after a reconnect without
            # a BOOT the first report is only the new baseline
            self._totals = list(now)
        self._last = now

    def _housekeeping(self) -> None:
        now = self.clock()
        if self.beacon is not None and now - self.beacon_t > self.beacon_timeout_s:
            self.beacon = None
            self.host.stale_stops += 1
            self._warn(f"serial {self.port_name}: no beacon for {self.beacon_timeout_s:g} s: "
                       "optical Tx stopped (STOP_TX)")
            self._write(lambda m: m.send(PacketType.STOP_TX))
        if now >= self._next_align:
            self._maybe_set_slot(now)
        if self.mcu is not None and now - self._last_sent >= self.heartbeat_s:
            self._write(lambda m: m.send(PacketType.GET_STATS))
        if not self._warned_silent and now - self._last_heard > 3.0:
            self._warned_silent = True
            self._warn(f"serial {self.port_name}: no answer from the MCU for 3 s (firmware "
                       "flashed? right port? 115200 baud)")

    def _maybe_set_slot(self, now: float) -> None:
        """Send SET_SLOT at a wall-clock cycle boundary (within ~15 ms after one)."""
        if self.mcu is None:
            return
        if self.align:
            phase = math.fmod(self.wall(), self.cycle_s)
            to_go = self.cycle_s - phase
            if to_go < 0.008:
                time.sleep(to_go)
            elif phase > 0.015:
                return                      # wait for the next boundary (polled every ~5 ms)
        self._slot_acked = False
        self._slot_seq = self._write(lambda m: m.set_slot(self.slot, self.n_slots, self.slot_ms))
        self._next_align = self.clock() + 0.5   # retry unless acked (then + realign_s)

    def _sync_host_stats(self) -> None:
        d = self.decoder.stats
        h = self.host
        h.packets_ok, h.crc_errors, h.cobs_errors = d.packets_ok, d.crc_errors, d.cobs_errors
        h.length_errors, h.overflows, h.bytes_dropped = (d.length_errors, d.overflows,
                                                         d.bytes_dropped)
        if d.v1_packets and not h.v1_packets:   # once: every packet of it would repeat this
            self._error(f"serial {self.port_name}: the MCU speaks serial protocol v1 (old "
                        f"firmware); its packets are refused, this host speaks v{PROTOCOL_VERSION}."
                        " Flash the firmware: make -C ros2_ws/src/owc_hw/firmware flash")
        h.version_errors, h.v1_packets = d.version_errors, d.v1_packets
        rep = (h.garbage + h.bad_rx_frames, h.bytes_dropped)
        if rep != self._last_host_report:
            self._last_host_report = rep
            self._warn_throttled(f"serial {self.port_name}: dropped {rep[0]} bad packets "
                                 f"({rep[1]} bytes) from the MCU since start; resynced")

    _last_throttle = -1e9

    def _warn_throttled(self, msg: str, period: float = 2.0) -> None:
        now = self.clock()
        if now - self._last_throttle >= period:
            self._last_throttle = now
            self._warn(msg)

    def describe(self) -> dict:
        return {"port": self.port_name, "connected": self.connected, "stats": self.stats(),
                "host": asdict(self.host), "slot_acked": self._slot_acked}
