"""The executor's status between decisions, on a robot's clock (ROS-free).

A decision's status says what held when it was made. Between decisions a robot's
evidence can go stale: the target may have moved further than the game's step allows
(the time assumption of :mod:`~surveillance_synth.runtime.timed_steps`), the pose or the
detector may have stopped speaking, or a late detection may have shown the belief wrong.
:func:`live_status` is the last decision's status as it stands at an instant, its
guarantee withdrawn, and why said, as soon as any of these holds; :class:`PoseStream`
watches the pose stream and decides what the setpoint stream does while it is silent.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable

from surveillance_synth.runtime.execution import Executor
from surveillance_synth.runtime.status import Fault, Level, Status

log = logging.getLogger(__name__)

#: What the executor does with its setpoint stream while the pose stream is silent:
#: keep it, stop it (the autopilot's own failsafe takes over), or keep it for a while.
STALE_POSE_ACTIONS = ("hold", "stop", "hold_then_stop")


class PoseStream:
    """When the pose stream last spoke, whether it is silent, what the setpoints do.

    Silent after ``timeout`` seconds without a pose: ``pose_silent`` is counted (once a
    silence) in ``executor``'s faults and ``warn`` says it.
    """

    def __init__(
        self,
        timeout: float,
        action: str,
        hold: float,
        executor: Executor,
        warn: Callable[[str], None],
    ) -> None:
        self.timeout, self.action, self.hold = timeout, action, hold
        self.executor, self.warn = executor, warn
        self.last: float | None = None
        #: when the pose stream fell silent (None while it speaks)
        self.silent_since: float | None = None

    def heard(self, now: float) -> None:
        """A pose at ``now``."""
        self.last = now
        if self.silent_since is not None:
            log.info("the pose stream speaks again after %.2f s", now - self.silent_since)
            self.silent_since = None

    def watch(self, now: float) -> None:
        """Count a pose stream that fell silent, once a silence (after the first pose)."""
        if self.last is None or self.silent_since is not None:
            return
        if now - self.last > self.timeout:
            self.silent_since = now
            self.executor.faults[Fault.POSE_SILENT.value] += 1
            self.warn(
                f"pose stream silent for {now - self.last:.2f} s (pose_timeout "
                f"{self.timeout:g} s): no guarantee; setpoints: {self.action}"
            )

    def streaming(self, now: float) -> bool:
        """Whether the setpoint stream goes on now (``stale_pose_action``)."""
        since = self.silent_since
        if since is None or self.action == "hold":
            return True
        return self.action == "hold_then_stop" and now - since < self.hold


def live_status(
    status: Status,
    now: float,
    executor: Executor,
    *,
    step_seconds: float,
    pose_silent: bool,
    detector_silent: bool,
) -> Status:
    """Decision ``status`` as it stands at ``now`` (module docstring); ``timed.live`` set.

    ``time_margin_s`` is the time assumption's step (``step_seconds``) less the time
    since the earliest instant the decision's observation can be of: negative, the
    target may have made more moves than the game allows, and no guarantee is claimed.
    """
    timed = status.timed
    assert timed is not None
    margin = None if math.isinf(step_seconds) else step_seconds - (now - timed.observed_since)
    why = [status.no_guarantee] if status.no_guarantee else []
    if executor.node is None and status.node is not None:
        why.append("evidence since the decision contradicts its belief")
    if margin is not None and margin < 0:
        why.append("time assumption lapsed")
    if pose_silent:
        why.append(Fault.POSE_SILENT.value)
    if detector_silent:
        why.append(Fault.DETECTOR_SILENT.value)
    level, message = status.level, status.message
    if why and status.guarantee:
        level = max(level, Level.ERROR if pose_silent else Level.WARN)
        message = ", ".join(m for m in (message, "no guarantee: " + "; ".join(why)) if m)
    return dataclasses.replace(
        status,
        guarantee=not why,
        no_guarantee="; ".join(why),
        longest_misses=executor.longest_misses,
        faults={f: executor.faults[f.value] for f in Fault},
        timed=dataclasses.replace(timed, time_margin_s=margin, live=True, said_at=now),
        level=level,
        message=message,
    )
