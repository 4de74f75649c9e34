"""Attacks on the executor's honesty over real DDS, on a robot's clock (issue 29).

The simulator flies its drone in continuous time; proxies in the test process
(:mod:`attacks`) stand between its detector or pose stream and the executor as a faulty
drone would. In none of these runs may a status, a decision's or a live one, claim the
guarantee while the true target is outside the exact belief; each fault is counted under
its own name. The logic is tested in process (``test_timed_evidence.py``); this proves
the wiring: parameters, message types, the live status, the setpoint stream.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from attacks import (
    RAW_DETECTION,
    RAW_POSE,
    Claims,
    DetectorFault,
    DetectorProxy,
    PoseProxy,
    unsound_claims,
)
from closed_loop import WORLDS, synthesize_to
from geometry_msgs.msg import PoseStamped

from ros_harness import PROBE_NAME, NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.robot import stamp_seconds
from surveillance_msgs_py.status import from_status

#: The target's top speed (m/s) of every run here: a game step may take 5 s.
SPEED = 0.2
PAPER = GridGeometry(5, 5, 1.0)


@pytest.fixture(scope="module")
def paper_stay(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The paper's world with a target that may stay, and a strategy for ``G p5``."""
    folder = tmp_path_factory.mktemp("paper_stay")
    world = folder / "paper5x5_stay.yaml"
    world.write_text(
        (WORLDS / "paper5x5.yaml")
        .read_text()
        .replace("target: {speed: 1, may_stay: false}", "target: {speed: 1, may_stay: true}")
    )
    return world, synthesize_to(world, "G p5", None, folder / "s.json").path


def start(
    launch: Callable[..., NodeProcess],
    paper: tuple[Path, Path],
    *,
    remap: tuple[str, ...] = (),
    executor: tuple[str, ...] = (),
    seed: int = 5,
) -> tuple[NodeProcess, NodeProcess]:
    """The continuous simulator (3x real time, an evasive target) and the executor on its
    clock, following the simulator and the test's proxies (``sources``)."""
    world, strategy = paper
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=[
            "-p", f"world:={world}", "-p", "mode:=continuous", "-p", "policy:=evasive",
            "-p", "real_time_factor:=3.0", "-p", f"target_speed_mps:={SPEED}",
            "-p", f"seed:={seed}", *remap,
        ],
    )  # fmt: skip
    exe = launch(
        "surveillance_synth",
        "executor_node",
        ros_args=[
            "-p", f"strategy:={strategy}", "-p", f"world:={world}", "-p", "clock:=time",
            "-p", "use_sim_time:=true", "-p", f"target_max_speed:={SPEED}",
            "-p", "detection_timeout:=0.3", "-p", f"sources:=['sim_node', '{PROBE_NAME}']",
            *executor,
        ],
    )  # fmt: skip
    return sim, exe


def run_until(
    probe: TopicProbe, claims: Claims, decisions: int, procs: list[NodeProcess]
) -> dict[str, str]:
    """Spin until ``decisions`` decisions were heard; the last decision's values."""
    probe.wait_for(
        lambda: min(len(claims.statuses), len(claims.beliefs)) >= decisions,
        180.0,
        what=f"{decisions} decisions",
        watch=procs,
    )
    for proc in procs:
        stop_cleanly(proc)
    return claims.decisions()[-1]


def assert_sound(claims: Claims, least_checked: int = 5) -> None:
    bad, checked = unsound_claims(claims, PAPER)
    assert not bad, bad
    assert checked >= least_checked or not any(
        v["guarantee"] == "True" for v in claims.decisions()[1:]
    ), checked


def test_a_detector_clock_five_seconds_behind_is_refused_and_claims_nothing_from_it(
    launch: Callable[..., NodeProcess], probe: TopicProbe, paper_stay: tuple[Path, Path]
) -> None:
    claims = Claims.heard_by(probe)
    proxy = DetectorProxy(probe, DetectorFault(offset=-5.0))
    sim, exe = start(launch, paper_stay, remap=("-r", f"{topics.DETECTION}:={RAW_DETECTION}"))
    probe.wait_for(lambda: proxy.sent >= 5, 180.0, what="5 detections", watch=[sim, exe])
    last = run_until(probe, claims, len(claims.statuses) + 10, [exe, sim])
    assert int(last["input:detection_off_clock"]) >= 5, last
    assert int(last["fault:detection_off_clock"]) >= 1, last
    assert_sound(claims, least_checked=0)


