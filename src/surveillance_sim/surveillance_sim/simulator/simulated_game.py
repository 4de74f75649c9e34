"""The simulated surveillance game: one concrete target, line-of-sight sensing, steps.

ROS-free. A run follows the belief-set game of the paper's Section II-B (CONTRACT §3)
concretely: at step ``k >= 1`` the target moves from ``t`` to some ``t' ∈
target.moves[t]`` chosen by its policy, the agent at ``a`` senses ``t'`` iff
``vis(a, t')``, and then the agent's waypoint ``a' ∈ agent.moves[a]`` is applied. Step 0
is the initial state ``(agent.initial, target.initial)``. Locations are the game's.

A game whose detector may miss (``target.cells``: several target locations stand for
one map cell, the cell after 0, 1, ..., m consecutive misses) is run over its target
locations: the target's cell is the location's, and a target in sight at a location
with misses is not in ``visible``: a miss. The policies choose among such locations as
among any, so the game's moves bound the misses in a row. An optional
:class:`~surveillance_sim.simulator.detector.MissingDetector` misses on top of that.

Target policies are seeded (:func:`make_policy`): ``random`` (uniform over the moves),
``evasive`` (out of the agent's sight first, using a miss only when every move is in
sight, then as far from it as it can get),
``goal`` (to a target label and away again, so that ``GF label`` holds) and
``replay`` (a synthesized counterexample, made concrete).
"""

from __future__ import annotations

import logging
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from surveillance_sim.simulator.detector import MissingDetector, sighted
from surveillance_synth.formats.errors import InputError
from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame, distances_to
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample

log = logging.getLogger(__name__)

POLICIES = ("random", "evasive", "goal", "replay")


class TargetPolicy(Protocol):
    """Chooses the target's next location; told where the agent went after each step."""

    def reset(self) -> None:
        """Back to the initial state (same seed, same run)."""

    def choose(self, target: int, agent: int) -> int:
        """The target's next location from ``target`` with the agent at ``agent``."""

    def agent_moved(self, agent: int) -> None:
        """The agent's location after this step's move."""


class RandomWalk:
    """Uniformly random moves."""

    def __init__(self, game: SurveillanceGame, seed: int) -> None:
        self.game = game
        self.seed = seed
        self.rng = random.Random(seed)

    def reset(self) -> None:
        """Restart the random stream."""
        self.rng = random.Random(self.seed)

    def choose(self, target: int, agent: int) -> int:
        """Any move, uniformly."""
        return self.rng.choice(self.game.target_moves[target])

    def agent_moved(self, agent: int) -> None:
        """Random walks ignore the agent."""


class Evasive(RandomWalk):
    """Hide if possible, then maximise the distance between cell centres; ties at random.

    ``coords``: each agent location's (row, col); ``target_coords``: each target
    location's (default ``coords``: a game whose locations are the same cells). In a
    game with misses, a move to a location with misses hides the target in plain sight;
    the policy spends one only when every move without is seen (the miss hurts most
    there: the agent looks right at it), so it keeps the game's budget for then.
    """

    def __init__(
        self,
        game: SurveillanceGame,
        seed: int,
        coords: Sequence[tuple[int, int]],
        target_coords: Sequence[tuple[int, int]] | None = None,
    ):
        super().__init__(game, seed)
        self.coords = coords
        self.target_coords = coords if target_coords is None else target_coords

    def choose(self, target: int, agent: int) -> int:
        """The move that is hidden from ``agent`` (without a miss if it can) and farthest."""
        ar, ac = self.coords[agent]
        game = self.game

        def key(t: int) -> tuple[bool, bool, float]:
            r, c = self.target_coords[t]
            return (game.vis(agent, t), game.misses_of(t) > 0, -math.hypot(r - ar, c - ac))

        moves = self.game.target_moves[target]
        best = min(key(t) for t in moves)
        return self.rng.choice([t for t in moves if key(t) == best])


