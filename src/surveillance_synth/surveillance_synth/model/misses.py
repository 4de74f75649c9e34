"""A detector that may miss: the plain game of ``sensor: {misses: m}`` (CONTRACT §1, §3).

The sensor of Section II-A sees the target whenever it is in sight. A detector that
may miss up to ``m`` consecutive times in sight is again a surveillance game, on copies
of the target's locations: location ``j * n + i`` is location ``i`` of the game with a
perfect detector after ``j`` consecutive missed detections (``j = 0 .. m``), and
``target.cells`` gives every copy the cell of ``i``, so ``p_K`` counts cells, not copies.

- The target moves from ``(i, j)`` to ``(i', 0)`` for each of ``i``'s moves ``i'``, and to
  ``(i', j + 1)`` too while ``j < m``;
- the agent sees only the copies ``j = 0``: the target at a cell in sight is seen there
  (its move to ``(i', 0)``) or missed (to ``(i', j + 1)``, unseen), and after ``m`` misses
  in a row it is seen. A target out of sight may be at either copy; the copy ``0``
  allows every behaviour the others do, so the beliefs of this game meet the same cells
  as those of the direct reading (misses reset out of sight; a test compares the two);
- labels and the initial location ``(t_init, 0)`` carry over, labels to every copy.

With ``m = 0`` the game is returned unchanged.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Sequence

from surveillance_synth.model import bitset
from surveillance_synth.model.game import SurveillanceGame

log = logging.getLogger(__name__)

#: The most consecutive misses a world may give (``sensor.misses``): the game grows m + 1 times.
MAX_MISSES = 16


def with_misses(game: SurveillanceGame, misses: int, cells: Sequence[int]) -> SurveillanceGame:
    """The game of ``game`` (one location per cell) when the detector misses up to ``misses``.

    ``cells[i]`` is the map cell of ``game``'s target location ``i`` (module docstring).
    """
    if misses < 0 or misses > MAX_MISSES:
        raise ValueError(f"sensor.misses: expected 0 to {MAX_MISSES}, got {misses}")
    if misses == 0:
        return game
    n = game.n_target
    if len(cells) != n:
        raise ValueError("cells: expected one cell per target location")
    copies = misses + 1
    moves: list[tuple[int, ...]] = []
    for j in range(copies):
        for i in range(n):
            succ = game.target_moves[i]
            after = tuple(succ) + (tuple((j + 1) * n + s for s in succ) if j < misses else ())
            moves.append(after)

    def spread(mask: int) -> int:
        out = 0
        for j in range(copies):
            out |= mask << (j * n)
        return out

    names = None if game.target_names is None else tuple(game.target_names) * copies
    return SurveillanceGame(
        name=game.name,
        agent_initial=game.agent_initial,
        target_initial=game.target_initial,
        agent_moves=game.agent_moves,
        target_moves=tuple(moves),
        visible=game.visible,
        agent_labels=dict(game.agent_labels),
        target_labels={k: spread(v) for k, v in game.target_labels.items()},
        agent_names=game.agent_names,
        target_names=names,
        target_cells=tuple(cells) * copies,
    )


def misses_of_game(game: SurveillanceGame) -> int:
    """The ``m`` of a game made by :func:`with_misses` (0 for one without copies)."""
    if game.target_cells is None:
        return 0
    distinct = len(set(game.target_cells))
    return game.n_target // distinct - 1 if distinct else 0


def misses_per_location(game: SurveillanceGame) -> tuple[int, ...]:
    """The missed detections in a row each target location records (0 without ``cells``).

    A world whose detector may miss (``sensor: {misses: m}``) has, for each cell, one
    location per count of misses so far, in increasing order (CONTRACT §1).
    """
    if game.target_cells is None:
        return (0,) * game.n_target
    seen: Counter[int] = Counter()
    out = []
    for cell in game.target_cells:
        out.append(seen[cell])
        seen[cell] += 1
    return tuple(out)


def same_cell_masks(game: SurveillanceGame) -> tuple[int, ...]:
    """Per target location, the bitset of the locations standing for its cell."""
    if game.target_cells is None:
        return tuple(1 << t for t in range(game.n_target))
    masks: dict[int, int] = {}
    for t, c in enumerate(game.target_cells):
        masks[c] = masks.get(c, 0) | 1 << t
    return tuple(masks[c] for c in game.target_cells)


def least_misses_before(
    belief: int, seen: int, post_mask: Sequence[int], misses: Sequence[int]
) -> int:
    """The fewest misses in a row a sighting at ``seen`` after ``belief`` needs.

    The least count of the locations of ``belief`` whose moves (``post_mask``) reach
    ``seen``: the run of misses the evidence shows (0 when none explains it).
    """
    return min((misses[t] for t in bitset.members(belief) if post_mask[t] >> seen & 1), default=0)


def describe_target(game: SurveillanceGame, t: int, name: str | None = None) -> str:
    """Target location ``t`` as a user reads it: ``cell 12`` or ``cell 12 (missed 1)``.

    ``name``: how the cell is shown (default ``cell <target.cells[t]>``).
    """
    shown = name if name is not None else f"cell {game.cell_of(t)}"
    j = game.misses_of(t)
    return shown if j == 0 else f"{shown} (missed {j})"


__all__ = [
    "MAX_MISSES",
    "describe_target",
    "least_misses_before",
    "misses_of_game",
    "misses_per_location",
    "same_cell_masks",
    "with_misses",
]
