"""The Dask cluster that runs the solves as tasks: a local one, or the user's.

Region games (:mod:`surveillance_synth.check.composition`), kstar's checks
(:mod:`surveillance_synth.check.parallel_kstar`) and ``simulate``'s campaigns are tasks
of a Dask ``distributed`` client (docs/command-line.md, "On a cluster"):

- by default an in-process :class:`~distributed.LocalCluster` of ``jobs`` worker
  processes with one thread each (so a task's ``--max-memory`` bound, measured on the
  process's resident memory by :mod:`surveillance_synth.refinement.budget`, stays a
  bound on that task's process), bound to 127.0.0.1, dashboard off, Dask's own memory
  limit off (the tasks' bounds are the limits);
- with ``scheduler`` an address (``tcp://HOST:PORT`` or ``HOST:PORT``), a client of a
  cluster the user started with ``dask scheduler`` and ``dask worker``; an address that
  is malformed, unreachable within :data:`CONNECT_TIMEOUT` seconds or not a Dask
  scheduler is one line (:class:`ClusterError`, exit 2).

A worker that dies in the middle of a task has the task run again elsewhere (Dask's
own retry: the scheduler reschedules it); a scheduler that goes away mid-run is
:class:`ClusterError` naming it, raised from :func:`results` once the answers that came
in before have been handed on. Answers are plain data: whoever uses one proves it
again where it is used (``verify``'s code), whichever worker made it.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import CancelledError
from contextlib import contextmanager
from typing import Any, TypeVar

from surveillance_synth.formats.errors import InputError, exception_line, one_line

log = logging.getLogger(__name__)

#: Seconds to reach a scheduler (``--scheduler``) before giving up.
CONNECT_TIMEOUT = 10.0
#: Dask's loggers: quiet, the one line of :class:`ClusterError` says what went wrong.
DASK_LOGGERS = ("distributed", "dask", "tornado")

T = TypeVar("T")


class ClusterError(InputError):
    """The cluster cannot be reached or went away (one line, exit 2)."""


class Cluster:
    """A connected client, the address it names in messages, and its worker threads."""

    def __init__(self, client: Any, where: str) -> None:
        self.client = client
        self.where = where

    @property
    def threads(self) -> int:
        """Worker threads of the cluster now (tasks that can run at once), at least 1."""
        try:
            workers = self.client.scheduler_info(n_workers=-1)["workers"]
        except Exception as exc:
            raise self.lost(exc) from None
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))

    def lost(self, exc: BaseException) -> ClusterError:
        """The one line for a scheduler that went away (or a task it could not run)."""
        return ClusterError(f"{self.where}: the cluster went away mid-run: {exception_line(exc)}")

    def submit(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> Any:
        """A task of ``fn`` (never cached by Dask: every call is run)."""
        try:
            return self.client.submit(fn, *args, pure=False, **kwargs)
        except Exception as exc:
            raise self.lost(exc) from None


def check_address(address: str, option: str = "--scheduler") -> str:
    """A scheduler address as Dask spells it (``tcp://HOST:PORT``), or a one-line error."""
    from distributed.comm.addressing import parse_address, unparse_address  # noqa: PLC0415

    text = address.strip()
    if not text or len(text) > 300 or not text.isprintable():
        raise ClusterError(f"{option}: expected an address tcp://HOST:PORT, got {one_line(text)!r}")
    try:
        scheme, loc = parse_address(text if "://" in text else f"tcp://{text}")
        if scheme not in {"tcp", "tls"} or ":" not in loc:
            raise ValueError("expected tcp://HOST:PORT")
        host, _, port = loc.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError("expected tcp://HOST:PORT with a port 1-65535")
    except ValueError as exc:
        raise ClusterError(f"{option}: {one_line(text)!r}: {exception_line(exc)}") from None
    return unparse_address(scheme, loc)


async def _identity(address: str, timeout: float) -> dict[str, Any]:
    """What the server at ``address`` says it is (Dask's ``identity`` call)."""
    from distributed.comm import connect  # noqa: PLC0415

    comm = await connect(address, timeout=timeout)  # type: ignore[no-untyped-call]
    try:
        await comm.write({"op": "identity", "reply": True})
        reply = await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()
    return reply if isinstance(reply, dict) else {}


def probe(address: str, option: str = "--scheduler", timeout: float = CONNECT_TIMEOUT) -> None:
    """A Dask scheduler answers at ``address`` within ``timeout`` s, or a one-line error."""
    try:
        reply = asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout + 1))
    except (Exception, MemoryError) as exc:
        raise ClusterError(f"{option} {address}: cannot reach it: {exception_line(exc)}") from None
    if reply.get("type") != "Scheduler":
        raise ClusterError(f"{option} {address}: not a Dask scheduler")


def quiet_dask() -> None:
    """Dask's loggers at CRITICAL: a lost connection is our one line, not its tracebacks.

    Dask's configuration gives some of them levels of their own (``distributed.client``),
    so every one already made is set, and the roots for those made later.
    """
    names = [*DASK_LOGGERS, *logging.root.manager.loggerDict]
    for name in names:
        if name.split(".")[0] in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)


