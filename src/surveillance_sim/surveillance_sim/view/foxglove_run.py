"""A run's topics drawn onto the Foxglove channels (ROS-free).

:class:`RunScene` takes a run's messages by their ROS topic (absolute names: the
simulator's ``/surveillance/map``, ``/surveillance/target/truth``,
``/surveillance/sim/status``; per drone ``/<drone>/surveillance/agent/pose``, its
executor's beliefs and statuses, or without the ``/<drone>`` of a single drone) and logs
them, drawn by :mod:`surveillance_sim.view.foxglove_scene`, on a
:class:`~surveillance_sim.view.foxglove_feed.FoxgloveFeed`. The live view node hands it
rclpy messages, the recorder messages decoded from their CDR by ``rosbags``: both have
the ROS field names the scene reads.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping, Set
from pathlib import Path
from typing import Any

from surveillance_msgs_py import topics
from surveillance_sim.recording.bag import SCENE_FILE, typestore
from surveillance_sim.view import foxglove_scene as scene
from surveillance_sim.view.foxglove_feed import FoxgloveFeed, topic_of
from surveillance_synth.formats.world_file import load_world

log = logging.getLogger(__name__)

#: A drone's topics (relative to its namespace) and what each is drawn as.
DRONE_TOPICS = {
    topics.AGENT_POSE: "pose",
    topics.BELIEF_EXACT: "exact",
    topics.BELIEF_ABSTRACT: "abstract",
    topics.EXECUTOR_STATUS: "status",
    topics.EXECUTOR_LIVE: "status",
}
#: The simulator's topics (one for the whole run).
RUN_TOPICS = {topics.MAP: "map", topics.TARGET_TRUTH: "truth", topics.SIM_STATUS: "sim"}


def absolute(drone: str, topic: str) -> str:
    """``/<drone>/<topic>``, or ``/<topic>`` for no drone."""
    return f"/{drone}/{topic}" if drone else f"/{topic}"


def drones_of(names: Iterable[str]) -> list[str]:
    """The drones whose pose is among the (absolute) topic ``names``, in order."""
    suffix = "/" + topics.AGENT_POSE
    return [n[: -len(suffix)].strip("/") for n in names if n.endswith(suffix)]


def feed_channels(drones: list[str]) -> tuple[list[str], list[str]]:
    """The grid and the scene channels of a run of ``drones``."""
    grids = ["/map"] + [topic_of(d, f"belief/{k}") for d in drones for k in ("exact", "abstract")]
    return grids, ["/scene", "/regions"]


class RunScene:
    """The latest poses and map of a run, and its messages logged on the feed."""

    def __init__(
        self, feed: FoxgloveFeed, drones: list[str], regions: Mapping[str, Set[int]]
    ) -> None:
        self.feed = feed
        self.drones = drones or [""]
        self.regions = dict(regions)
        self.undrawable = 0
        self.map: Any = None
        self.poses: dict[str, Any] = {}
        self.target: Any = None
        self.routes: dict[str, Callable[[Any], None]] = {}
        #: The ROS topics the scene is drawn from (absolute names) and their types.
        self.types: dict[str, str] = {}
        for topic, kind in RUN_TOPICS.items():
            self._route("", topic, kind)
        for drone in self.drones:
            for topic, kind in DRONE_TOPICS.items():
                self._route(drone, topic, kind)

    def _route(self, drone: str, topic: str, kind: str) -> None:
        name = absolute(drone, topic)
        self.routes[name] = self._handler(drone, kind)
        self.types[name] = topics.TYPES[topic]

    def _name(self, drone: str) -> str:
        return drone or "drone"

    def _handler(self, drone: str, kind: str) -> Callable[[Any], None]:
        if kind in ("exact", "abstract"):
            colour = scene.EXACT if kind == "exact" else scene.ABSTRACT
            channel = topic_of(drone, f"belief/{kind}")
            return lambda msg: self.feed.grid(channel, scene.belief_grid(msg, colour))
        if kind in ("status", "sim"):
            who, source = (self._name(drone), "executor") if kind == "status" else ("", "sim")
            return lambda msg: self.feed.status_record(scene.status_record(who, source, msg))
        if kind == "pose":
            return lambda msg: self._pose(self._name(drone), msg)
        return self._map if kind == "map" else self._truth

    def take(self, topic: str, msg: Any) -> None:
        """Draw ``msg`` of ``topic``; one that cannot be drawn is counted and said once."""
        handler = self.routes.get(topic)
        if handler is None:
            return
        try:
            handler(msg)
        except scene.SceneError as exc:
            self._undrawable(topic, str(exc))

    def take_cdr(self, topic: str, msgtype: str, data: bytes) -> None:
        """Draw a message of ``topic`` given as the CDR bytes DDS delivered (a recorder's)."""
        if topic not in self.routes:
            return
        try:
            msg = typestore().deserialize_cdr(bytes(data), msgtype)
        except Exception as exc:  # rosbags raises several kinds for bytes that do not fit
            self._undrawable(topic, f"not {msgtype} CDR: {type(exc).__name__}")
            return
        self.take(topic, msg)

    def _undrawable(self, topic: str, why: str) -> None:
        self.undrawable += 1
        if self.undrawable == 1:
            log.warning("%s: not drawn: %s (further ones are counted, not logged)", topic, why)

    def close(self) -> None:
        """Close the feed (its server and MCAP file)."""
        self.feed.close()

    def _pose(self, name: str, msg: Any) -> None:
        self.poses[name] = msg
        self._scene()

    def _truth(self, msg: Any) -> None:
        self.target = msg
        self._scene()

    def _map(self, msg: Any) -> None:
        scene.map_grid(msg)  # one that cannot be drawn is not kept
        self.map = msg
        self.repeat()

    def _scene(self) -> None:
        cell = float(self.map.info.resolution) if self.map is not None else 1.0
        names = [self._name(d) for d in self.drones]
        self.feed.scene("/scene", scene.drones_scene(self.poses, self.target, cell, names))

    def repeat(self) -> None:
        """The map and the regions again (for a client that came since)."""
        if self.map is None:
            return
        self.feed.grid("/map", scene.map_grid(self.map))
        if self.regions:
            where, _ = scene.grid_values(self.map)
            update = scene.regions_scene(
                where, self.regions, sorted(self.regions), scene.stamp(self.map.header)
            )
            self.feed.scene("/regions", update)


def world_regions(path: str) -> dict[str, frozenset[int]]:
    """The regions of the world file at ``path`` ({} for no path)."""
    if not path:
        return {}
    return dict(load_world(Path(path)).regions)


def recording_scene(
    bag: Path, names: Iterable[str], regions: Mapping[str, Set[int]] | None = None
) -> RunScene:
    """The scene of a bag being recorded: ``bag/foxglove.mcap``, drawn from topics ``names``.

    The drones are those whose pose is among ``names`` (one without a namespace when none).
    """
    drones = drones_of(names) or [""]
    feed = FoxgloveFeed(None, bag / SCENE_FILE, *feed_channels(drones))
    return RunScene(feed, drones, regions or {})
