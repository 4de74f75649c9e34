"""Fixtures for the process-level tests: a DDS domain per test, nodes, probes.

DDS discovery stays on loopback for this process and for every node it starts.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from ros_harness import DomainLease, NodeProcess, TopicProbe, ros_environment

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ``ROS_DOMAIN_ID`` held by this test alone."""
    with DomainLease() as lease:
        yield lease.domain_id


@pytest.fixture
def node_env(ros_domain: int, tmp_path: Path) -> dict[str, str]:
    """The environment of this test's node processes."""
    return ros_environment(ros_domain, tmp_path / "ros_log")


@pytest.fixture
def launch(node_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Start nodes from their installed executables; kill leftovers at teardown."""
    started: list[NodeProcess] = []

    def start(package: str, name: str, **kwargs: object) -> NodeProcess:
        kwargs.setdefault("env", node_env)
        kwargs.setdefault("log_dir", tmp_path)
        proc = NodeProcess(package, name, **kwargs)  # type: ignore[arg-type]
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.kill()


@pytest.fixture
def probe(ros_domain: int, node_env: dict[str, str]) -> Iterator[TopicProbe]:
    """An rclpy node in the test process on this test's domain."""
    os.environ["ROS_LOG_DIR"] = node_env["ROS_LOG_DIR"]
    p = TopicProbe(ros_domain)
    yield p
    p.close()