@pytest.mark.parametrize("frames", [True, False], ids=["pose_array", "point"])
def test_detections_held_back_twelve_seconds_claim_nothing_wrong(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    paper_stay: tuple[Path, Path],
    *,
    frames: bool,
) -> None:
    """A frame detector whose frames come 12 s late is silent to the executor: its steps
    tell nothing. A silent (point) detector's silence cannot show it: its late detections
    are refused and repair the belief; from the first one on nothing wrong is claimed."""
    claims = Claims.heard_by(probe)
    proxy = DetectorProxy(probe, DetectorFault(delay=12.0, frames=frames))
    kind = ("-p", "detection_type:=pose_array") if frames else ()
    sim, exe = start(
        launch, paper_stay, remap=("-r", f"{topics.DETECTION}:={RAW_DETECTION}"), executor=kind
    )
    probe.wait_for(lambda: proxy.sent >= 3, 180.0, what="3 late detections", watch=[sim, exe])
    last = run_until(probe, claims, len(claims.statuses) + 10, [exe, sim])
    assert int(last["input:detection_off_clock"]) >= 1, last
    if frames:
        assert int(last["fault:detector_silent"]) >= 1, last
        assert_sound(claims, least_checked=0)
    else:
        assert int(last["fault:detection_late"]) >= 1, last
        first = next(
            i
            for i, v in enumerate(claims.decisions())
            if int(v["fault:detection_late"]) or int(v["fault:detection_off_clock"])
        )
        later = Claims(claims.statuses[first:], claims.beliefs[first:], [], claims.truth)
        assert_sound(later, least_checked=0)


def test_a_frame_detector_slower_than_the_timeout_is_waited_for(
    launch: Callable[..., NodeProcess], probe: TopicProbe, paper_stay: tuple[Path, Path]
) -> None:
    """0.6 s of latency (and the frame's own 0.5 s) against detection_timeout 0.3 s: a
    frame detector's "not seen" is an empty frame, however late, so nothing wrong is
    claimed; the target is seen."""
    claims = Claims.heard_by(probe)
    proxy = DetectorProxy(probe, DetectorFault(delay=0.6, frames=True))
    sim, exe = start(
        launch,
        paper_stay,
        # (a random target: it is seen now and then, which an evasive one may avoid)
        remap=("-r", f"{topics.DETECTION}:={RAW_DETECTION}", "-p", "policy:=random"),
        # (its frames come about 1.1 s after their instant: within the clock's allowance)
        executor=(
            "-p", "detection_type:=pose_array", "-p", "detector_timeout:=3.0",
            "-p", "max_clock_offset:=3.0",
        ),
    )  # fmt: skip
    run_until(probe, claims, 30, [exe, sim])
    assert proxy.first_sent is not None
    # (before the first frames came, the detector was rightly silent)
    after = [v for v in claims.decisions() if float(v["observed_since"]) > proxy.first_sent]
    assert len(after) >= 20
    assert not [v["step"] for v in after if "detector_silent" in v["no_guarantee"]]
    assert_sound(claims)
    assert proxy.sightings and any(int(v["exact_size"]) == 1 for v in after)


def test_a_frame_detector_that_dies_is_silent_and_the_belief_keeps_the_truth(
    launch: Callable[..., NodeProcess], probe: TopicProbe, paper_stay: tuple[Path, Path]
) -> None:
    claims = Claims.heard_by(probe)
    DetectorProxy(probe, DetectorFault(frames=True, dies_at=25.0))
    sim, exe = start(
        launch,
        paper_stay,
        remap=("-r", f"{topics.DETECTION}:={RAW_DETECTION}"),
        executor=("-p", "detection_type:=pose_array", "-p", "detector_timeout:=1.0"),
    )
    probe.wait_for(
        lambda: any(
            "detector_silent" in v["no_guarantee"] and float(v["said_at"]) > 26.5
            for v in map(from_status, claims.live[-5:])
        ),
        180.0,
        what="a live status saying the detector is silent",
        watch=[sim, exe],
    )
    last = run_until(probe, claims, len(claims.statuses) + 5, [exe, sim])
    assert int(last["fault:detector_silent"]) >= 1, last
    assert_sound(claims)
    dead = [v for v in claims.decisions() if float(v["observed_since"]) > 27.0]
    assert dead and not any(v["guarantee"] == "True" for v in dead), dead[:2]


