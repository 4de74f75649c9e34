"""Findings of a red-team pass on the running nodes (issue 19), each over real DDS.

A reset early in a run, a second simulator on the same world, and an executor stalled
while the simulator repeats its initial state: the run goes on, what is foreign is
named, and a clean run counts no input error.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable

import pytest
from closed_loop import (
    Synthesized,
    example_map,
    run_closed_loop,
    sim_args,
    start_executor,
    synthesize_to,
)
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from std_srvs.srv import Trigger

from ros_harness import NodeProcess, TopicProbe, stop_cleanly
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import detection_msg, pose_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.status import from_status
from surveillance_sim.harness.observer import RunObserver
from surveillance_synth.formats.nav2_map import import_map
from surveillance_synth.formats.world_dump import dump_world


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Synthesized]:
    out = tmp_path_factory.mktemp("red_team")
    # a user's own map: the example flat's Nav2 map imported at 0.5 m (82 cells, K* = 7)
    map_yaml, overlay = example_map().write_example(out / "maps")
    flat, _ = import_map(map_yaml, overlay, 0.5)
    flat_path = out / "flat.yaml"
    flat_path.write_text(dump_world(flat))
    return {
        "p5": synthesize_to("paper5x5", "G p5", None, out / "p5.json"),
        "case1": synthesize_to("case1", "GF p1 & GF goal", "p7", out / "case1.json"),
        "flat": synthesize_to(flat_path, "G p10", None, out / "flat.json"),
    }


def _reset(probe: TopicProbe) -> None:
    client = probe.node.create_client(Trigger, topics.SIM_RESET)
    probe.wait_for(client.service_is_ready, 20.0, what="the reset service")
    future = client.call_async(Trigger.Request())
    probe.wait_for(future.done, 20.0, what="the reset's answer")
    result = future.result()
    assert result is not None and result.success
    probe.node.destroy_client(client)


def test_a_reset_early_in_a_run_starts_a_new_run(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    """A reset at step 34 used to leave the simulator repeating step 0 for good: its step 0
    repeated the first one byte for byte, and the executor dropped it as a repeat."""
    s = solved["p5"]
    # far more steps than the probe may lag behind a fast lockstep run: the reset comes
    # while the first run is still going (at 120 steps it could come after the end)
    steps = 2000

    def reset_at_34(obs: RunObserver, procs: list[NodeProcess]) -> None:
        probe.wait_for(lambda: obs.last_step >= 34, 60.0, what="step 34", watch=procs)
        _reset(probe)

    obs = run_closed_loop(launch, probe, s.world_path, s.path, steps, during=reset_at_34)
    final = obs.executor[steps]
    assert int(final["info:new_runs"]) >= 1, final
    assert int(obs.sim[steps]["resets"]) == 1
    assert obs.sim[steps]["missed_waypoints"] == "0", obs.sim[steps]
    # every decision the probe heard (in a fast run it may miss some of 2 000)
    heard = [v for k, v in obs.executor.items() if k >= 1]
    assert heard and all(v["exact_in_abstract"] == "True" for v in heard)


def refused(v: dict[str, str]) -> bool:
    """Whether an executor status counts a stranger's messages dropped unread (by their
    publisher's gid) or, where gids are not to be had, its new run refused."""
    return int(v.get("input:stranger_pose", "0")) + int(v.get("input:refused_new_run", "0")) > 0


