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
(:meth:`Executor.recovery`). It solves, on the spot and bounded
(:data:`RECOVERY_STATES` belief states), the reachability game "get back to such a
node" in the exact belief-set game from where it is, first keeping every ``G``
guarantee on the way, and follows that plan: a plan found is a guarantee, so the agent
is back on the strategy within the plan's depth whatever the target does. Failing
that, it synthesizes a new strategy for the whole specification from the belief state
it is in (the game with one more target location, the start, whose moves are the
exact belief; the strategy's partition as the first abstraction; at most
:data:`RESOLVE_SECONDS`), and runs that strategy from there. When the specification
cannot be guaranteed from there (a ``G pK`` already out of reach), it keeps what it
still can: a strategy that finds the target again and again (:data:`SIGHTING`), and
tries the specification again once the target is found. Only when none of these exists
does the agent head for the locations the strategy uses and wait there
(:meth:`Executor.hold`), and the decision says so.
"""

from __future__ import annotations

import functools
import logging
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

from surveillance_synth.model import bitset
from surveillance_synth.model.belief import UNSEEN, BeliefModel, observation_key
from surveillance_synth.model.game import distances_to
from surveillance_synth.model.spec import Atom, Spec, parse_spec
from surveillance_synth.runtime.recovery import (
    Prepared,
    plan_back,
    search_move,
    synthesize_from,
)
from surveillance_synth.solve.strategy import Strategy

log = logging.getLogger(__name__)

#: Belief states one recovery search may explore (a search runs when the executor is
#: lost and has no plan for where it is; about 50 ms).
RECOVERY_STATES = 2_000

#: Seconds one synthesis from the executor's belief state may take (when no plan back
#: to the strategy exists), in line: the executor answers nothing meanwhile, so two of
#: them and the search stay under the simulator's shortest waypoint timeout in the
#: tests (0.5 s). A node runs it :attr:`~Executor.deferred`, in a thread, and may allow more.
RESOLVE_SECONDS = 0.2

#: What a lost executor keeps when its spec cannot be guaranteed from where it is: it
#: finds the target again and again (then tries its spec from there).
SIGHTING = parse_spec("GF p1")

#: Fault kinds the executor counts.
FAULTS = (
    "stale_step",
    "missed_steps",
    "pose_off_command",
    "impossible_detection",
    "no_strategy_entry",
    "belief_escaped",
    "step_too_slow",
    "conflicting_evidence",
)


@dataclass
class Decision:
    """The executor's answer to one step's evidence.

    ``waypoint`` is the agent's next location, ``node`` the strategy node it is in
    (None while lost), ``exact`` the exact belief and ``abstract`` γ of the node's
    belief (bitsets of target locations), ``faults`` what went wrong this step.
    """

    step: int
    agent: int
    waypoint: int
    node: int | None
    exact: int
    abstract: int | None
    faults: list[str] = field(default_factory=list)
    resynced: bool = False
    #: while lost: ``safe`` or ``unsafe`` (a plan back to the strategy, keeping the ``G``
    #: guarantees or not), ``none`` (no plan within the bound: holding); ``resolved``: a
    #: strategy synthesized from here took over; ``sighting``: one that finds the target
    recovery: str = ""

    @property
    def exact_in_abstract(self) -> bool:
        """Exact ⊆ γ(abstract); vacuously False while lost."""
        return self.abstract is not None and self.exact & ~self.abstract == 0


class Executor:
    """A strategy with its node, the exact belief and fault counters."""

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
        self.recovery_states = RECOVERY_STATES
        self.resolve_seconds = RESOLVE_SECONDS
        self.resolves = 0
        #: decisions in a row made without a strategy node
        self.lost_steps = 0
        self._base = strategy
        self._plan: dict[tuple[int, int], int] = {}
        self._plan_kind = ""
        self._no_plan: set[tuple[int, int]] = set()
        self._no_resolve: set[tuple[int, int, str]] = set()
        #: whether the strategy run now only looks for the target (:data:`SIGHTING`)
        self.sighting = False
        #: Recovery computed elsewhere (:meth:`prepare`, in a thread on a robot): a lost
        #: decision flies :func:`search_move` and asks for a job in :attr:`wanted`.
        self.deferred = False
        #: ``(after, belief)``: the job a deferred decision asks for (None: none)
        self.wanted: tuple[int, int] | None = None
        self._prepared: list[Prepared] = []
        self._before = (self.agent, self.exact)
        self._decisions = 0
        #: the decision count when the agent last decided from each location it visited
        self._last_at: dict[int, int] = {}

    def state(self) -> tuple[object, ...]:
        """Where the executor is (node, beliefs, the strategy it runs), for :meth:`restore`."""
        return (
            self.node,
            self.exact,
            self.agent,
            self.last_step,
            self.strategy,
            self.gamma,
            self.sighting,
        )

    def restore(self, state: tuple[object, ...]) -> None:
        """Go back to a :meth:`state` (fault counters are kept: they count what happened)."""
        node, exact, agent, last, strategy, gamma, sighting = state
        assert isinstance(strategy, Strategy) and isinstance(gamma, list)
        assert isinstance(exact, int) and isinstance(agent, int)
        assert node is None or isinstance(node, int)
        assert last is None or isinstance(last, int)
        self.node, self.exact, self.agent, self.last_step = node, exact, agent, last
        if strategy is not self.strategy:
            self.__dict__.pop("_distance_to_strategy", None)
        self.strategy, self.gamma, self.sighting = strategy, gamma, bool(sighting)
        self._plan.clear()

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
    ) -> Decision | None:
        """Take step ``step``'s evidence: the agent at ``agent``, the target seen at ``seen``.

        Step 0 is the initial state. Returns None for a stale or repeated step (counted).
        ``target_steps`` is how many of its game moves the target may have made since
        the last step (more than one when the step took longer than the game's time
        assumption allows: ``step_too_slow``, the belief is widened to match and the
        executor recovers from there, as after missed steps). ``others`` are evidence of
        the same step that contradicts ``(agent, seen)`` (two sources, one of them
        forged): the safe side is taken, the belief is the union of what each allows
        (``conflicting_evidence``), and the executor recovers from there.
        """
        if self.last_step is not None and step <= self.last_step:
            self.faults["stale_step"] += 1
            return None
        faults: list[str] = []
        self._before = (self.agent, self.exact)
        if step == 0:
            if self.strategy is not self._base:  # a new run: the strategy it was given
                self.strategy = self._base
                self.sighting = False
                self.gamma = [self._gamma(b) for b in self._base.beliefs]
                self.__dict__.pop("_distance_to_strategy", None)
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
        self._update_belief(agent, seen, faults, others)
        if self.node is not None:
            nxt = self.strategy.next[self.node].get(
                observation_key(UNSEEN if seen is None else seen)
            )
            if nxt is None:
                faults.append("no_strategy_entry")
            elif self.exact & ~self.gamma[nxt]:
                faults.append("belief_escaped")
                nxt = None
            self.node = nxt
        decision = self._decide(step, agent, faults, seen)
        self._count(faults)
        return decision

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
        if not nxt:
            faults.append("impossible_detection")
            self.node = None
            if seen is not None:
                nxt = 1 << seen
            else:
                nxt = self.model.hidden[agent] or self.game.all_targets
        self.exact = nxt

    def _decide(self, step: int, agent: int, faults: list[str], seen: int | None) -> Decision:
        resynced = False
        if self.node is None:
            self.node = self.resync(agent, self.exact)
            resynced = self.node is not None
            if resynced:
                self.resyncs += 1
                log.info("resynchronised at step %d to strategy node %s", step, self.node)
        recovery = ""
        planned: tuple[int, str] | None = None
        if self.deferred:
            recovery = self._adopt_prepared(seen)
        found = self.node is not None and self.sighting and self.exact.bit_count() <= 1
        if found and not self.deferred and self.resolve(agent, self.exact):
            # the strategy that only looked for the target found it: the spec took over
            recovery = "resolved"
        if self.node is None and self.deferred:
            move = self._plan.get((agent, self.exact))
            if move is not None:
                planned = (move, self._plan_kind)
            else:
                searched = search_move(self.game, self.model, agent, self.exact, self._last_seen())
                planned = (searched, "search")
        elif self.node is None:
            planned = self.recovery(agent, self.exact)
            if planned is None and self.resolve(agent, self.exact):
                recovery = "resolved"
            elif planned is None and self.resolve(agent, self.exact, SIGHTING):
                recovery = "sighting"
        if self.node is None:
            if planned is None:
                waypoint, recovery = self.hold(agent), "none"
            else:
                waypoint, recovery = planned
            abstract = None
        else:
            self._plan.clear()
            waypoint = self.strategy.agents[self.node]
            abstract = self.gamma[self.node]
        self.agent = waypoint
        self.lost_steps = self.lost_steps + 1 if self.node is None else 0
        self._decisions += 1
        self._last_at[agent] = self._decisions
        lost = self.node is None and recovery not in ("safe", "unsafe")
        self.wanted = (waypoint, self.exact) if self.deferred and (lost or found) else None
        return Decision(
            step, agent, waypoint, self.node, self.exact, abstract, faults, resynced, recovery
        )

    def _last_seen(self) -> list[int]:
        """The decision count when each target location was last in view (-1: never).

        Kept as the last decision from each agent location and spread over their views
        only when a search asks (a lost agent): a loop over the view at every step cost
        the running executor half its decision time.
        """
        seen = [-1] * self.game.n_target
        for a, when in sorted(self._last_at.items(), key=lambda item: item[1]):
            for t in bitset.members(self.model.visible[a]):
                seen[t] = when
        return seen

    # -- recovery elsewhere (a thread) --------------------------------------------------
    def prepare(self, after: int, belief: int, *, synthesis: bool = False) -> Prepared:
        """Compute the way back for the state after the agent's move to ``after``.

        ``belief`` is the exact belief the target moves from. Reads the executor and
        changes nothing (it runs in a :class:`~surveillance_synth.runtime.recovery.
        BackgroundRecovery` thread). A plan back from every state that move can lead to;
        with ``synthesis``, a strategy for the spec, else for :data:`SIGHTING`, from there
        instead (seconds: a node runs it in a thread of its own, so that plans, which
        take milliseconds, are never held up behind it).
        """
        if synthesis:
            if self.resolve_seconds > 0:
                moves = self.model.post(belief)
                specs = [(self.spec, False)] + ([] if self.sighting else [(SIGHTING, True)])
                for spec, sighting in specs:
                    found = synthesize_from(self._base, spec, after, moves, self.resolve_seconds)
                    if found is not None:
                        return Prepared(after, belief, strategy=found, sighting=sighting)
            return Prepared(after, belief)
        strategy, gamma = self.strategy, self.gamma  # as they are now: the caller may switch

        def covered(a: int, b: int) -> bool:
            return self._resync_in(strategy, gamma, a, b) is not None

        roots = [(after, b) for _, b in self.model.observations(after, belief)]
        # on the sighting strategy, the target found: only the spec's own strategy helps
        for kind in () if self.sighting else ("safe", "unsafe"):
            plan = plan_back(
                self.model,
                self.game.agent_moves,
                self.spec.safety if kind == "safe" else (),
                covered,
                roots=roots,
                bound=self.recovery_states,
            )
            if plan is not None:
                return Prepared(after, belief, plan=plan, kind=kind)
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
            self._plan, self._plan_kind = p.plan, p.kind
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
        return "sighting" if p.sighting else "resolved"

    def recovery(self, agent: int, exact: int) -> tuple[int, str] | None:
        """The move of a plan back to the strategy from ``(agent, exact)``, and its kind.

        The plan is a winning strategy of the agent in the exact belief-set game (Section
        II-B) for reaching a state :meth:`resync` accepts, solved on the explored part
        (at most :attr:`recovery_states` states): first keeping the ``G`` guarantees on
        the way (``safe``), else without them (``unsafe``). ``None`` when neither exists
        within the bound. Plans are kept for the states they cover.
        """
        key = (agent, exact)
        if key in self._plan:
            return self._plan[key], self._plan_kind
        if key in self._no_plan:
            return None
        for kind in ("safe", "unsafe"):
            plan = self._solve_recovery(agent, exact, safe=kind == "safe")
            if plan is not None:
                self._plan, self._plan_kind = plan, kind
                log.info("lost at %s: a %s plan back to the strategy", key[0], kind)
                return plan[key], kind
        if len(self._no_plan) > 10_000:
            self._no_plan.clear()
        self._no_plan.add(key)
        return None

    def resolve(self, agent: int, exact: int, spec: Spec | None = None) -> bool:
        """Synthesize ``spec`` from the belief state ``(agent, exact)`` and switch to it.

        ``spec`` is the executor's own by default. The game gets one more target location,
        the start, seen from nowhere, whose moves are ``exact``: from ``(agent, {start})``
        the target's first move makes the belief ``exact`` again, with the agent to move,
        as now. True when a strategy was found
        (within :attr:`resolve_seconds`); the executor is then at its node after that
        first move.
        """
        target = self.spec if spec is None else spec
        key = (agent, exact, target.text)
        if key in self._no_resolve or self.resolve_seconds <= 0:
            return False
        strategy = synthesize_from(self._base, target, agent, exact, self.resolve_seconds)
        if strategy is None:
            self._forget(key)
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

    def _switch(self, strategy: Strategy, node: int | None, *, sighting: bool) -> None:
        """Run ``strategy`` from ``node`` on (one synthesized from a belief state)."""
        self.strategy = strategy
        self.gamma = [self._gamma(b) for b in strategy.beliefs]
        self.node = node
        self.sighting = sighting
        self.resolves += 1
        self._plan.clear()
        self.__dict__.pop("_distance_to_strategy", None)

    def _forget(self, key: tuple[int, int, str]) -> None:
        if len(self._no_resolve) > 10_000:
            self._no_resolve.clear()
        self._no_resolve.add(key)

    def _solve_recovery(
        self, agent: int, exact: int, *, safe: bool
    ) -> dict[tuple[int, int], int] | None:
        """:func:`~surveillance_synth.runtime.recovery.plan_back` from ``(agent, exact)``."""
        plan = plan_back(
            self.model,
            self.game.agent_moves,
            self.spec.safety if safe else (),
            lambda a, b: self.resync(a, b) is not None,
            roots=[(agent, exact)],
            bound=self.recovery_states,
        )
        return None if plan is None or (agent, exact) not in plan else plan

    def hold(self, agent: int) -> int:
        """Where the agent goes while lost: towards the strategy's locations, else stays.

        Resynchronising needs a node whose location the agent can move to, so a lost
        agent heads (by a shortest path of its moves) for the locations the strategy
        uses, and waits among them.
        """
        moves = self.game.agent_moves[agent]
        dist = self._distance_to_strategy
        best = min(dist[m] for m in moves)
        if dist[agent] <= best and agent in moves:
            return agent
        return next(m for m in moves if dist[m] == best)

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
        moves = set(self.game.agent_moves[agent])
        best: tuple[int, int] | None = None
        for n, a in enumerate(strategy.agents):
            g = gamma[n]
            if a in moves and exact & ~g == 0:
                key = (g.bit_count(), n)
                if best is None or key < best:
                    best = key
        return None if best is None else best[1]