@pytest.mark.parametrize("action", ["hold", "stop", "hold_then_stop"])
def test_a_pose_stream_cut_for_five_seconds_withdraws_the_guarantee(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    paper_stay: tuple[Path, Path],
    action: str,
) -> None:
    """No pose from 20 s to 25 s: within pose_timeout the live status claims nothing and
    /diagnostics says pose_silent as an error; the setpoints go on ('hold'), stop
    ('stop'), or stop after stale_pose_hold ('hold_then_stop')."""
    claims = Claims.heard_by(probe)
    goals = probe.subscribe(topics.WAYPOINT, PoseStamped, qos.STEP)
    PoseProxy(probe, cut=(20.0, 25.0))
    sim, exe = start(
        launch,
        paper_stay,
        remap=("-r", f"{topics.AGENT_POSE}:={RAW_POSE}"),
        executor=(
            "-p", "setpoint_rate_hz:=10.0", "-p", "pose_timeout:=0.5",
            "-p", f"stale_pose_action:={action}", "-p", "stale_pose_hold:=2.0",
            "-p", "status_rate_hz:=5.0",
        ),
    )  # fmt: skip
    probe.wait_for(
        lambda: bool(claims.statuses) and float(claims.decisions()[-1]["observed_since"]) > 27.0,
        180.0,
        what="a decision after the cut",
        watch=[sim, exe],
    )
    stop_cleanly(exe)
    stop_cleanly(sim)
    silent = [v for v in map(from_status, claims.live) if "pose_silent" in v["no_guarantee"]]
    assert silent and all(v["guarantee"] == "False" for v in silent)
    during = [v for v in map(from_status, claims.live) if 20.6 <= float(v["said_at"]) <= 25.0]
    assert during and not any(v["guarantee"] == "True" for v in during), during[:2]
    assert int(claims.decisions()[-1]["fault:pose_silent"]) >= 1
    sent = sorted(stamp_seconds(g.header.stamp) for g in goals)
    in_cut = [t for t in sent if 20.6 < t < 25.0]
    late_cut = [t for t in sent if 23.0 < t < 25.0]
    if action == "hold":
        assert len(late_cut) >= 10, late_cut
    elif action == "stop":
        assert not in_cut, in_cut
    else:
        assert in_cut and not late_cut, (in_cut, late_cut)
    assert_sound(claims)


FORGER = Path(__file__).with_name("forger.py")


def run_forger(
    probe: TopicProbe,
    node_env: dict[str, str],
    tmp_path: Path,
    argv: list[str],
    watch: list[NodeProcess],
) -> int:
    """Run ``test/forger.py argv`` to its end beside the run; the messages it sent."""
    out = tmp_path / "forger.out"
    with out.open("w") as stdout:
        forger = subprocess.Popen(
            [sys.executable, str(FORGER), *argv],
            stdout=stdout,
            stderr=subprocess.STDOUT,
            env=node_env,
        )
    try:
        probe.wait_for(lambda: forger.poll() is not None, 90.0, what="the forger", watch=watch)
    finally:
        if forger.poll() is None:
            forger.kill()
        forger.wait(10)
    assert forger.returncode == 0, out.read_text()[-2000:]
    return int(out.read_text().split()[-1])


@pytest.mark.parametrize(
    ("kind", "cells", "rate"),
    [
        ("detection", "0", 10),
        ("detection", "0,1", 1000),
        ("pose", "0", 20),
        ("detection", "12", 1000),
    ],
    ids=["detections_10Hz", "in_view_flood_1kHz", "poses", "junk_flood_1kHz"],
)
def test_a_stranger_on_the_inputs_is_dropped_unread_and_named(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    paper_stay: tuple[Path, Path],
    node_env: dict[str, str],
    tmp_path: Path,
    *,
    kind: str,
    cells: str,
    rate: int,
) -> None:
    """A node not in ``sources`` publishes forged detections (10 Hz, a 1 kHz flood in
    view, junk on an obstacle at 1 kHz) or poses, stamped with the run's clock: every one
    is dropped before it is read, counted and named; the drone's own loop goes on, and
    nothing wrong is claimed."""
    claims = Claims.heard_by(probe)
    sim, exe = start(launch, paper_stay)
    probe.wait_for(lambda: len(claims.statuses) >= 3, 120.0, what="3 decisions", watch=[sim, exe])
    before = len(claims.statuses)
    sent = run_forger(probe, node_env, tmp_path, [kind, cells, str(rate), "15"], [sim, exe])
    during = len(claims.statuses) - before
    last = run_until(probe, claims, len(claims.statuses) + 2, [exe, sim])
    assert during >= 5, during  # the drone's own loop went on through it
    assert int(last[f"input:stranger_{kind}"]) >= sent // 2, (sent, last)
    assert "/forger" in last["foreign_sources"].split(), last["foreign_sources"]
    assert_sound(claims)


