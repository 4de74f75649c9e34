"""``synthesis_node``: the CEGAR loop of Section V, offline, from parameters.

Runs :func:`surveillance_synth.refinement.loop.synthesize` on a world or game file, logs every
refinement round, writes the strategy file (realizable) or the counterexample file
(unrealizable), publishes a latched summary on ``surveillance/synthesis/summary`` and
exits. Exit status: 0 realizable, 1 unrealizable (counterexample written), 3 no answer
within the round or time limit, 2 bad parameters or input.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import time
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from surveillance_msgs_py import exit_status, qos, topics
from surveillance_msgs_py.diagnostics import Diagnostics
from surveillance_msgs_py.node_main import (
    EXIT_BAD_INPUT,
    PARAMETER_ERRORS,
    asks_for_help,
    report_startup_error,
    ros_args_error,
)
from surveillance_msgs_py.param_table import Param, help_text
from surveillance_msgs_py.params import declare_params
from surveillance_msgs_py.status import ERROR, OK, WARN, to_status
from surveillance_synth.check.cluster import synthesize_on
from surveillance_synth.check.composition import named_region_game
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.files.writing import write_atomic
from surveillance_synth.formats.inputs import load_any, load_partition
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.budget import Budget, BudgetSpent, Status, default_max_memory
from surveillance_synth.refinement.loop import RoundLimitError, synthesize

EXIT_REALIZABLE = exit_status.OK
EXIT_UNREALIZABLE = exit_status.FAILED
EXIT_LIMIT = exit_status.LIMIT


class _RoundLog(logging.Handler):
    """Forwards the CEGAR loop's messages (its rounds, its races) to the node's logger."""

    def __init__(self, node: Node) -> None:
        super().__init__(logging.INFO)
        self.node = node

    def emit(self, record: logging.LogRecord) -> None:
        self.node.get_logger().info(record.getMessage())


class Outcome(StrEnum):
    """The synthesis summary's ``answer``."""

    REALIZABLE = "realizable"
    UNREALIZABLE = "unrealizable"
    NO_ANSWER = "no answer"


#: The node's parameters.
TABLE = (
    Param("game", "", "surveillance-game/1 or surveillance-world/1 file (required)."),
    Param("spec", "", "Specification, e.g. 'G p5' (docs/formats.md; default: the world's)."),
    Param("partition", "", "Initial partition: JSON file or a partition of the world."),
    Param("region", "", "A region of the world: solve its game (regions --kstar)."),
    Param("margin", 0, "With region: cells its drone may fly beyond it.", 0),
    Param("strategy_out", "strategy.json", "Where to write the strategy when realizable."),
    Param("counterexample_out", "counterexample.json", "Where to write the counterexample."),
    Param("max_rounds", 0, "Give up after this many refinement rounds; 0: no limit.", 0),
    Param(
        "time_limit",
        0.0,
        "Give up after this many seconds (checked inside every phase); 0: none.",
        0.0,
        1e6,
    ),
    Param(
        "max_memory_mb",
        0.0,
        "Give up when the node's memory passes this many MB (checked inside every phase); "
        "0: three quarters of this machine's RAM.",
        0.0,
        1e9,
    ),
    Param(
        "scheduler",
        "",
        "A Dask scheduler's address (tcp://HOST:PORT): synthesize as a task on its cluster, "
        "the answer verified here; empty: in this process.",
    ),
    Param(
        "linger",
        1.0,
        "Seconds to stay up after publishing the summary, for late joiners.",
        0.0,
        60.0,
    ),
    Param(
        "wait_subscribers",
        0,
        "Leave as soon as this many subscribers have the summary (at most linger s).",
        0,
    ),
)

SUMMARY = """\
Synthesizes a strategy for a game or world and a spec once (abstraction, GR(1) games,
counterexample-guided refinement), writes the strategy or the target's counterexample,
publishes a latched summary on surveillance/synthesis/summary and exits: 0 realizable,
1 unrealizable, 2 bad input, 3 no answer within its limits."""


