"""A real Dask cluster for the tests: ``dask scheduler`` and ``dask worker`` processes
started on 127.0.0.1 (a free port the scheduler picks), ended by their PIDs."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import surveillance_synth

DASK = Path(sys.executable).parent / "dask"
READY_S = 240.0  # generous: the machine may be loaded


def wait_for(what: str, ready: Callable[[], Any], timeout: float = READY_S) -> Any:
    """Poll ``ready`` until it returns something true (or fail naming ``what``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = ready()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"not ready within {timeout} s: {what}")


class DaskCluster:
    """A ``dask scheduler`` and ``dask worker`` processes of this test, and a client."""

    def __init__(self, folder: Path, workers: int) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []
        package = Path(surveillance_synth.__file__).resolve().parents[1]
        self.env = {
            **os.environ,
            "PYTHONPATH": f"{package}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
            "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False",  # as README starts them
        }
        address_file = folder / "scheduler.json"
        self.scheduler = self._start(
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(address_file),
        )
        info = wait_for("the scheduler's address", lambda: _json_or_none(address_file))
        self.address: str = info["address"]
        self.workers = [
            self._start(
                "worker",
                self.address,
                "--nthreads",
                "1",
                "--no-nanny",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
                "--memory-limit",
                "0",
                "--local-directory",
                str(folder),
            )
            for _ in range(workers)
        ]
        from distributed import Client

        self.client = Client(self.address, timeout=READY_S, set_as_default=False)
        self.client.wait_for_workers(workers, timeout=READY_S)

    def _start(self, *args: str) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(
            [str(DASK), *args], env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        self.procs.append(proc)
        return proc

    def worker_pids(self) -> dict[str, int]:
        """Each worker's address and process id (as the worker says)."""
        pids: dict[str, int] = self.client.run(os.getpid)
        return pids

    def end(self) -> None:
        """Close the client and end every process this test started, by its PID."""
        with contextlib.suppress(Exception):
            self.client.close(timeout=5)
        for proc in self.procs:
            if proc.poll() is None:
                os.kill(proc.pid, 9)
            proc.wait(timeout=60)


def _json_or_none(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@contextlib.contextmanager
def dask_cluster(folder: Path, workers: int = 2) -> Iterator[DaskCluster]:
    """A fresh two-worker cluster, ended (by PID) whatever happens."""
    folder.mkdir(parents=True, exist_ok=True)
    cluster = None
    try:
        cluster = DaskCluster(folder, workers)
        yield cluster
    finally:
        if cluster is not None:
            cluster.end()
