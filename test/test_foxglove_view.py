"""The live view in Foxglove: a real run served over the Foxglove WebSocket protocol.

A closed-loop run (simulator + executor over DDS) is watched by ``foxglove_view``; a
client made of the ``websockets`` library (:mod:`foxglove_client`, no code of the view)
connects, sees the channels advertised, subscribes and decodes a grid, a scene update
and a status; the MCAP file the view wrote is read back with the ``mcap`` library and
holds the same channels. Hostile clients (garbage, a flood of subscriptions, a message
beyond the server's bounds) leave the view serving, counted. The scene's construction
is tested in process on the side.
"""

from __future__ import annotations

import json
import re
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from bag_readers import read_any
from closed_loop import run_closed_loop, synthesize_to, wait_hearing
from foxglove_client import (
    SUBPROTOCOL,
    advertised,
    decode,
    message_data,
    open_client,
    protobuf_class,
)
from mcap.reader import make_reader

from ros_harness import NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import topics
from surveillance_sim.harness.observer import RecorderWatch
from surveillance_sim.view import foxglove_scene as scene
from surveillance_sim.view.foxglove_feed import FoxgloveFeed
from surveillance_sim.view.foxglove_run import RunScene, feed_channels

ROOT = Path(__file__).resolve().parents[1]

#: The channels of a one-drone run.
CHANNELS = {"/map", "/belief/exact", "/belief/abstract", "/scene", "/regions", "/status"}


def _grid_msg(rows: int, cols: int, data: list[int]) -> Any:
    """An OccupancyGrid as the scene reads it (ROS field names only)."""
    point = SimpleNamespace(x=1.0, y=2.0, z=0.0)
    return SimpleNamespace(
        header=SimpleNamespace(frame_id="map", stamp=SimpleNamespace(sec=3, nanosec=0)),
        info=SimpleNamespace(
            width=cols, height=rows, resolution=0.5, origin=SimpleNamespace(position=point)
        ),
        data=data,
    )


def as_proto(message: Any) -> Any:
    """An SDK message decoded as the protobuf its schema describes."""
    schema = type(message).get_schema()
    return protobuf_class(schema.name, schema.data).FromString(message.encode())


def test_belief_grid_colours_its_cells_only() -> None:
    msg = _grid_msg(2, 3, [100, 0, -1, 0, 100, 100])
    grid = as_proto(scene.belief_grid(msg, scene.EXACT))
    assert grid.column_count == 3 and grid.row_stride == 12 and grid.cell_stride == 4
    cells = [tuple(grid.data[k : k + 4]) for k in range(0, len(grid.data), 4)]
    assert cells == [scene.EXACT, (0,) * 4, (0,) * 4, (0,) * 4, scene.EXACT, scene.EXACT]
    assert (grid.pose.position.x, grid.pose.position.y) == (1.0, 2.0)
    walls = as_proto(scene.map_grid(_grid_msg(1, 2, [100, 0])))
    assert tuple(walls.data[:4]) == scene.OBSTACLE and tuple(walls.data[4:]) == scene.FREE


def test_a_grid_that_does_not_fit_is_refused_by_field() -> None:
    with pytest.raises(scene.SceneError, match="data: expected 6 values, got 5"):
        scene.belief_grid(_grid_msg(2, 3, [0] * 5), scene.EXACT)
    with pytest.raises(scene.SceneError, match="info: expected 1 to"):
        scene.map_grid(_grid_msg(0, 3, []))


def test_a_region_outline_runs_along_its_border_only() -> None:
    where = scene.GridFrame("map", rows=2, cols=3, resolution=1.0, origin=(0.0, 0.0))
    # cells 0, 1 (top row, left two): a 2x1 block; its outline is 6 unit edges
    points = scene.outline_segments(where, {0, 1})
    edges = {tuple(sorted(points[k : k + 2])) for k in range(0, len(points), 2)}
    assert len(points) == 12 and len(edges) == 6
    assert ((1.0, 1.0), (1.0, 2.0)) not in edges  # between the two cells: inside
    assert ((0.0, 1.0), (1.0, 1.0)) in edges and ((2.0, 1.0), (2.0, 2.0)) in edges
    update = as_proto(
        scene.regions_scene(where, {"a": frozenset({0, 1})}, ["a"], scene.Timestamp(sec=0, nsec=0))
    )
    assert [e.id for e in update.entities] == ["region:a"]
    assert len(update.entities[0].lines[0].points) == 12


def test_drones_are_named_and_an_unseen_target_is_left_out() -> None:
    def pose(x: float, y: float) -> Any:
        return SimpleNamespace(
            header=SimpleNamespace(frame_id="map", stamp=SimpleNamespace(sec=1, nanosec=0)),
            pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y, z=0.0)),
        )

    nan = float("nan")
    update = as_proto(
        scene.drones_scene(
            {"d1": pose(0.5, 0.5), "d2": pose(1.5, 0.5)}, pose(nan, nan), 1.0, ["d1", "d2"]
        )
    )
    assert [e.id for e in update.entities] == ["drone:d1", "drone:d2"]
    assert [e.texts[0].text for e in update.entities] == ["d1", "d2"]
    seen = as_proto(scene.drones_scene({}, pose(2.5, 1.5), 1.0, []))
    assert [e.id for e in seen.entities] == ["target"]


