"""Topic names of the surveillance suite.

Names are relative, so a node started in a namespace keeps its topics inside it. Types
and conventions are in :mod:`surveillance_msgs_py.convert`.
"""

from typing import Final

#: ``nav_msgs/OccupancyGrid``, latched: the world's map (the simulator's).
MAP: Final = "surveillance/map"

#: ``geometry_msgs/PoseStamped``: the agent's cell at each step (the simulator's).
AGENT_POSE: Final = "surveillance/agent/pose"

#: ``geometry_msgs/PointStamped``: one detection per step (the simulator's).
DETECTION: Final = "surveillance/detection"

#: ``geometry_msgs/PoseStamped``: the target's true cell at each step (the simulator's).
TARGET_TRUTH: Final = "surveillance/target/truth"

#: ``geometry_msgs/PoseStamped``: the agent's next cell for a step (the executor's).
WAYPOINT: Final = "surveillance/agent/waypoint"

#: ``nav_msgs/OccupancyGrid``: the executor's exact belief after each step.
BELIEF_EXACT: Final = "surveillance/executor/belief/exact"

#: ``nav_msgs/OccupancyGrid``: γ of the strategy node's abstract belief after each step.
BELIEF_ABSTRACT: Final = "surveillance/executor/belief/abstract"

#: ``nav_msgs/OccupancyGrid``, latched: a team's regions (``team_sim_node``'s), each
#: region cell holding its drone's index in the status's ``drones``
#: (:func:`surveillance_msgs_py.convert.regions_msg`).
TEAM_REGIONS: Final = "surveillance/team/regions"

#: ``diagnostic_msgs/DiagnosticStatus``: the simulator's status, once per step.
SIM_STATUS: Final = "surveillance/sim/status"

#: ``diagnostic_msgs/DiagnosticStatus``: the executor's status, once per decision.
EXECUTOR_STATUS: Final = "surveillance/executor/status"

#: ``diagnostic_msgs/DiagnosticStatus``: on time, the executor's status between decisions
#: (``status_rate_hz``): the last decision's, with its guarantee and margin of now.
EXECUTOR_LIVE: Final = "surveillance/executor/live"

#: ``diagnostic_msgs/DiagnosticStatus``, latched: the synthesis node's summary.
SYNTHESIS_SUMMARY: Final = "surveillance/synthesis/summary"

#: ``diagnostic_msgs/DiagnosticStatus``, latched: a recorder's view of its topics, 4 Hz
#: (publishers it has discovered and messages it wrote, per topic). Not in ALL_TOPICS:
#: recorders do not record each other unless asked to.
RECORDER_STATUS: Final = "surveillance/recorder/status"

#: ``rosgraph_msgs/Clock``: simulated time from ``sim_node``, each step's stamp (step k
#: is k seconds), so nodes and tools run with ``use_sim_time:=true`` agree with the
#: messages. Absolute, as ROS 2 expects it; not in ALL_TOPICS (a recorder records it
#: when asked to).
CLOCK: Final = "/clock"

#: ``visualization_msgs/MarkerArray`` for RViz (:mod:`surveillance_msgs_py.markers`):
#: the executor's agent, sighting, waypoint, belief, partition and labels, and the
#: simulator's target truth. Not in ALL_TOPICS (a view, not a record of the run).
MARKERS: Final = "surveillance/markers"

#: ``std_srvs/Trigger`` service: put the simulation back at its initial state.
SIM_RESET: Final = "surveillance/sim/reset"

#: Every topic of the suite, for tools that want them all (recorders, tests).
ALL_TOPICS: Final = (
    MAP,
    AGENT_POSE,
    DETECTION,
    TARGET_TRUTH,
    WAYPOINT,
    BELIEF_EXACT,
    BELIEF_ABSTRACT,
    SIM_STATUS,
    EXECUTOR_STATUS,
    SYNTHESIS_SUMMARY,
)

#: What a team run (``team_sim_node`` and one executor a drone) publishes: the team's
#: topics in the root namespace, and each drone's in its own (``<drone>/<topic>``). A
#: recorder of a team gets :func:`team_topics` (not in ALL_TOPICS: a one-drone run
#: has no regions).
TEAM_ROOT_TOPICS: Final = (MAP, TEAM_REGIONS, SIM_STATUS, TARGET_TRUTH)
DRONE_TOPICS: Final = (
    AGENT_POSE,
    DETECTION,
    WAYPOINT,
    EXECUTOR_STATUS,
    BELIEF_EXACT,
    BELIEF_ABSTRACT,
)


def team_topics(drones: tuple[str, ...] | list[str]) -> list[str]:
    """Every topic of a team of ``drones`` (their namespaces), for a recorder."""
    return [*TEAM_ROOT_TOPICS, *(f"{d}/{t}" for d in drones for t in DRONE_TOPICS)]


#: The ROS 2 type of each topic of the suite (``package/msg/Name``, as bags spell it).
TYPES: Final = {
    MAP: "nav_msgs/msg/OccupancyGrid",
    AGENT_POSE: "geometry_msgs/msg/PoseStamped",
    DETECTION: "geometry_msgs/msg/PointStamped",
    TARGET_TRUTH: "geometry_msgs/msg/PoseStamped",
    WAYPOINT: "geometry_msgs/msg/PoseStamped",
    BELIEF_EXACT: "nav_msgs/msg/OccupancyGrid",
    BELIEF_ABSTRACT: "nav_msgs/msg/OccupancyGrid",
    TEAM_REGIONS: "nav_msgs/msg/OccupancyGrid",
    SIM_STATUS: "diagnostic_msgs/msg/DiagnosticStatus",
    EXECUTOR_STATUS: "diagnostic_msgs/msg/DiagnosticStatus",
    EXECUTOR_LIVE: "diagnostic_msgs/msg/DiagnosticStatus",
    SYNTHESIS_SUMMARY: "diagnostic_msgs/msg/DiagnosticStatus",
    RECORDER_STATUS: "diagnostic_msgs/msg/DiagnosticStatus",
    MARKERS: "visualization_msgs/msg/MarkerArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
}

#: The topics published latched (:data:`surveillance_msgs_py.qos.LATCHED`).
LATCHED_TOPICS: Final = frozenset({MAP, TEAM_REGIONS, SYNTHESIS_SUMMARY, RECORDER_STATUS})
