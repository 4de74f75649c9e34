"""A team's summary: the team first, then one row a drone.

A team's bag (``team_sim_node`` and one executor a drone, each in its namespace) is
summed up as the team: the composed bound of its regions' guarantees (each drone's
executor reports the ``K`` of its region strategy's ``G pK`` as ``threshold``; one drone
a region of the world, so the drones' guarantees compose to
:func:`~surveillance_synth.model.region.team_bound`, ``sum(K_r) - (R - 1)``, the proof
in docs/teams-and-regions.md, "What composes, and why"), the largest union of the
drones' beliefs over the run, and each drone's guarantee held or not; then each drone
as :func:`~surveillance_sim.report.summary.summarize` says it, a row of
:data:`COLUMNS` in ``summary.txt`` and an object of a list in ``summary.json``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from surveillance_sim.report.run import Run, threshold_of
from surveillance_synth.model.region import team_bound

#: The table of ``summary.txt``: a column a drone's figure (header, key of its object).
COLUMNS: tuple[tuple[str, str], ...] = (
    ("drone", "name"),
    ("region", "region"),
    ("K", "threshold"),
    ("guarantee", "guarantee"),
    ("decisions", "decisions"),
    ("largest exact", "largest_exact"),
    ("largest unseen", "largest_exact_unknown"),
    ("faults", "faults"),
    ("input errors", "input_errors"),
    ("spec", "spec"),
)


def drone_row(name: str, run: Run, summary: Mapping[str, Any]) -> dict[str, Any]:
    """One drone's object: its name, region, K, its guarantee held or not, its summary.

    ``guarantee_held``: the drone's status claimed its guarantee at every decision
    (``guarantee: True``); ``decisions_with_guarantee`` counts those that did.
    """
    statuses = run.team[name]
    decided = [v for k, v in statuses.items() if k > 0]
    claimed = sum(v.get("guarantee") == "True" for v in decided)
    row: dict[str, Any] = {"name": name, "region": region_of(run, name)}
    row["threshold"] = threshold_of(statuses)
    row["guarantee_held"] = bool(decided) and claimed == len(decided)
    row["decisions_with_guarantee"] = claimed
    row.update(summary)
    return row


def region_of(run: Run, name: str) -> str | None:
    """The region of drone ``name`` (``a`` of ``drone_a``) if the bag's regions have it."""
    index = list(run.team).index(name)
    if index not in run.regions:
        return None
    return name.removeprefix("drone_") if name.startswith("drone_") else str(index)


def union_unseen(run: Run) -> dict[int, int]:
    """Lockstep: per step, the cells of the drones' beliefs their drones do not see.

    Steps at which every drone decided and drew its belief; a drone sees from its next
    cell (``exact_unknown``, what ``pK`` bounds).

    A drone's ``exact_unknown`` counts its region game's ``out`` when its belief holds it
    (``exact_size`` is then one more than the cells it drew): that is taken off, so the
    sum counts map cells, what the composed bound bounds. On time the drones' beliefs are
    of different instants, and no such sum is made.
    """
    if run.continuous:
        return {}
    out: dict[int, int] = {}
    for step in run.steps:
        total = 0
        for name, statuses in run.team.items():
            values, drawn = statuses.get(step), run.drone_exact.get(name, {}).get(step)
            if values is None or drawn is None:
                break
            out_cell = int(values["exact_size"]) - drawn
            total += int(values["exact_unknown"]) - out_cell
        else:
            out[step] = total
    return out


def team_head(run: Run, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The team's figures: its drones, composed bound, largest union belief, guarantees."""
    ks = {row["name"]: row["threshold"] for row in rows}
    bound = team_bound(ks) if ks and all(k is not None for k in ks.values()) else None
    unseen = union_unseen(run)
    largest_unseen = max(unseen.values(), default=None)
    within = None if bound is None or largest_unseen is None else largest_unseen <= bound
    return {
        "drones": [row["name"] for row in rows],
        "composed_bound": bound,
        "composed_from": ks,
        "largest_union_belief": max((len(b) for b in run.exact.values()), default=0),
        "largest_union_unseen": largest_unseen,
        "union_unseen_within_bound": within,
        "every_guarantee_held": all(row["guarantee_held"] for row in rows),
    }


def team_lines(summary: Mapping[str, Any]) -> list[str]:
    """The team's part of ``summary.txt``: its head, then the drones' table."""
    head, rows = summary["team"], summary["drones"]
    names = head["drones"]
    bound = head["composed_bound"]
    ks = [k for k in head["composed_from"].values()]
    if bound is None:
        composed = "none (a drone reports no G pK)"
    else:
        terms = " + ".join(str(k) for k in ks)
        composed = f"{bound} (G p{bound} for the team: K {terms} - {len(ks) - 1})"
    union = f"{head['largest_union_belief']} cells"
    if head["largest_union_unseen"] is not None:
        within = "within" if head["union_unseen_within_bound"] else "NOT within"
        union += f", {head['largest_union_unseen']} unseen ({within} the bound)"
    held = [r["name"] for r in rows if r["guarantee_held"]]
    missed = [r["name"] for r in rows if not r["guarantee_held"]]
    guarantees = f"held by {', '.join(held) or 'none'}"
    if missed:
        guarantees += f"; NOT held by {', '.join(missed)}"
    lines = [
        f"team: {len(names)} drones ({', '.join(names)})",
        f"team composed bound: {composed}",
        f"team largest union belief: {union}",
        f"team guarantees: {guarantees}",
        f"spec_held: {summary['spec_held']}",
        "",
    ]
    return lines + table(rows, COLUMNS, _cell) + [""]


def _cell(row: Mapping[str, Any], key: str) -> str:
    if key == "guarantee":
        held = "held" if row["guarantee_held"] else "NOT held"
        return f"{held} {row['decisions_with_guarantee']}/{row['decisions']}"
    if key == "spec":
        return "held" if row["spec_held"] else "NOT held"
    value = row.get(key)
    return "-" if value is None else str(value)


def table(
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[tuple[str, str]],
    cell: Callable[[Mapping[str, Any], str], str],
) -> list[str]:
    """``rows`` as a plain-text table: a header, then a line a row, columns padded."""
    cells = [[header for header, _ in columns]]
    cells += [[cell(row, key) for _, key in columns] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    return [
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in cells
    ]
