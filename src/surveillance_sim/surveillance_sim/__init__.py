"""Headless simulator of the surveillance suite (stands in for Gazebo)."""
