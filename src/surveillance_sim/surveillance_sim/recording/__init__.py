"""Runs as rosbag2 bags (ROS-free): written as messages arrive, read back, recovered."""
