"""What the executor answers (a :class:`Decision` per step) and where it is (ROS-free).

:class:`~surveillance_synth.runtime.execution.Executor` makes the decisions; the step
pairing keeps an :class:`ExecutorState` after each decided step to roll back to.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from surveillance_synth.runtime.status import RecoveryKind, Status
from surveillance_synth.solve.strategy import Strategy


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
    #: while lost: how the agent moves (:class:`~surveillance_synth.runtime.status.
    #: RecoveryKind`: a plan back, a search, holding), or what took over
    recovery: str = RecoveryKind.ON_STRATEGY

    def no_guarantee(self, *, sighting: bool) -> str:
        """Why this decision claims no guarantee ('' when it does; Section III).

        The guarantee holds on a strategy node (whose γ covers the exact belief) reached
        from evidence without a fault, while the strategy run is the specification's
        (not ``sighting``: one that only finds the target again and again).
        """
        if self.faults:
            return "fault:" + ",".join(dict.fromkeys(self.faults))
        if self.node is None:
            return "lost"
        if sighting:
            return "finding the target"
        return ""

    @property
    def exact_in_abstract(self) -> bool:
        """Exact ⊆ γ(abstract); vacuously False while lost."""
        return self.abstract is not None and self.exact & ~self.abstract == 0


@dataclass(frozen=True)
class ExecutorState:
    """Where an executor is, for :meth:`Executor.restore` (fault counters are not in it)."""

    node: int | None
    exact: int
    agent: int
    last_step: int | None
    strategy: Strategy
    gamma: list[int]
    sighting: bool


@dataclass(frozen=True)
class Output:
    """What one decision publishes: the status, the beliefs' cells, the markers' data.

    ``waypoint`` is the map cell to send the agent to now (None: held for the way-back
    jobs, :meth:`StrategyRun.release_held`, or sent by the caller on time); ``released``
    an earlier held waypoint to send first (its cell and step); ``seen`` the cell the
    target was seen in at this step (for the markers).
    """

    decision: Decision
    status: Status
    waypoint: int | None
    released: tuple[int, int] | None
    agent_cell: int
    waypoint_cell: int
    exact_cells: list[int]
    abstract_cells: list[int]
    seen: int | None
    marker_text: str = ""
