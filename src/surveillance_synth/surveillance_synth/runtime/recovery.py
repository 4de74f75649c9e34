"""Getting a lost executor back on its strategy (ROS-free).

A lost executor (joined late, after a fault, after a step slower than the game's time
assumption) is at a belief state ``(agent, B)`` of the exact belief-set game (Section
II-B) that no strategy node covers. Three ways back, cheapest first:

- :func:`plan_back`: the attractor, in the explored part of the exact game, to the
  states where some node of the strategy covers the belief (a node of a winning
  strategy wins from every belief its γ contains, Section III);
- :func:`synthesize_from`: a new strategy for the specification from that belief state
  (the game with one more target location, the start, whose moves are the belief);
- :func:`search_move`: while neither has answered (or neither exists), a move that
  shrinks the belief: towards the cells of the belief the agent sees least recently.

The first two are what the executor computes; on a robot they run in a
:class:`BackgroundRecovery` thread, so pose and detection handling never wait for them,
and the agent flies :func:`search_move` meanwhile, never holding in place.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from surveillance_synth.model import bitset
from surveillance_synth.model.belief import BeliefModel
from surveillance_synth.model.game import SurveillanceGame, distances_to
from surveillance_synth.model.spec import Atom, Spec
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)

#: ``(agent, belief)``: a state of the exact belief-set game.
State = tuple[int, int]


def plan_back(
    model: BeliefModel,
    moves_of: Sequence[Sequence[int]],
    safety: Sequence[Atom],
    covered: Callable[[int, int], bool],
    *,
    roots: Sequence[State],
    bound: int,
) -> dict[State, int] | None:
    """A winning plan to reach a ``covered`` state from every root it can, or None.

    Explores the exact belief-set game breadth first from ``roots`` (at most ``bound``
    states; a state not expanded counts as lost), keeping the ``safety`` atoms at every
    move, and solves the reachability game by the attractor (Section IV). The plan maps
    each winning state not yet covered to its move; None when no root wins.
    """
    states: list[State] = list(dict.fromkeys(roots))
    index = {s: i for i, s in enumerate(states)}
    options: list[list[tuple[int, list[int]]]] = []
    goal: list[bool] = []
    k = 0
    while k < len(states) and len(states) <= bound:
        a, b = states[k]
        k += 1
        if covered(a, b):
            goal.append(True)
            options.append([])
            continue
        goal.append(False)
        mine = []
        for m in moves_of[a]:
            if not all(model.holds(atom, m, b) for atom in safety):
                continue
            kids = []
            for _, b2 in model.observations(m, b):
                key = (m, b2)
                j = index.get(key)
                if j is None:
                    j = index[key] = len(states)
                    states.append(key)
                kids.append(j)
            mine.append((m, kids))
        options.append(mine)
    n = len(states)
    goal += [False] * (n - len(goal))  # not expanded: unknown, taken as lost
    options += [[] for _ in range(n - len(options))]
    left = [[len(set(kids)) for _, kids in opts] for opts in options]
    waiting: dict[int, list[tuple[int, int]]] = {}
    for s_, opts in enumerate(options):
        for o, (_, kids) in enumerate(opts):
            for c in set(kids):
                waiting.setdefault(c, []).append((s_, o))
    won = list(goal)
    move: dict[int, int] = {}
    queue = [s_ for s_ in range(n) if goal[s_]]
    roots_at = {index[r] for r in roots}
    while queue and not all(won[r] for r in roots_at):
        c = queue.pop()
        for s_, o in waiting.get(c, ()):
            if won[s_]:
                continue
            left[s_][o] -= 1
            if left[s_][o] == 0:
                won[s_] = True
                move[s_] = options[s_][o][0]
                queue.append(s_)
    if not any(won[r] for r in roots_at):
        return None
    # the plan: the winning move of every winning state not yet back on the strategy
    return {states[s_]: m for s_, m in move.items()}


def synthesize_from(
    base: Strategy, spec: Spec, agent: int, moves: int, seconds: float
) -> Strategy | None:
    """A strategy for ``spec`` from the agent at ``agent``, the target's next move ``moves``.

    The game is ``base``'s with one more target location, the start, seen from nowhere,
    whose moves are the bitset ``moves``: from ``(agent, {start})`` the target's first
    move lands in ``moves`` and the agent observes it, as in the belief state the
    executor is heading for. The refinement loop (Algorithm 1) starts from ``base``'s
    partition plus the start, and runs at most ``seconds``. None when the spec cannot
    be guaranteed from there, or not found in time.
    """
    # the engines load only when a lost executor needs them: the executor itself checks
    # strategies with code independent of the solver
    from surveillance_synth.abstraction.partition import Partition  # noqa: PLC0415
    from surveillance_synth.refinement.loop import RoundLimitError, synthesize  # noqa: PLC0415

    game = base.game
    start = game.n_target
    names = None if game.target_names is None else (*game.target_names, "recovery")
    from_start = dataclasses.replace(
        game,
        agent_initial=agent,
        target_initial=start,
        target_moves=(*game.target_moves, tuple(bitset.members(moves))),
        target_names=names,
    )
    blocks = [*base.partition.to_lists(), [start]]
    try:
        result = synthesize(
            from_start,
            spec,
            Partition.from_lists(blocks, from_start.n_target),
            time_limit=seconds,
        )
    except RoundLimitError:
        log.info("no strategy from the belief state at %d within %g s", agent, seconds)
        return None
    if result.strategy is None:
        log.info("%s is not realizable from the belief state at %d", spec.text, agent)
    return result.strategy


def search_move(
    game: SurveillanceGame, model: BeliefModel, agent: int, belief: int, last_seen: list[int]
) -> int:
    """A move from ``agent`` that shrinks ``belief``: it looks where the target may be.

    Prefers the move that sees the most cells of the belief after the target's move,
    then the one whose view was looked at least recently (``last_seen[location]``: the
    decision count when a location was last in sight; the caller updates it), then a
    move towards the belief's nearest hidden cell. It moves whenever it can (a search
    that holds in place finds nothing new).
    """
    moves = [m for m in game.agent_moves[agent] if m != agent] or list(game.agent_moves[agent])
    after = model.post(belief)
    dist = distances_to(game.agent_moves, _watchers(game, after))

    def key(m: int) -> tuple[int, float, float, int]:
        view = model.visible[m]
        stale = min((last_seen[t] for t in bitset.members(after & view)), default=10**9)
        return (-(after & view).bit_count(), stale, dist[m], m)

    return min(moves, key=key)


def _watchers(game: SurveillanceGame, belief: int) -> list[int]:
    """Agent locations that see some cell of ``belief``."""
    return [a for a in range(game.n_agent) if any(game.vis(a, t) for t in bitset.members(belief))]


@dataclass
class Prepared:
    """What a recovery job found for the state after the agent's move to ``after``.

    ``belief`` is the belief the target moves from; ``plan`` a plan back covering the
    states that move leads to (``kind``: ``safe`` or ``unsafe``); ``strategy`` one
    synthesized from there (``sighting``: for the sighting spec, not the executor's).
    """

    after: int
    belief: int
    plan: dict[State, int] | None = None
    kind: str = ""
    strategy: Strategy | None = None
    sighting: bool = False


class BackgroundRecovery:
    """One worker thread computing :class:`Prepared` answers, one job at a time.

    :meth:`ask` hands it a job (a callable returning a :class:`Prepared`) unless one is
    running; :meth:`take` returns the last answer once, from the caller's thread. The
    job reads the executor it prepares for; the caller changes that executor only
    between :meth:`take` and the next :meth:`ask`, never while a job runs on fields a
    job reads (strategy, partition, γ).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._busy = False
        self._answer: Prepared | None = None
        self.jobs = 0
        self.seconds = 0.0

    @property
    def busy(self) -> bool:
        """Whether a job runs now."""
        with self._lock:
            return self._busy

    def ask(self, job: Callable[[], Prepared]) -> bool:
        """Start ``job`` in the worker thread; False when one is running already."""
        with self._lock:
            if self._busy:
                return False
            self._busy = True
        threading.Thread(target=self._run, args=(job,), daemon=True, name="recovery").start()
        return True

    def take(self) -> Prepared | None:
        """The answer of the last job finished, once (None when there is none)."""
        with self._lock:
            answer, self._answer = self._answer, None
            return answer

    def _run(self, job: Callable[[], Prepared]) -> None:
        start = time.perf_counter()
        answer: Prepared | None = None
        try:
            answer = job()
        except Exception:  # a bug in a job must not end the node: logged, answer dropped
            log.exception("a recovery job failed")
        finally:
            with self._lock:
                self._answer = answer
                self._busy = False
                self.jobs += 1
                self.seconds += time.perf_counter() - start
