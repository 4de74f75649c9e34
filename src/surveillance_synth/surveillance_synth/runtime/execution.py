"""Running a synthesized strategy on evidence: the executor's core (ROS-free).

The strategy is the Mealy machine of CONTRACT §4 over abstract beliefs (Section III).
Beside its node the executor keeps the exact belief of the belief-set game (Section
II-B), updated from each step's agent location and detection, and checks every step
that the exact belief lies in γ of the node's abstract belief — the
over-approximation the strategy's correctness rests on.

Evidence the model forbids (a detection no target move explains, a pose off the
commanded cell, missed steps, an observation the strategy has no entry for) is a
fault: counted, and handled by re-synchronising. The exact belief is rebuilt from the
evidence (a sighting puts it at that cell; an impossible "not seen" makes it every
hidden cell), and the executor looks for a strategy node to continue from: one whose
location the agent can move to now and whose γ contains the exact belief. Any node
of a winning strategy is winning from every belief its γ covers, so the guarantee
holds again from there.

Until one exists the executor does not wait for the target to be kind
(:class:`~surveillance_synth.runtime.way_back.WayBack`). It solves, on the spot and
bounded (:data:`~surveillance_synth.runtime.way_back.PLAN_STATES` belief states), the
reachability game "get back to such a node" in the exact belief-set game from where it
is, first keeping every ``G`` guarantee on the way, and follows that plan: a plan found
is a guarantee, so the agent is back on the strategy within the plan's depth whatever
the target does. Failing that, it synthesizes a new strategy for the whole specification
from the belief state it is in (the game with one more target location, the start, whose
moves are the exact belief; the strategy's partition as the first abstraction; at most
:data:`~surveillance_synth.runtime.way_back.RESOLVE_SECONDS`), and runs that strategy
from there. When the specification cannot be guaranteed from there (a ``G pK`` already
out of reach), it keeps what it still can: a strategy that finds the target again and
again (:data:`SIGHTING`), and tries the specification again once the target is found.
Only when none of these exists does the agent head for the locations the strategy uses
and wait there (:meth:`Executor.hold`), and the decision says so.
"""

from __future__ import annotations

import functools
import logging
from collections import Counter
from collections.abc import Sequence

from surveillance_synth.model import bitset
from surveillance_synth.model.belief import UNSEEN, BeliefModel, observation_key
from surveillance_synth.model.game import distances_to
from surveillance_synth.model.misses import (
    least_misses_before,
    misses_per_location,
    same_cell_masks,
)
from surveillance_synth.model.spec import Atom, Spec, parse_spec
from surveillance_synth.runtime.decision import Decision, ExecutorState
from surveillance_synth.runtime.status import Fault, RecoveryKind
from surveillance_synth.runtime.way_back import (
    PLAN_STATES,
    RESOLVE_SECONDS,
    Prepared,
    WayBack,
    last_in_view,
    resync_node,
    search_move,
    synthesize_from,
    toward,
)
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)

#: Belief states one search for a plan back may explore (the node's ``recovery_states``).
RECOVERY_STATES = PLAN_STATES

#: What a lost executor keeps when its spec cannot be guaranteed from where it is: it
#: finds the target again and again (then tries its spec from there).
SIGHTING = parse_spec("GF p1")

#: Fault kinds the executor counts (:class:`~surveillance_synth.runtime.status.Fault`).
FAULTS = tuple(f.value for f in Fault)

__all__ = [
    "FAULTS",
    "RECOVERY_STATES",
    "RESOLVE_SECONDS",
    "SIGHTING",
    "Decision",
    "Executor",
    "ExecutorState",
]