class SynthesisNode(Node):
    """Declares the synthesis parameters; :meth:`run` does the work once."""

    def __init__(self, **options: Any) -> None:
        super().__init__("synthesis_node", **options)

        self.values = declare_params(self, TABLE)
        self.pub = self.create_publisher(DiagnosticStatus, topics.SYNTHESIS_SUMMARY, qos.LATCHED)
        self.diagnostics = Diagnostics(self)

    def param(self, name: str) -> Any:
        """A parameter's value (declared and checked at construction)."""
        return self.values[name]

    def run(self) -> int:
        """Synthesize, write the result, publish the summary; the exit status."""
        path = str(self.param("game"))
        if not path:
            raise InputError("game: the synthesis node needs a game or world file")
        limit = float(self.param("time_limit")) or None
        memory_mb = float(self.param("max_memory_mb"))
        memory = int(memory_mb * 2**20) if memory_mb else default_max_memory()
        start = time.perf_counter()  # the limits hold from here: loading is a phase too
        budget = Budget(limit, max_memory=memory, status=Status(started=start))
        try:
            game, world = load_any(Path(path), None, budget)
        except BudgetSpent as exc:
            return self._no_answer(str(self.param("spec")), exc, start)
        if str(self.param("region")):
            region, margin = str(self.param("region")), int(self.param("margin"))
            game = named_region_game(world, region, margin, path)
        spec_text = str(self.param("spec")) or (world.spec if world and world.spec else "")
        if not spec_text:
            raise InputError("spec: no specification given and the world has none")
        spec = parse_spec(spec_text)
        spec.check_labels(game)
        part = str(self.param("partition"))
        partition = load_partition(part, game, world) if part else None
        rounds = int(self.param("max_rounds")) or None
        handler = _RoundLog(self)
        cegar_log = logging.getLogger("surveillance_synth.refinement")  # the loop, its races
        cegar_log.addHandler(handler)
        cegar_log.setLevel(logging.INFO)
        limits: dict[str, Any] = {"max_rounds": rounds, "time_limit": limit, "max_memory": memory}
        scheduler = str(self.param("scheduler"))
        try:
            if scheduler:
                # a worker's clock is its own: the time spent loading here is taken off
                if limit is not None:
                    limits["time_limit"] = max(0.001, limit - (time.perf_counter() - start))
                result = synthesize_on(scheduler, game, spec, partition, **limits)
            else:
                result = synthesize(game, spec, partition, started=start, **limits)
        except RoundLimitError as exc:
            return self._no_answer(spec.text, exc, start)
        finally:
            cegar_log.removeHandler(handler)
        values: dict[str, Any] = {
            "spec": spec.text,
            "answer": (Outcome.REALIZABLE if result.realizable else Outcome.UNREALIZABLE).value,
            "rounds": result.iterations,
            "partition_size": len(result.partition),
            "abstract_states": result.rounds[-1].target_states,
            "seconds": f"{result.seconds:.3f}",
        }
        if result.strategy is not None:
            out = str(self.param("strategy_out"))
            _write(out, result.strategy.write)
            values["strategy"] = out
            values["strategy_nodes"] = len(result.strategy)
        else:
            out = str(self.param("counterexample_out"))
            data = {"spec": spec.text, **result.to_json()}
            _write(out, lambda path: write_atomic(path, json.dumps(data)))
            values["counterexample"] = out
        self.get_logger().info(", ".join(f"{k}={v}" for k, v in values.items()))
        self._summary(values, OK if result.realizable else WARN)
        return EXIT_REALIZABLE if result.realizable else EXIT_UNREALIZABLE

    def _no_answer(self, spec: str, exc: Exception, start: float) -> int:
        """A limit reached, loading or solving: logged, published, exit status 3."""
        self.get_logger().error(str(exc))
        values = {"spec": spec, "answer": Outcome.NO_ANSWER.value, "reason": str(exc)}
        self._summary({**values, "seconds": f"{time.perf_counter() - start:.3f}"}, ERROR)
        return EXIT_LIMIT

    def _summary(self, values: dict[str, Any], level: int) -> None:
        status = to_status(self.get_name(), values, level=level)
        self.pub.publish(status)
        self.diagnostics.update(status)
        end = time.monotonic() + float(self.param("linger"))
        wanted = int(self.param("wait_subscribers"))
        while rclpy.ok() and time.monotonic() < end:
            heard = wanted and self.pub.get_subscription_count() >= wanted
            if heard and self.pub.wait_for_all_acked(Duration(seconds=0.05)):
                return
            rclpy.spin_once(self, timeout_sec=0.05)


def _write(path: str, write: Callable[[str], None]) -> None:
    """Write an output file whole (:func:`~.formats.files.writing.write_atomic`)."""
    try:
        write(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror or exc}") from None


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run surveillance_synth synthesis_node``.

    rclpy's own signal handlers would only shut its context down and let the solve run
    on; here SIGINT and SIGTERM raise :class:`KeyboardInterrupt` in the solve itself
    (the budget checks it inside every phase), nothing partial is written (files are
    renamed into place whole) and the node exits 128 + the signal's number.
    """
    if asks_for_help(args):
        print(help_text("synthesis_node", SUMMARY, TABLE), end="")
        return 0
    received: list[int] = []

    def stop(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        raise KeyboardInterrupt

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = SynthesisNode()
        return node.run()
    except (InputError, OSError, *PARAMETER_ERRORS) as exc:  # type: ignore[misc]
        report_startup_error("synthesis_node", str(exc), node)
        return EXIT_BAD_INPUT
    except _rclpy.RCLError as exc:
        if rclpy.ok():
            raise
        print(f"synthesis_node: error: {ros_args_error(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        signum = received[-1] if received else signal.SIGINT
        print(f"synthesis_node: stopped by {signal.Signals(signum).name}", file=sys.stderr)
        return exit_status.signalled(signum)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
