"""Process-level test harness: real node processes over real DDS on loopback.

- :class:`DomainLease` holds a ``ROS_DOMAIN_ID`` no other run on this machine holds
  (the same flock files as ``scripts/ros_env.sh``).
- :class:`NodeProcess` starts a node from its installed executable (the file ``ros2 run``
  resolves through the ament index), stops it with SIGINT and checks a clean exit.
- :class:`TopicProbe` is an rclpy node in the test process, in its own context on the
  lease's domain, that records topics and waits, with a bound, for a condition.

Nothing here sleeps: every wait is a bounded spin or a bounded ``Popen.wait``.
"""

from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from surveillance_msgs_py.robot import stamp_seconds
from surveillance_sim.harness.processes import (
    NodeProcess,
    executable,
    installed_executables,
    package_prefix,
)

__all__ = [
    "PROBE_NAME",
    "DomainLease",
    "NodeProcess",
    "TopicProbe",
    "executable",
    "installed_executables",
    "package_prefix",
    "ros_environment",
    "run_report",
    "stop_cleanly",
    "truth_during",
]

WORKSPACE = Path(__file__).resolve().parents[1]
PROBE_NAME = "test_probe"  # the probe's node: name it in the simulator's wait_nodes
DOMAIN_IDS = range(1, 102)


def lock_dir() -> Path:
    """The folder of domain lock files shared with ``scripts/ros_env.sh``."""
    default = Path(os.environ.get("TMPDIR", "/tmp")) / "surveillance-ros-domains"
    path = Path(os.environ.get("SURVEILLANCE_DOMAIN_LOCK_DIR", default))
    path.mkdir(parents=True, exist_ok=True)
    return path


class DomainLease:
    """An exclusive ``ROS_DOMAIN_ID`` for as long as the lease is open."""

    def __init__(self, seed: int | None = None) -> None:
        ids = list(DOMAIN_IDS)
        start = random.Random(seed).randrange(len(ids))
        for offset in range(len(ids)):
            domain = ids[(start + offset) % len(ids)]
            fd = os.open(lock_dir() / f"{domain}.lock", os.O_CREAT | os.O_WRONLY, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.domain_id = domain
            self._fd: int | None = fd
            return
        raise RuntimeError("every ROS_DOMAIN_ID in 1..101 is held by another run")

    def close(self) -> None:
        """Release the domain."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def ros_environment(domain_id: int, log_dir: Path) -> dict[str, str]:
    """The environment for a node process of a test: loopback DDS, own domain and logs."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    log_dir.mkdir(parents=True, exist_ok=True)
    return env


def stop_cleanly(proc: NodeProcess, sig: int = signal.SIGINT, timeout: float = 15.0) -> None:
    """Stop the node with ``sig`` and assert it exits 0 without a traceback."""
    code = proc.stop(sig, timeout)
    text = proc.output()
    assert code == 0, f"{proc.name} exited with {code}:\n{text[-4000:]}"
    assert "Traceback" not in text, f"{proc.name} printed a traceback:\n{text[-4000:]}"


class TopicProbe:
    """An rclpy node in the test process, on its own context and domain."""

    def __init__(self, domain_id: int, name: str = PROBE_NAME) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[Any]] = {}
        self.subscriptions: dict[str, Any] = {}

    def subscribe(self, topic: str, msg_type: type, qos: Any) -> list[Any]:
        """Record every message on ``topic``; returns the live list of them."""
        messages: list[Any] = self.received.setdefault(topic, [])
        sub = self.node.create_subscription(msg_type, topic, messages.append, qos)
        self.subscriptions[topic] = sub
        return messages

    def hears_publishers(self, topics: Iterable[str]) -> bool:
        """Whether each of the probe's subscriptions to ``topics`` has matched a publisher
        (its middleware will take what they publish from now on)."""
        return all(self.subscriptions[t].get_publisher_count() >= 1 for t in topics)

    def publisher(self, topic: str, msg_type: type, qos: Any) -> Any:
        """A publisher on ``topic`` owned by the probe."""
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for(
        self,
        condition: Callable[[], bool],
        timeout: float,
        *,
        what: str = "condition",
        watch: Iterable[NodeProcess] = (),
    ) -> None:
        """Spin until ``condition()`` holds; fail after ``timeout`` s or if a node fails.

        A watched node that ends with status 0 (a simulator at the end of its run) has
        not failed: what it published before it left is still taken.
        """
        watched = list(watch)
        deadline = time.monotonic() + timeout
        while not condition():
            for proc in watched:
                if proc.failed:
                    raise AssertionError(
                        f"{proc.name} exited ({proc.popen.returncode}) while waiting for "
                        f"{what}:\n{proc.output()[-4000:]}"
                    )
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                ended = [p.name for p in watched if not p.alive]
                after = f" ({', '.join(ended)} ended by itself with 0)" if ended else ""
                raise AssertionError(f"timed out after {timeout} s waiting for {what}{after}")
            self.executor.spin_once(timeout_sec=min(0.05, remaining))

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` (to observe that nothing arrives)."""
        deadline = time.monotonic() + seconds
        while (remaining := deadline - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(0.05, remaining))

    def node_names(self) -> list[str]:
        """Names of the nodes this probe's participant has discovered."""
        return list(self.node.get_node_names())

    def close(self) -> None:
        """Destroy the node and shut the probe's context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def truth_during(truth: list[Any], geometry: Any) -> Callable[[float, float], set[int] | None]:
    """The cells the true target was in at the instants of ``[since, at]``, by the
    ``PoseStamped`` messages heard on its topic; None for a window the truth heard does
    not span: what was sent before the probe matched is not heard, and what came after
    its last spin may still be queued in its reader (a spin takes one message)."""
    stamped = [(stamp_seconds(m.header.stamp), m.pose.position) for m in truth]
    first, last = min(t for t, _ in stamped), max(t for t, _ in stamped)

    def during(since: float, at: float) -> set[int] | None:
        if since < first or at > last:
            return None
        return {geometry.cell_at(p.x, p.y) for t, p in stamped if since - 1e-3 <= t <= at + 1e-3}

    return during


def run_report(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """The installed ``report`` executable on ``args``, its output captured."""
    return subprocess.run(
        [str(executable("surveillance_sim", "report", env)), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
