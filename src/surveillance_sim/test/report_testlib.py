"""What the report's tests share: an executor's status as it arrives, pixels of a frame."""

from __future__ import annotations

import numpy as np
from PIL import Image

from surveillance_synth.runtime.status import Fault, RecoveryKind, Status


def decision(
    step: int, *, agent: int, waypoint: int, exact: int, unknown: int, abstract: int, goal: int = 0
) -> dict[str, str]:
    """The executor's status of a decision of ``G p3`` (and ``GF goal`` once visited), as
    its key-values arrive: the record :class:`Status` writes, each value a string."""
    status = Status(
        step=step,
        node=step,
        agent=agent,
        waypoint=waypoint,
        exact_size=exact,
        exact_unknown=unknown,
        abstract_size=abstract,
        exact_in_abstract=True,
        threshold=3,
        guarantee=True,
        resynced=False,
        resyncs=0,
        recovery=RecoveryKind.ON_STRATEGY,
        resolves=0,
        recovery_jobs=0,
        recovery_busy=False,
        decide_us=10,
        evidence_us=20,
        holds={"p3": True, **({"goal": True} if goal else {})},
        visits={"goal": goal} if goal else {},
        faults=dict.fromkeys(Fault, 0),
    )
    return {k: str(v) for k, v in status.values().items()}


def rgb(img: Image.Image) -> np.ndarray:
    return np.asarray(img.convert("RGB"))


def colours(pixels: np.ndarray) -> set[tuple[int, ...]]:
    return {tuple(int(v) for v in p) for p in pixels.reshape(-1, 3)}


def at(pixels: np.ndarray, yx: tuple[int, int]) -> tuple[int, ...]:
    return tuple(int(v) for v in pixels[yx])
