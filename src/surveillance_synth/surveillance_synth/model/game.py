"""Surveillance game structures G = (S, s_init, T, vis) (Section II-A, CONTRACT §1).

``S = L_a x L_t``; T is the product of the agent's and the target's move relations (so
the agent's moves never depend on an invisible target, as Section II-A assumes); vis is
given per agent location as the set of target locations in sight. Locations are
``0 .. n-1`` on each side. Target-side sets are kept as bitsets (see :mod:`bitset`).
"""

from __future__ import annotations

import logging
import math
import re
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from surveillance_synth.formats.errors import GameError
from surveillance_synth.formats.files.limits import check_locations
from surveillance_synth.formats.files.strict_json import load_json
from surveillance_synth.model import bitset

log = logging.getLogger(__name__)

FORMAT = "surveillance-game/1"


@dataclass(frozen=True)
class SurveillanceGame:
    """An explicit surveillance game structure (Section II-A).

    ``agent_moves[a]`` and ``target_moves[t]`` list successor locations; ``visible[a]``
    is the bitset of target locations in sight from ``a``; labels map names to sets
    (agent labels as frozensets of agent locations, target labels as bitsets).
    ``target_cells[t]`` is the map cell target location ``t`` stands for (CONTRACT §1's
    ``target.cells``; several locations may stand for one cell, for instance a cell after
    0, 1, ... consecutive missed detections); None: every location is its own cell.
    """

    name: str
    agent_initial: int
    target_initial: int
    agent_moves: tuple[tuple[int, ...], ...]
    target_moves: tuple[tuple[int, ...], ...]
    visible: tuple[int, ...]
    agent_labels: dict[str, frozenset[int]] = field(default_factory=dict)
    target_labels: dict[str, int] = field(default_factory=dict)
    agent_names: tuple[str, ...] | None = None
    target_names: tuple[str, ...] | None = None
    target_cells: tuple[int, ...] | None = None
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def n_agent(self) -> int:
        """|L_a|."""
        return len(self.agent_moves)

    @property
    def n_target(self) -> int:
        """|L_t|."""
        return len(self.target_moves)

    @property
    def all_targets(self) -> int:
        """L_t as a bitset."""
        return (1 << self.n_target) - 1

    def vis(self, a: int, t: int) -> bool:
        """Whether target location ``t`` is in sight from agent location ``a`` (vis)."""
        return bool(self.visible[a] >> t & 1)

    def cell_of(self, t: int) -> int:
        """The map cell target location ``t`` stands for (``target.cells``, else ``t``)."""
        return t if self.target_cells is None else self.target_cells[t]

    def misses_of(self, t: int) -> int:
        """How many locations before ``t`` stand for its cell: 0 without ``target.cells``.

        In a world whose detector may miss (``sensor: {misses: m}``) this is the number
        of consecutive missed detections the location records.
        """
        if self.target_cells is None:
            return 0
        return self.target_cells[:t].count(self.target_cells[t])

    def post_masks(self) -> tuple[int, ...]:
        """succ_t of every single target location, as bitsets (Section II-A)."""
        return tuple(bitset.from_iter(m) for m in self.target_moves)

    def same_as(self, other: SurveillanceGame) -> bool:
        """Whether ``other`` is this game, names aside (CONTRACT §4's embedded game)."""

        def shape(g: SurveillanceGame) -> dict[str, Any]:
            data = g.to_json()
            data.pop("names", None)
            data.pop("name", None)
            return data

        return shape(self) == shape(other)

    def to_json(self) -> dict[str, Any]:
        """The ``surveillance-game/1`` object of this game."""
        out: dict[str, Any] = {"format": FORMAT, "name": self.name}
        out["agent"] = {
            "initial": self.agent_initial,
            "moves": [list(m) for m in self.agent_moves],
            "labels": {k: sorted(v) for k, v in self.agent_labels.items()},
        }
        out["target"] = {
            "initial": self.target_initial,
            "moves": [list(m) for m in self.target_moves],
            "labels": {k: bitset.to_list(v) for k, v in self.target_labels.items()},
        }
        if self.target_cells is not None:
            out["target"]["cells"] = list(self.target_cells)
        out["visible"] = [bitset.to_list(v) for v in self.visible]
        if self.agent_names is not None and self.target_names is not None:
            out["names"] = {"agent": list(self.agent_names), "target": list(self.target_names)}
        return out

    def grid_cells(self) -> tuple[int, ...]:
        """The grid cell of every location, for a game exported from a grid world.

        CONTRACT §1: such a game names each location by its row-major cell number, the
        same for agent and target. Raises :class:`GameError` for any other game.
        """
        target = self.target_names
        if target is not None and self.target_cells is not None:
            target = target[: self.n_agent]  # a world whose detector misses: its copy 0
        if self.agent_names is None or self.agent_names != target:
            raise GameError("names: a grid game names agent and target locations alike")
        try:
            cells = tuple(int(n) for n in self.agent_names)
        except ValueError:
            raise GameError("names: a grid game names each location by its cell number") from None
        if len(set(cells)) != len(cells) or min(cells, default=0) < 0:
            raise GameError("names: cell numbers must be distinct and non-negative")
        if self.target_cells is not None and self.target_cells[: self.n_agent] != cells:
            raise GameError("target.cells: a grid game's cells must be its names' cell numbers")
        return cells

    def target_grid_cells(self) -> tuple[int, ...]:
        """The map cell of every target location: ``target.cells``, else :meth:`grid_cells`.

        CONTRACT §1: a world whose detector misses has several locations per cell.
        """
        if self.target_cells is not None:
            return self.target_cells
        return self.grid_cells()

    def location_of_cell(self, cell: int) -> int | None:
        """The first target location standing for map cell ``cell`` (its zero-miss copy).

        ``cell`` is a ``target.cells`` value (without them, a location itself); None
        when no location stands for it.
        """
        if self.target_cells is None:
            return cell if 0 <= cell < self.n_target else None
        try:
            return self.target_cells.index(cell)
        except ValueError:
            return None


