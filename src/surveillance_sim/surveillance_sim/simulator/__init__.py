"""The simulated game and its protocol (ROS-free).

- :mod:`.simulated_game`: one concrete target, line-of-sight sensing, target policies;
- :mod:`.lockstep`: when the simulator steps and what a waypoint may do;
- :mod:`.campaign`: many seeded runs in process, the strategy beside baselines.
"""
