"""Running a strategy (ROS-free): the executor's core and the pairing of each step's evidence.

- :mod:`.execution`: the Mealy machine driven by observations, with the exact belief;
- :mod:`.evidence`: each step's pose and detection, paired and ordered.
"""