class Executor:
    """A strategy with its node, the exact belief and fault counters (module docstring)."""

    def __init__(self, strategy: Strategy) -> None:
        self.strategy = strategy
        self.game = strategy.game
        self.model = BeliefModel(self.game)
        self.spec = parse_spec(strategy.spec)
        self.gamma = [self._gamma(b) for b in strategy.beliefs]
        self.faults: Counter[str] = Counter()
        self.resyncs = 0
        self.node: int | None = None
        self.exact = self.game.all_targets
        self.agent = self.game.agent_initial
        self.last_step: int | None = None
        self.way_back = WayBack(strategy, self.model, self.spec.safety)
        self.resolves = 0
        #: decisions in a row made without a strategy node
        self.lost_steps = 0
        self._base = strategy
        #: whether the strategy run now only looks for the target (:data:`SIGHTING`)
        self.sighting = False
        #: The way back is computed elsewhere (:meth:`prepare`, in a thread on a robot):
        #: a lost decision flies :func:`search_move` and asks for a job in :attr:`wanted`.
        self.deferred = False
        #: ``(after, belief)``: the job a deferred decision asks for (None: none)
        self.wanted: tuple[int, int] | None = None
        self._prepared: list[Prepared] = []
        self._before = (self.agent, self.exact)
        self._decisions = 0
        #: the decision count when the agent last decided from each location it visited
        self._last_at: dict[int, int] = {}
        #: the missed detections each target location records (``sensor.misses``)
        self.misses = misses_per_location(self.game)
        #: per target location, every location of its cell (its misses' copies)
        self.same_cell = same_cell_masks(self.game)
        #: the longest run of misses a sighting has shown so far
        self.longest_misses = 0

    def state(self) -> ExecutorState:
        """Where the executor is (node, beliefs, the strategy it runs), for :meth:`restore`."""
        return ExecutorState(
            self.node,
            self.exact,
            self.agent,
            self.last_step,
            self.strategy,
            self.gamma,
            self.sighting,
        )

    def restore(self, state: ExecutorState) -> None:
        """Go back to a :meth:`state` (fault counters are kept: they count what happened)."""
        self.node, self.exact, self.agent = state.node, state.exact, state.agent
        self.last_step = state.last_step
        if state.strategy is not self.strategy:
            self.__dict__.pop("_distance_to_strategy", None)
        self.strategy, self.gamma, self.sighting = state.strategy, state.gamma, state.sighting
        self.way_back.forget_plan()

    def _gamma(self, belief: tuple[str, object], strategy: Strategy | None = None) -> int:
        """γ of a strategy node's belief, in ``strategy`` (the one run now by default)."""
        kind, value = belief
        if kind == "at":
            assert isinstance(value, int)
            return 1 << value
        assert isinstance(value, tuple)
        return (strategy or self.strategy).partition.gamma(bitset.from_iter(value))

    @property
    def threshold(self) -> int | None:
        """The smallest K of the spec's ``G pK`` guarantees, if any."""
        ks = [a.k for a in self.spec.safety if a.k is not None]
        return min(ks) if ks else None

    def holds(self, atom: Atom, decision: Decision) -> bool:
        """Whether ``atom`` holds at the belief state ``(waypoint, exact)`` (Section II-C)."""
        return self.model.holds(atom, decision.waypoint, decision.exact)

    def unknown(self, decision: Decision) -> int:
        """|exact \\ vis(waypoint)|: the quantity p_K bounds at the next belief state."""
        return self.model.unknown(decision.waypoint, decision.exact)

    def observe(
        self,
        step: int,
        agent: int,
        seen: int | None,
        target_steps: int = 1,
        others: Sequence[tuple[int, int | None]] = (),
        *,
        told: bool = True,
        why: Sequence[str] = (),
    ) -> Decision | None:
        """Take step ``step``'s evidence: the agent at ``agent``, the target seen at ``seen``.

        Step 0 is the initial state. Returns None for a stale or repeated step (counted).
        ``target_steps`` is how many of its game moves the target may have made since
        the last step (more than one when the step took longer than the game's time
        assumption allows: ``step_too_slow``, the belief is widened to match and the
        executor recovers from there, as after missed steps). ``others`` are evidence of
        the same step that contradicts ``(agent, seen)`` (two sources, one of them
        forged): the safe side is taken, the belief is the union of what each allows
        (``conflicting_evidence``), and the executor recovers from there. ``told`` False:
        the step's observation is unknown (a silent detector, a detection off the clock:
        the faults ``why``); the target moved and nothing of the view is ruled out, so
        the belief is every location it may have moved to, and the executor recovers.
        """
        if self.last_step is not None and step <= self.last_step:
            self.faults["stale_step"] += 1
            return None
        faults: list[str] = []
        self._before = (self.agent, self.exact)
        if step == 0:
            if self.strategy is not self._base:  # a new run: the strategy it was given
                self._switch(self._base, None, sighting=False, counted=False)
            self.node = self.strategy.initial
            self.exact = 1 << self.game.target_initial
            self.agent = self.game.agent_initial
            self.last_step = 0
            if agent != self.agent:
                faults.append("pose_off_command")
                self.node = None
            decision = self._decide(step, agent, faults, seen)
            self._count(faults)
            return decision
        if self.last_step is None:
            log.info("joining the run at step %d: the target may be anywhere", step)
            self.node = None
            self.exact = self.game.all_targets
        elif step > self.last_step + 1:
            faults.append("missed_steps")
            for _ in range(step - self.last_step - 1):
                self.exact = self.model.post(self.exact)
            self.node = None
        if target_steps > 1:
            faults.append("step_too_slow")
            for _ in range(target_steps - 1):
                self.exact = self.model.post(self.exact)
            self.node = None
        self.last_step = step
        if self.node is not None and agent != self.strategy.agents[self.node]:
            faults.append("pose_off_command")
            self.node = None
        if others:
            faults.append("conflicting_evidence")
            self.node = None
        if not told:
            faults.extend(why)
            self.node = None
            self.exact = self.model.post(self.exact)
        else:
            self._update_belief(agent, seen, faults, others)
        if self.node is not None:
            self.node = self._next_node(seen, faults)
        decision = self._decide(step, agent, faults, seen)
        self._count(faults)
        return decision

    def _next_node(self, seen: int | None, faults: list[str]) -> int | None:
        """The strategy's next node on the observation, if its γ holds the exact belief."""
        assert self.node is not None
        nxt = self.strategy.next[self.node].get(observation_key(UNSEEN if seen is None else seen))
        if nxt is None:
            faults.append("no_strategy_entry")
        elif self.exact & ~self.gamma[nxt]:
            faults.append("belief_escaped")
            nxt = None
        return nxt

    def repair(self, reach: int, fault: str) -> None:
        """Evidence between decisions showed the belief wrong: add ``reach``, count ``fault``.

        The executor is lost until a node's γ covers the repaired belief (its next
        decision resynchronises), so no guarantee is claimed from the wrong belief.
        """
        self.exact |= reach
        self.node = None
        self.faults[fault] += 1
        log.warning("faults: %s (belief repaired)", fault)

    def _count(self, faults: list[str]) -> None:
        for f in faults:
            self.faults[f] += 1
        if faults:
            log.warning("faults: %s", ", ".join(faults))

    def _update_belief(
        self,
        agent: int,
        seen: int | None,
        faults: list[str],
        others: Sequence[tuple[int, int | None]] = (),
    ) -> None:
        """Section II-B's successor from the evidence; impossible evidence resets it.

        With contradicting evidence ``others``, the union of the successors of each.
        """
        nxt = self.model.successor(self.exact, agent, seen)
        for a, t in others:
            nxt |= self.model.successor(self.exact, a, t)
        if nxt and seen is not None:
            self._misses_before(seen)
        if not nxt:
            outside = seen is not None and self.game.vis(agent, seen)
            faults.append("detection_outside_belief" if outside else "impossible_detection")
            self.node = None
            if seen is not None:
                nxt = 1 << seen
            else:
                nxt = self.model.hidden[agent] or self.game.all_targets
        self.exact = nxt

    def _misses_before(self, seen: int) -> None:
        """A sighting at ``seen``: the fewest misses in a row any explanation of it needs."""
        least = least_misses_before(self.exact, seen, self.model.post_mask, self.misses)
        self.longest_misses = max(self.longest_misses, least)

    def _decide(self, step: int, agent: int, faults: list[str], seen: int | None) -> Decision:
        """The decision at ``agent`` after the belief update: the strategy's move, or a way back."""
        resynced = False
        if self.node is None:
            self.node = self.resync(agent, self.exact)
            resynced = self.node is not None
            if resynced:
                self.resyncs += 1
                log.info("resynchronised at step %d to strategy node %s", step, self.node)
        recovery = self._adopt_prepared(seen) if self.deferred else ""
        found = self.node is not None and self.sighting and self.exact.bit_count() <= 1
        if found and not self.deferred and self.resolve(agent, self.exact):
            # the strategy that only looked for the target found it: the spec took over
            recovery = RecoveryKind.RESOLVED
        planned: tuple[int, str] | None = None
        if self.node is None:
            planned, recovery = self._lost_move(agent, recovery)
        if self.node is None:
            waypoint, recovery = planned if planned is not None else (self.hold(agent), "none")
            abstract = None
        else:
            self.way_back.forget_plan()
            waypoint = self.strategy.agents[self.node]
            abstract = self.gamma[self.node]
        self.agent = waypoint
        self.lost_steps = self.lost_steps + 1 if self.node is None else 0
        self._decisions += 1
        self._last_at[agent] = self._decisions
        lost = self.node is None and recovery not in (RecoveryKind.SAFE, RecoveryKind.UNSAFE)
        self.wanted = (waypoint, self.exact) if self.deferred and (lost or found) else None
        return Decision(
            step, agent, waypoint, self.node, self.exact, abstract, faults, resynced, recovery
        )

    def _lost_move(self, agent: int, recovery: str) -> tuple[tuple[int, str] | None, str]:
        """Lost at ``agent``: a planned move (with its kind), and what took over, if anything.

        Deferred: the kept plan's move, else a search move (the way back is computed
        elsewhere). In line: a plan back, else a strategy from here for the spec, else
        for :data:`SIGHTING` (either switches the executor onto a node).
        """
        state = (agent, self.exact)
        if self.deferred:
            kept = self.way_back.kept_move(state)
            if kept is not None:
                return kept, recovery
            searched = search_move(self.game, self.model, agent, self.exact, self._last_seen())
            return (searched, RecoveryKind.SEARCH), recovery
        planned = self.way_back.plan_move(state, self._covered)
        if planned is None and self.resolve(agent, self.exact):
            recovery = RecoveryKind.RESOLVED
        elif planned is None and self.resolve(agent, self.exact, SIGHTING):
            recovery = RecoveryKind.SIGHTING
        return planned, recovery

    def _covered(self, agent: int, exact: int) -> bool:
        return self.resync(agent, exact) is not None

    def _last_seen(self) -> list[int]:
        """The decision count when each target location was last in view (-1: never)."""
        return last_in_view(self.game.n_target, self.model.visible, self._last_at)

    # -- the way back computed elsewhere (a thread) ----------------------------------
    def prepare(self, after: int, belief: int, *, synthesis: bool = False) -> Prepared:
        """Compute the way back for the state after the agent's move to ``after``.

        ``belief`` is the exact belief the target moves from. Reads the executor and
        changes nothing (it runs in a :class:`~surveillance_synth.runtime.way_back.
        WayBackWorker` thread). A plan back from every state that move can lead to;
        with ``synthesis``, a strategy for the spec, else for :data:`SIGHTING`, from there
        instead (seconds: a node runs it in a thread of its own, so that plans, which
        take milliseconds, are never held up behind it).
        """
        if synthesis:
            return self._prepare_strategy(after, belief)
        strategy, gamma = self.strategy, self.gamma  # as they are now: the caller may switch

        def covered(a: int, b: int) -> bool:
            return self._resync_in(strategy, gamma, a, b) is not None

        roots = [(after, b) for _, b in self.model.observations(after, belief)]
        # on the sighting strategy, the target found: only the spec's own strategy helps
        for kind in () if self.sighting else (RecoveryKind.SAFE, RecoveryKind.UNSAFE):
            plan = self.way_back.search(kind, covered, roots)
            if plan is not None:
                return Prepared(after, belief, plan=plan, kind=kind)
        return Prepared(after, belief)

    def _prepare_strategy(self, after: int, belief: int) -> Prepared:
        """:meth:`prepare`'s synthesis: the spec's strategy from there, else a sighting one."""
        seconds = self.way_back.seconds
        if seconds > 0:
            moves = self.model.post(belief)
            specs = [(self.spec, False)] + ([] if self.sighting else [(SIGHTING, True)])
            for spec, sighting in specs:
                found = synthesize_from(self._base, spec, after, moves, seconds)
                if found is not None:
                    return Prepared(after, belief, strategy=found, sighting=sighting)
        return Prepared(after, belief)

    def adopt(self, prepared: Prepared) -> None:
        """Take a :meth:`prepare` answer; it is used at the next decision, if it applies."""
        self._prepared.append(prepared)

    def _adopt_prepared(self, seen: int | None) -> str:
        """Use the prepared answers at this decision: a plan, or a strategy's node."""
        answers, self._prepared = self._prepared, []
        said = ""
        for p in answers:
            said = self._adopt_one(p, seen) or said
        return said

    def _adopt_one(self, p: Prepared, seen: int | None) -> str:
        if not (self.node is None or self.sighting):
            return ""
        if p.plan is not None and self.node is None:
            self.way_back.keep(p.plan, p.kind)
        after, belief = self._before
        if p.strategy is None or p.after != after or belief & ~p.belief:
            # the agent did not make the move it was prepared for (a belief narrowed
            # since, by other drones' evidence, is still one it was prepared for)
            return ""
        if p.sighting and self.node is not None:
            return ""  # on a strategy already: a sighting one is no better
        obs = seen if seen is not None else UNSEEN
        node = p.strategy.next[p.strategy.initial].get(observation_key(obs))
        if node is None or self.exact & ~self._gamma(p.strategy.beliefs[node], p.strategy):
            return ""  # (a belief widened since: too slow a step, contradicting evidence)
        self._switch(p.strategy, node, sighting=p.sighting)
        log.info("a strategy of %d nodes from the belief state took over", len(p.strategy))
        return RecoveryKind.SIGHTING if p.sighting else RecoveryKind.RESOLVED

    def resolve(self, agent: int, exact: int, spec: Spec | None = None) -> bool:
        """Synthesize ``spec`` from the belief state ``(agent, exact)`` and switch to it.

        ``spec`` is the executor's own by default. The game gets one more target location,
        the start, seen from nowhere, whose moves are ``exact``: from ``(agent, {start})``
        the target's first move makes the belief ``exact`` again, with the agent to move,
        as now. True when a strategy was found (within ``way_back.seconds``); the
        executor is then at its node after that first move.
        """
        strategy = self.way_back.strategy_from(self.spec if spec is None else spec, agent, exact)
        if strategy is None:
            return False
        seen = next(iter(bitset.members(exact))) if exact.bit_count() == 1 else None
        obs = seen if seen is not None and self.game.vis(agent, seen) else UNSEEN
        node = strategy.next[strategy.initial].get(observation_key(obs))
        if node is None:
            return False
        self._switch(strategy, node, sighting=spec is not None)
        log.info(
            "a strategy of %d nodes from the belief state at %d took over", len(strategy), agent
        )
        return True

    def _switch(
        self, strategy: Strategy, node: int | None, *, sighting: bool, counted: bool = True
    ) -> None:
        """Run ``strategy`` from ``node`` on (one synthesized from a belief state, or the base)."""
        self.strategy = strategy
        self.gamma = [self._gamma(b) for b in strategy.beliefs]
        self.node = node
        self.sighting = sighting
        self.resolves += counted
        self.way_back.forget_plan()
        self.__dict__.pop("_distance_to_strategy", None)

    def hold(self, agent: int) -> int:
        """Where the agent goes while lost: towards the strategy's locations, else stays.

        Resynchronising needs a node whose location the agent can move to, so a lost
        agent heads (by a shortest path of its moves) for the locations the strategy
        uses, and waits among them.
        """
        return toward(self.game.agent_moves[agent], self._distance_to_strategy, agent)

    @functools.cached_property
    def _distance_to_strategy(self) -> list[float]:
        return distances_to(self.game.agent_moves, self.strategy.agents)

    def resync(self, agent: int, exact: int) -> int | None:
        """A strategy node to continue from: reachable from ``agent``, γ ⊇ ``exact``.

        Among them the one with the smallest γ, then the smallest index (deterministic).
        """
        return self._resync_in(self.strategy, self.gamma, agent, exact)

    def _resync_in(
        self, strategy: Strategy, gamma: Sequence[int], agent: int, exact: int
    ) -> int | None:
        """:meth:`resync` in ``strategy`` with its ``gamma`` (a job's snapshot of them)."""
        return resync_node(strategy, gamma, self.game.agent_moves[agent], exact)