def test_a_second_simulator_is_named_and_not_followed(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    """A second sim_node on the same world (another node name) used to start a "new run"
    in the executor, which then followed the impostor: now its messages are dropped
    before they are read (or, without gids, its new run is refused), and it is named."""
    s = solved["p5"]
    steps = 1200  # 30 s at 40 Hz: the impostor is up and refused long before the end
    impostor: list[NodeProcess] = []

    def second_sim(obs: RunObserver, procs: list[NodeProcess]) -> None:
        probe.wait_for(lambda: obs.last_step >= 20, 60.0, what="step 20", watch=procs)
        impostor.append(
            launch(
                "surveillance_sim",
                "sim_node",
                ros_args=[*sim_args(s.world_path, wait_subscribers=0), "-r", "__node:=impostor"],
            )
        )
        probe.wait_for(
            lambda: any(
                "/impostor" in v.get("foreign_sources", "") and refused(v) for v in obs.executor_log
            ),
            30.0,
            what="the executor to name the impostor and drop its messages",
            watch=[*procs, *impostor],
        )

    # at a rate, so the run is still going when the impostor is up (lockstep would be over)
    obs = run_closed_loop(
        launch, probe, s.world_path, s.path, steps, during=second_sim, mode="rate", rate_hz=40
    )
    final = obs.executor[steps]
    assert refused(final), final
    # the genuine run went on to its end, followed: its waypoints came for its steps
    # (the hijacked run had 1 093 stale ones in 1 100; at 40 Hz a busy machine makes a
    # waypoint late now and then)
    assert int(obs.sim[steps]["stale_waypoints"]) <= steps // 20, obs.sim[steps]
    assert int(obs.sim[steps]["missed_waypoints"]) <= steps // 20, obs.sim[steps]
    assert any("/impostor" in v["other_publishers"] for v in obs.sim_log)
    assert int(final.get("info:new_runs", "0")) == 0
    claimed = [v for k, v in obs.executor.items() if k >= 1 and v["guarantee"] == "True"]
    assert claimed and all(v["exact_in_abstract"] == "True" for v in claimed)
    stop_cleanly(impostor[0])


def test_a_clean_run_with_a_stalled_executor_counts_no_input_error(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized]
) -> None:
    """The executor stopped for 5 s while the simulator repeats step 0: the queued copies
    come as one burst, and what a healthy run does is information, not an input error."""
    s = solved["case1"]
    steps = 80

    def stall(procs: list[NodeProcess]) -> None:
        procs[0].popen.send_signal(signal.SIGSTOP)

    def resume(obs: RunObserver, procs: list[NodeProcess]) -> None:
        time.sleep(5.0)  # the simulator repeats step 0 every waypoint_timeout meanwhile
        procs[1].popen.send_signal(signal.SIGCONT)

    obs = run_closed_loop(
        launch,
        probe,
        s.world_path,
        s.path,
        steps,
        before_sim=stall,
        during=resume,
        policy="goal",
        goal_cells=[1],
    )
    final = obs.executor[steps]
    errors = {k: v for k, v in final.items() if k.startswith("input:") and int(v)}
    assert errors == {}, errors
    assert obs.summary()["input_errors"] == 0
    assert all(int(v) == 0 for k, v in final.items() if k.startswith("fault:")), final


@pytest.mark.parametrize("what", ["detection", "pose"])
def test_pre_empted_forged_evidence_breaks_no_guarantee_the_status_claims(
    launch: Callable[..., NodeProcess], probe: TopicProbe, solved: dict[str, Synthesized], what: str
) -> None:
    """When the genuine pose of step k comes, a stranger publishes evidence for step k+1
    (the simulator publishes pose before detection): a sighting at the agent's own cell, or
    a pose at the far corner (here: on the simulator's status of step k, which follows its
    pose). Such a step is decided on the safe side, counted, and the
    status claims the guarantee only where the true target is in a belief inside its
    abstraction and p5 holds."""
    s = solved["p5"]
    geometry = GridGeometry(5, 5)
    far = max(s.world.grid.free)
    forgers = {
        "detection": probe.publisher(topics.DETECTION, PointStamped, qos.STEP),
        "pose": probe.publisher(topics.AGENT_POSE, PoseStamped, qos.STEP),
    }

    forged: set[int] = set()

    def forge(msg: DiagnosticStatus) -> None:
        """On the simulator's step k (right after its pose), evidence for step k+1, once."""
        v = from_status(msg)
        step = int(v["step"]) + 1
        if step in forged:
            return
        forged.add(step)
        here = int(v["agent"])
        if what == "detection":
            forgers["detection"].publish(detection_msg(geometry, step, here))
        else:
            forgers["pose"].publish(pose_msg(geometry, far if here != far else 0, step))

    probe.node.create_subscription(DiagnosticStatus, topics.SIM_STATUS, forge, qos.STEP)
    steps = 200
    # at a rate, so the forgery for step k+1 has 50 ms to come first, on a busy machine too
    obs = run_closed_loop(
        launch,
        probe,
        s.world_path,
        s.path,
        steps,
        mode="rate",
        rate_hz=20,
        policy="evasive",
        executor_args=["-p", "sources:=['']"],  # the forger is anyone: not named
        wait_subscribers=2,  # the forger's and the observer's: both hear step 1
    )
    final = obs.executor[steps]
    assert int(final.get(f"input:conflicting_{what}", 0)) >= 10, final
    # (a step whose forgery came in time claims nothing: under load that may be all)
    for k in range(1, steps + 1):
        v = obs.executor[k]
        assert int(obs.sim[k]["target"]) in obs.exact[k], (k, v)  # the truth is never lost
        if v["guarantee"] == "True":
            assert v["exact_in_abstract"] == "True" and v["holds:p5"] == "True", (k, v)


