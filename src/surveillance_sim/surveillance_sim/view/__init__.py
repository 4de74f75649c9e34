"""Views of a run: Foxglove's schemas and its live feed (ROS-free)."""