def distances_to(moves: Sequence[Sequence[int]], goal: Iterable[int]) -> list[float]:
    """Fewest moves from every location to one in ``goal`` (inf where none leads there).

    ``moves[v]`` lists the successors of ``v`` (``agent_moves`` or ``target_moves``);
    a breadth-first search backwards from ``goal``.
    """
    back: list[list[int]] = [[] for _ in moves]
    for v, succ in enumerate(moves):
        for w in succ:
            back[w].append(v)
    dist = [math.inf] * len(moves)
    queue = deque(sorted(set(goal)))
    for g in queue:
        dist[g] = 0
    while queue:
        w = queue.popleft()
        for v in back[w]:
            if dist[v] == math.inf:
                dist[v] = dist[w] + 1
                queue.append(v)
    return dist


def _require(obj: Any, key: str, kind: type | tuple[type, ...], where: str) -> Any:
    here = f"{where}.{key}" if where else key
    if key not in obj:
        raise GameError(f"{here}: missing field")
    value = obj[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        expected = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        raise GameError(f"{here}: expected {_article(expected)}, got {_kind(value)}")
    return value


def _article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(value), type(value).__name__
    )


def _location(value: Any, n: int, where: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise GameError(f"{where}: expected a location index, got {_kind(value)}")
    if not 0 <= value < n:
        raise GameError(f"{where}: location {value} out of range 0..{n - 1}")
    return value


def _moves(side: dict[str, Any], where: str) -> tuple[tuple[int, ...], ...]:
    moves = _require(side, "moves", list, where)
    if not moves:
        raise GameError(f"{where}.moves: expected at least one location")
    check_locations(len(moves), f"{where}.moves", GameError)
    n = len(moves)
    out = []
    for i, succ in enumerate(moves):
        here = f"{where}.moves[{i}]"
        if not isinstance(succ, list):
            raise GameError(f"{here}: expected a list of locations, got {_kind(succ)}")
        if not succ:
            raise GameError(f"{here}: empty move list (T must be total)")
        out.append(
            tuple(dict.fromkeys(_location(s, n, f"{here}[{k}]") for k, s in enumerate(succ)))
        )
    return tuple(out)


def _labels(side: dict[str, Any], n: int, where: str) -> dict[str, list[int]]:
    raw = side.get("labels", {})
    if not isinstance(raw, dict):
        raise GameError(f"{where}.labels: expected an object, got {_kind(raw)}")
    out: dict[str, list[int]] = {}
    for name, locs in raw.items():
        here = f"{where}.labels.{name}"
        if not isinstance(locs, list):
            raise GameError(f"{here}: expected a list of locations, got {_kind(locs)}")
        out[name] = [_location(x, n, f"{here}[{k}]") for k, x in enumerate(locs)]
    return out


def game_from_json(data: Any) -> SurveillanceGame:
    """Validate a parsed ``surveillance-game/1`` object and build the game (CONTRACT §1).

    Raises :class:`GameError` with a one-line message naming the offending field.
    """
    if not isinstance(data, dict):
        raise GameError(f"expected a JSON object, got {_kind(data)}")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise GameError(f"format: expected {FORMAT!r}, got {fmt!r}")
    agent = _require(data, "agent", dict, "")
    target = _require(data, "target", dict, "")
    agent_moves = _moves(agent, "agent")
    target_moves = _moves(target, "target")
    na, nt = len(agent_moves), len(target_moves)
    a0 = _location(_require(agent, "initial", int, "agent"), na, "agent.initial")
    t0 = _location(_require(target, "initial", int, "target"), nt, "target.initial")
    visible = _require(data, "visible", list, "")
    if len(visible) != na:
        raise GameError(
            f"visible: expected {na} entries (one per agent location), got {len(visible)}"
        )
    vis = []
    for a, seen in enumerate(visible):
        if not isinstance(seen, list):
            raise GameError(f"visible[{a}]: expected a list of locations")
        vis.append(
            bitset.from_iter(_location(t, nt, f"visible[{a}][{k}]") for k, t in enumerate(seen))
        )
    agent_labels = _labels(agent, na, "agent")
    target_labels = _labels(target, nt, "target")
    names = data.get("names")
    agent_names = target_names = None
    if names is not None:
        if not isinstance(names, dict):
            raise GameError(f"names: expected an object, got {_kind(names)}")
        for side, n in (("agent", na), ("target", nt)):
            lst = names.get(side)
            if (
                not isinstance(lst, list)
                or len(lst) != n
                or not all(isinstance(s, str) for s in lst)
            ):
                raise GameError(f"names.{side}: expected a list of {n} strings")
        agent_names = tuple(names["agent"])
        target_names = tuple(names["target"])
    target_cells = _cells(target, nt)
    name = data.get("name", "")
    if not isinstance(name, str):
        raise GameError(f"name: expected a string, got {_kind(name)}")
    game = SurveillanceGame(
        name=name,
        agent_initial=a0,
        target_initial=t0,
        agent_moves=agent_moves,
        target_moves=target_moves,
        visible=tuple(vis),
        agent_labels={k: frozenset(v) for k, v in agent_labels.items()},
        target_labels={k: bitset.from_iter(v) for k, v in target_labels.items()},
        agent_names=agent_names,
        target_names=target_names,
        target_cells=target_cells,
    )
    check_label_names(game)
    return game


def _cells(target: dict[str, Any], n: int) -> tuple[int, ...] | None:
    """``target.cells``: one non-negative integer per target location, or absent."""
    raw = target.get("cells")
    if raw is None:
        return None
    if not isinstance(raw, list) or len(raw) != n:
        raise GameError(f"target.cells: expected a list of {n} cells (one per target location)")
    for k, c in enumerate(raw):
        if not isinstance(c, int) or isinstance(c, bool) or c < 0:
            raise GameError(f"target.cells[{k}]: expected a non-negative integer, got {c!r}")
    return tuple(raw)


def load_json_file(path: Path | str, what: str) -> Any:
    """Parse a JSON file, bounded and strict; failures raise :class:`GameError`."""
    return load_json(path, what, GameError)


def load_game(path: Path | str) -> SurveillanceGame:
    """Load and validate a ``surveillance-game/1`` file; errors name the file and field."""
    data = load_json_file(path, "game file")
    try:
        return game_from_json(data)
    except GameError as exc:
        raise GameError(f"{path}: {exc}") from None


def check_label_names(game: SurveillanceGame) -> None:
    """Labels may not be named like surveillance predicates (CONTRACT §2)."""
    for side, labels in (("agent", game.agent_labels), ("target", game.target_labels)):
        for name in labels:
            if re.fullmatch(r"p_?[0-9]+", name) or not re.fullmatch(
                r"[A-Za-z_][A-Za-z0-9_]*", name
            ):
                raise GameError(
                    f"{side}.labels.{name}: a label must be a NAME not shaped like p<K> or p_<K>"
                )
