"""Each step's evidence, paired and ordered for the executor (ROS-free).

The simulator (or a robot) publishes per step ``k`` the agent's pose and the detection
(a target location, or none), stamped ``k``; the executor answers each complete pair
with a waypoint for step ``k``. Messages come in any order, may repeat, be lost, be
late, or be forged by anyone on the domain. :class:`StepPairing` turns that stream into
calls of :meth:`Executor.observe <surveillance_synth.runtime.execution.Executor.observe>` in
increasing step order, and never lets one message, or one pair, move the executor's
clock on its own:

- a step is decided once its pose and detection are both in; the pair for the next
  step (``last + 1``) is decided at once, and so is the first pair an executor hears
  (the start of a run, or a run it joins);
- a pair from further ahead is decided (the gap counted) when its pose is where the
  executor last sent the agent, and otherwise held until the pair after it is in too
  (the source has moved on: the steps between were lost);
- a pair for a step already passed, whose pose is where the executor sent the agent at
  the last step it decided in order before it, continues the executor's own run: when
  it differs from what was decided at that step (or the step was jumped over), the
  executor was led astray by messages that did not continue its run, and it rolls back
  to its state after that step and decides the genuine pair;
- evidence that comes more than :data:`EARLY` steps before its step is held until a
  message of that step is repeated or replaced in time;
- a complete pair for step 0 after later steps starts a new run, unless the pairing is
  :attr:`~StepPairing.guarded` (another source publishes: a second simulator); the
  simulator repeats step 0 until it hears a waypoint for it, and each repeat gets the
  same answer again;
- an identical repeat of a message is counted, not an error; a second, different
  message for a step (decided or not: a forger can send early, before the genuine one,
  or late) is an input error, and the step is decided on the safe side: the belief is
  the union of what each message allows, and the executor recovers from there (no
  strategy node claims a belief it cannot vouch for).

Everything is counted in :attr:`StepPairing.counts` (the node reports them); the keys in
:data:`NOT_ERRORS` are what a healthy run does too.
"""

from __future__ import annotations

import logging
import time
from collections import Counter, OrderedDict
from dataclasses import dataclass

from surveillance_synth.runtime.decision import Decision, ExecutorState
from surveillance_synth.runtime.execution import Executor

log = logging.getLogger(__name__)

#: A slot not filled yet (``None`` is "target not seen").
MISSING = object()

#: Evidence for a step more than this many steps after the last one decided came "long
#: before" its step: genuine messages come in time (the simulator publishes step k+1 once
#: it has the waypoint for k, or a timeout later; in rate mode an executor may lag a few
#: steps), so such a pair is decided only once a message of it is repeated or replaced
#: in time.
EARLY = 8

#: Counts that are not input errors: the simulator repeats step 0, runs restart.
NOT_ERRORS = frozenset({"repeated_pose", "repeated_detection", "new_runs"})

#: Decided steps remembered, for repeats and roll-back.
HISTORY = 256


@dataclass
class Answer:
    """A decision to publish; ``again`` for a repeated answer to a repeated step 0.

    ``seconds`` is the decision's own time (the complete pair to the decision).
    """

    decision: Decision
    again: bool = False
    seconds: float = 0.0


@dataclass
class _Record:
    """A decided step: its evidence, the decision and the executor's state after it."""

    pose: int
    seen: int | None
    decision: Decision
    after: ExecutorState
    jumped: bool = False
    #: every pose and detection heard for the step, when sources contradicted each other
    poses: frozenset[int] = frozenset()
    seens: frozenset[int | None] = frozenset()
    #: a pose of another run came for the step (its detections are that run's too)
    strangers: bool = False