class GoalSeeking(RandomWalk):
    """Go to the label by a shortest path, wander a few random steps, come back; repeat."""

    def __init__(
        self, game: SurveillanceGame, seed: int, goal: Sequence[int], wander: int = 6
    ) -> None:
        super().__init__(game, seed)
        self.distance = distances_to(game.target_moves, goal)
        self.wander = wander
        self.left = 0

    def reset(self) -> None:
        """Restart the random stream and the goal cycle."""
        super().reset()
        self.left = 0

    def choose(self, target: int, agent: int) -> int:
        """A step towards the label, or a random step while wandering."""
        moves = self.game.target_moves[target]
        if self.left > 0:
            self.left -= 1
            return self.rng.choice(moves)
        best = min(self.distance[t] for t in moves)
        nxt = self.rng.choice([t for t in moves if self.distance[t] == best])
        if self.distance[nxt] == 0:
            self.left = self.rng.randint(1, self.wander)
        return nxt


class Replay(RandomWalk):
    """Follow a counterexample with a concrete target; evasive once off it.

    The counterexample is a strategy of the belief-set game: an unseen move only says
    the belief becomes ``P \\ vis(a)``. A concrete target must also be somewhere: the
    pairs ``(node, location)`` from which it can make every observation the tree asks
    for, whatever the agent does, are a greatest fixpoint computed once; an unseen move
    goes to a location that keeps the target inside it.
    """

    def __init__(
        self,
        game: SurveillanceGame,
        seed: int,
        tree: ConcreteCounterexample,
        coords: Sequence[tuple[int, int]],
        target_coords: Sequence[tuple[int, int]] | None = None,
    ) -> None:
        super().__init__(game, seed)
        self.tree = tree
        self.fallback = Evasive(game, seed, coords, target_coords)
        self.good = self._realizable_pairs()
        self.node: int | None = tree.initial
        self.deviations = 0
        if (tree.initial, game.target_initial) not in self.good:
            log.warning("a concrete target cannot follow every branch of the counterexample")

    def _candidates(self, d: int, t: int) -> list[int]:
        """The moves from ``t`` that make node ``d``'s observation."""
        obs = self.tree.observations[d]
        moves = self.game.target_moves[t]
        if self.tree.violates[d]:
            return list(moves)
        if obs is None:
            return [u for u in moves if not self.game.vis(self.tree.agents[d], u)]
        return [u for u in moves if u == obs]

    def _options(self, d: int, t: int, good: set[tuple[int, int]]) -> list[int]:
        """The candidates after which the target can go on following the tree."""
        return [
            u
            for u in self._candidates(d, t)
            if all((n, u) in good for n in self.tree.next[d].values())
        ]

    def _realizable_pairs(self) -> set[tuple[int, int]]:
        good = {
            (d, t) for d, belief in enumerate(self.tree.beliefs) for t in bitset.members(belief)
        }
        while True:
            keep = {(d, t) for d, t in good if self._options(d, t, good)}
            if keep == good:
                return good
            good = keep

    def reset(self) -> None:
        """Back to the tree's root."""
        super().reset()
        self.fallback.reset()
        self.node = self.tree.initial
        self.deviations = 0

    def choose(self, target: int, agent: int) -> int:
        """The counterexample's move, or an evasive one once the play has left it."""
        d = self.node
        if d is None or self.tree.violates[d]:
            return self.fallback.choose(target, agent)  # off the tree, or already won
        if self.tree.agents[d] != agent:
            self._leave(
                f"the agent is at {agent}, the counterexample expected {self.tree.agents[d]}"
            )
            return self.fallback.choose(target, agent)
        options = self._options(d, target, self.good) or self._candidates(d, target)
        if not options:
            self._leave(f"no move from {target} makes the counterexample's observation")
            return self.fallback.choose(target, agent)
        return options[0]

    def agent_moved(self, agent: int) -> None:
        """Follow the agent's move down the tree."""
        d = self.node
        if d is None or self.tree.violates[d]:
            return
        nxt = self.tree.next[d].get(agent)
        if nxt is None:
            self._leave(f"the agent moved to {agent}, which the counterexample does not cover")
        self.node = nxt

    def _leave(self, why: str) -> None:
        if self.node is not None:
            self.deviations += 1
            log.warning("replay leaves the counterexample: %s", why)
        self.node = None