@contextmanager
def connected(
    jobs: int, scheduler: str | None = None, option: str = "--scheduler"
) -> Iterator[Cluster]:
    """A client: of a local cluster of ``jobs`` processes, or of the one at ``scheduler``.

    ``option`` names the address in the one-line errors (an option or a parameter).
    """
    from distributed import Client  # noqa: PLC0415 (heavy: imported when used)

    quiet_dask()  # after the import: distributed sets its loggers' levels when imported

    if scheduler:
        address = check_address(scheduler, option)
        probe(address, option)
        try:
            client = Client(  # type: ignore[no-untyped-call]
                address, timeout=CONNECT_TIMEOUT, set_as_default=False
            )
        except (Exception, MemoryError) as exc:
            raise ClusterError(
                f"{option} {address}: cannot connect: {exception_line(exc)}"
            ) from None
        try:
            yield Cluster(client, f"{option} {address}")
        finally:
            _close(client)
        return
    local = _local_cluster(jobs)
    client = Client(local, set_as_default=False)  # type: ignore[no-untyped-call]
    try:
        yield Cluster(client, "the local cluster")
    finally:
        _close(client)
        local.close(timeout=CONNECT_TIMEOUT)


def _local_cluster(jobs: int) -> Any:
    """A local cluster of ``jobs`` one-thread worker processes on 127.0.0.1.

    Its workers are forked where the system can (as the process pool before it did), with
    the solver imported first: they start in a fraction of a second instead of importing
    everything again (about 2 s a worker, more on a loaded machine).
    """
    import dask  # noqa: PLC0415
    from distributed import LocalCluster  # noqa: PLC0415

    # the solver and its checks (what every task runs), inherited by the fork
    import surveillance_synth.check.kstar  # noqa: PLC0415
    import surveillance_synth.check.verify  # noqa: F401, PLC0415

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    # Dask's statistical profiler samples the running task's stack every 10 ms: off,
    # the tasks are long solves that need the interpreter to themselves
    settings = {
        "distributed.worker.multiprocessing-method": method,
        "distributed.worker.profile.enabled": False,
    }
    with dask.config.set(settings):
        return LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=max(1, jobs),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # the scheduler's HTTP server (health routes) on a free loopback port: its
            # default, 8787, may be another cluster's here (then a warning on stderr)
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            memory_limit=0,
            silence_logs=logging.CRITICAL,
        )


def _close(client: Any) -> None:
    """Close a client without waiting on a scheduler that is gone."""
    try:
        client.close(timeout=2)
    except Exception:
        log.debug("the client closed uncleanly")


def results(cluster: Cluster, futures: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
    """Each future with its result as it arrives (``as_completed``).

    A scheduler lost mid-run raises :class:`ClusterError` (after the earlier answers
    were yielded); a task's own exception is raised as it is.
    """
    from distributed import as_completed  # noqa: PLC0415
    from distributed.scheduler import KilledWorker  # noqa: PLC0415

    try:
        done = as_completed(list(futures), loop=cluster.client.loop)  # type: ignore[no-untyped-call]
        for future in done:
            yield future, future.result()
    except (CancelledError, OSError, TimeoutError, KilledWorker) as exc:
        raise cluster.lost(exc) from None


def _synthesis_task(game: Any, spec: Any, partition: Any, limits: dict[str, Any]) -> Any:
    """One synthesis on a worker: its result, or a limit's ``(message, stats)``."""
    from surveillance_synth.refinement.budget import reset_peak_memory  # noqa: PLC0415
    from surveillance_synth.refinement.loop import RoundLimitError, synthesize  # noqa: PLC0415

    reset_peak_memory()  # this task's memory bound, not an earlier task's on this worker
    try:
        return synthesize(game, spec, partition, **limits)
    except RoundLimitError as exc:
        return (str(exc), exc.stats)


def synthesize_on(
    scheduler: str, game: Any, spec: Any, partition: Any = None, **limits: Any
) -> Any:
    """One synthesis as a task on the cluster at ``scheduler``, its answer proved here.

    :func:`~surveillance_synth.refinement.loop.synthesize` (Section V) runs on a worker
    with its limits. The strategy or counterexample that comes back is checked by
    ``verify``'s code on this process's game; one that fails is refused
    (:class:`ClusterError`). A limit reached on the worker raises
    :class:`~surveillance_synth.refinement.loop.RoundLimitError`.
    """
    from surveillance_synth.check.verify import (  # noqa: PLC0415
        verify_counterexample,
        verify_strategy,
    )
    from surveillance_synth.refinement.loop import RoundLimitError  # noqa: PLC0415

    with connected(1, scheduler, "scheduler") as cluster:
        future = cluster.submit(_synthesis_task, game, spec, partition, limits)
        [(_, answer)] = list(results(cluster, [future]))
        where = cluster.where
    if isinstance(answer, tuple):
        raise RoundLimitError(*answer)
    if answer.strategy is not None:
        verdict = verify_strategy(game, answer.strategy, spec)
    else:
        verdict = verify_counterexample(game, spec, answer.counterexample)
    if not verdict.ok:
        raise ClusterError(f"{where}: the answer of a worker failed its check: {verdict.message}")
    return answer
