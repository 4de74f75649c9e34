"""``executor_node``: runs a synthesized strategy against the simulator.

Today it follows the simulator's step counter and reports what it has received; loading
a strategy and tracking beliefs arrive with the node suite (issue 5).
"""

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.status import from_status, to_status


class ExecutorNode(Node):
    """Republishes, per simulator step received, a status with its counters."""

    def __init__(self) -> None:
        super().__init__("executor_node")
        self._received = 0
        self._faults = 0
        self._status = self.create_publisher(DiagnosticStatus, topics.EXECUTOR_STATUS, qos.STEP)
        self.create_subscription(DiagnosticStatus, topics.SIM_STATUS, self._on_sim, qos.STEP)

    def _on_sim(self, msg: DiagnosticStatus) -> None:
        values = from_status(msg)
        try:
            step = int(values["step"])
        except (KeyError, ValueError):
            self._faults += 1
            self.get_logger().warning(f"sim status without an integer 'step': {values!r}")
            return
        self._received += 1
        self._status.publish(
            to_status(
                self.get_name(),
                {"sim_step": step, "received": self._received, "faults": self._faults},
            )
        )


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_synth executor_node``."""
    return run_node(ExecutorNode, args)


if __name__ == "__main__":
    sys.exit(main())