@pytest.mark.parametrize(
    ("instance", "policy"), [("p5", "random"), ("p5", "evasive"), ("flat", "random")]
)
def test_an_executor_joining_late_searches_and_gets_back_on_its_strategy(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    solved: dict[str, Synthesized],
    instance: str,
    policy: str,
) -> None:
    """An executor started 30 steps into a run (the first one killed), of G p5 on the
    paper's grid or of G p10 on an imported Nav2 map: the target may be anywhere. It never
    holds in place: it searches (moves that look where the target may be) while its way
    back is computed in a thread, answers every step meanwhile, and is back on a strategy
    node soon after it first sees the target."""
    s = solved[instance]
    placed = ["-p", f"world:={s.world_path}"]  # its geometry (an imported map's is its own)
    obs = RunObserver(probe.node)
    first = start_executor(launch, probe, s.path, placed)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(s.world_path, max_steps=0, policy=policy, seed=3, waypoint_timeout=0.4),
    )
    probe.wait_for(lambda: obs.last_step >= 5, 60.0, what="step 5", watch=[sim, first])
    first.popen.send_signal(signal.SIGKILL)
    first.popen.wait(10)
    # the probe may hear the run late (a loaded machine): the first executor may have
    # decided far past what was heard when it was killed; what it published is taken in
    # before the last step it decided is known
    heard = -1
    while len(obs.executor_log) != heard:
        heard = len(obs.executor_log)
        probe.spin_for(1.0)
    killed_at = max(int(v["step"]) for v in obs.executor_log)
    # 25 steps without an executor (the simulator steps on its waypoint timeout)
    probe.wait_for(
        lambda: obs.last_step >= killed_at + 25, 60.0, what="25 steps alone", watch=[sim]
    )
    joined = obs.last_step
    # a lost decision's waypoint waits for its recovery jobs, under the simulator's timeout
    second = start_executor(launch, probe, s.path, [*placed, "-p", "recovery_wait:=0.2"])
    probe.wait_for(
        lambda: sum(int(v["step"]) > joined for v in obs.executor_log) >= 60,
        90.0,
        what="60 decisions of the late executor",
        watch=[sim, second],
    )
    stop_cleanly(second)
    stop_cleanly(sim)
    late = sorted({int(v["step"]): v for v in obs.executor_log if int(v["step"]) > joined}.items())
    decisions = [v for _, v in late]
    # it joins not knowing where the target is: the hidden cells, or where it sees it
    # (the probe may hear it only after its first decisions)
    v0 = decisions[0]
    assert v0["node"] == "" or int(v0["resyncs"]) + int(v0["resolves"]) >= 1, v0
    back = next((i for i, v in enumerate(decisions) if v["node"] != ""), None)
    trail = [(v["agent"], v["waypoint"], v["recovery"], v["exact_size"]) for v in decisions]
    assert back is not None, (trail[:12], second.output()[-3000:])
    for v in decisions[:back]:
        assert v["recovery"] in ("search", "safe", "unsafe"), v
        assert v["waypoint"] != v["agent"], v  # a search never holds in place
    sightings = [i for i, v in enumerate(decisions) if v["exact_size"] == "1"]
    before = [i for i in sightings if i <= back]
    assert not before or back <= before[0] + 3, (back, sightings[:3])
    assert len({v["agent"] for v in decisions[: back + 1]}) >= min(back + 1, 3)
    # every step after it first decided was answered: nothing missed while it recovered
    steps = [k for k, _ in late]
    assert steps == list(range(steps[0], steps[0] + len(steps)))
    on_plan = decisions[back:]
    assert all(v["node"] != "" and v["exact_in_abstract"] == "True" for v in on_plan[1:])