def test_the_layout_shows_every_channel_of_a_run() -> None:
    """docs/foxglove/surveillance.json: a 3D panel on the grids and scenes, status panels."""
    layout = json.loads((ROOT / "docs/foxglove/surveillance.json").read_text())
    assert layout["version"] == 1
    panels: list[dict[str, Any]] = []
    stack = [layout["content"]]
    while stack:
        node = stack.pop()
        if node["type"] == "panel":
            panels.append(node)
        stack += [item["content"] for item in node.get("items", [])]
    three_d = [p for p in panels if p["panelType"] == "ThreeDee"]
    assert len(three_d) == 1
    grids, scenes = feed_channels([""])
    shown = three_d[0]["config"]["topics"]
    assert set(grids) | set(scenes) <= set(shown)
    assert all(shown[g]["colorMode"] == "rgba-fields" for g in grids)
    paths = {p["config"].get("topicPath", "").split(".")[0] for p in panels}
    assert "/status" in paths and set(grids) | set(scenes) | {"/status"} == CHANNELS


def test_a_team_run_is_drawn_with_its_drones_and_regions(tmp_path: Path) -> None:
    """RunScene in process: two drones by namespace, regions outlined, into an MCAP file."""

    def pose(x: float, y: float) -> Any:
        return SimpleNamespace(
            header=SimpleNamespace(frame_id="map", stamp=SimpleNamespace(sec=1, nanosec=0)),
            pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y, z=0.0)),
        )

    drones = ["drone_a", "drone_b"]
    path = tmp_path / "team.mcap"
    feed = FoxgloveFeed(None, path, *feed_channels(drones))
    run = RunScene(feed, drones, {"a": frozenset({0, 1}), "b": frozenset({2, 3, 4, 5})})
    run.take("/surveillance/map", _grid_msg(2, 3, [0] * 6))
    run.take("/drone_a/surveillance/agent/pose", pose(1.25, 2.75))
    run.take("/drone_b/surveillance/agent/pose", pose(2.25, 2.25))
    run.take("/drone_b/surveillance/executor/belief/exact", _grid_msg(2, 3, [100] * 6))
    run.take("/drone_b/surveillance/executor/belief/exact", _grid_msg(2, 3, [100] * 5))
    run.take("/elsewhere", object())  # not one of the run's topics: left alone
    assert run.undrawable == 1
    run.close()
    last: dict[str, Any] = {}
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None
            last[channel.topic] = protobuf_class(schema.name, schema.data).FromString(message.data)
    assert {"/map", "/drone_b/belief/exact", "/scene", "/regions"} <= set(last)
    names = {e.id: e.texts[0].text for e in last["/scene"].entities}
    assert names == {"drone:drone_a": "drone_a", "drone:drone_b": "drone_b"}
    regions = {e.id: len(e.lines[0].points) for e in last["/regions"].entities}
    # a: two cells side by side, 6 unit edges; b: an L of four cells, 10 (2 points an edge)
    assert regions == {"region:a": 2 * 6, "region:b": 2 * 10}


def view_port(view: NodeProcess, probe: TopicProbe) -> int:
    """The port the view logged it serves on."""
    found: list[int] = []

    def logged() -> bool:
        m = re.search(r"serving Foxglove on ws://127\.0\.0\.1:(\d+)", view.output())
        if m:
            found.append(int(m.group(1)))
        return bool(found)

    probe.wait_for(logged, 60.0, what="the view's port", watch=[view])
    return found[0]


class Watcher(threading.Thread):
    """A client that subscribes to every channel and keeps the first frame of each."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.subscribed = threading.Event()
        self.channels: dict[str, Any] = {}
        self.frames: dict[str, list[tuple[int, bytes]]] = {}
        self.subprotocol: str | None = None
        self.error: BaseException | None = None
        self.stop = False

    def run(self) -> None:
        try:
            with open_client(self.port) as ws:
                self.subprotocol = ws.subprotocol
                self.channels = advertised(ws, CHANNELS, 60.0)
                by_id = {k: c for k, c in enumerate(self.channels.values(), start=1)}
                subs = [{"id": k, "channelId": c["id"]} for k, c in by_id.items()]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                self.subscribed.set()
                end = time.monotonic() + 180.0
                while not self.stop and time.monotonic() < end:
                    try:
                        msg = ws.recv(timeout=0.5)
                    except TimeoutError:
                        continue
                    if isinstance(msg, bytes):
                        sub, stamp, payload = message_data(msg)
                        topic = by_id[sub]["topic"]
                        self.frames.setdefault(topic, []).append((stamp, payload))
        except BaseException as exc:  # the test reports it
            self.error = exc
            self.subscribed.set()


def hostile_clients(port: int) -> None:
    """Garbage, a flood of subscriptions, then a message beyond the server's bounds."""
    with open_client(port) as ws:
        advertised(ws, CHANNELS, 60.0)
        ws.send("{not json")
        ws.send(b"\x99 no such opcode")
        flood = [{"id": k, "channelId": 1 + k % 7} for k in range(5000)]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": flood}))
        try:
            ws.send("x" * (20 * 2**20))
            ws.recv(timeout=30.0)
            ws.recv(timeout=30.0)
        except Exception:  # the server drops a client beyond its bounds: what we want
            pass


