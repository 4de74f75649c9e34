"""The node suite in closed loop over real DDS: simulator and executor processes.

Strategies are synthesized once per session with the library; the nodes are started
from their installed executables, in lockstep, on this test's own domain.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from closed_loop import (
    Synthesized,
    run_closed_loop,
    sim_args,
    start_executor,
    synthesize_to,
)
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.duration import Duration

from ros_harness import PROBE_NAME, NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import detection_msg, pose_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.harness.observer import FROM, RunObserver
from surveillance_synth.check.verify import verify_strategy
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.solve.strategy import load_strategy

STEPS = 200


@pytest.fixture(scope="session")
def solved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Synthesized]:
    """The strategies and counterexamples the tests run (5x5 and case 1)."""
    out = tmp_path_factory.mktemp("synthesized")
    jobs = {
        "p5": ("paper5x5", "G p5", None),
        "gf2": ("paper5x5", "GF p2", None),
        "p2": ("paper5x5", "G p2", None),
        "case1": ("case1", "GF p1 & GF goal", "p7"),
    }
    made = {k: synthesize_to(w, s, q, out / f"{k}.json") for k, (w, s, q) in jobs.items()}
    for key in ("p2",):
        data = json.loads(made[key].path.read_text())
        assert data["realizable"] is False, key
        game = made[key].world.to_game()
        made[key].depth = ConcreteCounterexample.from_json(data, game).depth()
    return made


def policy_params(policy: str, solved: dict[str, Synthesized], world: str) -> dict[str, object]:
    """Simulator parameters for ``policy`` on ``world`` (replay: that world's counterexample)."""
    if policy == "goal":
        return {"goal_cells": [0] if world == "paper5x5" else [140]}
    if policy == "replay":
        return {"counterexample": solved["p2"].path}
    return {}


def check_run(obs: RunObserver, steps: int) -> dict[str, object]:
    """What holds for every run: every step decided, no illegal waypoint, exact ⊆ abstract."""
    summary = obs.summary()
    assert summary["steps"] == steps
    assert sorted(obs.executor) == list(range(steps + 1))
    assert summary["illegal_waypoints"] == 0
    assert summary["missed_waypoints"] == 0
    for k in range(1, steps + 1):
        assert obs.executor[k]["exact_in_abstract"] == "True", k
        assert obs.exact[k] <= obs.abstract[k], k
        assert len(obs.exact[k]) == int(obs.executor[k]["exact_size"])
    # the waypoint the executor chose at step k is where the simulator has the agent at k+1
    for k in range(1, steps):
        assert int(obs.sim[k + 1]["agent"]) == int(obs.executor[k]["waypoint"]), k
    return summary


@pytest.mark.parametrize("policy", ["random", "evasive", "goal", "replay"])
def test_g_p5_holds_on_the_5x5_world_against_every_policy(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    solved: dict[str, Synthesized],
    policy: str,
) -> None:
    s = solved["p5"]
    params = policy_params(policy, solved, "paper5x5")
    obs = run_closed_loop(
        launch, probe, s.world_path, s.path, STEPS, policy=policy, seed=3, **params
    )
    summary = check_run(obs, STEPS)
    assert summary["largest_exact_unknown"] <= 5
    assert summary["G p5"] is True and summary["spec_held"] is True
    assert all(int(obs.executor[k]["exact_unknown"]) <= 5 for k in range(STEPS + 1))
    assert summary["faults"] == 0
    print(f"5x5 G p5 vs {policy}: {summary}")


@pytest.mark.parametrize("policy", ["random", "evasive", "goal"])
def test_case1_liveness_recurs_against_every_policy(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    solved: dict[str, Synthesized],
    policy: str,
) -> None:
    s = solved["case1"]
    params = policy_params(policy, solved, "case1")
    obs = run_closed_loop(
        launch, probe, s.world_path, s.path, STEPS, policy=policy, seed=5, **params
    )
    summary = check_run(obs, STEPS)
    # Without assumptions the strategy's attractor ranks strictly fall between two
    # visits, so no strategy node repeats: a gap is at most the number of nodes.
    for atom in ("p1", "goal"):
        assert summary[f"GF {atom} visits"] >= 2, atom
        assert summary[f"GF {atom} longest gap"] <= s.nodes, atom
    assert summary["faults"] == 0
    print(f"case 1 GF p1 & GF goal vs {policy}: {summary}")


@pytest.mark.parametrize("agent", ["p5", "gf2"])
def test_the_g_p2_counterexample_beats_the_agent_in_the_steps_it_predicts(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    solved: dict[str, Synthesized],
    agent: str,
) -> None:
    cex = solved["p2"]
    assert cex.depth is not None and cex.depth >= 1
    s = solved[agent]
    steps = cex.depth + 5
    obs = run_closed_loop(
        launch, probe, s.world_path, s.path, steps, policy="replay", counterexample=cex.path
    )
    check_run(obs, steps)
    unknown = [int(obs.executor[k]["exact_unknown"]) for k in range(steps + 1)]
    first = next(k for k, u in enumerate(unknown) if u > 2)
    assert first <= cex.depth, (unknown, cex.depth)
    assert obs.sim[steps]["replay_deviations"] == "0"


def test_the_executor_killed_and_restarted_resynchronises(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    # Case 1's strategy (hundreds of nodes, an agent that may stay) leaves a restarted
    # executor many nodes to resynchronise to; the 5x5 one has 27, and some plays
    # (under load, with a long downtime) never offer one.
    s = solved["case1"]
    restarted_at: list[int] = []

    def kill_and_restart(obs: RunObserver, procs: list[NodeProcess]) -> None:
        probe.wait_for(lambda: obs.last_step >= 40, 60.0, what="step 40", watch=procs)
        procs[1].popen.send_signal(signal.SIGKILL)
        procs[1].popen.wait(10)
        restarted_at.append(obs.last_step)
        procs[1] = launch(
            "surveillance_synth",
            "executor_node",
            ros_args=["-p", f"strategy:={s.path}", "-r", "__node:=executor_again"],
        )
        probe.wait_for(
            lambda: any(
                i.node_name == "executor_again"
                for i in probe.node.get_publishers_info_by_topic(topics.EXECUTOR_STATUS)
            ),
            30.0,
            what="the restarted executor's status publisher",
            watch=procs,
        )
        # and until it has heard the simulator (discovery can take seconds under load)
        probe.wait_for(
            lambda: any(int(v["step"]) > restarted_at[0] for v in obs.executor_log),
            60.0,
            what="the restarted executor's first decision",
            watch=procs,
        )

    # An endless lockstep run (150 steps take well under a second, less than the
    # probe may lag behind), ended here 100 steps after the restarted executor spoke.
    obs = RunObserver(probe.node)
    first_executor = start_executor(launch, probe, s.path)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(
            s.world_path, max_steps=0, policy="random", seed=11, waypoint_timeout=0.2
        ),
    )
    procs = [sim, first_executor]
    kill_and_restart(obs, procs)
    back_at = max(int(v["step"]) for v in obs.executor_log)
    probe.wait_for(
        lambda: max(int(v["step"]) for v in obs.executor_log) >= back_at + 100,
        60.0,
        what="100 steps after the restart",
        watch=procs,
    )
    for proc in procs:
        stop_cleanly(proc)
    steps = max(k for k in obs.sim if k in obs.executor)
    killed = restarted_at[0]
    assert int(obs.sim[steps]["missed_waypoints"]) >= 1
    assert obs.sim[steps]["illegal_waypoints"] == "0"
    # the restarted executor's own statuses (the probe may hear the killed one's backlog
    # of steps past `killed` after it was killed)
    again = [v for v in obs.executor_log if v[FROM] == "executor_again"]
    assert all(int(v["step"]) > killed for v in again)
    assert again and int(again[-1]["resyncs"]) >= 1, "the restarted executor never resynchronised"
    # Until the simulator hears the new executor its waypoints are late (the agent
    # stays, a pose_off_command fault, another resync); the last resync is the one
    # that holds. It comes from the evidence the new executor heard: a sighting, or
    # (with case 1's large abstract beliefs) the hidden cells alone; from there on the
    # strategy is followed with exact ⊆ γ(abstract). (The probe may hear the new
    # executor only after its first statuses, so the step after the last resync is
    # where its resync counter reaches its final value.)
    final = int(again[-1]["resyncs"])
    first = next(int(v["step"]) for v in again if int(v["resyncs"]) == final)
    for v in again:
        if int(v["step"]) >= first:
            assert v["node"] != "", v
            assert v["exact_in_abstract"] == "True", v


def test_hostile_input_is_survived_and_counted(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    s = solved["p5"]
    geometry = GridGeometry(5, 5)
    pose_pub = probe.publisher(topics.AGENT_POSE, PoseStamped, qos.STEP)
    det_pub = probe.publisher(topics.DETECTION, PointStamped, qos.STEP)

    def attack(obs: RunObserver, procs: list[NodeProcess]) -> None:
        probe.wait_for(lambda: obs.last_step >= 20, 60.0, what="step 20", watch=procs)
        nan = pose_msg(geometry, 3, 21)
        nan.pose.position.x = math.nan
        off = pose_msg(geometry, 3, 21)
        off.pose.position.y = 99.0
        frame = detection_msg(geometry, 21, None)
        frame.header.frame_id = "odom"
        stale = pose_msg(geometry, 3, 2)
        stale_det = detection_msg(geometry, 2, None)
        for msg in (nan, off, stale):
            pose_pub.publish(msg)
        for msg in (frame, stale_det):
            det_pub.publish(msg)
        # (read before the flood: of a burst of one publisher the newest are read)
        probe.wait_for(
            lambda: any(int(v.get("input:malformed_detection", "0")) for v in obs.executor_log),
            30.0,
            what="the malformed detection counted",
            watch=procs,
        )
        for i in range(300):  # a flood of detections for steps long gone
            det_pub.publish(detection_msg(geometry, 1 + i % 15, 7))
        # a second publisher of waypoints: refused while it is there (only the executor
        # drives the run), then the run goes on
        way_pub = probe.publisher(topics.WAYPOINT, PoseStamped, qos.STEP)
        probe.wait_for(
            lambda: any(v["foreign_publishers"] for v in obs.sim_log[-5:]),
            30.0,
            what="the simulator to see the second publisher",
            watch=procs,
        )
        way_pub.publish(pose_msg(geometry, 12, obs.last_step))  # an obstacle cell
        probe.wait_for(
            lambda: int(obs.sim_log[-1]["foreign_waypoints"]) >= 1,
            30.0,
            what="the simulator to refuse the second publisher's waypoint",
            watch=procs,
        )
        probe.node.destroy_publisher(way_pub)

    # long enough that the attack at step 20 lands mid-run: lockstep runs hundreds of
    # steps a second, and the probe may lag behind the simulator
    steps = 600
    obs = run_closed_loop(
        launch,
        probe,
        s.world_path,
        s.path,
        steps,
        during=attack,
        policy="evasive",
        seed=2,
        # the probe is a source here: what it sends is read (a stranger's is not)
        executor_args=["-p", f"sources:=['sim_node', '{PROBE_NAME}']"],
    )
    final = obs.executor[steps]
    assert int(final["input:malformed_pose"]) >= 2
    assert int(final["input:malformed_detection"]) >= 1
    # the burst: stale pairs, exact repeats dropped before they are deserialized, and the
    # older messages of the burst (of one publisher the newest are read)
    repeats = int(final.get("input:dropped_repeated_detection", "0"))
    repeats += int(final.get("info:flood_detection", "0"))
    assert int(final["input:stale_step"]) + repeats >= 50
    sim_final = obs.sim[steps]
    assert int(sim_final["foreign_waypoints"]) >= 1 and sim_final["illegal_waypoints"] == "0"
    assert any(v["foreign_publishers"] == "/test_probe" for v in obs.sim_log)
    assert sim_final["foreign_publishers"] == ""
    if int(sim_final["missed_waypoints"]):
        # refused while the second publisher was there: the agent stayed, the executor
        # saw it off its command and went on
        assert int(final["fault:pose_off_command"]) >= 1
    assert obs.summary()["steps"] == steps
    # the attack landed mid-run: the counters rose before the last step
    assert any(v.get("input:malformed_pose", "0") != "0" for v in obs.executor_log[:-1])
    assert all(obs.executor[k]["exact_in_abstract"] == "True" for k in range(1, 20))


def test_a_forged_pair_from_the_future_does_not_stall_the_run(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    """Issue 12: a pose and detection stamped 90 steps ahead, the pose where the agent
    stands, used to make the executor skip ahead and ignore the next 90 real steps."""
    s = solved["p5"]
    geometry = GridGeometry(5, 5)
    pose_pub = probe.publisher(topics.AGENT_POSE, PoseStamped, qos.STEP)
    det_pub = probe.publisher(topics.DETECTION, PointStamped, qos.STEP)
    forged_at: list[int] = []

    def attack(obs: RunObserver, procs: list[NodeProcess]) -> None:
        probe.wait_for(lambda: obs.last_step >= 20, 60.0, what="step 20", watch=procs)
        k = obs.last_step
        where = int(obs.sim[k]["agent"])
        forged_at.append(k)
        pose_pub.publish(pose_msg(geometry, where, k + 90))
        det_pub.publish(detection_msg(geometry, k + 90, None))
        for pub in (pose_pub, det_pub):  # the executor's reader has the forged pair
            assert pub.get_subscription_count() >= 1, pub.topic_name
            assert pub.wait_for_all_acked(Duration(seconds=30)), pub.topic_name

    steps = 400
    obs = run_closed_loop(
        launch, probe, s.world_path, s.path, steps, during=attack, policy="random", seed=3
    )
    assert obs.summary()["steps"] == steps
    # every step was answered in time: the simulator never waited out a timeout
    assert obs.sim[steps]["missed_waypoints"] == "0", obs.sim[steps]
    final = obs.executor[steps]
    assert final["node"] != "" and final["exact_in_abstract"] == "True"
    assert forged_at and forged_at[0] < steps - 90


#: The flood (messages a second), from another process: about half the 22 000 a second
#: the red team sent, which passes on an idle machine but not always beside the rest of
#: the suite on two cores; the executor before this change missed steps at either rate.
FLOOD_RATE = 12_000
FLOOD = Path(__file__).with_name("flood.py")


@pytest.mark.parametrize(
    ("topic", "kind"), [(topics.AGENT_POSE, "stale"), (topics.DETECTION, "nan")]
)
def test_a_flood_of_ignored_messages_does_not_stall_the_run(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    *,
    solved: dict[str, Synthesized],
    node_env: dict[str, str],
    tmp_path: Path,
    topic: str,
    kind: str,
) -> None:
    """Issue 12: about 22 000 stale poses or NaN detections a second for 10 s made the
    executor miss genuine messages. Another process floods at that rate for 5 s mid-run.
    (Beyond about 45 000 a second on these machines the executor falls behind: the
    waypoints come late. Only DDS security keeps strangers off the topic.)

    The run has no end: it is judged 100 steps after the flood, so a loaded machine that
    is slow to start the flooding process cannot let the run end before the flood."""
    s = solved["p5"]
    obs = RunObserver(probe.node)
    executor = start_executor(launch, probe, s.path)
    # a message lost is a missed step whatever the timeout; a loaded CI machine can
    # delay one by seconds, which is not what this test is about
    params = sim_args(s.world_path, max_steps=0, policy="random", seed=5, waypoint_timeout=5.0)
    sim = launch("surveillance_sim", "sim_node", ros_args=params)
    procs = [sim, executor]
    probe.wait_for(lambda: obs.last_step >= 20, 60.0, what="step 20", watch=procs)
    out, err = tmp_path / "flood.out", tmp_path / "flood.err"
    with out.open("w") as stdout, err.open("w") as stderr:
        flood = subprocess.Popen(
            [sys.executable, str(FLOOD), f"/{topic}", kind, "5", str(FLOOD_RATE)],
            stdout=stdout,
            stderr=stderr,
            env=node_env,
        )
    try:
        probe.wait_for(lambda: flood.poll() is not None, 60.0, what="the flood", watch=procs)
    finally:
        if flood.poll() is None:
            flood.kill()
        flood.wait(10)
    assert flood.returncode == 0, err.read_text()[-2000:]
    sent = int(out.read_text().strip())
    after = obs.last_step + 100

    def judged() -> int | None:
        """The first step from ``after`` on that the probe heard from both nodes."""
        return next((k for k in sorted(obs.sim) if k >= after and k in obs.executor), None)

    probe.wait_for(lambda: judged() is not None, 120.0, what=f"step {after}", watch=procs)
    for proc in procs:
        stop_cleanly(proc)
    k = judged()
    assert k is not None
    print(f"flood of {sent} {kind} on {topic}: sim {obs.sim[k]} ex {obs.executor[k]}")
    assert sent >= FLOOD_RATE * 4
    assert obs.sim[k]["missed_waypoints"] == "0", obs.sim[k]
    final = obs.executor[k]
    what = "pose" if kind == "stale" else "detection"
    # a stranger's flood is dropped by its publisher's gid, unread (without gids: exact
    # repeats are dropped before they are deserialized); counted either way
    dropped = int(final.get(f"input:stranger_{what}", 0))
    dropped += int(final.get(f"input:dropped_repeated_{what}", 0))
    assert dropped > 1000, final


def test_identical_seeds_give_identical_runs(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    s = solved["case1"]
    runs = []
    for seed in (7, 7, 8):
        obs = run_closed_loop(launch, probe, s.world_path, s.path, 60, policy="random", seed=seed)
        runs.append({k: (v["agent"], v["target"], v["seen"]) for k, v in obs.sim.items()})
    # A loaded probe can miss a step's message (seen once: step 0); compare the steps
    # both runs were heard at, which must be nearly all of them.
    common = sorted(set(runs[0]) & set(runs[1]) & set(runs[2]))
    assert len(common) >= 55, common
    assert [runs[0][k] for k in common] == [runs[1][k] for k in common]
    assert [runs[0][k] for k in common] != [runs[2][k] for k in common]


def test_the_strategy_files_used_here_load(solved: dict[str, Synthesized]) -> None:
    """Each file the executors run loads as a strategy for its world's game and spec,
    and is a winning one there (the closed-loop runs check single plays only)."""
    for key in ("p5", "gf2", "case1"):
        s = solved[key]
        strategy = load_strategy(s.path)
        game = s.world.to_game()
        assert (strategy.spec, strategy.game.to_json()) == (s.spec, game.to_json()), key
        verdict = verify_strategy(game, strategy, parse_spec(s.spec))
        assert verdict.ok, (key, verdict.kind, verdict.message)
