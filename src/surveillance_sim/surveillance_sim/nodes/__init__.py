"""ROS 2 nodes of ``surveillance_sim``: thin adapters over the simulator and the bag code."""
