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

#: ``diagnostic_msgs/DiagnosticStatus``: the simulator's status, once per step.
SIM_STATUS: Final = "surveillance/sim/status"

#: ``diagnostic_msgs/DiagnosticStatus``: the executor's status, once per decision.
EXECUTOR_STATUS: Final = "surveillance/executor/status"

#: ``diagnostic_msgs/DiagnosticStatus``, latched: the synthesis node's summary.
SYNTHESIS_SUMMARY: Final = "surveillance/synthesis/summary"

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