def test_a_live_run_is_served_and_recorded(launch: Any, probe: TopicProbe, tmp_path: Path) -> None:
    strategy = synthesize_to("paper5x5", "G p5", None, tmp_path / "p5.json")
    mcap_path = tmp_path / "scene.mcap"
    watcher: list[Watcher] = []
    views: list[NodeProcess] = []

    bag = tmp_path / "run"
    watch = RecorderWatch(probe.node)
    recorders: list[NodeProcess] = []

    def start_view(procs: list[NodeProcess]) -> None:
        recorders.append(
            launch(
                "surveillance_sim",
                "recorder_node",
                ros_args=["-p", f"bag:={bag}", "-p", "foxglove:=true"],
            )
        )
        wait_hearing(watch, probe, ["recorder_node"], [*recorders, *procs])
        view = launch(
            "surveillance_sim",
            "foxglove_view",
            ros_args=["-p", "port:=0", "-p", f"mcap:={mcap_path}"],
        )
        views.append(view)
        wanted = [f"/{t}" for t in (topics.BELIEF_EXACT, topics.EXECUTOR_STATUS, topics.AGENT_POSE)]
        probe.wait_for(
            lambda: all(
                any(
                    i.node_name == "foxglove_view"
                    for i in probe.node.get_subscriptions_info_by_topic(t)
                )
                for t in wanted
            ),
            120.0,
            what="the view's subscriptions",
            watch=[view, *procs],
        )
        w = Watcher(view_port(view, probe))
        w.start()
        assert w.subscribed.wait(120.0) and w.error is None, w.error
        watcher.append(w)

    run_closed_loop(
        launch,
        probe,
        strategy.world_path,
        strategy.path,
        60,
        before_sim=start_view,
        timeout=240.0,
        wait_subscribers=3,  # the status's: the view's, the recorder's and the probe's
    )
    view, w = views[0], watcher[0]
    probe.wait_for(
        lambda: {"/map", "/belief/exact", "/scene", "/status"} <= set(w.frames),
        60.0,
        what="a frame of each channel",
        watch=[view],
    )
    check_frames(w)

    hostile_clients(w.port)
    with open_client(w.port) as again:  # still serving
        assert "/map" in advertised(again, CHANNELS, 60.0)
    w.stop = True
    w.join(30.0)
    stop_cleanly(view)
    out = view.output()
    faults = re.search(r"input:client_refused=(\d+)", out)
    assert faults and int(faults.group(1)) >= 2, out[-3000:]
    assert out.count("further ones are counted, not logged") == 1, out[-3000:]

    stop_cleanly(recorders[0])
    live = {t for t in w.frames}
    assert recorded_channels(mcap_path) >= live  # the view's file
    # the bag: its rosbag2 topics as before, and beside them the same Foxglove channels
    assert recorded_channels(bag / "foxglove.mcap") >= live
    in_bag = {r.topic for r in read_any(bag)}  # the independent reader of test_bags
    assert in_bag >= {f"/{t}" for t in topics.ALL_TOPICS} - {f"/{topics.SYNTHESIS_SUMMARY}"}


def check_frames(w: Watcher) -> None:
    """A grid, a scene update and a status decoded from what the live server sent."""
    assert w.subprotocol == SUBPROTOCOL
    grid = decode(w.channels["/belief/exact"], w.frames["/belief/exact"][-1][1])
    assert w.channels["/belief/exact"]["schemaName"] == "foxglove.Grid"
    assert grid.column_count == 5 and len(grid.data) == 5 * 5 * 4
    assert any(grid.data[k : k + 4] == bytes(scene.EXACT) for k in range(0, 100, 4))
    update = decode(w.channels["/scene"], w.frames["/scene"][-1][1])
    assert w.channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert "drone:drone" in {e.id for e in update.entities}
    statuses = [decode(w.channels["/status"], p) for _, p in w.frames["/status"]]
    executor = [s for s in statuses if s["source"] == "executor"]
    assert executor and "step" in executor[-1]["values"], statuses[-1]


def recorded_channels(path: Path) -> set[str]:
    """The channels of a Foxglove MCAP file, read with the ``mcap`` library; one grid decoded."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        recorded = {c.topic for c in summary.channels.values()}
        for schema, _channel, message in reader.iter_messages(topics=["/belief/exact"]):
            assert schema is not None and schema.name == "foxglove.Grid"
            first = protobuf_class(schema.name, schema.data).FromString(message.data)
            assert first.column_count == 5
            break
        else:
            pytest.fail(f"{path}: no belief recorded")
    return recorded
