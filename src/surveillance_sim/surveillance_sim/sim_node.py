"""``sim_node``: the headless simulator.

Today it is the suite's clock: it advances a step counter at a fixed rate and publishes
the step on the simulator status topic. The world, sensing and target policies arrive
with the grid-world file (issue 4) and the node suite (issue 5).
"""

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.node_main import run_node
from surveillance_msgs_py.status import to_status


class SimNode(Node):
    """Publishes ``step`` on ``surveillance/sim/status`` at ``rate_hz``."""

    def __init__(self) -> None:
        super().__init__("sim_node")
        self.declare_parameter(
            "rate_hz",
            10.0,
            ParameterDescriptor(
                description="Steps per second.",
                floating_point_range=[
                    FloatingPointRange(from_value=0.1, to_value=1000.0, step=0.0)
                ],
            ),
        )
        self.declare_parameter(
            "max_steps",
            0,
            ParameterDescriptor(
                description="Stop stepping after this many steps; 0 steps forever.",
                integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)],
            ),
        )
        rate = self.get_parameter("rate_hz").get_parameter_value().double_value
        self._max_steps = self.get_parameter("max_steps").get_parameter_value().integer_value
        self._step = 0
        self._status = self.create_publisher(DiagnosticStatus, topics.SIM_STATUS, qos.STEP)
        self._timer = self.create_timer(1.0 / rate, self._tick)
        self.get_logger().info(f"stepping at {rate:g} Hz")

    def _tick(self) -> None:
        if self._max_steps and self._step >= self._max_steps:
            self._timer.cancel()
            return
        self._step += 1
        self._status.publish(to_status(self.get_name(), {"step": self._step}))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_sim sim_node``."""
    return run_node(SimNode, args)


if __name__ == "__main__":
    sys.exit(main())
