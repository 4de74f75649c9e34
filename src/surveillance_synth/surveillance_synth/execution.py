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
holds again from there. Until one exists the agent heads for the locations the
strategy uses and waits there (:meth:`Executor.hold`).
"""

from __future__ import annotations

import functools
import logging
from collections import Counter
from dataclasses import dataclass, field

from surveillance_synth import bitset
from surveillance_synth.belief import UNSEEN, BeliefModel, observation_key
from surveillance_synth.game import distances_to
from surveillance_synth.spec import Atom, parse_spec
from surveillance_synth.strategy import Strategy

log = logging.getLogger(__name__)

#: Fault kinds the executor counts.
FAULTS = (
    "stale_step",
    "missed_steps",
    "pose_off_command",
    "impossible_detection",
    "no_strategy_entry",
    "belief_escaped",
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

    def _gamma(self, belief: tuple[str, object]) -> int:
        kind, value = belief
        if kind == "at":
            assert isinstance(value, int)
            return 1 << value
        assert isinstance(value, tuple)
        return self.strategy.partition.gamma(bitset.from_iter(value))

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

    def observe(self, step: int, agent: int, seen: int | None) -> Decision | None:
        """Take step ``step``'s evidence: the agent at ``agent``, the target seen at ``seen``.

        Step 0 is the initial state. Returns None for a stale or repeated step (counted).
        """
        if self.last_step is not None and step <= self.last_step:
            self.faults["stale_step"] += 1
            return None
        faults: list[str] = []
        if step == 0:
            self.node = self.strategy.initial
            self.exact = 1 << self.game.target_initial
            self.agent = self.game.agent_initial
            self.last_step = 0
            if agent != self.agent:
                faults.append("pose_off_command")
                self.node = None
            decision = self._decide(step, agent, faults)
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
        self.last_step = step
        if self.node is not None and agent != self.strategy.agents[self.node]:
            faults.append("pose_off_command")
            self.node = None
        self._update_belief(agent, seen, faults)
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
        decision = self._decide(step, agent, faults)
        self._count(faults)
        return decision

    def _count(self, faults: list[str]) -> None:
        for f in faults:
            self.faults[f] += 1
        if faults:
            log.warning("faults: %s", ", ".join(faults))

    def _update_belief(self, agent: int, seen: int | None, faults: list[str]) -> None:
        """Section II-B's successor from the evidence; impossible evidence resets it."""
        reach = self.model.post(self.exact)
        if seen is not None:
            if not (reach >> seen & 1 and self.game.vis(agent, seen)):
                faults.append("impossible_detection")
                self.node = None
            self.exact = 1 << seen
            return
        hidden = reach & self.model.hidden[agent]
        if not hidden:
            faults.append("impossible_detection")
            self.node = None
            hidden = self.model.hidden[agent] or self.game.all_targets
        self.exact = hidden

    def _decide(self, step: int, agent: int, faults: list[str]) -> Decision:
        resynced = False
        if self.node is None:
            self.node = self.resync(agent, self.exact)
            resynced = self.node is not None
            if resynced:
                self.resyncs += 1
                log.info("resynchronised at step %d to strategy node %s", step, self.node)
        if self.node is None:
            waypoint = self.hold(agent)
            abstract = None
        else:
            waypoint = self.strategy.agents[self.node]
            abstract = self.gamma[self.node]
        self.agent = waypoint
        return Decision(step, agent, waypoint, self.node, self.exact, abstract, faults, resynced)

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
        moves = set(self.game.agent_moves[agent])
        best: tuple[int, int] | None = None
        for n, a in enumerate(self.strategy.agents):
            g = self.gamma[n]
            if a in moves and exact & ~g == 0:
                key = (g.bit_count(), n)
                if best is None or key < best:
                    best = key
        return None if best is None else best[1]
