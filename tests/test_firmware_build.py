"""The ATmega328P firmware builds warning-free, fits the chip, and shares its constants with the
Python link layer (a mismatch here would make the two sides silently unable to talk)."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from owc_hw.link import (BEACON_LEN, BEACON_VERSION, DEADMAN_MS, MAX_BODY, MAX_PAYLOAD,
                         PROTOCOL_VERSION, VERSION_BYTE, NackReason, PacketType)
from owc_hw.link.serial_proto import HEADER, MAX_ENCODED, MAX_PACKET
from owc_hw.link.frame import OVERHEAD, SYNC, SYNC_CHIPS

FW = Path(__file__).resolve().parents[1] / "ros2_ws/src/owc_hw/firmware"
needs_avr = pytest.mark.skipif(shutil.which("avr-gcc") is None,
                               reason="avr-gcc missing: apt-get install $(cat scripts/apt-packages.txt)")


def c_define(text: str, name: str) -> int:
    m = re.search(rf"#define\s+{name}\s+(0x[0-9A-Fa-f]+|\d+)u?l?", text)
    assert m, f"{name} not defined"
    return int(m.group(1), 0)


def test_constants_match_python():
    cfg = (FW / "config.h").read_text()
    assert c_define(cfg, "MAX_PAYLOAD") == MAX_PAYLOAD
    assert c_define(cfg, "FRAME_OVERHEAD") == OVERHEAD
    assert bytes([c_define(cfg, "SYNC_HI"), c_define(cfg, "SYNC_LO")]) == SYNC
    assert c_define(cfg, "DEADMAN_MS") == DEADMAN_MS
    assert c_define(cfg, "BEACON_LEN") == BEACON_LEN
    assert c_define(cfg, "BEACON_VERSION") == BEACON_VERSION
    assert c_define((FW / "optical.c").read_text(), "SYNC_CHIPS") == SYNC_CHIPS
    ser = (FW / "serial.h").read_text()
    assert c_define(ser, "MAX_BODY") == MAX_BODY
    assert c_define(ser, "PROTOCOL_VERSION") == PROTOCOL_VERSION == 2
    assert c_define(ser, "VERSION_BYTE") == VERSION_BYTE
    assert c_define(ser, "PKT_HEADER") == HEADER
    # the firmware's buffers (serial.c) hold exactly the host's largest packet, encoded
    src = (FW / "serial.c").read_text()
    assert re.search(r"#define MAX_RAW \(PKT_MIN \+ MAX_BODY\)", src) and HEADER + 2 + MAX_BODY == MAX_PACKET
    assert re.search(r"#define MAX_ENC \(MAX_RAW \+ 1u\)", src) and MAX_PACKET + 1 == MAX_ENCODED
    for t in PacketType:
        assert re.search(rf"PKT_{t.name}\s*=\s*0x{t.value:02X}", ser), t
    for r in NackReason:
        assert re.search(rf"NACK_{r.name}\s*=\s*{r.value}", ser), r


@needs_avr
def test_firmware_builds_and_fits():
    out = subprocess.run(["make", "-s", "-C", str(FW)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    size = subprocess.run(["avr-size", str(FW / "build/owc_link.elf")], capture_output=True,
                          text=True, check=True).stdout.splitlines()[1].split()
    text, data, bss = (int(v) for v in size[:3])
    assert text + data < 30 * 1024      # 32 KiB flash less the 2 KiB bootloader
    assert data + bss < 1536            # leave 512 B of the 2 KiB SRAM for the stack
