"""The summary of a run from its per-step statuses (live from a run, or from a bag).

The simulator's status of step k and the executor's status of its decision at step k
(:mod:`surveillance_sim.harness.observer` collects them live, :mod:`surveillance_sim.report.cli`
from a bag) give steps, belief sizes, predicate recurrences, faults, and whether the
run met its spec (Section II-C): every ``G`` atom held at every decision, every ``GF``
atom held at some decision.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any

Statuses = Mapping[int, Mapping[str, str]]


def longest_gap(steps: list[int], last: int) -> int | None:
    """The longest stretch of steps without an occurrence (None if none occurred)."""
    if not steps:
        return None
    points = [0, *steps, last]
    return max(b - a for a, b in itertools.pairwise(points))


def summarize(sim: Statuses, executor: Statuses) -> dict[str, Any]:
    """Steps, largest beliefs, predicate recurrences, faults and whether the spec held."""
    ex = executor
    last_step = max(sim, default=0)
    last_sim = sim.get(last_step, {})
    decided = sorted(k for k in ex if k > 0)
    out: dict[str, Any] = {
        "steps": last_step,
        "decisions": len(decided),
        "largest_exact": max((int(ex[k]["exact_size"]) for k in decided), default=0),
        "largest_exact_unknown": max((int(ex[k]["exact_unknown"]) for k in decided), default=0),
        "largest_abstract": max(
            (int(ex[k]["abstract_size"]) for k in decided if ex[k]["abstract_size"]),
            default=0,
        ),
        "exact_in_abstract_every_step": all(ex[k]["exact_in_abstract"] == "True" for k in decided),
        "illegal_waypoints": int(last_sim.get("illegal_waypoints", 0)),
        "missed_waypoints": int(last_sim.get("missed_waypoints", 0)),
    }
    final = ex[decided[-1]] if decided else {}
    out["faults"] = sum(int(v) for k, v in final.items() if k.startswith("fault:"))
    out["input_errors"] = sum(int(v) for k, v in final.items() if k.startswith("input:"))
    held = bool(decided)
    for key in final:
        if not key.startswith("holds:"):
            continue
        atom = key.removeprefix("holds:")
        hits = [k for k in decided if ex[k][key] == "True"]
        if f"visits:{atom}" not in final:
            out[f"G {atom}"] = len(hits) == len(decided)
            held = held and len(hits) == len(decided)
        else:
            out[f"GF {atom} visits"] = len(hits)
            out[f"GF {atom} longest gap"] = longest_gap(hits, last_step)
            held = held and bool(hits)
    out["spec_held"] = held
    return out
