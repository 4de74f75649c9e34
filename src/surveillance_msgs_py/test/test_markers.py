"""RViz markers: namespaces, frames, stamps and where each marker stands."""

from __future__ import annotations

from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.markers import block_colour, step_markers, truth_markers

PLACED = GridGeometry(rows=3, cols=4, cell_size=0.5, frame="drone1/map", origin=(2.0, -1.0))


def by_ns(array: MarkerArray) -> dict[tuple[str, int], Marker]:
    return {(m.ns, m.id): m for m in array.markers}


def test_step_markers_stand_on_their_cells_in_the_grids_frame_and_step() -> None:
    raw = step_markers(
        PLACED,
        7,
        agent=0,
        waypoint=1,
        seen=11,
        belief=[11, 10, 6],
        blocks=[[0, 1, 2], [3, 7, 11]],
        labels={"goal": [5]},
    )
    array = deserialize_message(serialize_message(raw), MarkerArray)  # a valid message
    marks = by_ns(array)
    assert set(marks) == {
        ("agent", 0),
        ("seen", 0),
        ("waypoint", 0),
        ("belief", 0),
        ("partition", 0),
        ("label:goal", 0),
        ("label:goal", 1),
    }
    for m in array.markers:
        assert m.header.frame_id == "drone1/map"
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (7, 0)
        assert m.action == Marker.ADD
    agent = marks[("agent", 0)]
    assert (agent.type, agent.pose.position.x, agent.pose.position.y) == (Marker.SPHERE, 2.25, 0.25)
    seen = marks[("seen", 0)]
    assert (seen.pose.position.x, seen.pose.position.y) == PLACED.centre(11)
    arrow = marks[("waypoint", 0)]
    assert arrow.type == Marker.ARROW
    assert [(p.x, p.y) for p in arrow.points] == [PLACED.centre(0), PLACED.centre(1)]
    belief = marks[("belief", 0)]
    assert belief.type == Marker.CUBE_LIST
    assert [(p.x, p.y) for p in belief.points] == [PLACED.centre(c) for c in (6, 10, 11)]
    tiles = marks[("partition", 0)]
    assert len(tiles.points) == len(tiles.colors) == 6
    raw_tiles = by_ns(raw)[("partition", 0)]
    assert raw_tiles.colors[0] == block_colour(0) and raw_tiles.colors[3] == block_colour(1)
    assert block_colour(0) != block_colour(1)
    assert marks[("label:goal", 1)].text == "goal"


def test_an_unseen_target_deletes_the_sighting_and_the_truth_marker_is_the_sims() -> None:
    array = step_markers(PLACED, 3, agent=2, waypoint=2, seen=None, belief=[])
    seen = by_ns(array)[("seen", 0)]
    assert seen.action == Marker.DELETE
    assert ("partition", 0) not in by_ns(array)
    (truth,) = truth_markers(PLACED, 3, 9).markers
    assert (truth.ns, truth.header.frame_id, truth.header.stamp.sec) == (
        "target_truth",
        "drone1/map",
        3,
    )
    assert (truth.pose.position.x, truth.pose.position.y) == PLACED.centre(9)


def test_on_time_the_belief_sizes_are_written_above_the_agent() -> None:
    raw = step_markers(PLACED, 3, agent=5, waypoint=6, seen=None, belief=[1, 2], text="b 2 / 7")
    array = deserialize_message(serialize_message(raw), MarkerArray)
    note = by_ns(array)[("note", 0)]
    assert note.type == Marker.TEXT_VIEW_FACING and note.text == "b 2 / 7"
    x, y = PLACED.centre(5)
    assert (note.pose.position.x, note.pose.position.y) == (x, y) and note.pose.position.z > 0
    plain = step_markers(PLACED, 3, agent=5, waypoint=6, seen=None, belief=[1, 2])
    assert ("note", 0) not in by_ns(plain)
