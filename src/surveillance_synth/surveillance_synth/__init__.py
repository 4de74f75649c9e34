"""Surveillance strategy synthesis via belief abstraction.

The core (games, beliefs, abstraction, solver, refinement, strategies) imports without
rclpy; the ROS 2 nodes live in :mod:`surveillance_synth.nodes` and are thin adapters.
"""

__version__ = "0.1.0"
