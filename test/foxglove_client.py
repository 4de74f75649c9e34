"""A Foxglove WebSocket client for the tests: the ``websockets`` library and ``protobuf``.

Shares no code with the view: it reads the protocol's messages as the protocol defines
them (JSON text messages ``serverInfo`` and ``advertise``; binary message data, opcode 1,
then the subscription id as a little-endian u32, the log time as a u64, the payload) and
decodes a payload by the channel's encoding: ``protobuf`` with the message class built
from the advertised schema (a base64 ``FileDescriptorSet``) by ``protobuf`` itself,
``json`` with :mod:`json`.
"""

from __future__ import annotations

import base64
import json
import struct
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import ClientConnection, connect

#: The subprotocol the SDK's server speaks (it refuses ``foxglove.websocket.v1``).
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1


def open_client(port: int, timeout: float = 30.0) -> ClientConnection:
    """A connection to the view, offering both of Foxglove's subprotocol names."""
    return connect(
        f"ws://127.0.0.1:{port}",
        subprotocols=[SUBPROTOCOL, "foxglove.websocket.v1"],  # type: ignore[list-item]
        open_timeout=timeout,
        max_size=None,
        compression=None,
    )


def protobuf_class(schema_name: str, schema: bytes) -> Any:
    """The message class of ``schema_name`` from a serialized ``FileDescriptorSet``."""
    files = descriptor_pb2.FileDescriptorSet.FromString(schema)
    pool = descriptor_pool.DescriptorPool()
    for proto in files.file:
        pool.Add(proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def decode(channel: dict[str, Any], payload: bytes) -> Any:
    """A payload decoded by its channel's encoding: a protobuf message, or a JSON value."""
    if channel["encoding"] == "json":
        return json.loads(payload)
    assert channel["encoding"] == "protobuf", channel
    cls = protobuf_class(channel["schemaName"], base64.b64decode(channel["schema"]))
    return cls.FromString(payload)


def message_data(frame: bytes) -> tuple[int, int, bytes]:
    """``(subscription id, log time ns, payload)`` of a binary message-data frame."""
    assert frame[0] == MESSAGE_DATA, frame[:1]
    sub, stamp = struct.unpack_from("<IQ", frame, 1)
    return sub, stamp, frame[13:]


def advertised(ws: ClientConnection, topics: set[str], timeout: float) -> dict[str, Any]:
    """Read until every one of ``topics`` is advertised; their channels by topic."""
    channels: dict[str, Any] = {}
    while not topics <= set(channels):
        msg = ws.recv(timeout=timeout)
        if isinstance(msg, str):
            doc = json.loads(msg)
            if doc.get("op") == "advertise":
                channels.update({c["topic"]: c for c in doc["channels"]})
    return channels