def make_policy(
    name: str,
    game: SurveillanceGame,
    seed: int,
    coords: Sequence[tuple[int, int]],
    *,
    goal_label: str = "",
    goal: Sequence[int] = (),
    counterexample: ConcreteCounterexample | None = None,
    target_coords: Sequence[tuple[int, int]] | None = None,
) -> TargetPolicy:
    """The target policy ``name`` (one of :data:`POLICIES`).

    ``coords``: each agent location's (row, col); ``target_coords``: each target
    location's (None: ``coords``, a game without misses). The ``goal`` policy heads for
    the target label ``goal_label`` or, without one, the target locations ``goal``.
    """
    if name == "random":
        return RandomWalk(game, seed)
    if name == "evasive":
        return Evasive(game, seed, coords, target_coords)
    if name == "goal":
        if goal_label:
            if goal_label not in game.target_labels:
                known = ", ".join(sorted(game.target_labels)) or "none"
                raise InputError(
                    f"goal_label: unknown target label '{goal_label}' (known: {known})"
                )
            goal = bitset.to_list(game.target_labels[goal_label])
        if not goal:
            raise InputError("goal_label: the goal policy needs a target label or goal cells")
        return GoalSeeking(game, seed, goal)
    if name == "replay":
        if counterexample is None:
            raise InputError("counterexample: the replay policy needs a counterexample file")
        return Replay(game, seed, counterexample, coords, target_coords)
    raise InputError(f"policy: expected one of {', '.join(POLICIES)}, got '{name}'")


@dataclass
class StepRecord:
    """What one step produced: the agent's location while sensing, the target's, the detection."""

    step: int
    agent: int
    target: int
    seen: int | None


def target_coords(game: SurveillanceGame, cols: int) -> list[tuple[int, int]]:
    """Each target location's (row, col) on a map of ``cols`` columns (its cell's)."""
    return [divmod(c, cols) for c in game.target_grid_cells()]


@dataclass
class Simulation:
    """A run of the surveillance game with a target policy (Section II-A, concretely).

    ``detector``: misses of its own on top of the game's (None: it reports every
    target in ``visible``); a frame is a step, from step 1.
    """

    game: SurveillanceGame
    policy: TargetPolicy
    detector: MissingDetector | None = None
    step: int = 0
    agent: int = field(init=False)
    target: int = field(init=False)
    illegal: int = 0

    def __post_init__(self) -> None:
        self.sighted = sighted(self.game.target_cells, self.game.n_target)
        self.reset()

    def reset(self) -> StepRecord:
        """Back to the initial state; returns step 0 (the target is known there)."""
        self.policy.reset()
        if self.detector is not None:
            self.detector.reset()
            self.detector.start(self.game.cell_of(self.game.target_initial))
        self.step = 0
        self.agent = self.game.agent_initial
        self.target = self.game.target_initial
        return StepRecord(0, self.agent, self.target, self.target)

    def sense(self) -> int | None:
        """The target's location if the agent sees it (vis, and the detector), else ``None``."""
        game, agent, target = self.game, self.agent, self.target
        visible = game.vis(agent, target)
        if self.detector is not None:
            in_sight = game.vis(agent, self.sighted[target])
            visible = self.detector.frame(self.step, game.cell_of(target), in_sight, visible)
        return target if visible else None

    def advance(self) -> StepRecord:
        """Step ``k+1``: the target moves and the agent senses from where it is."""
        self.step += 1
        nxt = self.policy.choose(self.target, self.agent)
        if nxt not in self.game.target_moves[self.target]:
            raise RuntimeError(f"target policy made an illegal move {self.target} -> {nxt}")
        self.target = nxt
        return StepRecord(self.step, self.agent, self.target, self.sense())

    def is_legal(self, waypoint: int) -> bool:
        """Whether the agent may move to ``waypoint`` now."""
        return waypoint in self.game.agent_moves[self.agent]

    def apply(self, waypoint: int | None) -> bool:
        """Move the agent to ``waypoint`` if legal (else it stays); True when applied."""
        ok = waypoint is not None and self.is_legal(waypoint)
        if waypoint is not None and not ok:
            self.illegal += 1
        if ok:
            assert waypoint is not None
            self.agent = waypoint
        self.policy.agent_moved(self.agent)
        return ok
