"""Strategies as finite-state controllers over abstract beliefs (CONTRACT §4).

A ``surveillance-strategy/1`` file is a Mealy machine: being at node ``n`` (agent
location, abstract belief, memory), the agent observes ``seen:<t>`` or ``unseen`` and
goes to ``next[n][obs]``, whose ``agent`` is its move. Extraction from a GR(1) solution
keeps only the nodes reachable from the initial one; memory is the guarantee index
the agent pursues (Section V).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.errors import InputError, StrategyError
from surveillance_synth.formats.files.strict_json import load_json
from surveillance_synth.formats.files.writing import write_atomic
from surveillance_synth.model.game import SurveillanceGame, game_from_json

FORMAT = "surveillance-strategy/1"


@dataclass
class Strategy:
    """A finite-state controller: nodes ``(agent, belief, memory)`` and transitions.

    ``beliefs[n]`` is ``("at", t)`` or ``("blocks", (q, ...))``.
    """

    spec: str
    game: SurveillanceGame
    partition: Partition
    initial: int
    agents: list[int]
    beliefs: list[tuple[str, Any]]
    memories: list[int]
    next: list[dict[str, int]]

    def __len__(self) -> int:
        return len(self.agents)

    def to_json(self) -> dict[str, Any]:
        """The ``surveillance-strategy/1`` object."""
        nodes = []
        for a, (kind, value), m in zip(self.agents, self.beliefs, self.memories, strict=True):
            belief: dict[str, Any] = {"at": value} if kind == "at" else {"blocks": list(value)}
            nodes.append({"agent": a, "belief": belief, "memory": m})
        return {
            "format": FORMAT,
            "spec": self.spec,
            "game": self.game.to_json(),
            "partition": self.partition.to_lists(),
            "initial": self.initial,
            "nodes": nodes,
            "next": self.next,
        }

    def write(self, path: Path | str) -> None:
        """Write the strategy file (deterministic: same strategy, same bytes)."""
        write_atomic(path, json.dumps(self.to_json(), separators=(",", ":")) + "\n")


def _fail(msg: str) -> StrategyError:
    return StrategyError(msg)


def strategy_from_json(data: Any) -> Strategy:
    """Validate a parsed ``surveillance-strategy/1`` object (CONTRACT §4)."""
    if not isinstance(data, dict):
        raise _fail("expected a JSON object")
    if data.get("format") != FORMAT:
        raise _fail(f"format: expected {FORMAT!r}, got {data.get('format')!r}")
    for key in ("spec", "game", "partition", "initial", "nodes", "next"):
        if key not in data:
            raise _fail(f"{key}: missing field")
    if not isinstance(data["spec"], str):
        raise _fail("spec: expected a string")
    try:
        game = game_from_json(data["game"])
    except InputError as exc:
        raise _fail(f"game.{exc}") from None
    try:
        partition = Partition.from_lists(data["partition"], game.n_target)
    except InputError as exc:
        raise _fail(str(exc)) from None
    nodes, nxt = data["nodes"], data["next"]
    if not isinstance(nodes, list) or not nodes:
        raise _fail("nodes: expected a non-empty list")
    if not isinstance(nxt, list) or len(nxt) != len(nodes):
        raise _fail(f"next: expected a list of {len(nodes)} objects (one per node)")
    initial = data["initial"]
    if not _is_index(initial, len(nodes)):
        raise _fail(f"initial: expected a node index 0..{len(nodes) - 1}")
    agents: list[int] = []
    beliefs: list[tuple[str, Any]] = []
    memories: list[int] = []
    for n, node in enumerate(nodes):
        a, belief, memory = _node(f"nodes[{n}]", node, game, partition)
        agents.append(a)
        beliefs.append(belief)
        memories.append(memory)
    return Strategy(
        spec=data["spec"],
        game=game,
        partition=partition,
        initial=initial,
        agents=agents,
        beliefs=beliefs,
        memories=memories,
        next=_transitions(nxt, len(nodes)),
    )


def _is_index(value: object, n: int) -> TypeGuard[int]:
    """Whether ``value`` is an integer (not a bool) in ``0 .. n-1``."""
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < n


def _node(
    where: str, node: Any, game: SurveillanceGame, partition: Partition
) -> tuple[int, tuple[str, Any], int]:
    """A node's agent location, belief and memory, validated (``where``: its path)."""
    if not isinstance(node, dict):
        raise _fail(f"{where}: expected an object")
    a = node.get("agent")
    if not _is_index(a, game.n_agent):
        raise _fail(f"{where}.agent: expected an agent location 0..{game.n_agent - 1}")
    belief = node.get("belief")
    if not isinstance(belief, dict) or len(belief) != 1:
        raise _fail(f"{where}.belief: expected {{'at': t}} or {{'blocks': [...]}}")
    if "at" in belief:
        t = belief["at"]
        if not _is_index(t, game.n_target):
            raise _fail(f"{where}.belief.at: expected a target location 0..{game.n_target - 1}")
        parsed: tuple[str, Any] = ("at", t)
    elif "blocks" in belief:
        qs = belief["blocks"]
        if not isinstance(qs, list) or not all(_is_index(q, len(partition)) for q in qs):
            raise _fail(f"{where}.belief.blocks: expected block indices 0..{len(partition) - 1}")
        parsed = ("blocks", tuple(sorted(set(qs))))
    else:
        raise _fail(f"{where}.belief: expected {{'at': t}} or {{'blocks': [...]}}")
    memory = node.get("memory", 0)
    if not isinstance(memory, int) or isinstance(memory, bool):
        raise _fail(f"{where}.memory: expected an integer")
    return a, parsed, memory


def _transitions(nxt: list[Any], n_nodes: int) -> list[dict[str, int]]:
    """The ``next`` rows, validated: objects of observation: node index."""
    transitions = []
    for n, row in enumerate(nxt):
        if not isinstance(row, dict):
            raise _fail(f"next[{n}]: expected an object of observation: node")
        for key, target in row.items():
            if not _is_index(target, n_nodes):
                raise _fail(f"next[{n}][{key!r}]: expected a node index 0..{n_nodes - 1}")
        transitions.append(dict(row))
    return transitions


def load_strategy(path: Path | str) -> Strategy:
    """Load and validate a strategy file; errors name the file and field."""
    p = Path(path)
    data = load_json(p, "strategy file", StrategyError)
    try:
        return strategy_from_json(data)
    except StrategyError as exc:
        raise StrategyError(f"{p}: {exc}") from None
