"""One QoS for many endpoints: reliable, or latched, only if all of them are."""

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from surveillance_msgs_py.qos import shared_by_all

R, B = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
T, V = DurabilityPolicy.TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE


@pytest.mark.parametrize(
    ("reliable", "latched", "none_reliable", "want"),
    [
        ([True, True], [True, True], False, (R, T, 1)),
        ([True, False], [True, True], False, (B, T, 1)),
        ([True, True], [True, False], False, (R, V, 7)),
        ([False], [False], True, (B, V, 7)),
        ([], [], False, (B, V, 7)),
        ([], [], True, (R, V, 7)),
    ],
)
def test_reliable_and_latched_only_if_all_are(
    reliable: list[bool], latched: list[bool], none_reliable: bool, want: tuple[object, ...]
) -> None:
    p = shared_by_all(reliable, latched, 7, none_reliable=none_reliable)
    assert (p.reliability, p.durability, p.depth) == want
