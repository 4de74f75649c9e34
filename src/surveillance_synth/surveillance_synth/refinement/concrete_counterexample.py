"""The concrete counterexample: the target's winning strategy in the belief-set game.

When refinement finds an abstract counterexample that is not spurious (Sections IV-B
and V-B: forward propagation meets no witness), its annotation D is a strategy of the
target in the belief-set game of Section II-B itself, and proves the specification
unrealizable. This module is its one model, its one writer (:meth:`to_json`, the
``counterexample`` object of ``solve --json`` and of ``synthesis_node``'s file) and its
one reader (:meth:`from_json`, as strict as the game loader), used by ``verify``, the
simulator's ``replay`` target and the tests. It imports no builder and no solver.

File form (JSON)::

    {"initial": 0, "target_initial": 15,
     "nodes": [{"agent": 4, "belief": [15], "observation": "unseen",
                "next": {"3": 1, "9": 2}},
               {"agent": 3, "belief": [14, 16], "violates": true}, ...]}

At node ``d`` (belief state ``(agent, belief)``) the target makes ``observation``
(``seen:<t>`` or ``unseen``) and the agent's move ``m`` leads to node ``next[m]``; a node
that ``violates`` a safety guarantee is a leaf.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.files.strict_json import load_json
from surveillance_synth.model import bitset
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame

#: Most nodes a counterexample file may hold (D is cut at 200 000 nodes when refining).
MAX_NODES = 2_000_000


def _index(value: Any, n: int, where: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise InputError(f"{where}: expected an integer, got {type(value).__name__}")
    if not 0 <= value < n:
        raise InputError(f"{where}: {value} out of range 0..{n - 1}")
    return value


@dataclass
class ConcreteCounterexample:
    """A target strategy in the belief-set game, as a graph of belief states.

    ``observations[d]`` is the location seen, ``None`` for unseen, or ``None`` with
    ``violates[d]`` for a leaf; ``next[d]`` maps each agent move to the next node.
    """

    agents: list[int] = field(default_factory=list)
    beliefs: list[int] = field(default_factory=list)
    observations: list[int | None] = field(default_factory=list)
    next: list[dict[int, int]] = field(default_factory=list)
    violates: list[bool] = field(default_factory=list)
    initial: int = 0
    target_initial: int | None = None

    def __len__(self) -> int:
        return len(self.agents)

    def add(
        self,
        agent: int,
        belief: int,
        observation: int | None = None,
        nxt: Mapping[int, int] | None = None,
        *,
        violates: bool = False,
    ) -> int:
        """Append a node; its index."""
        self.agents.append(agent)
        self.beliefs.append(belief)
        self.observations.append(None if violates else observation)
        self.next.append({} if violates or nxt is None else dict(nxt))
        self.violates.append(violates)
        return len(self.agents) - 1

    def to_json(self) -> dict[str, Any]:
        """The file form (module docstring)."""
        nodes = []
        for d in range(len(self)):
            node: dict[str, Any] = {
                "agent": self.agents[d],
                "belief": bitset.to_list(self.beliefs[d]),
            }
            if self.violates[d]:
                node["violates"] = True
            else:
                obs = self.observations[d]
                node["observation"] = "unseen" if obs is None else f"seen:{obs}"
                node["next"] = {str(m): n for m, n in self.next[d].items()}
            nodes.append(node)
        out: dict[str, Any] = {"initial": self.initial}
        if self.target_initial is not None:
            out["target_initial"] = self.target_initial
        out["nodes"] = nodes
        return out

    @classmethod
    def from_json(cls, data: Any, game: SurveillanceGame) -> ConcreteCounterexample:
        """Read the file form (or a whole ``solve --json`` answer holding one) for ``game``.

        Every field is checked for type and range; an error names it in one line.
        Whether the strategy wins for the target is for ``verify_counterexample``
        (:mod:`surveillance_synth.check.verify`) to say, not for this reader.
        """
        if isinstance(data, Mapping) and "counterexample" in data:
            data = data["counterexample"]
        elif isinstance(data, Mapping) and data.get("realizable") is True:
            raise InputError("counterexample: the answer is realizable, it holds none")
        where = "counterexample"
        if not isinstance(data, Mapping):
            raise InputError(f"{where}: expected an object")
        nodes = data.get("nodes")
        if not isinstance(nodes, list) or not nodes:
            raise InputError(f"{where}.nodes: expected a non-empty list")
        if len(nodes) > MAX_NODES:
            raise InputError(f"{where}.nodes: {len(nodes)} nodes, at most {MAX_NODES}")
        n = len(nodes)
        cex = cls(initial=_index(data.get("initial", 0), n, f"{where}.initial"))
        if "target_initial" in data:
            cex.target_initial = _index(
                data["target_initial"], game.n_target, f"{where}.target_initial"
            )
        for d, node in enumerate(nodes):
            here = f"{where}.nodes[{d}]"
            if not isinstance(node, Mapping):
                raise InputError(f"{here}: expected an object")
            a = _index(node.get("agent"), game.n_agent, f"{here}.agent")
            raw = node.get("belief")
            if not isinstance(raw, list) or not raw:
                raise InputError(f"{here}.belief: expected a non-empty list of target locations")
            belief = bitset.from_iter(
                _index(t, game.n_target, f"{here}.belief[{k}]") for k, t in enumerate(raw)
            )
            violates = node.get("violates", False)
            if not isinstance(violates, bool):
                raise InputError(f"{here}.violates: expected true or false")
            if violates:
                cex.add(a, belief, violates=True)
                continue
            key = node.get("observation")
            if key == "unseen":
                obs = None
            elif isinstance(key, str) and key.startswith("seen:") and key[5:].isdigit():
                obs = _index(int(key[5:]), game.n_target, f"{here}.observation")
            else:
                raise InputError(f"{here}.observation: expected 'unseen' or 'seen:<t>'")
            raw_next = node.get("next")
            if not isinstance(raw_next, Mapping) or not raw_next:
                raise InputError(f"{here}.next: expected an object of agent move: node")
            nxt = {}
            for m, target in raw_next.items():
                if not isinstance(m, str) or not m.isdigit() or len(m) > 9:
                    raise InputError(f"{here}.next: key {m!r} is not an agent location")
                move = _index(int(m), game.n_agent, f"{here}.next[{m!r}]")
                nxt[move] = _index(target, n, f"{here}.next[{m!r}]")
            cex.add(a, belief, obs, nxt)
        return cex

    def check_plays_in(self, game: SurveillanceGame) -> None:
        """Refuse a counterexample that is not a play of ``game``'s belief-set game.

        :meth:`from_json` checks types and ranges only, so a counterexample of another game
        with as many locations passes it. Here (Section II-B): the root is the initial
        state ``(agent.initial, {target.initial})``; at each inner node the target can make
        its observation from its belief; each move is one of ``agent.moves[agent]``; and
        it leads to a node at that location whose belief is the one the observation gives,
        or a nonempty part of it the target commits to (as ``verify_counterexample``).
        Moves left out are allowed (a play that takes one leaves the counterexample);
        whether the target wins is ``verify``'s to say. One line names the node and field.
        """
        model = BeliefModel(game)
        root = self.initial
        where = "counterexample"
        if self.target_initial is not None and self.target_initial != game.target_initial:
            raise InputError(
                f"{where}.target_initial: {self.target_initial}, but the game's target starts "
                f"at {game.target_initial}"
            )
        start = (game.agent_initial, 1 << game.target_initial)
        if (self.agents[root], self.beliefs[root]) != start:
            raise InputError(
                f"{where}.nodes[{root}]: agent {self.agents[root]} with belief "
                f"{_cells(self.beliefs[root])}, but the game starts with agent "
                f"{game.agent_initial} and target {game.target_initial}"
            )
        for d in range(len(self)):
            if self.violates[d]:
                continue
            a, obs, here = self.agents[d], self.observations[d], f"{where}.nodes[{d}]"
            after = dict(model.observations(a, self.beliefs[d])).get(UNSEEN if obs is None else obs)
            if after is None:
                shown_obs = "unseen" if obs is None else f"seen:{obs}"
                raise InputError(
                    f"{here}.observation: the target cannot make {shown_obs!r} from belief "
                    f"{_cells(self.beliefs[d])} with the agent at {a}"
                )
            for move, m in self.next[d].items():
                if move not in game.agent_moves[a]:
                    raise InputError(
                        f"{here}.next: {move} is not an agent move from {a} "
                        f"(expected one of {shown(game.agent_moves[a])})"
                    )
                part = self.beliefs[m]
                if self.agents[m] != move or not part or part & ~after:
                    raise InputError(
                        f"{where}.nodes[{m}]: agent {self.agents[m]} with belief "
                        f"{_cells(part)}, but node {d}'s move {move} leads to "
                        f"agent {move} with belief {_cells(after)} (or a part of it)"
                    )

    def depth(self) -> int | None:
        """The most steps the target needs to reach a violation; ``None`` if it never must.

        ``None`` when a cycle is reachable: the target may then stay on it forever.
        """
        value: dict[int, int] = {}
        on_path = {self.initial}
        stack = [(self.initial, iter(self.next[self.initial].values()))]
        while stack:
            d, children = stack[-1]
            child = next(children, None)
            if child is None:
                stack.pop()
                on_path.discard(d)
                value[d] = 0 if self.violates[d] else value.get(d, 0)
                if stack:
                    p = stack[-1][0]
                    value[p] = max(value.get(p, 0), value[d] + 1)
            elif child in on_path:
                return None
            elif child in value:
                value[d] = max(value.get(d, 0), value[child] + 1)
            else:
                on_path.add(child)
                stack.append((child, iter(self.next[child].values())))
        return value[self.initial]


def _cells(belief: int) -> str:
    return shown(bitset.to_list(belief))


def load_counterexample(path: Path | str, game: SurveillanceGame) -> ConcreteCounterexample:
    """Read a counterexample file of ``game`` (bounded, strict); errors name the file and field.

    Besides :meth:`ConcreteCounterexample.from_json`'s checks, its plays must be plays of
    ``game`` (:meth:`ConcreteCounterexample.check_plays_in`): a counterexample of another
    game is refused here, for every program that replays one.
    """
    data = load_json(path, "counterexample file")
    try:
        cex = ConcreteCounterexample.from_json(data, game)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    try:
        cex.check_plays_in(game)
    except InputError as exc:
        raise InputError(f"{path}: not a counterexample of this game: {exc}") from None
    return cex
