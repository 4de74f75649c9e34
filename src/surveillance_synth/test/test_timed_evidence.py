"""What a robot's evidence may get wrong, on time and without ROS (issue 29).

A :class:`~surveillance_synth.runtime.timed_run.TimedRun` on the paper's 5x5 world (a
target that may stay, ``G p5``) is fed poses, detections, frames and clock ticks as a
drone's interfaces would give them, wrong in one way each: a sighting the belief cannot
explain, a frame detector that falls silent, a detection off the clock or late, a
detector slower than its timeout, a pose stream that stops. Each is counted under its
own name, and no status claims the guarantee on a belief that may have lost the truth.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import pytest

from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.world_file import World, load_world
from surveillance_synth.model import bitset
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.runtime.status import Fault, Level, Status
from surveillance_synth.runtime.strategy_run import RunConfig, StrategyRun
from surveillance_synth.runtime.timed_run import Position, TimedConfig, TimedOutput, TimedRun
from surveillance_synth.runtime.timed_steps import Detector
from surveillance_synth.runtime.world_params import world_geometry
from surveillance_synth.solve.strategy import Strategy

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth/worlds"
#: the target's top speed, m/s: a game step may take 5 s on 1 m cells
SPEED = 0.2


@functools.cache
def paper() -> tuple[World, Strategy]:
    """The paper's world with a staying target, and a strategy for ``G p5`` on it."""
    world = load_world(WORLDS / "paper5x5.yaml")
    world.grid = dataclasses.replace(world.grid, target_may_stay=True)
    result = synthesize(world.to_game(), parse_spec("G p5"))
    assert result.strategy is not None
    return world, result.strategy


def timed(**config: object) -> TimedRun:
    """A run on the paper's world, placed, with ``config`` over the defaults."""
    world, strategy = paper()
    run = StrategyRun(strategy, RunConfig(recovery_seconds=0.0), world)
    run.place(world_geometry(world, "map"), "paper5x5.yaml")
    settings = {"target_max_speed": SPEED, "detection_timeout": 0.3, **config}
    return TimedRun(run, TimedConfig(**settings))  # type: ignore[arg-type]


def at(run: TimedRun, cell: int) -> Position:
    assert run.run.geometry is not None
    return Position("map", *run.run.geometry.centre(cell))


def start(run: TimedRun, now: float = 0.0) -> TimedOutput:
    """The first pose at the agent's initial cell: step 0's decision."""
    first = run.pose(now, at(run, run.run.agent_cells[run.run.executor.game.agent_initial]))
    assert len(first) == 1 and first[0].output.status.guarantee
    return first[0]


def arrive(run: TimedRun, now: float) -> float:
    """The agent at the last decision's goal by ``now``: when its window opened.

    A decision that keeps the agent where it is opens the window at once.
    """
    assert run.last is not None
    if run.steps.at is None:
        assert run.pose(now, at(run, run.last.goal.cell)) == []
    assert run.steps.at is not None
    return run.steps.arrived


def in_view(run: TimedRun, *, inside: bool) -> int:
    """A cell the agent sees from the open window, in the belief's reach or not."""
    steps, ex = run.steps, run.run.executor
    assert steps.at is not None
    reach = ex.model.post(ex.exact)
    for t in bitset.members(ex.game.visible[steps.at]):
        if bool(reach >> t & 1) == inside:
            return run.run.cells[t]
    raise AssertionError(f"no cell in view from {steps.at} {'in' if inside else 'out of'} reach")


def status(out: list[TimedOutput]) -> Status:
    assert len(out) == 1, out
    return out[0].output.status


def test_a_sighting_outside_the_belief_is_a_fault_and_restarts_the_belief() -> None:
    run = timed()
    start(run)
    t0 = arrive(run, 1.0)
    cell = in_view(run, inside=False)
    s = status(run.detection(t0 + 0.1, at(run, cell), t0 + 0.05))
    assert s.faults[Fault.DETECTION_OUTSIDE_BELIEF] == 1 and s.assumption_breaks == 1
    assert not s.guarantee and "detection_outside_belief" in s.no_guarantee
    assert run.run.executor.exact == 1 << run.run.location[cell]
    assert "input:detection_unreachable" not in run.refused_counts()


