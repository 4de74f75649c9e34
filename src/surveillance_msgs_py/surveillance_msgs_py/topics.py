"""Topic names of the surveillance suite.

Names are relative, so a node started in a namespace keeps its topics inside it.
"""

from typing import Final

#: ``diagnostic_msgs/DiagnosticStatus``: the simulator's status, once per step.
SIM_STATUS: Final = "surveillance/sim/status"

#: ``diagnostic_msgs/DiagnosticStatus``: the executor's status, once per decision.
EXECUTOR_STATUS: Final = "surveillance/executor/status"

#: Every topic of the suite, for tools that want them all (recorders, tests).
ALL_TOPICS: Final = (SIM_STATUS, EXECUTOR_STATUS)
