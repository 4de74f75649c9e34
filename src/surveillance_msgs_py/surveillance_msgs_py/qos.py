"""QoS profiles of the surveillance suite.

``STEP`` carries per-step data: reliable, so a lockstep run loses no step, with a depth
that lets a slow listener (a recorder, a test on a loaded machine) fall a thousand
steps behind a fast lockstep run without losing one. ``LATCHED`` carries data a late
joiner must still get (the map, a synthesis summary): reliable and transient-local with
depth one.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
