"""A lost executor's way back to a strategy (ROS-free).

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

The first two are what the executor computes (:class:`WayBack` keeps what it found);
on a robot they run in a :class:`WayBackWorker` thread, so pose and detection handling
never wait for them, and the agent flies :func:`search_move` meanwhile, never holding in place.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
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
    """What a way-back job found for the state after the agent's move to ``after``.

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


class WayBackWorker:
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
        threading.Thread(target=self._run, args=(job,), daemon=True, name="way-back").start()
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
            log.exception("a way-back job failed")
        finally:
            with self._lock:
                self._answer = answer
                self._busy = False
                self.jobs += 1
                self.seconds += time.perf_counter() - start


#: Belief states one search for a plan back may explore (a search runs when the
#: executor is lost and has no plan for where it is; about 50 ms).
PLAN_STATES = 2_000

#: Seconds one synthesis from the executor's belief state may take (when no plan back
#: to the strategy exists), in line: the executor answers nothing meanwhile, so two of
#: them and the search stay under the simulator's shortest waypoint timeout in the
#: tests (0.5 s). A node runs it in a :class:`WayBackWorker` thread and may allow more.
RESOLVE_SECONDS = 0.2

#: Most belief states remembered as having no way back (then forgotten at once).
FORGET_AFTER = 10_000

#: ``covered(agent, belief)``: whether a node of the strategy run now covers the state.
Covered = Callable[[int, int], bool]


class WayBack:
    """What a lost executor found, and finds, on its way back (module docstring).

    Plans back are kept for the states they cover (one plan at a time, with its kind:
    ``safe`` keeps the spec's ``G`` guarantees on the way, ``unsafe`` does not); states
    and specs without a way back are remembered so they are not searched again.
    ``states`` bounds a search for a plan, ``seconds`` a synthesis (0: none).
    """

    def __init__(self, base: Strategy, model: BeliefModel, safety: Sequence[Atom]) -> None:
        self.base = base
        self.model = model
        self.safety = tuple(safety)
        self.states = PLAN_STATES
        self.seconds = RESOLVE_SECONDS
        self.plan: dict[State, int] = {}
        self.kind = ""
        self._no_plan: set[State] = set()
        self._no_strategy: set[tuple[int, int, str]] = set()

    def forget_plan(self) -> None:
        """Drop the plan kept (the strategy it leads back to is no longer run)."""
        self.plan.clear()

    def keep(self, plan: dict[State, int], kind: str) -> None:
        """Keep ``plan`` (one computed elsewhere) for the states it covers."""
        self.plan, self.kind = plan, kind

    def kept_move(self, state: State) -> tuple[int, str] | None:
        """The kept plan's move at ``state`` and its kind, if it covers ``state``."""
        move = self.plan.get(state)
        return None if move is None else (move, self.kind)

    def plan_move(self, state: State, covered: Covered) -> tuple[int, str] | None:
        """The move of a plan back from ``state`` (searched now if none is kept), and its kind.

        The plan is a winning strategy of the agent in the exact belief-set game (Section
        II-B) for reaching a ``covered`` state, solved on the explored part (at most
        :attr:`states` states): first keeping the ``G`` guarantees on the way (``safe``),
        else without them (``unsafe``). None when neither exists within the bound.
        """
        kept = self.kept_move(state)
        if kept is not None or state in self._no_plan:
            return kept
        for kind in ("safe", "unsafe"):
            plan = self.search(kind, covered, [state])
            if plan is not None and state in plan:
                self.keep(plan, kind)
                log.info("lost at %s: a %s plan back to the strategy", state[0], kind)
                return plan[state], kind
        if len(self._no_plan) > FORGET_AFTER:
            self._no_plan.clear()
        self._no_plan.add(state)
        return None

    def search(
        self, kind: str, covered: Covered, roots: Sequence[State]
    ) -> dict[State, int] | None:
        """:func:`plan_back` of ``kind`` (``safe``: keeping the ``G`` guarantees) from ``roots``."""
        return plan_back(
            self.model,
            self.base.game.agent_moves,
            self.safety if kind == "safe" else (),
            covered,
            roots=roots,
            bound=self.states,
        )

    def strategy_from(self, spec: Spec, agent: int, moves: int) -> Strategy | None:
        """:func:`synthesize_from` the base strategy's game, unless known to fail (remembered)."""
        key = (agent, moves, spec.text)
        if key in self._no_strategy or self.seconds <= 0:
            return None
        found = synthesize_from(self.base, spec, agent, moves, self.seconds)
        if found is None:
            if len(self._no_strategy) > FORGET_AFTER:
                self._no_strategy.clear()
            self._no_strategy.add(key)
        return found


def resync_node(
    strategy: Strategy, gamma: Sequence[int], moves: Iterable[int], exact: int
) -> int | None:
    """A node of ``strategy`` at one of ``moves`` whose γ (``gamma``) holds ``exact``.

    Among them the one with the smallest γ, then the smallest index (deterministic).
    Any node of a winning strategy wins from every belief its γ covers (Section III).
    """
    reachable = set(moves)
    best: tuple[int, int] | None = None
    for n, a in enumerate(strategy.agents):
        g = gamma[n]
        if a in reachable and exact & ~g == 0:
            key = (g.bit_count(), n)
            if best is None or key < best:
                best = key
    return None if best is None else best[1]


def last_in_view(n_target: int, visible: Sequence[int], last_at: Mapping[int, int]) -> list[int]:
    """The decision count when each target location was last in view (-1: never).

    ``last_at``: the last decision from each agent location. Spread over the views only
    when a search asks (a lost agent): a loop over the view at every step cost the
    running executor half its decision time.
    """
    seen = [-1] * n_target
    for a, when in sorted(last_at.items(), key=lambda item: item[1]):
        for t in bitset.members(visible[a]):
            seen[t] = when
    return seen


def toward(moves: Sequence[int], dist: Sequence[float], agent: int) -> int:
    """A move from ``agent`` among ``moves`` down ``dist`` (fewest moves to a goal).

    Staying where it is when the agent is as close as any move gets (and may stay).
    """
    best = min(dist[m] for m in moves)
    if dist[agent] <= best and agent in moves:
        return agent
    return next(m for m in moves if dist[m] == best)
