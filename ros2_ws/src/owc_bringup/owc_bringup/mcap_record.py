"""MCAP recording of ROS 2 topics, pure (no rclpy): the recorder node's parameters, the QoS it
requests from a topic's publishers, message definitions from the installed .msg files (with
their dependencies, the way rosbag2 writes them, so Foxglove decodes them) and a writer of
serialized CDR messages.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from mcap.writer import CompressionType, Writer

from owc_common.node_params import ParamError, check_range

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEP = "=" * 80


@dataclass
class RecorderParams:
    path: str = "run.mcap"        # output file (its directory must exist)
    # seconds between topic discovery passes (short: early messages of volatile topics are lost
    # before it)
    scan_s: float = 0.1

    def __post_init__(self) -> None:
        check_range("scan_s", self.scan_s, 0.0, low_open=True)
        if not Path(self.path).resolve().parent.is_dir():
            raise ParamError(f"parameter 'path' = {self.path!r}: its directory does not "
                             "exist; allowed a file path in an existing directory")


def subscription_qos(offered: List[Tuple[str, str]]) -> Tuple[str, str]:
    """(reliability, durability) to request from publishers offering ``offered`` [(reliability,
    durability)] ('reliable' | 'best_effort', 'transient_local' | 'volatile'): the strongest
    request every publisher can serve.
    """
    if not offered:
        raise ValueError("no publishers: nothing to match yet")
    reliability = "reliable" if all(r == "reliable" for r, _ in offered) else "best_effort"
    durability = ("transient_local" if all(d == "transient_local" for _, d in offered)
                  else "volatile")
    return reliability, durability


def _share_dirs() -> List[Path]:
    return [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(":") if p]


def find_msg(pkg: str, name: str) -> Path:
    for share in _share_dirs():
        f = share / pkg / "msg" / f"{name}.msg"
        if f.is_file():
            return f
    raise FileNotFoundError(f"no {pkg}/msg/{name}.msg under AMENT_PREFIX_PATH")


def _deps(text: str, pkg: str) -> List[str]:
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line.split()[0] or len(line.split()) < 2:
            continue
        ftype = re.sub(r"(\[.*\]|<=\d+)$", "", line.split()[0])
        if ftype in PRIMITIVES or ftype.startswith(("string<", "wstring<")):
            continue
        if ftype == "Header":
            ftype = "std_msgs/Header"
        out.append(ftype if "/" in ftype else f"{pkg}/{ftype}")
    return out


def msgdef(type_name: str) -> str:
    """'pkg/msg/Type' -> the concatenated definition (ros2msg schema text)."""
    pkg, _, name = type_name.split("/")
    text = find_msg(pkg, name).read_text()
    parts, seen, todo = [text], {f"{pkg}/{name}"}, _deps(text, pkg)
    while todo:
        dep = todo.pop(0)
        dep = dep.replace("/msg/", "/")
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split("/")
        dtext = find_msg(dpkg, dname).read_text()
        parts.append(f"{SEP}\nMSG: {dpkg}/{dname}\n{dtext}")
        todo += _deps(dtext, dpkg)
    return "\n".join(parts)


class McapRecorder:
    """Write serialized CDR messages of many topics into one MCAP file."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._fh = open(path, "wb")
        self.writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library="owc recorder")
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._seq: Dict[str, int] = {}
        self.count = 0

    def add_topic(self, topic: str, type_name: str) -> Optional[int]:
        if topic in self._channels:
            return self._channels[topic]
        if type_name not in self._schemas:
            self._schemas[type_name] = self.writer.register_schema(
                name=type_name, encoding="ros2msg", data=msgdef(type_name).encode())
        cid = self.writer.register_channel(topic=topic, message_encoding="cdr",
                                           schema_id=self._schemas[type_name])
        self._channels[topic] = cid
        self._seq[topic] = 0
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int = 0) -> None:
        self._seq[topic] += 1
        self.writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                                data=bytes(data), publish_time=publish_time_ns or log_time_ns,
                                sequence=self._seq[topic])
        self.count += 1

    def close(self) -> None:
        if self._fh is not None:
            self.writer.finish()
            self._fh.close()
            self._fh = None
