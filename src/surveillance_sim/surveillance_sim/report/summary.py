"""The summary of a run from its per-step statuses (live from a run, or from a bag).

The simulator's status of step k and the executor's status of its decision at step k
(:mod:`surveillance_sim.harness.observer` collects them live, :mod:`surveillance_sim.report.cli`
from a bag) give steps, belief sizes, predicate recurrences, faults, and whether the
run met its spec (Section II-C): every ``G`` atom held at every decision, every ``GF``
atom held at some decision. The executor's statuses are read as the typed record
:class:`~surveillance_synth.runtime.status.Status`.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any

from surveillance_synth.runtime.status import Status

Statuses = Mapping[int, Mapping[str, str]]


def longest_gap(steps: list[int], last: int) -> int | None:
    """The longest stretch of steps without an occurrence (None if none occurred)."""
    if not steps:
        return None
    points = [0, *steps, last]
    return max(b - a for a, b in itertools.pairwise(points))


def summarize(sim: Statuses, executor: Statuses) -> dict[str, Any]:
    """Steps, largest beliefs, predicate recurrences, faults and whether the spec held.

    ``ValueError`` names the status (the executor's, every step's, or the simulator's
    last) that is not as its node writes it.
    """
    last_step = max(sim, default=0)
    last_sim = sim.get(last_step, {})
    statuses = _parsed(executor)
    decided = sorted(k for k in statuses if k > 0)
    ex = {k: statuses[k] for k in decided}
    out: dict[str, Any] = {
        "steps": last_step,
        "decisions": len(decided),
        "largest_exact": max((s.exact_size for s in ex.values()), default=0),
        "largest_exact_unknown": max((s.exact_unknown for s in ex.values()), default=0),
        "largest_abstract": max(
            (s.abstract_size for s in ex.values() if s.abstract_size is not None), default=0
        ),
        "exact_in_abstract_every_step": all(s.exact_in_abstract for s in ex.values()),
        "illegal_waypoints": _count(last_sim, "illegal_waypoints", last_step),
        "missed_waypoints": _count(last_sim, "missed_waypoints", last_step),
    }
    final = ex[decided[-1]] if decided else None
    out["faults"] = sum(final.faults.values()) if final else 0
    out["input_errors"] = sum(final.input.values()) if final else 0
    held = final is not None
    for atom, visits in _atoms(final):
        hits = [k for k, s in ex.items() if s.holds.get(atom)]
        if visits is None:  # a G atom: at every decision
            out[f"G {atom}"] = len(hits) == len(decided)
            held = held and len(hits) == len(decided)
        else:
            out[f"GF {atom} visits"] = len(hits)
            out[f"GF {atom} longest gap"] = longest_gap(hits, last_step)
            held = held and bool(hits)
    out["spec_held"] = held
    return out


def _atoms(final: Status | None) -> list[tuple[str, int | None]]:
    """The spec's atoms the last decision reports on, with its visits (None: a ``G`` atom)."""
    if final is None:
        return []
    return [(atom, final.visits.get(atom)) for atom in final.holds]


def _parsed(executor: Statuses) -> dict[int, Status]:
    """Every step's executor status as the typed record, step 0 included."""
    out = {}
    for step, values in executor.items():
        try:
            out[step] = Status.parse(values)
        except ValueError as exc:
            raise ValueError(f"executor's status of step {step}: {exc}") from None
    return out


def _count(values: Mapping[str, str], key: str, step: int) -> int:
    """A counter of the simulator's status (0 when it has none)."""
    try:
        return int(values.get(key, 0))
    except ValueError:
        raise ValueError(
            f"simulator's status of step {step}: {key}: expected a count, got {values[key]!r}"
        ) from None