def test_a_frame_detector_decides_not_seen_on_an_empty_frame_and_nothing_on_silence() -> None:
    run = timed(detector=Detector(frames=True, silent_after=0.8))
    start(run)
    t0 = arrive(run, 1.0)
    s = status(run.frame(t0 + 0.05, [], t0 + 0.02, "map"))  # evidence at once: no timeout
    assert s.guarantee and s.timed is not None and s.timed.observed_at == pytest.approx(t0 + 0.02)
    assert run.last is not None
    ex = run.run.executor
    assert not ex.exact & ex.game.visible[run.last.output.decision.agent]
    # the next window: no frame at all for detector_timeout
    t1 = arrive(run, t0 + 1.0)
    before = ex.exact
    assert run.tick(t1 + 0.5) == []  # silent for less than detector_timeout: undecided
    live = run.live(t1 + 0.5)
    assert live is not None and not live.guarantee
    assert Fault.DETECTOR_SILENT.value in live.no_guarantee
    s = status(run.tick(t1 + 0.81))
    assert s.faults[Fault.DETECTOR_SILENT] == 1 and not s.guarantee
    # the step told nothing: every cell the target can reach is kept, the view too
    assert ex.exact & ex.model.post(before) == ex.model.post(before)


def test_confirmation_needs_a_world_whose_detector_may_miss() -> None:
    with pytest.raises(InputError, match=r"^confirm_frames: 2 frames .*\(sensor\.misses: 0\)"):
        timed(detector=Detector(confirm=2))


def test_a_detection_off_the_clock_is_refused_and_its_step_tells_nothing() -> None:
    run = timed(max_clock_offset=1.0)
    start(run, 10.0)
    t0 = arrive(run, 11.0)
    ex = run.run.executor
    before = ex.exact
    cell = in_view(run, inside=True)
    assert run.detection(t0 + 0.1, at(run, cell), t0 - 4.9) == []  # a clock 5 s behind
    assert run.refused_counts()["input:detection_off_clock"] == 1
    s = status(run.tick(t0 + 0.31))
    assert not s.guarantee and s.faults[Fault.DETECTION_OFF_CLOCK] == 1
    assert ex.exact & ex.model.post(before) == ex.model.post(before)  # nothing ruled out


def test_a_detection_held_back_past_its_not_seen_decision_repairs_the_belief() -> None:
    run = timed(max_clock_offset=1.0)
    start(run)
    t0 = arrive(run, 1.0)
    ex = run.run.executor
    seen = in_view(run, inside=True)  # where the target really was
    d = status(run.tick(t0 + 0.31))  # decided "not seen": the detection is held back
    assert d.guarantee and not ex.exact >> run.run.location[seen] & 1
    assert run.detection(t0 + 12.2, at(run, seen), t0 + 0.2) == []  # 12 s late
    assert ex.faults[Fault.DETECTION_LATE] == 1 and ex.exact >> run.run.location[seen] & 1
    live = run.live(t0 + 12.2)
    assert live is not None and not live.guarantee


def test_a_detector_slower_than_its_timeout_is_said_and_then_waited_for() -> None:
    warned: list[str] = []
    run = timed()
    run.warn = warned.append
    start(run)
    t0 = arrive(run, 1.0)
    ex = run.run.executor
    seen = in_view(run, inside=True)
    assert status(run.tick(t0 + 0.31)).guarantee  # "not seen": wrong, the detector is slow
    assert run.detection(t0 + 0.65, at(run, seen), t0 + 0.05) == []  # 0.6 s of latency
    assert ex.faults[Fault.DETECTION_LATE] == 1 and ex.exact >> run.run.location[seen] & 1
    assert any("latency 0.600 s exceeds detection_timeout 0.3" in w for w in warned)
    assert run.steps.timeout == pytest.approx(0.62)
    # from now on "not seen" waits for the detector's latency
    t1 = arrive(run, t0 + 1.0)
    assert run.tick(t1 + 0.5) == []
    assert status(run.tick(t1 + 0.63)).timed is not None


