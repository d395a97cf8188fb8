"""CRC-16/CCITT-FALSE and CRC-8 (SMBus polynomial).

CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0x0000, check 0x29B1 for
b"123456789". That is exactly the stdlib's ``binascii.crc_hqx(data, 0xFFFF)`` (C, no table of our
own to get wrong). The same algorithm runs in the firmware (firmware/crc16.c: avr-libc's
_crc_xmodem_update), so a frame built on either side checks on the other. On the wire it is
appended MSB first, as the CRC is defined: then `crc16(data + crc_bytes) == 0`, which the tests pin.
"""
from __future__ import annotations

import binascii

CRC16_INIT = 0xFFFF
CRC16_POLY = 0x1021  # documentation: crc_hqx implements this polynomial
CRC8_POLY = 0x07  # CRC-8/SMBUS: init 0x00, check 0xF4


def _make_table8() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ CRC8_POLY) if crc & 0x80 else (crc << 1)
        table.append(crc & 0xFF)
    return tuple(table)


_T8 = _make_table8()


def crc16_ccitt_false(data: bytes | bytearray | memoryview, crc: int = CRC16_INIT) -> int:
    """CRC-16/CCITT-FALSE of `data`; pass a previous result as `crc` to continue a running CRC."""
    return binascii.crc_hqx(data, crc)


def crc16_bytes(data: bytes | bytearray | memoryview) -> bytes:
    """The CRC-16 of `data` as the 2 bytes appended on the wire (MSB first)."""
    return crc16_ccitt_false(data).to_bytes(2, "big")


def crc8_smbus(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-8/SMBUS (poly 0x07, init 0, check 0xF4). Not used by the frame; kept for short fields."""
    for b in bytes(data):
        crc = _T8[(crc ^ b) & 0xFF]
    return crc
