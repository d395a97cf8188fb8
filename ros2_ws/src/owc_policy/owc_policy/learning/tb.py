"""TensorBoard scalar event files without the tensorboard package (no extra dependency).

An event file is a TFRecord stream (u64 length, masked CRC-32C of it, payload, masked CRC-32C
of the payload) of ``Event`` protobufs: the first carries ``file_version`` "brain.Event:2",
the others a ``Summary`` of ``(tag, simple_value)`` pairs at a step. That is the whole of
what ``torch.utils.tensorboard.SummaryWriter.add_scalar`` writes, encoded by hand here:

    Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }
    Summary { repeated Value value = 1; }   Value { string tag = 1; float simple_value = 2; }

A resumed run opens a new file that starts with ``SessionLog { status: START }`` at the step
after its checkpoint's (Event field 7, as ``SummaryWriter(purge_step=...)`` writes it):
TensorBoard then drops the earlier files' events at or after that step, which a killed run
had logged past its last checkpoint and the resumed run logs again.

``read_scalars`` parses one such file back (CRCs checked); ``read_run_scalars`` reads a log
directory's files in order with TensorBoard's purge, for the tests.
"""
from __future__ import annotations

import math
import socket
import struct
import time
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple, Union

_POLY = 0x82F63B78  # CRC-32C (Castagnoli), reflected
_TABLE = []
for _n in range(256):
    _c = _n
    for _ in range(8):
        _c = (_c >> 1) ^ _POLY if _c & 1 else _c >> 1
    _TABLE.append(_c)


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc = _TABLE[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def _masked(data: bytes) -> int:
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(n: int) -> bytes:
    out = bytearray()
    n &= (1 << 64) - 1
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field(num: int, wire: int, payload: bytes) -> bytes:
    key = _varint(num << 3 | wire)
    return key + (_varint(len(payload)) + payload if wire == 2 else payload)


_SESSION_START = _field(1, 0, _varint(1))  # SessionLog { status: START }


def _event(step: int, wall_time: float, summary: bytes = b"", version: str = "",
           session_log: bytes = b"") -> bytes:
    msg = _field(1, 1, struct.pack("<d", wall_time)) + _field(2, 0, _varint(step))
    if version:
        msg += _field(3, 2, version.encode())
    if summary:
        msg += _field(5, 2, summary)
    if session_log:
        msg += _field(7, 2, session_log)
    return msg


def _record(payload: bytes) -> bytes:
    head = struct.pack("<Q", len(payload))
    return head + struct.pack("<I", _masked(head)) + payload + struct.pack("<I", _masked(payload))


class ScalarWriter:
    """Append scalars to ``<log_dir>/events.out.tfevents.<time>.<host>`` (flushed each call).
    ``purge_step``: the step a resumed run restarts from; events of earlier files at or after
    it are superseded (a SessionLog START at that step).
    """

    def __init__(self, log_dir: Union[str, Path], purge_step: Optional[int] = None) -> None:
        self.dir = Path(log_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        now = time.time()
        name = f"events.out.tfevents.{int(now)}.{socket.gethostname()}"
        while (self.dir / name).exists():  # a resume in the same second: keep both files
            now += 1.0
            name = f"events.out.tfevents.{int(now)}.{socket.gethostname()}"
        self.path = self.dir / name
        self._fh = open(self.path, "ab")
        self._fh.write(_record(_event(0, now, version="brain.Event:2")))
        if purge_step is not None:
            self._fh.write(_record(_event(int(purge_step), now, session_log=_SESSION_START)))
        self._fh.flush()

    def add_scalars(self, step: int, values: Dict[str, float]) -> None:
        """One event at ``step`` with every finite value of ``values`` (tag -> number)."""
        summary = b"".join(
            _field(1, 2, _field(1, 2, tag.encode()) + _field(2, 5, struct.pack("<f", v)))
            for tag, v in values.items() if isinstance(v, (int, float)) and math.isfinite(v))
        if summary:
            self._fh.write(_record(_event(int(step), time.time(), summary)))
            self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _read_varint(buf: bytes, i: int) -> Tuple[int, int]:
    shift = n = 0
    while True:
        b = buf[i]
        i += 1
        n |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return n, i


def _fields(buf: bytes) -> Iterator[Tuple[int, int, object]]:
    i = 0
    while i < len(buf):
        key, i = _read_varint(buf, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            val, i = _read_varint(buf, i)
        elif wire == 1:
            val, i = buf[i:i + 8], i + 8
        elif wire == 5:
            val, i = buf[i:i + 4], i + 4
        elif wire == 2:
            n, i = _read_varint(buf, i)
            val, i = buf[i:i + n], i + n
        else:
            raise ValueError(f"unsupported protobuf wire type {wire}")
        yield num, wire, val


def read_scalars(path: Union[str, Path],
                 out: Optional[Dict[str, List[Tuple[int, float]]]] = None
                 ) -> Dict[str, List[Tuple[int, float]]]:
    """tag -> [(step, value)] of an event file, added to ``out`` if given; a SessionLog START
    at step s first drops every value at step >= s (TensorBoard's purge of a restart). Raises
    ValueError on a CRC mismatch.
    """
    data = Path(path).read_bytes()
    out = {} if out is None else out
    i = 0
    while i < len(data):
        head = data[i:i + 8]
        (n,) = struct.unpack("<Q", head)
        if struct.unpack("<I", data[i + 8:i + 12])[0] != _masked(head):
            raise ValueError(f"{path}: bad length CRC at byte {i}")
        payload = data[i + 12:i + 12 + n]
        if struct.unpack("<I", data[i + 12 + n:i + 16 + n])[0] != _masked(payload):
            raise ValueError(f"{path}: bad payload CRC at byte {i}")
        i += 16 + n
        step = 0
        for num, _, val in _fields(payload):
            if num == 2:
                step = val
            elif num == 7 and (1, 0, 1) in _fields(val):  # SessionLog START: purge
                for tag in out:
                    out[tag] = [(s, x) for s, x in out[tag] if s < step]
            elif num == 5:
                for _, _, value in _fields(val):
                    tag, x = "", float("nan")
                    for vn, _, vv in _fields(value):
                        if vn == 1:
                            tag = vv.decode()
                        elif vn == 2:
                            (x,) = struct.unpack("<f", vv)
                    out.setdefault(tag, []).append((step, x))
    return out


def read_run_scalars(log_dir: Union[str, Path]) -> Dict[str, List[Tuple[int, float]]]:
    """tag -> [(step, value)] of every event file of ``log_dir`` in the order they were
    written (name = creation time), each restart's purge applied, as TensorBoard shows them.
    """
    files = sorted(Path(log_dir).glob("events.out.tfevents.*"),
                   key=lambda p: (int(p.name.split(".")[3]), p.name))
    out: Dict[str, List[Tuple[int, float]]] = {}
    for f in files:
        read_scalars(f, out)
    return out
