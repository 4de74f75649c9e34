"""Readers of rosbag2 bags for the tests, independent of the suite's own bag code.

MCAP files are read with the ``mcap`` library and decoded with ``mcap_ros2`` from the
message definitions stored in the file; sqlite3 files with Python's ``sqlite3`` and
rclpy's deserializer; ``metadata.yaml`` with PyYAML. Decoded messages of any of these
(and rclpy's own messages) compare through :func:`plain`.
"""

from __future__ import annotations

import array
import importlib
import math
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml


@dataclass(frozen=True)
class Record:
    """One message of a bag: topic, type, log time (ns), decoded fields."""

    topic: str
    msgtype: str
    log_time: int
    fields: Any


def plain(msg: Any) -> Any:
    """A message as nested lists, dicts and scalars; NaN becomes the string ``"nan"``."""
    if isinstance(msg, bool | int | str):
        return msg
    if isinstance(msg, float):
        return "nan" if math.isnan(msg) else msg
    if isinstance(msg, bytes | bytearray):
        return msg[0] if len(msg) == 1 else list(msg)
    if isinstance(msg, np.ndarray | array.array | list | tuple):
        return [plain(x) for x in msg]
    if isinstance(msg, np.generic):
        return plain(msg.item())
    if hasattr(msg, "get_fields_and_field_types"):
        names = list(msg.get_fields_and_field_types())
    else:
        names = list(msg.__slots__)
    return {name: plain(getattr(msg, name)) for name in names}


def metadata(bag: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of the bag's ``metadata.yaml``."""
    data = yaml.safe_load((bag / "metadata.yaml").read_text())
    info: dict[str, Any] = data["rosbag2_bagfile_information"]
    return info


def topic_metadata(bag: Path) -> dict[str, dict[str, Any]]:
    """Per topic: its ``topic_metadata`` plus ``message_count``."""
    return {
        t["topic_metadata"]["name"]: {**t["topic_metadata"], "message_count": t["message_count"]}
        for t in metadata(bag)["topics_with_message_count"]
    }


def rclpy_class(msgtype: str) -> type:
    """The rclpy class of ``pkg/msg/Name``."""
    pkg, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return cls


def read_mcap(path: Path) -> list[Record]:
    """Every message of an MCAP file in log-time order, decoded by ``mcap_ros2``."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert schema is not None
            out.append(Record(channel.topic, schema.name, message.log_time, plain(decoded)))
    return out


def read_sqlite3(path: Path) -> list[Record]:
    """Every message of a rosbag2 sqlite3 file in timestamp order, decoded by rclpy."""
    from rclpy.serialization import deserialize_message

    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        topics = {
            row[0]: (row[1], row[2]) for row in db.execute("SELECT id, name, type FROM topics")
        }
        rows = db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        out = []
        for topic_id, stamp, data in rows:
            name, msgtype = topics[topic_id]
            msg = deserialize_message(bytes(data), rclpy_class(msgtype))
            out.append(Record(name, msgtype, int(stamp), plain(msg)))
        return out
    finally:
        db.close()


def read_any(bag: Path) -> list[Record]:
    """The messages of the bag's one storage file (MCAP or sqlite3)."""
    files = metadata(bag)["relative_file_paths"]
    assert len(files) == 1, files
    path = bag / files[0]
    return read_mcap(path) if path.suffix == ".mcap" else read_sqlite3(path)