class StepPairing:
    """Pairs pose and detection by step and feeds complete pairs to an :class:`Executor`."""

    def __init__(self, executor: Executor, *, max_gap: int = 100, pending_limit: int = 16) -> None:
        self.executor = executor
        self.max_gap = max_gap
        self.pending_limit = pending_limit
        self.counts: Counter[str] = Counter()
        self.last: Decision | None = None
        #: Another source publishes on the executor's topics (the node sees it in the
        #: graph): a step 0 after later steps does not start a new run meanwhile.
        self.guarded = False
        self._ahead: dict[int, list[object]] = {}  # evidence for steps not decided yet
        self._behind: dict[int, list[object]] = {}  # other evidence for steps decided
        self._early: dict[int, list[bool]] = {}  # which evidence ahead came long before
        self._history: OrderedDict[int, _Record] = OrderedDict()
        #: steps to come with contradicting evidence: every pose and detection heard
        self._conflicts: dict[int, tuple[set[object], set[object]]] = {}

    @property
    def last_step(self) -> int | None:
        """The last step decided."""
        return self.executor.last_step

    @property
    def waiting(self) -> int:
        """Steps with evidence held, not decided yet."""
        return len(self._ahead)

    def pose(self, step: int, location: int) -> list[Answer]:
        """The agent's location at ``step``; the answers it completes."""
        return self._put(step, 0, location, "pose")

    def detection(self, step: int, seen: int | None) -> list[Answer]:
        """The target seen at ``seen`` at ``step`` (None: not seen); the answers it completes."""
        return self._put(step, 1, seen, "detection")

    def reset(self) -> None:
        """Forget the run (a new one starts)."""
        self._ahead.clear()
        self._early.clear()
        self._behind.clear()
        self._history.clear()
        self._conflicts.clear()
        self.executor.last_step = None
        self.last = None

    # -- internals ------------------------------------------------------------------
    def _put(self, step: int, i: int, value: int | None, what: str) -> list[Answer]:
        last = self.last_step
        if step < 0:
            self.counts["negative_step"] += 1
            return []
        if last is not None and step <= last:
            return self._past(step, i, value, what)
        if last is not None and step > last + self.max_gap:
            self.counts["implausible_step"] += 1
            log.warning("%s for step %d after step %d: implausible, ignored", what, step, last)
            return []
        early = last is not None and step > last + EARLY
        if not self._fill(self._ahead, step, i, value, what, early=early):
            return []
        while len(self._ahead) > self.pending_limit:
            gone = min(self._ahead)
            del self._ahead[gone]
            self._early.pop(gone, None)
            self.counts["dropped_steps"] += 1
        return self._drain()

    def _fill(
        self,
        slots: dict[int, list[object]],
        step: int,
        i: int,
        value: object,
        what: str,
        *,
        early: bool = False,
    ) -> bool:
        """Put ``value`` in its slot; False for a repeat (counted).

        For steps to come, ``early`` marks evidence that came long before its step
        (:data:`EARLY`); a repeat that comes in time confirms it.
        """
        slot = slots.setdefault(step, [MISSING, MISSING])
        flags = self._early.setdefault(step, [False, False]) if slots is self._ahead else None
        if slot[i] is MISSING:
            slot[i] = value
            if flags is not None:
                flags[i] = early
            return True
        if slot[i] == value:
            self.counts[f"repeated_{what}"] += 1
            if flags is not None and flags[i] and not early:
                flags[i] = False  # confirmed in time
                return True
            return False
        # two sources disagree about a step to come: the later one counts (evidence
        # stamped ahead of time is what a forger can send early), and the other half of
        # the step, if it came early too, goes with the first
        self.counts[f"conflicting_{what}"] += 1
        log.warning("a second, different %s for step %d: deciding on the safe side", what, step)
        if slots is self._ahead and not (flags is not None and flags[i] and not early):
            # (a message that came long before its step gives way to one in time: only a
            # forger sends that early; otherwise both are kept, and the step decided on both)
            heard = self._conflicts.setdefault(step, (set(), set()))
            heard[i].update((slot[i], value))
        slot[i] = value
        if flags is not None:
            flags[i] = early
            if flags[1 - i]:
                slot[1 - i], flags[1 - i] = MISSING, False
        return True

    def _past(self, step: int, i: int, value: int | None, what: str) -> list[Answer]:
        """Evidence for a step already decided, or jumped over."""
        last = self.last_step
        known = self._history.get(step)
        if self._contradicts(known, step, i, value):
            assert known is not None
            return self._contradicted(known, i, value, what)
        if known is not None and i == 0 and value not in (known.poses or {known.pose}):
            known.strangers = True
        slot = self._behind.setdefault(step, [MISSING, MISSING])
        slot[i] = value  # the latest evidence heard for the step
        while len(self._behind) > self.pending_limit:
            # the oldest goes, but not step 0's: its pair may start (or be refused as) a
            # new run, and steps passed over would push it out first
            rest = [k for k in self._behind if k != 0]
            del self._behind[min(rest) if rest else 0]
        if known is not None and (known.pose, known.seen)[i] == value:
            self.counts[f"repeated_{what}"] += 1
            if step == 0 and last == 0 and i == 0 and self.last is not None:
                # the simulator repeats the initial state until it hears the answer
                return [Answer(self.last, again=True)]
        elif not (step == 0 and last):
            self.counts["stale_step"] += 1
        pose, seen = slot
        if pose is MISSING or seen is MISSING:
            return []
        del self._behind[step]
        assert isinstance(pose, int) and (seen is None or isinstance(seen, int))
        if step == 0 and last and self.guarded:
            self.counts["refused_new_run"] += 1
            log.warning("step 0 after step %s while another source publishes: ignored", last)
            return []
        if step == 0 and last:
            log.info("step 0 after step %s: a new run starts", last)
            self.counts["new_runs"] += 1
            self.reset()
            self._ahead[0] = [pose, seen]
            return self._drain()
        if known is not None and (pose, seen) == (known.pose, known.seen):
            return []
        # the last step decided in order before this one: the run this pair may continue
        # (the agent stays where it was sent when the simulator timed out in between)
        earlier = [k for k, r in self._history.items() if k < step and not r.jumped]
        before = self._history[max(earlier)] if earlier else None
        if before is None or pose != before.decision.waypoint:
            log.warning("a pair for step %d after step %s: stale, ignored", step, last)
            return []
        # the pair continues the executor's own run from ``before``: what came after it
        # did not (forged, or from another run); go back to the state after ``before``
        log.warning("step %d continues the run, step %s did not: rolling back", step, last)
        self.counts["rolled_back"] += 1
        undone = {k: r for k, r in self._history.items() if k > before.decision.step}
        for k in undone:
            del self._history[k]
        self.executor.restore(before.after)
        self.last = before.decision
        # what was decided after ``step`` in order is evidence again, up to a jump
        self._ahead = {}
        self._early.clear()
        for k, r in sorted(undone.items()):
            if r.jumped:
                break
            if k > step:
                self._ahead[k] = [r.pose, r.seen]
        self._ahead[step] = [pose, seen]
        self._behind.clear()
        return self._drain()

    def _contradicts(self, known: _Record | None, step: int, i: int, value: int | None) -> bool:
        """Whether late evidence for a step decided lately contradicts its own run's.

        Only the last two steps decided, with the step before them still known. A pose
        contradicts when it continues the run (where the agent was sent, or where it was
        when the simulator refused or missed the waypoint) and the decided one was not
        that; a detection when no pose of another run came for the
        step with it (a pair from elsewhere is stale, not a contradiction).
        """
        last = self.last_step
        if known is None or last is None or last - step > 1 or step < 1:
            return False
        before = self._history.get(step - 1)
        if before is None:
            return False
        heard = (known.poses or {known.pose}, known.seens or {known.seen})[i]
        if value in heard:
            return False
        if i == 0:  # where it was sent, or where it was (a waypoint refused or missed)
            return value in (before.decision.waypoint, before.pose)
        return not known.strangers

    def _contradicted(self, known: _Record, i: int, value: int | None, what: str) -> list[Answer]:
        """Evidence for a step decided lately that contradicts what it was decided on.

        Two sources disagree (one of them forged, whichever came first): the executor
        goes back to its state before the step and decides it again on the safe side,
        with all the evidence heard (:meth:`Executor.observe`'s ``others``), then the
        steps after it again from their own evidence.
        """
        step = known.decision.step
        self.counts[f"conflicting_{what}"] += 1
        log.warning("a different %s for step %d, decided already: deciding it again", what, step)
        poses: set[object] = set(known.poses or {known.pose})
        seens: set[object] = set(known.seens or {known.seen})
        (poses, seens)[i].add(value)
        before = self._history[step - 1]
        undone = {k: r for k, r in self._history.items() if k >= step}
        for k in undone:
            del self._history[k]
        self.executor.restore(before.after)
        self.last = before.decision
        self._conflicts[step] = (poses, seens)
        for k, r in sorted(undone.items()):
            if r.jumped and k > step:
                break
            self._ahead[k] = [r.pose, r.seen]
            if k > step and (r.poses or r.seens):
                self._conflicts[k] = (set(r.poses), set(r.seens))
        self._behind.pop(step, None)
        return self._drain()

    def _decide(
        self, step: int, pose: int, seen: int | None, *, jumped: bool = False
    ) -> Answer | None:
        heard = self._conflicts.pop(step, None)
        others: list[tuple[int, int | None]] = []
        poses: frozenset[int] = frozenset()
        seens: frozenset[int | None] = frozenset()
        if heard is not None:
            poses = frozenset(p for p in heard[0] | {pose} if isinstance(p, int))
            seens = frozenset(t for t in heard[1] | {seen} if t is None or isinstance(t, int))
            before = self._history.get(step - 1)
            for likely in () if before is None else (before.decision.waypoint, before.pose):
                if likely in poses:  # continues the run: the genuine one, or harmless
                    pose = likely
                    break
            others = [(p, t) for p in poses for t in seens if (p, t) != (pose, seen)]
        start = time.perf_counter()
        decision = self.executor.observe(step, pose, seen, others=others)
        seconds = time.perf_counter() - start
        if decision is None:
            return None
        self._history[step] = _Record(
            pose, seen, decision, self.executor.state(), jumped, poses, seens
        )
        while len(self._history) > HISTORY:
            self._history.popitem(last=False)
        self.last = decision
        return Answer(decision, seconds=seconds)

    def _drain(self) -> list[Answer]:
        out: list[Answer] = []
        while True:
            early = self._early
            # complete, and none of it came long before its step unconfirmed
            ready = sorted(
                k
                for k, slot in self._ahead.items()
                if MISSING not in slot and not any(early.get(k, (False, False)))
            )
            if not ready:
                return out
            last = self.last_step
            jumped = False
            if last is None:
                nxt = ready[0]  # the start of a run, or joining one under way
            elif last + 1 in ready:
                nxt = last + 1
            else:
                jumped = True
                # further ahead: when the agent is where it was sent (the steps between
                # were lost on the way), or once the pair after it is in too (the source
                # has moved on)
                sent = None if self.last is None else self.last.waypoint
                later = [k for k in ready if self._ahead[k][0] == sent or k + 1 in ready]
                if not later:
                    return out
                nxt = later[0]
                self.counts["jumps"] += 1
                log.warning(
                    "steps %d..%d never came: going on from step %d", last + 1, nxt - 1, nxt
                )
            for k in [k for k in self._ahead if k < nxt]:
                # passed over: what came of them is kept apart, should they continue the run
                slot = self._ahead.pop(k)
                self._early.pop(k, None)
                if jumped:
                    self._behind[k] = slot
            pose, seen = self._ahead.pop(nxt)
            self._early.pop(nxt, None)
            assert isinstance(pose, int) and (seen is None or isinstance(seen, int))
            answer = self._decide(nxt, pose, seen, jumped=jumped)
            if answer is not None:
                out.append(answer)
