"""Node processes over real DDS on loopback: start, exchange a message, stop cleanly."""

import signal
from collections.abc import Callable
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from ros_harness import (
    DomainLease,
    NodeProcess,
    TopicProbe,
    installed_executables,
    ros_environment,
    stop_cleanly,
)
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.status import from_status

NODES = [
    (package, name)
    for package in ("surveillance_sim", "surveillance_synth")
    for name in installed_executables(package)
    if name.endswith("_node")
]


def test_the_suite_has_nodes() -> None:
    assert ("surveillance_sim", "sim_node") in NODES
    assert ("surveillance_synth", "executor_node") in NODES


@pytest.mark.parametrize(("package", "name"), NODES)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_installed_node_starts_and_exits_cleanly(
    launch: Callable[..., NodeProcess], probe: TopicProbe, package: str, name: str, sig: int
) -> None:
    node = launch(package, name)
    probe.wait_for(
        lambda: name in probe.node_names(), 20.0, what=f"{name} in the graph", watch=[node]
    )
    stop_cleanly(node, sig)


def test_one_message_crosses_between_two_node_processes(
    launch: Callable[..., NodeProcess], probe: TopicProbe
) -> None:
    statuses = probe.subscribe(topics.EXECUTOR_STATUS, DiagnosticStatus, qos.STEP)
    sim = launch("surveillance_sim", "sim_node", ros_args=["-p", "rate_hz:=20.0"])
    executor = launch("surveillance_synth", "executor_node")
    probe.wait_for(
        lambda: any(int(from_status(m)["received"]) >= 1 for m in statuses),
        20.0,
        what="the executor to report a simulator step",
        watch=[sim, executor],
    )
    first = from_status(statuses[0])
    assert int(first["sim_step"]) >= 1
    assert first["faults"] == "0"
    stop_cleanly(executor)
    stop_cleanly(sim)


def test_a_run_on_another_domain_hears_nothing(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """Two runs at once (two clones' ``make test``) do not cross-talk: domains differ."""
    mine = probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    with DomainLease() as other_lease:
        other = TopicProbe(other_lease.domain_id, name="other_run_probe")
        try:
            theirs = other.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
            other_env = ros_environment(other_lease.domain_id, tmp_path / "other_log")
            their_sim = launch(
                "surveillance_sim", "sim_node", env=other_env, ros_args=["-p", "rate_hz:=50.0"]
            )
            other.wait_for(lambda: len(theirs) >= 5, 20.0, what="5 steps", watch=[their_sim])
            probe.spin_for(1.0)
            assert mine == []
            assert {probe.node.get_name()} >= set(probe.node_names()) - {"other_run_probe"}
            assert "sim_node" not in probe.node_names()
            stop_cleanly(their_sim)
        finally:
            other.close()