@pytest.fixture(scope="module")
def misses_stay(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The paper's world with a staying target and a detector that may miss the target
    twice in a row (``sensor.misses: 2``), and a strategy for its K* (``G p15``)."""
    folder = tmp_path_factory.mktemp("misses_stay")
    world = folder / "paper5x5_misses.yaml"
    world.write_text(
        (WORLDS / "paper5x5.yaml")
        .read_text()
        .replace("target: {speed: 1, may_stay: false}", "target: {speed: 1, may_stay: true}")
        .replace("sensor: {range: null}", "sensor: {range: null, misses: 2}")
    )
    return world, synthesize_to(world, "G p15", None, folder / "s.json").path


MISSES = (
    "-p", "miss_episode_probability:=0.3", "-p", "miss_episode_seconds:=0.5",
)  # fmt: skip


@pytest.mark.parametrize("policy", ["random", "evasive"])
def test_a_detector_that_misses_within_the_worlds_budget_keeps_the_guarantee_honest(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    misses_stay: tuple[Path, Path],
    policy: str,
) -> None:
    """Blind for 0.5 s with probability 0.3 each time the target changes cell: at most
    two "not seen" windows (0.3 s each) in a row are wrong, which the world's misses
    allow. The executor's belief over (cell, misses) keeps the truth; the grids are per
    cell; nothing is claimed wrong."""
    claims = Claims.heard_by(probe)
    world, strategy = misses_stay
    sim, exe = start(launch, (world, strategy), remap=(*MISSES, "-p", f"policy:={policy}"))
    last = run_until(probe, claims, 40, [exe, sim])
    assert_sound(claims)
    assert int(last["fault:detection_outside_belief"]) == 0, last
    assert any(v["guarantee"] == "True" for v in claims.decisions()[1:])


def test_misses_beyond_the_worlds_budget_are_found_at_a_sighting_and_counted(
    launch: Callable[..., NodeProcess], probe: TopicProbe, paper_stay: tuple[Path, Path]
) -> None:
    """A world whose detector never misses, flown with a detector blind for 3 s now and
    then: a sighting the belief cannot explain shows the assumption broke; it is counted
    (``detection_outside_belief``, ``assumption_breaks``) and the belief restarts there."""
    claims = Claims.heard_by(probe)
    blind = ("-p", "miss_episode_probability:=0.5", "-p", "miss_episode_seconds:=3.0")
    sim, exe = start(launch, paper_stay, remap=(*blind, "-p", "policy:=random"), seed=3)
    probe.wait_for(
        lambda: (
            bool(claims.statuses)
            and int(claims.decisions()[-1]["fault:detection_outside_belief"]) >= 1
        ),
        240.0,
        what="a sighting outside the belief",
        watch=[sim, exe],
    )
    last = run_until(probe, claims, len(claims.statuses) + 1, [exe, sim])
    assert int(last["assumption_breaks"]) >= 1, last
    broke = next(v for v in claims.decisions() if int(v["fault:detection_outside_belief"]))
    assert broke["guarantee"] == "False" and broke["exact_size"] == "1", broke


def test_a_strangers_setpoints_make_the_executor_say_so(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    paper_stay: tuple[Path, Path],
    node_env: dict[str, str],
    tmp_path: Path,
) -> None:
    """A node publishing setpoints on the executor's own waypoint topic: the executor
    names it on /diagnostics and its console (an error: the robot may follow it), counts
    it, and its own loop goes on (its goals streamed: the simulator takes none while a
    stranger publishes there, and takes them again after)."""
    claims = Claims.heard_by(probe)
    sim, exe = start(launch, paper_stay, executor=("-p", "setpoint_rate_hz:=5.0"))
    probe.wait_for(lambda: len(claims.statuses) >= 3, 120.0, what="3 decisions", watch=[sim, exe])
    before = len(claims.statuses)
    run_forger(probe, node_env, tmp_path, ["setpoint", "0", "50", "8"], [sim, exe])
    probe.wait_for(
        lambda: len(claims.statuses) >= before + 3, 120.0, what="3 decisions more", watch=[sim, exe]
    )
    # a decision after the rival watch's tick counts it (on a busy machine the three
    # decisions may all come before it: CI, stop 36)
    probe.wait_for(
        lambda: "input:waypoint_rival_seconds" in claims.decisions()[-1],
        60.0,
        what="a decision counting the rival",
        watch=[sim, exe],
    )
    stop_cleanly(exe)
    stop_cleanly(sim)
    assert "another node publishes on /surveillance/agent/waypoint: /forger" in exe.output()
    assert int(claims.decisions()[-1]["input:waypoint_rival_seconds"]) >= 1
