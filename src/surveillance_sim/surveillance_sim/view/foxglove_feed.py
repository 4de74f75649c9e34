"""The Foxglove channels of a run, served live and written to MCAP (ROS-free).

:class:`FoxgloveFeed` owns a ``foxglove`` SDK context with the run's channels, a
Foxglove WebSocket server on ``127.0.0.1`` (the SDK's, protocol ``foxglove.sdk.v1``) and,
when asked, an MCAP file the SDK writes with the same channels, so a recorded scene
opens in Foxglove with the same layout as the live one. The MCAP file is written under
a temporary name beside it and renamed when the feed closes.

Channels (``drone`` is a drone's namespace; one drone without one has none):
``/map`` (``foxglove.Grid``), ``[/drone]/belief/exact`` and ``[/drone]/belief/abstract``
(``foxglove.Grid``), ``/scene`` (``foxglove.SceneUpdate``: drones and target),
``/regions`` (``foxglove.SceneUpdate``), ``/status`` (JSON, one object a status).

What clients send is the SDK's to check: it answers a malformed message with an error
to that client and goes on, and drops a client whose message is beyond its bounds. The
SDK logs each such event through Python's ``logging`` (logger ``foxglove``); the feed
counts them (:attr:`FoxgloveFeed.refused`) and lets the first one through as one line.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import foxglove
from foxglove import Channel, Context
from foxglove.channels import GridChannel, SceneUpdateChannel
from foxglove.messages import Grid, SceneUpdate
from foxglove.websocket import ServerListener

log = logging.getLogger(__name__)

#: The JSON schema of the status channel's objects (:func:`foxglove_scene.status_record`).
STATUS_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "drone": {"type": "string"},
        "source": {"type": "string"},
        "name": {"type": "string"},
        "level": {"type": "integer"},
        "message": {"type": "string"},
        "values": {"type": "object", "additionalProperties": {"type": "string"}},
    },
}
#: Messages buffered per client before the oldest is dropped (the SDK's default is 1024).
BACKLOG = 256


class FeedError(Exception):
    """The feed cannot start (a port in use, an MCAP path that exists); one line."""


class _Refusals(logging.Handler):
    """Counts the SDK's warnings and errors (a client's bad input); lets the first through."""

    def __init__(self, report: logging.Logger) -> None:
        super().__init__(logging.WARNING)
        self.count = 0
        self.report = report

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1
        if self.count == 1:
            self.report.warning(
                "foxglove: %s (further ones are counted, not logged)", record.getMessage()
            )


class _Subscriptions(ServerListener):
    """The server's listener: counts subscriptions (a client's flood of them too)."""

    def __init__(self) -> None:
        self.count = 0

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.count += 1

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None


def _temporary(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


class FoxgloveFeed:
    """A run's Foxglove channels, served on ``127.0.0.1:port`` and written to ``mcap``."""

    def __init__(
        self,
        port: int | None,
        mcap: Path | None,
        grids: list[str],
        scenes: list[str],
        name: str = "surveillance",
    ) -> None:
        self.context = Context()
        # every channel from the start: a client subscribes to all it is shown at once
        self.grids = {t: GridChannel(t, context=self.context) for t in grids}
        self.scenes = {t: SceneUpdateChannel(t, context=self.context) for t in scenes}
        self.status = Channel("/status", schema=STATUS_SCHEMA, context=self.context)
        self.sent: dict[str, int] = {}
        self.listener = _Subscriptions()
        self.refusals = _Refusals(log)
        sdk = logging.getLogger("foxglove")
        sdk.addHandler(self.refusals)
        sdk.propagate = False
        self.mcap_path = mcap
        self._writer = None
        if mcap is not None:
            if mcap.exists():
                raise FeedError(f"mcap: {mcap} exists already; a recording is never overwritten")
            if not mcap.parent.is_dir():
                raise FeedError(f"mcap: the folder {mcap.parent} does not exist")
            try:
                self._writer = foxglove.open_mcap(_temporary(mcap), context=self.context)
            except Exception as exc:  # the SDK raises its own error for an unwritable file
                raise FeedError(f"mcap: cannot write {mcap}: {exc}") from None
        self.server = None
        if port is not None:
            try:
                self.server = foxglove.start_server(
                    name=name,
                    host="127.0.0.1",
                    port=port,
                    context=self.context,
                    server_listener=self.listener,
                    message_backlog_size=BACKLOG,
                )
            except Exception as exc:  # the SDK raises its own error for a port in use
                self.close()
                raise FeedError(f"port: cannot serve on 127.0.0.1:{port}: {exc}") from None

    @property
    def port(self) -> int:
        """The port the server listens on (the one chosen when ``port`` was 0)."""
        return int(self.server.port) if self.server is not None else 0

    @property
    def refused(self) -> int:
        """How many warnings and errors the SDK logged: clients' bad input, dropped clients."""
        return self.refusals.count

    def _count(self, topic: str) -> None:
        self.sent[topic] = self.sent.get(topic, 0) + 1

    def grid(self, topic: str, message: Grid) -> None:
        """Log a grid on ``topic`` (one of the feed's grid channels)."""
        self.grids[topic].log(message)
        self._count(topic)

    def scene(self, topic: str, message: SceneUpdate) -> None:
        """Log a scene update on ``topic`` (one of the feed's scene channels)."""
        self.scenes[topic].log(message)
        self._count(topic)

    def status_record(self, record: dict[str, Any]) -> None:
        """Log one status object on ``/status``."""
        self.status.log(record)
        self._count("/status")

    def close(self) -> None:
        """Stop the server; finish the MCAP file and give it its name."""
        if self.server is not None:
            self.server.stop()
            self.server = None
        if self._writer is not None and self.mcap_path is not None:
            self._writer.close()
            self._writer = None
            os.replace(_temporary(self.mcap_path), self.mcap_path)
        logging.getLogger("foxglove").removeHandler(self.refusals)


def topic_of(drone: str, name: str) -> str:
    """The Foxglove topic of a drone's channel: ``/drone/name``, or ``/name`` for no drone."""
    return f"/{drone}/{name}" if drone else f"/{name}"
