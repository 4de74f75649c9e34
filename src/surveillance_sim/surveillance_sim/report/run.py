"""A recorded run as the report reads it: per-step poses, beliefs and statuses from a bag.

Frame t shows the messages stamped with step t: the simulator's agent pose and
detection, and the executor's beliefs after its decision at t. A bag that is not a
complete recording of a run is refused (:class:`~surveillance_sim.recording.bag.BagError`).
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from surveillance_msgs_py import topics
from surveillance_msgs_py.convert import (
    belief_cells,
    belief_grid_cells,
    check_frame,
    detection_cell,
    map_from_msg,
    pose_cell,
    regions_from_msg,
)
from surveillance_msgs_py.grid import GridGeometry, MessageError
from surveillance_sim.recording.bag import Bag, BagError, BagMessage
from surveillance_synth.formats.errors import exception_line

#: ``(seconds, x, y)``: where a pose was, when it was received.
Position = tuple[float, float, float]


@dataclass
class Run:
    """What a bag says about a run, by step."""

    geometry: GridGeometry
    obstacles: frozenset[int]
    agent: dict[int, int] = field(default_factory=dict)
    seen: dict[int, int | None] = field(default_factory=dict)
    truth: dict[int, int] = field(default_factory=dict)
    waypoint: dict[int, int] = field(default_factory=dict)
    exact: dict[int, frozenset[int]] = field(default_factory=dict)
    abstract: dict[int, frozenset[int]] = field(default_factory=dict)
    sim: dict[int, dict[str, str]] = field(default_factory=dict)
    executor: dict[int, dict[str, str]] = field(default_factory=dict)
    synthesis: dict[str, str] | None = None
    #: on time (``clock:=time``): the decisions' receive times, and the positions the
    #: agent's and the target's poses went through, as ``(seconds, x, y)`` in the map
    #: frame; frame k draws what happened since decision k-1
    decided_at: dict[int, float] = field(default_factory=dict)
    agent_path: list[Position] = field(default_factory=list)
    target_path: list[Position] = field(default_factory=list)
    #: a team's run (``team_sim_node``): each drone's cell and executor statuses by
    #: step; ``exact`` and ``abstract`` are then the union of the drones' region beliefs
    drones: dict[str, dict[int, int]] = field(default_factory=dict)
    team: dict[str, dict[int, dict[str, str]]] = field(default_factory=dict)
    #: a team's: per drone, the cells its exact belief drew (its region's, no ``out``)
    #: by its own step, and (on time) the receive time of each of its decisions
    drone_exact: dict[str, dict[int, int]] = field(default_factory=dict)
    drone_decided_at: dict[str, dict[int, float]] = field(default_factory=dict)
    #: a team's regions (``surveillance/team/regions``): per cell the index of its
    #: drone in ``drones``, -1 for none; empty when the bag has no regions
    regions: list[int] = field(default_factory=list)

    @property
    def continuous(self) -> bool:
        """Whether the run was on time (a drone's poses), not in lockstep steps."""
        return bool(self.decided_at)

    def between(
        self, path: list[tuple[float, float, float]], step: int
    ) -> list[tuple[float, float]]:
        """The positions of ``path`` from decision ``step - 1`` to decision ``step``."""
        end = self.decided_at.get(step)
        if end is None:
            return []
        start = self.decided_at.get(step - 1, end - 1e9)
        lo = bisect.bisect_left(path, (start,))
        hi = bisect.bisect_right(path, (end, math.inf, math.inf))
        return [(x, y) for _, x, y in path[max(0, lo - 1) : hi]]

    @property
    def steps(self) -> list[int]:
        """Every step the simulator reported, in order."""
        return sorted(self.sim)

    def threshold(self) -> int | None:
        """The K of the spec's ``G pK`` the executor reports, if any."""
        return threshold_of(self.executor)

    def atoms(self) -> list[str]:
        """The spec's predicates the executor reports on (``holds:ATOM``), in its order."""
        keys = dict.fromkeys(key for values in self.executor.values() for key in values)
        return [key.removeprefix("holds:") for key in keys if key.startswith("holds:")]

    def label_cells(self) -> dict[str, frozenset[int]]:
        """For each agent label of the spec (``goal``), the cells where it held in the run.

        A label holds at a decision when its waypoint is in the label, so these are the
        label's cells the agent was sent to; the bag has no list of the label's cells.
        ``pK`` (a belief size) and negated labels say nothing of a cell.
        """
        out: dict[str, frozenset[int]] = {}
        for atom in self.atoms():
            if atom.startswith("!") or re.fullmatch(r"p\d+", atom):
                continue
            out[atom] = frozenset(
                int(values["waypoint"])
                for values in self.executor.values()
                if values.get(f"holds:{atom}") == "True" and values.get("waypoint", "")
            )
        return out

    def blocks(self) -> list[int]:
        """Per cell, a number for the partition block the run's abstract beliefs put it in.

        The bag does not hold the partition, but every abstract belief is a union of its
        blocks: cells that are in the same abstract beliefs throughout the run are one
        block as far as the run shows (blocks always seen together stay one). Obstacles
        are -1.
        """
        cells = self.geometry.rows * self.geometry.cols
        beliefs = sorted({b for b in self.abstract.values() if b}, key=sorted)
        member = np.zeros((len(beliefs), cells), dtype=bool)
        for i, belief in enumerate(beliefs):
            member[i, list(belief)] = True
        _, block = np.unique(member, axis=1, return_inverse=True)
        out = [int(b) for b in np.asarray(block).reshape(-1)]
        for cell in self.obstacles:
            out[cell] = -1
        return out


def threshold_of(executor: dict[int, dict[str, str]]) -> int | None:
    """The K of the ``G pK`` an executor's statuses report (``threshold``), if any."""
    for values in executor.values():
        if values.get("threshold"):
            return int(values["threshold"])
    return None


def _topic(bag: Bag, name: str) -> str | None:
    """The bag's topic for the suite's ``name`` (in the root or in one namespace)."""
    exact = "/" + name
    if exact in bag.topics:
        return exact
    found = sorted(t for t in bag.topics if t.endswith(exact))
    return found[0] if found else None


def _messages(bag: Bag, name: str) -> list[BagMessage]:
    topic = _topic(bag, name)
    return [] if topic is None else bag.on(topic)


def _decode(bag: Bag, msg: BagMessage) -> Any:
    try:
        return msg.decode()
    except Exception as exc:  # the CDR reader raises struct/index errors on damage
        raise BagError(
            f"{bag.path}: {msg.topic}: damaged message, it does not decode: {exception_line(exc)}"
        ) from exc


def load_run(bag: Bag) -> Run:
    """The run a bag recorded; :class:`BagError` when it is not a recording of a run."""
    if not bag.messages:
        raise BagError(f"{bag.path}: the bag has no messages")
    maps = _messages(bag, topics.MAP)
    if not maps:
        raise BagError(
            f"{bag.path}: no message on {topics.MAP}: record the simulator's topics "
            f"(the bag has {', '.join(sorted(bag.topics)) or 'no topics'})"
        )
    statuses = _messages(bag, topics.SIM_STATUS)
    if not statuses:
        raise BagError(f"{bag.path}: no message on {topics.SIM_STATUS}: the run has no steps")
    current = topics.MAP
    try:
        geometry, obstacles = map_from_msg(_decode(bag, maps[-1]), frame=None)
        run = Run(geometry, obstacles)

        first = _key_values(_decode(bag, statuses[0]), stepped=False)
        if first.get("mode") == "continuous" and first.get("drones"):
            return _load_team_on_time(bag, run, first["drones"].split())
        if first.get("mode") == "continuous":
            return _load_on_time(bag, run)

        def status(msg: Any) -> tuple[int, dict[str, str]]:
            values = _key_values(msg)
            return int(values["step"]), values

        readers: list[tuple[str, dict[int, Any], Callable[[Any], tuple[int, Any]]]] = [
            (topics.SIM_STATUS, run.sim, status),
            (topics.EXECUTOR_STATUS, run.executor, status),
            (topics.AGENT_POSE, run.agent, lambda m: pose_cell(geometry, m)),
            (topics.TARGET_TRUTH, run.truth, lambda m: pose_cell(geometry, m)),
            (topics.WAYPOINT, run.waypoint, lambda m: pose_cell(geometry, m)),
            (topics.DETECTION, run.seen, lambda m: detection_cell(geometry, m)),
            (topics.BELIEF_EXACT, run.exact, lambda m: belief_cells(m, geometry.frame)),
            (topics.BELIEF_ABSTRACT, run.abstract, lambda m: belief_cells(m, geometry.frame)),
        ]
        for current, into, read in readers:
            for m in _messages(bag, current):
                step, value = read(_decode(bag, m))
                into[step] = value  # the last message of a step wins
        names = run.sim[max(run.sim)].get("drones", "").split() if run.sim else []
        if names:
            current = _load_team(bag, run, names)
        current = topics.SYNTHESIS_SUMMARY
        summaries = _messages(bag, current)
        if summaries:
            run.synthesis = _key_values(_decode(bag, summaries[-1]), stepped=False)
    except (MessageError, KeyError, ValueError) as exc:
        raise BagError(f"{bag.path}: {current}: {exc}") from exc
    return run


def _load_team(bag: Bag, run: Run, names: list[str]) -> str:
    """Every drone of a team's bag: its cells, statuses, and its beliefs into the union.

    Returns the last topic read (for an error's message).
    """
    run.exact, run.abstract, run.seen, run.waypoint = {}, {}, {}, {}
    for name in names:
        _load_drone(bag, run, name)
    first = names[0]
    run.agent, run.executor = run.drones[first], run.team[first]
    return _load_regions(bag, run)


def _load_regions(bag: Bag, run: Run) -> str:
    """A team's regions grid, if the bag has it (the last topic read)."""
    found = _messages(bag, topics.TEAM_REGIONS)
    if found:
        run.regions = regions_from_msg(_decode(bag, found[-1]), run.geometry.frame)
        if len(run.regions) != run.geometry.rows * run.geometry.cols:
            raise MessageError("data: the regions grid is not the map's size")
    return topics.TEAM_REGIONS


def _load_drone(bag: Bag, run: Run, name: str) -> str:
    """One drone of a team (its topics in its namespace); the last topic read."""
    g = run.geometry
    cells: dict[int, int] = {}
    statuses: dict[int, dict[str, str]] = {}
    drawn: dict[int, int] = {}

    def status(msg: Any) -> None:
        values = _key_values(msg)
        statuses[int(values["step"])] = values

    def exact(msg: Any) -> None:
        step, belief = belief_cells(msg, g.frame)
        drawn[step] = len(belief)
        _union_into(run.exact, (step, belief))

    parts: list[tuple[str, Callable[[Any], None]]] = [
        (topics.AGENT_POSE, lambda m: cells.__setitem__(*pose_cell(g, m))),
        (topics.EXECUTOR_STATUS, status),
        (topics.BELIEF_EXACT, exact),
        (topics.BELIEF_ABSTRACT, lambda m: _union_into(run.abstract, belief_cells(m, g.frame))),
        (topics.DETECTION, lambda m: _seen_into(run.seen, detection_cell(g, m))),
    ]
    current = ""
    for topic, take in parts:
        current = f"/{name}/{topic}"
        for m in bag.on(current) if current in bag.topics else []:
            take(_decode(bag, m))
    run.drones[name], run.team[name], run.drone_exact[name] = cells, statuses, drawn
    return current


def _union_into(beliefs: dict[int, frozenset[int]], step_cells: tuple[int, frozenset[int]]) -> None:
    step, cells = step_cells
    beliefs[step] = beliefs.get(step, frozenset()) | cells


def _seen_into(seen: dict[int, int | None], step_cell: tuple[int, int | None]) -> None:
    step, cell = step_cell
    if cell is not None or step not in seen:
        seen[step] = cell if cell is not None else seen.get(step)


def _load_on_time(bag: Bag, run: Run) -> Run:
    """A run on time: one frame per decision of the executor (its ``step``).

    Nothing there is stamped with a step: the decisions are ordered by the bag's
    receive times, and each gets the beliefs published just before its status, the
    simulator's last status, the target's cell of its last true pose and the cell of
    the last detection since the decision before. Poses are kept as positions.
    """
    current = topics.EXECUTOR_STATUS
    try:
        g = run.geometry
        decisions: list[tuple[int, int]] = []  # (receive time ns, step)
        for m in _messages(bag, current):
            values = _key_values(_decode(bag, m))
            step = int(values["step"])
            run.executor[step] = values
            run.decided_at[step] = m.timestamp / 1e9
            decisions.append((m.timestamp, step))
            if values.get("agent", ""):
                run.agent[step] = int(values["agent"])
            if values.get("waypoint", ""):
                run.waypoint[step] = int(values["waypoint"])
        if not decisions:
            raise BagError(f"{bag.path}: no message on {current}: the executor decided nothing")
        times = [t for t, _ in decisions]

        def decision_at(t: int, *, before: bool) -> int | None:
            """The decision a message received at ``t`` belongs to (the next, or the last)."""
            i = bisect.bisect_left(times, t) if before else bisect.bisect_right(times, t) - 1
            return decisions[i][1] if 0 <= i < len(decisions) else None

        for current, into in (
            (topics.BELIEF_EXACT, run.exact),
            (topics.BELIEF_ABSTRACT, run.abstract),
        ):
            for m in _messages(bag, current):
                at = decision_at(m.timestamp, before=True)
                if at is not None:
                    into[at] = belief_grid_cells(_decode(bag, m), g.frame)
        current = topics.SIM_STATUS
        sims = [
            (m.timestamp, _key_values(_decode(bag, m), stepped=False))
            for m in _messages(bag, current)
        ]
        sim_times = [t for t, _ in sims]
        for t, step in decisions:
            i = max(0, bisect.bisect_right(sim_times, t) - 1)
            run.sim[step] = {**sims[i][1], "step": str(step)}
        for current, path in (
            (topics.AGENT_POSE, run.agent_path),
            (topics.TARGET_TRUTH, run.target_path),
        ):
            for m in _messages(bag, current):
                msg = _decode(bag, m)
                check_frame(msg.header.frame_id, g.frame)
                p = msg.pose.position
                path.append((m.timestamp / 1e9, float(p.x), float(p.y)))
        for step in run.decided_at:
            here = run.between(run.target_path, step)
            if here:
                run.truth[step] = g.cell_at(*here[-1], "target truth")
            run.seen[step] = None
        current = topics.DETECTION
        for m in _messages(bag, current):
            at = decision_at(m.timestamp, before=True)
            p = _decode(bag, m).point
            if at is not None and math.isfinite(p.x):
                run.seen[at] = g.cell_at(float(p.x), float(p.y), "point")
        return run
    except (MessageError, KeyError, ValueError, AttributeError) as exc:
        raise BagError(f"{bag.path}: {current}: {exc}") from exc


def _load_team_on_time(bag: Bag, run: Run, names: list[str]) -> Run:
    """A team's run on time: one frame per status of the simulator (twice a second).

    The drones decide each on its own clock, so a frame shows the simulator's instant:
    every drone's cell and the target's from the status, each drone's latest beliefs
    received by then (their union), and a sighting received since the frame before.
    ``team`` keeps each drone's decisions by its own step, for its summary.
    """
    g, current = run.geometry, topics.SIM_STATUS
    try:
        sims = [
            (m.timestamp, _key_values(_decode(bag, m), stepped=False))
            for m in _messages(bag, current)
        ]
        times = [t for t, _ in sims]
        for k, (t, values) in enumerate(sims):
            run.sim[k] = {**values, "step": str(k)}
            run.decided_at[k] = t / 1e9
            run.truth[k] = int(values["target"])
            run.seen[k] = None
        for name in names:
            current = f"{name}/{topics.EXECUTOR_STATUS}"
            decided = [(m.timestamp, _key_values(_decode(bag, m))) for m in _messages(bag, current)]
            run.team[name] = {int(v["step"]): v for _, v in decided}
            run.drone_decided_at[name] = {int(v["step"]): t / 1e9 for t, v in decided}
            key = f"agent:{name}"
            run.drones[name] = {k: int(v[key]) for k, (_, v) in enumerate(sims) if v.get(key)}
            for current, into in (
                (f"{name}/{topics.BELIEF_EXACT}", run.exact),
                (f"{name}/{topics.BELIEF_ABSTRACT}", run.abstract),
            ):
                beliefs = [(m.timestamp, _decode(bag, m)) for m in _messages(bag, current)]
                received = [t for t, _ in beliefs]
                for k, t in enumerate(times):
                    i = bisect.bisect_right(received, t) - 1
                    if i >= 0:
                        cells = belief_grid_cells(beliefs[i][1], g.frame)
                        into[k] = into.get(k, frozenset()) | cells
            current = f"{name}/{topics.DETECTION}"
            for m in _messages(bag, current):
                k, p = bisect.bisect_left(times, m.timestamp), _decode(bag, m).point
                if k < len(times) and math.isfinite(p.x):
                    run.seen[k] = g.cell_at(float(p.x), float(p.y), "point")
        run.agent, run.executor = run.drones[names[0]], run.team[names[0]]
        current = _load_regions(bag, run)
        return run
    except (MessageError, KeyError, ValueError, AttributeError) as exc:
        raise BagError(f"{bag.path}: {current}: {exc}") from exc


def _key_values(msg: Any, *, stepped: bool = True) -> dict[str, str]:
    values = {str(kv.key): str(kv.value) for kv in msg.values}
    if stepped and "step" not in values:
        raise MessageError("values: expected a 'step' key")
    return values


#: What the legend shows, in order: (marker, colour, words); then one ``label`` entry
#: per label of the spec, and ``truth`` only with --truth.
