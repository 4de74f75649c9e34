"""Closed-loop runs of the installed simulator and executor for the tests."""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ros_harness import NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import topics
from surveillance_sim.harness.observer import EXECUTOR_TOPICS, RecorderWatch, RunObserver
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.world_file import World, load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "src/surveillance_synth/surveillance_synth/worlds"


def example_map() -> Any:
    """``scripts/example_map.py`` as a module: a flat's Nav2 map and overlay, written anew."""
    spec = importlib.util.spec_from_file_location("example_map", ROOT / "scripts/example_map.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass
class Synthesized:
    """A world with a strategy file (realizable) or a counterexample file."""

    world_path: Path
    world: World
    spec: str
    path: Path
    nodes: int = 0
    depth: int | None = None


def synthesize_to(
    world_name: str | Path, spec: str, partition: str | None, out: Path
) -> Synthesized:
    """Solve ``spec`` on a bundled world (or a world file); write the strategy or the
    ``solve --json`` object."""
    path = world_name if isinstance(world_name, Path) else WORLDS / f"{world_name}.yaml"
    world = load_world(path)
    game = world.to_game()
    q: Partition | None = world.partitions[partition] if partition else None
    result = synthesize(game, parse_spec(spec), q)
    if result.strategy is not None:
        result.strategy.write(out)
        return Synthesized(path, world, spec, out, nodes=len(result.strategy))
    out.write_text(json.dumps({"spec": spec, **result.to_json()}))
    return Synthesized(path, world, spec, out)


def sim_args(world: Path, **params: Any) -> list[str]:
    """``--ros-args`` for the simulator: lockstep, short timeouts, the given parameters."""
    merged = {
        "world": str(world),
        "mode": "lockstep",
        "waypoint_timeout": 0.5,
        "wait_subscribers": 1,
        **params,
    }
    args: list[str] = []
    for key, value in merged.items():
        text = "[" + ",".join(map(str, value)) + "]" if isinstance(value, list) else value
        args += ["-p", f"{key}:={text}"]
    return args


def start_executor(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    strategy: Path,
    extra: Sequence[str] = (),
) -> NodeProcess:
    """Start an executor node on ``strategy``; return once the probe sees its publishers.

    ``extra``: more ``--ros-args`` (``-p world:=...``).
    """
    executor = launch(
        "surveillance_synth",
        "executor_node",
        ros_args=["-p", f"strategy:={strategy}", *extra],
    )
    probe.wait_for(
        lambda: all(
            probe.node.count_publishers(t) >= 1
            for t in (topics.EXECUTOR_STATUS, topics.BELIEF_EXACT, topics.BELIEF_ABSTRACT)
        ),
        20.0,
        what="the executor's publishers",
        watch=[executor],
    )
    return executor


def run_closed_loop(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    world: Path,
    strategy: Path,
    steps: int,
    *,
    during: Callable[[RunObserver, list[NodeProcess]], None] | None = None,
    before_sim: Callable[[list[NodeProcess]], None] | None = None,
    timeout: float = 90.0,
    executor_args: Sequence[str] = (),
    **sim_params: Any,
) -> RunObserver:
    """Run simulator + executor for ``steps`` lockstep steps; the observer's records.

    ``before_sim(procs)`` runs once the executor is up, before the simulator starts;
    ``during(observer, [sim, executor])`` once the simulator is started.
    """
    obs = RunObserver(probe.node)
    executor = start_executor(launch, probe, strategy, executor_args)
    if before_sim is not None:
        before_sim([executor])
    sim = launch(
        "surveillance_sim", "sim_node", ros_args=sim_args(world, max_steps=steps, **sim_params)
    )
    procs = [sim, executor]
    if during is not None:
        during(obs, procs)
    probe.wait_for(lambda: obs.done, timeout, what=f"{steps} steps", watch=procs)
    probe.wait_for(
        lambda: steps in obs.executor and steps in obs.exact and steps in obs.abstract,
        10.0,
        what="the executor's last reports",
        watch=procs,
    )
    for proc in procs:
        if proc.alive:
            stop_cleanly(proc)
    return obs


def least_recorded(steps: Iterable[int]) -> int:
    """Of the messages a probe heard on a per-step topic (their steps), how many a recorder
    that heard the same run must have written: every one after step 0, and one of step 0
    (the simulator repeats step 0 until the executor answers, and how many copies each
    subscriber hears depends on when discovery matched it)."""
    heard = list(steps)
    return sum(1 for s in heard if s > 0) + (0 in heard)


def wait_hearing(
    watch: RecorderWatch, probe: TopicProbe, names: list[str], procs: list[NodeProcess]
) -> None:
    """Wait until the named recorders have discovered the executor's publishers.

    (A recorder that has not discovered a publisher yet misses its first messages; on
    a loaded machine discovery of a new process can take seconds.)
    """
    probe.wait_for(
        lambda: watch.hears(names, EXECUTOR_TOPICS),
        60.0,
        what=f"{names} to discover the executor",
        watch=procs,
    )
