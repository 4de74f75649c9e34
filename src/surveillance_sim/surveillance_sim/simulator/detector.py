"""A detector that misses, ROS-free: per-frame misses and blind episodes, seeded.

Real detectors miss a target in plain sight: now and then, one frame at a time
(``miss_probability``), and in episodes (``miss_episode_probability``: each time the
target changes cell, the detector goes blind with this probability for
``miss_episode_seconds``; motion blur, occlusion, a re-identification lost).
:class:`MissingDetector` decides, frame by frame, whether a target in sight is reported,
and counts what it missed: ``missed_frames`` (frames with the target in sight and
nothing reported) and ``longest_miss_run`` (the most such frames in a row; a reported
frame or one with the target out of sight ends a run). The count includes a miss the
game itself makes (a target location with misses, ``sensor: {misses: m}``, in sight of
the drone is not in ``visible``), so a run's ``longest_miss_run`` can be held against
the ``m`` its strategy was synthesized for.

Times are in the caller's unit: simulated seconds in continuous time; in the step modes
a frame is a step, and an episode lasts :func:`episode_frames` steps.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass


@dataclass(frozen=True)
class MissModel:
    """How the detector misses: per frame, and blind episodes (length in time units)."""

    probability: float = 0.0
    episode_probability: float = 0.0
    episode_length: float = 0.0

    def __post_init__(self) -> None:
        for name in ("probability", "episode_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {value}")
        if not self.episode_length >= 0.0:
            raise ValueError(f"episode_length: expected >= 0, got {self.episode_length}")

    @property
    def misses(self) -> bool:
        """Whether this detector ever misses a target in sight by itself."""
        return self.probability > 0 or (self.episode_probability > 0 and self.episode_length > 0)


def episode_frames(seconds: float, frames_per_second: float = 1.0) -> int:
    """The frames (steps) a blind episode of ``seconds`` lasts: ``ceil(seconds * rate)``.

    Lockstep makes a step one simulated second; rate mode ``1 / rate_hz``.
    """
    return math.ceil(seconds * frames_per_second - 1e-9)


class MissingDetector:
    """One detector's misses and counts (module docstring), seeded by ``seed``."""

    def __init__(self, model: MissModel | None = None, seed: int | str = 0) -> None:
        self.model = model or MissModel()
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Back to the start: same seed, same misses."""
        self.rng = random.Random(f"detector-{self.seed}")
        self.cell: int | None = None
        self.blind_until = -math.inf
        self.frames = 0
        self.missed_frames = 0
        self.run = 0
        self.longest_miss_run = 0
        self.episodes = 0

    def start(self, cell: int) -> None:
        """The target's cell before the first frame (a change from it may start an episode)."""
        self.cell = cell

    def frame(self, time: float, cell: int, in_sight: bool, visible: bool) -> bool:
        """Frame at ``time`` of a target in map cell ``cell``; whether it is reported.

        ``in_sight``: the cell is in the drone's sight; ``visible``: the target's
        location is in the game's ``visible`` from the drone (False for a location with
        misses). The episode a cell change starts covers this frame.
        """
        model = self.model
        if cell != self.cell:
            chance = model.episode_probability if model.episode_length > 0 else 0.0
            if self.cell is not None and chance > 0 and self.rng.random() < chance:
                self.blind_until = time + model.episode_length
                self.episodes += 1
            self.cell = cell
        self.frames += 1
        reported = visible
        if reported and time < self.blind_until - 1e-9:
            reported = False
        if reported and model.probability > 0 and self.rng.random() < model.probability:
            reported = False
        if in_sight and not reported:
            self.missed_frames += 1
            self.run += 1
            self.longest_miss_run = max(self.longest_miss_run, self.run)
        else:
            self.run = 0
        return reported

    def counts(self) -> dict[str, int]:
        """The status's counts: ``missed_frames``, ``longest_miss_run``, ``miss_episodes``."""
        return {
            "missed_frames": self.missed_frames,
            "longest_miss_run": self.longest_miss_run,
            "miss_episodes": self.episodes,
        }


def sighted(game_cells: tuple[int, ...] | None, n: int) -> tuple[int, ...]:
    """For each of ``n`` target locations, the first location of its cell (no misses).

    ``game_cells``: the game's ``target_cells`` (None: each location its own cell).
    A target at location ``t`` is in sight of ``a`` when ``vis(a, sighted[t])``.
    """
    if game_cells is None:
        return tuple(range(n))
    first: dict[int, int] = {}
    for t, c in enumerate(game_cells):
        first.setdefault(c, t)
    return tuple(first[c] for c in game_cells)
