"""ROS 2 nodes of ``surveillance_synth``: thin adapters over the ROS-free core."""