@pytest.mark.parametrize(
    ("action", "streams"),
    [("hold", (True, True)), ("stop", (False, False)), ("hold_then_stop", (True, False))],
)
def test_a_silent_pose_stream_withdraws_the_guarantee_and_may_stop_the_setpoints(
    action: str, streams: tuple[bool, bool]
) -> None:
    run = timed(pose_timeout=0.5, stale_pose_action=action, stale_pose_hold=2.0)
    start(run)
    t0 = arrive(run, 1.0)
    run.pose(t0 + 0.2, at(run, run.last.goal.cell if run.last else 0))
    status(run.tick(t0 + 0.31))
    assert run.streaming(t0 + 0.4)
    live = run.live(t0 + 0.4)
    assert live is not None and live.guarantee
    run.tick(t0 + 1.0)  # the last pose was at t0 + 0.2
    assert run.run.executor.faults[Fault.POSE_SILENT] == 1
    live = run.live(t0 + 1.0)
    assert live is not None and not live.guarantee and live.level == Level.ERROR
    assert Fault.POSE_SILENT.value in live.no_guarantee and live.timed is not None
    assert live.timed.live
    assert (run.streaming(t0 + 1.1), run.streaming(t0 + 3.5)) == streams


def test_the_live_margin_goes_negative_once_the_time_assumption_lapses() -> None:
    run = timed(pose_timeout=100.0)
    start(run)
    t0 = arrive(run, 1.0)
    s = status(run.tick(t0 + 0.31))
    assert s.timed is not None
    allowed = run.steps.assumption.step_seconds  # 5 s on 1 m cells at 0.2 m/s
    live = run.live(s.timed.observed_since + allowed - 0.1)
    assert live is not None and live.guarantee and live.timed is not None
    assert live.timed.time_margin_s == pytest.approx(0.1, abs=1e-6)
    live = run.live(s.timed.observed_since + allowed + 0.1)
    assert live is not None and not live.guarantee and live.timed is not None
    assert live.timed.time_margin_s is not None and live.timed.time_margin_s < 0
    assert "time assumption lapsed" in live.no_guarantee


@functools.cache
def missing_paper() -> tuple[World, Strategy]:
    """The paper's world with a staying target and a detector that may miss once in a
    row, and a strategy for its K* (12, bench/detector.md)."""
    world = load_world(WORLDS / "paper5x5.yaml")
    world.grid = dataclasses.replace(world.grid, target_may_stay=True, sensor_misses=1)
    result = synthesize(world.to_game(), parse_spec("G p12"))
    assert result.strategy is not None
    return world, result.strategy


def test_a_sighting_counts_only_once_confirmed_and_an_unconfirmed_one_is_a_miss() -> None:
    """``confirm_frames:=2`` on a world whose detector may miss: one detection in a step
    is no sighting (the step decides "not seen", a miss the world allows, and the belief
    keeps the cell's missed copy); two of one cell are."""
    world, strategy = missing_paper()
    run = StrategyRun(strategy, RunConfig(recovery_seconds=0.0), world)
    run.place(world_geometry(world, "map"), "paper5x5.yaml")
    config = TimedConfig(
        target_max_speed=SPEED, detection_timeout=0.3, detector=Detector(confirm=2)
    )
    timed_run = TimedRun(run, config)
    start(timed_run)
    t0 = arrive(timed_run, 1.0)
    cell = in_view(timed_run, inside=True)
    ex = run.executor
    assert timed_run.detection(t0 + 0.05, at(timed_run, cell), t0 + 0.02) == []  # one frame
    s = status(timed_run.tick(t0 + 0.31))  # unconfirmed: "not seen"
    assert s.guarantee and s.timed is not None and s.timed.observed_at == pytest.approx(t0 + 0.31)
    assert cell in run.cells_of(ex.exact)  # the target may be there, missed once
    assert not ex.exact >> run.location[cell] & 1  # (not its copy without a miss)
    t1 = arrive(timed_run, t0 + 1.0)
    seen = in_view(timed_run, inside=True)
    assert timed_run.detection(t1 + 0.05, at(timed_run, seen), t1 + 0.02) == []
    s = status(timed_run.detection(t1 + 0.15, at(timed_run, seen), t1 + 0.12))  # confirmed
    assert s.exact_size == 1 and run.cells_of(ex.exact) == [seen]
