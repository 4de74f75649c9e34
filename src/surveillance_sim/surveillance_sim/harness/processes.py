"""Node processes of the suite, started from their installed executables.

``ros2 run P E`` runs ``<prefix>/lib/P/E`` for the prefix in ``AMENT_PREFIX_PATH`` whose
ament index lists ``P``; :func:`executable` does the same lookup, so the demo, the tests
and a user without ros2cli run exactly the files ``ros2 run`` would. A node runs in its
own process group with its output in a file, and is stopped by a signal with a bounded
wait (SIGKILL of the group if it hangs).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path


class NodeHangError(RuntimeError):
    """A node did not exit within the bound after its stop signal (it was killed)."""


def package_prefix(package: str, env: dict[str, str] | None = None) -> Path:
    """The install prefix of ``package`` by the ament index (``ament_index_python``).

    ``env`` is the environment whose ``AMENT_PREFIX_PATH`` is searched (a child node's;
    this process's by default): ament_index_python reads it from ``os.environ``, so it is
    put there for the lookup and restored.
    """
    from ament_index_python.packages import (  # noqa: PLC0415 - ROS only when a node runs
        PackageNotFoundError,
        get_package_prefix,
    )

    prefixes = (env or os.environ).get("AMENT_PREFIX_PATH", "")
    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = prefixes
    try:
        return Path(get_package_prefix(package))
    except (PackageNotFoundError, LookupError):
        raise LookupError(f"package {package!r} is not in AMENT_PREFIX_PATH={prefixes!r}") from None
    finally:
        if saved is None:
            del os.environ["AMENT_PREFIX_PATH"]
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved


def share_file(package: str, *parts: str) -> Path:
    """A file ``package`` installs under ``share/<package>`` (``rviz/surveillance.rviz``)."""
    from ament_index_python.packages import get_package_share_directory  # noqa: PLC0415

    return Path(get_package_share_directory(package), *parts)


def executable(package: str, name: str, env: dict[str, str] | None = None) -> Path:
    """``<prefix>/lib/<package>/<name>``: the file ``ros2 run package name`` runs."""
    path = package_prefix(package, env) / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise LookupError(f"no executable {name!r} in package {package!r} ({path})")
    return path


def installed_executables(package: str) -> list[str]:
    """Names of every executable that ``package`` installs to ``lib/<package>``."""
    folder = package_prefix(package) / "lib" / package
    return sorted(p.name for p in folder.iterdir() if p.is_file() and os.access(p, os.X_OK))


class NodeProcess:
    """A node started from its installed executable, in its own process group."""

    def __init__(
        self,
        package: str,
        name: str,
        *,
        env: dict[str, str],
        log_dir: Path,
        args: Sequence[str] = (),
        ros_args: Sequence[str] = (),
    ) -> None:
        self.package = package
        self.name = name
        self.path = executable(package, name, env)
        self.output_path = log_dir / f"{package}.{name}.{time.monotonic_ns()}.out"
        command = [str(self.path), *args]
        if ros_args:
            command += ["--ros-args", *ros_args]
        self.command = command
        self._out = self.output_path.open("wb")
        self.popen = subprocess.Popen(
            command,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    @property
    def alive(self) -> bool:
        """Whether the process is still running."""
        return self.popen.poll() is None

    @property
    def failed(self) -> bool:
        """Whether the process ended with a status other than 0.

        A node that finished its run, as a simulator at ``max_steps`` does, ends with 0.
        """
        code = self.popen.poll()
        return code is not None and code != 0

    def output(self) -> str:
        """Everything the process wrote to stdout and stderr so far."""
        if not self._out.closed:
            self._out.flush()
        return self.output_path.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig``, wait up to ``timeout`` s for the exit; kill the group if it hangs."""
        if self.alive:
            self.popen.send_signal(sig)
        try:
            code = self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait(timeout=timeout)
            self._out.close()
            raise NodeHangError(
                f"{self.name} did not exit within {timeout} s of signal {sig}; killed.\n"
                + self.output()[-4000:]
            ) from None
        self._out.close()
        return code

    def kill(self) -> None:
        """Kill the process group at once (for teardown after a failure)."""
        if self.alive:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait(timeout=15.0)
        self._out.close()
