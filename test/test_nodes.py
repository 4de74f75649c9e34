"""Node processes over real DDS on loopback: start, exchange a message, stop cleanly."""

import dataclasses
import json
import signal
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest
from bag_readers import rclpy_class
from closed_loop import WORLDS, sim_args, start_executor, synthesize_to
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from ros_harness import (
    PROBE_NAME,
    DomainLease,
    NodeProcess,
    TopicProbe,
    installed_executables,
    ros_environment,
    stop_cleanly,
)
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.convert import map_msg
from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.status import from_status, status_level, to_status
from surveillance_sim.recording.bag import BagWriter, make_qos
from surveillance_synth.formats.world_file import dump_world, load_world
from surveillance_synth.solve.strategy import load_strategy

NODES = [
    (package, name)
    for package in ("surveillance_sim", "surveillance_synth")
    for name in installed_executables(package)
    if name.endswith("_node")
]
#: Nodes that run until stopped (the synthesis node does its job and exits).
LONG_RUNNING = [n for n in NODES if n[1] != "synthesis_node"]


@pytest.fixture(scope="module")
def p5_strategy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A strategy for the executor to load."""
    return synthesize_to("paper5x5", "G p5", None, tmp_path_factory.mktemp("p5") / "p5.json").path


@pytest.fixture(scope="module")
def minute_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of 61 simulator statuses one second apart: a player of it runs a minute."""
    path = tmp_path_factory.mktemp("bags") / "minute"
    writer = BagWriter(path)
    topic, msgtype = "/" + topics.SIM_STATUS, topics.TYPES[topics.SIM_STATUS]
    writer.add_topic(topic, msgtype, [make_qos(reliable=True, transient_local=False, depth=10)])
    for k in range(61):
        writer.write(topic, serialize_message(to_status("sim_node", {"step": k})), k * 10**9)
    writer.close()
    return path


#: /rosout as rclpy publishes it (reliable, transient local, 1000 deep).
ROSOUT = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def node_args(name: str, strategy: Path, bag: Path, tmp_path: Path) -> list[str]:
    """The parameters each node needs to start (and keep running)."""
    if name == "sim_node":
        return sim_args(WORLDS / "paper5x5.yaml")
    if name == "executor_node":
        return ["-p", f"strategy:={strategy}"]
    if name == "recorder_node":
        return ["-p", f"bag:={tmp_path / 'recorded'}"]
    if name == "player_node":
        return ["-p", f"bag:={bag}"]
    if name == "team_sim_node":
        return ["-p", f"world:={regions_world(tmp_path)}"]
    return []


def regions_world(tmp_path: Path) -> Path:
    """The 5x5 world with two regions (its left and right halves)."""
    world = load_world(WORLDS / "paper5x5.yaml")
    cols = world.grid.cols
    left = frozenset(c for c in world.grid.free if c % cols < 2)
    halves = {"a": left, "b": frozenset(world.grid.free) - left}
    path = tmp_path / "regions.yaml"
    path.write_text(dump_world(dataclasses.replace(world, regions=halves)))
    return path


def test_the_suite_has_nodes() -> None:
    """Every node is installed to its package's lib folder (``ros2 run`` finds it there),
    and the tests parametrized over NODES know each one's parameters (node_args)."""
    assert sorted(NODES) == [
        ("surveillance_sim", "player_node"),
        ("surveillance_sim", "recorder_node"),
        ("surveillance_sim", "sim_node"),
        ("surveillance_sim", "team_sim_node"),
        ("surveillance_synth", "executor_node"),
        ("surveillance_synth", "synthesis_node"),
    ]


@pytest.mark.parametrize(("package", "name"), LONG_RUNNING)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_installed_node_starts_and_exits_cleanly(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    package: str,
    name: str,
    *,
    sig: int,
    p5_strategy: Path,
    minute_bag: Path,
    tmp_path: Path,
) -> None:
    node = launch(package, name, ros_args=node_args(name, p5_strategy, minute_bag, tmp_path))
    probe.wait_for(
        lambda: name in probe.node_names(), 20.0, what=f"{name} in the graph", watch=[node]
    )
    stop_cleanly(node, sig)


#: One refused parameter of each node, and those only a command line can give (text
#: that ROS 2 types from ``-p name:=value``); every other refusal is tested in process
#: (test_nodes_in_process.py, test_sims_in_process.py, test_executor_in_process.py).
@pytest.mark.parametrize(
    ("name", "args", "needle"),
    [
        ("sim_node", [], "world"),
        ("sim_node", ["-p", "seed:=minus"], "seed"),
        ("sim_node", ["-p", "rate_hz:=fast"], "rate_hz"),
        ("executor_node", [], "strategy"),
        ("synthesis_node", [], "game"),
        ("synthesis_node", ["-p", "spec:=G q5"], "q5"),
        ("synthesis_node", ["-p", "region:=z"], "region"),
        ("recorder_node", [], "bag"),
        ("recorder_node", ["-p", "bag:=b", "-p", "flush_period:=0"], "flush_period"),
        ("player_node", [], "bag"),
        ("team_sim_node", [], "world"),
        ("team_sim_node", ["-p", "drones:=['bad name', 'b']"], "drones"),
    ],
)
def test_bad_parameters_end_a_node_with_one_line_and_status_2(
    launch: Callable[..., NodeProcess],
    name: str,
    args: list[str],
    needle: str,
    *,
    tmp_path: Path,
) -> None:
    sim_package = name in {"sim_node", "recorder_node", "player_node", "team_sim_node"}
    package = "surveillance_sim" if sim_package else "surveillance_synth"
    if name == "sim_node" and args and "world" not in args[1]:
        args = [*sim_args(WORLDS / "paper5x5.yaml"), *args]
    if name == "team_sim_node" and args and "world" not in args[1]:
        args = ["-p", f"world:={regions_world(tmp_path)}", *args]
    if name == "synthesis_node" and args:
        args = ["-p", f"game:={WORLDS / 'paper5x5.yaml'}", *args]
    node = launch(package, name, ros_args=args)
    assert node.popen.wait(30) == 2
    errors = [line for line in node.output().splitlines() if "error" in line]
    assert len(errors) == 1 and needle in errors[0], node.output()
    assert "Traceback" not in node.output()


@pytest.mark.parametrize(("spec", "status"), [("G p5", 0), ("G p2", 1)])
def test_the_synthesis_node_writes_its_answer_and_a_latched_summary(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path, spec: str, status: int
) -> None:
    summaries = probe.subscribe(topics.SYNTHESIS_SUMMARY, DiagnosticStatus, qos.LATCHED)
    strategy, cex = tmp_path / "s.json", tmp_path / "c.json"
    node = launch(
        "surveillance_synth",
        "synthesis_node",
        ros_args=[
            "-p", f"game:={WORLDS / 'paper5x5.yaml'}",
            "-p", f"spec:={spec}",
            "-p", f"strategy_out:={strategy}",
            "-p", f"counterexample_out:={cex}",
            "-p", "linger:=5.0",
        ],
    )  # fmt: skip
    probe.wait_for(lambda: bool(summaries), 30.0, what="the summary")
    values = from_status(summaries[-1])
    assert node.popen.wait(30) == status
    assert values["answer"] == ("realizable" if status == 0 else "unrealizable")
    assert "round 1:" in node.output()
    if status == 0:
        assert len(load_strategy(strategy)) == int(values["strategy_nodes"])
        assert not cex.exists()
    else:
        assert json.loads(cex.read_text())["realizable"] is False
        assert not strategy.exists()


def test_the_synthesis_node_solves_a_region_of_a_world(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    summaries = probe.subscribe(topics.SYNTHESIS_SUMMARY, DiagnosticStatus, qos.LATCHED)
    world = regions_world(tmp_path)
    strategy = tmp_path / "region-b.json"
    node = launch(
        "surveillance_synth",
        "synthesis_node",
        ros_args=[
            "-p", f"game:={world}",
            "-p", "region:=b",
            "-p", "spec:=G p20",
            "-p", f"strategy_out:={strategy}",
            "-p", "linger:=5.0",
        ],
    )  # fmt: skip
    probe.wait_for(lambda: bool(summaries), 30.0, what="the summary")
    assert node.popen.wait(30) == 0
    game = load_strategy(strategy).game
    region = load_world(world).regions["b"]
    assert game.target_names is not None and game.target_names[-1] == "out"
    assert {int(n) for n in game.target_names[:-1]} == set(region)


def _open_world(path: Path, side: int = 40) -> Path:
    """An open map whose `GF p1` takes refinement and antichains many seconds (a long solve)."""
    rows = ["A" + "." * (side - 1)] + ["." * side] * (side - 2) + ["." * (side - 1) + "T"]
    path.write_text(
        "format: surveillance-world/1\nmap: |\n"
        + "".join(f"  {r}\n" for r in rows)
        + "agent: {speed: 2, may_stay: true}\ntarget: {speed: 1, may_stay: true}\n"
        + "sensor: {range: 4}\n"
    )
    return path


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_synthesis_node_inside_the_solve(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path, sig: int, status: int
) -> None:
    folder = tmp_path / "out"  # the node's outputs only: whatever it leaves there shows
    folder.mkdir()
    logs = probe.subscribe("/rosout", Log, ROSOUT)
    strategy, cex = folder / "s.json", folder / "c.json"
    node = launch(
        "surveillance_synth",
        "synthesis_node",
        ros_args=[
            "-p", f"game:={_open_world(tmp_path / 'open.yaml')}",
            "-p", "spec:=GF p1",
            "-p", f"strategy_out:={strategy}",
            "-p", f"counterexample_out:={cex}",
        ],
    )  # fmt: skip
    under_way = "antichains: solving"  # after refinement's head start: inside the solve
    probe.wait_for(
        lambda: any(under_way in m.msg for m in logs if m.name == "synthesis_node"),
        60.0,
        what=f"'{under_way}' on /rosout",
        watch=[node],
    )
    node.popen.send_signal(sig)
    try:
        code = node.popen.wait(timeout=5)  # "within a second", with room for a loaded CI
    except subprocess.TimeoutExpired:
        pytest.fail("the synthesis node did not stop within 5 s of the signal")
    assert code == status, node.output()
    out = node.output()
    assert "Traceback" not in out
    assert out.strip().splitlines()[-1] == f"synthesis_node: stopped by {signal.Signals(sig).name}"
    # neither answer, nor write_atomic's temporary files (.s.json.XXXXXX.tmp), nor any other
    assert sorted(p.name for p in folder.iterdir()) == []


def test_a_run_on_another_domain_hears_nothing(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """Two runs at once (two clones' ``make test``) do not cross-talk: domains differ."""
    mine = probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    with DomainLease() as other_lease:
        other = TopicProbe(other_lease.domain_id, name="other_run_probe")
        try:
            theirs = other.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
            other_env = ros_environment(other_lease.domain_id, tmp_path / "other_log")
            their_sim = launch(
                "surveillance_sim",
                "sim_node",
                env=other_env,
                # rate_hz an integer: a double parameter takes it
                ros_args=sim_args(WORLDS / "paper5x5.yaml", mode="rate", rate_hz=50),
            )
            other.wait_for(lambda: len(theirs) >= 5, 20.0, what="5 steps", watch=[their_sim])
            probe.spin_for(1.0)
            assert mine == []
            assert {probe.node.get_name()} >= set(probe.node_names()) - {"other_run_probe"}
            assert "sim_node" not in probe.node_names()
            stop_cleanly(their_sim)
        finally:
            other.close()


def _diagnostics_of(arrays: list[DiagnosticArray], node: str) -> list[DiagnosticStatus]:
    return [s for a in arrays for s in a.status if s.hardware_id.endswith(f"/{node}")]


def test_the_executor_refuses_a_map_of_another_resolution_and_says_so(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """Issue 12: the same free cells at 2 m a cell were taken, then nothing was decided."""
    s = synthesize_to("paper5x5", "G p5", None, tmp_path / "s.json")
    diagnostics = probe.subscribe("/diagnostics", DiagnosticArray, 50)
    executor = launch("surveillance_synth", "executor_node", ros_args=["-p", f"strategy:={s.path}"])
    wide = GridGeometry(5, 5, 2.0)
    map_pub = probe.publisher(topics.MAP, OccupancyGrid, qos.LATCHED)
    map_pub.publish(map_msg(wide, s.world.grid.obstacles))

    def refused() -> bool:
        mine = _diagnostics_of(diagnostics, "executor_node")
        return any(status_level(m) == 2 and "resolution 2" in m.message for m in mine)

    probe.wait_for(refused, 30.0, what="the executor's refusal on /diagnostics", watch=[executor])
    # and on its console; that no step is decided on a refused map is tested in process
    # (test_executor_in_process.py), where the count of evidence heard shows it
    assert "resolution 2 m is not the cell size 1 m" in executor.output()
    stop_cleanly(executor)


#: The fault counters docs/nodes.md documents, written out here on purpose (not imported
#: from surveillance_synth.runtime.execution.FAULTS): a counter renamed or dropped in the
#: code, but not in the documentation, fails this test.
FAULTS = (
    "stale_step",
    "missed_steps",
    "pose_off_command",
    "impossible_detection",
    "no_strategy_entry",
    "belief_escaped",
    "step_too_slow",
    "conflicting_evidence",
)
#: The status keys each node documents (docs/nodes.md, "The nodes' parameters and status keys").
DOCUMENTED_KEYS = {
    "sim_node": {
        "step", "agent", "target", "seen", "illegal_waypoints", "missed_waypoints",
        "stale_waypoints", "malformed_waypoints", "foreign_publishers", "other_publishers",
        "resets", "replay_deviations", "done", "target_misses", "missed_frames",
        "longest_miss_run", "miss_episodes",
    },
    "executor_node": {
        "step", "node", "agent", "waypoint", "exact_size", "exact_unknown", "abstract_size",
        "exact_in_abstract", "threshold", "holds:p5", "guarantee", "resynced", "resyncs",
        "recovery", "resolves", "recovery_jobs", "recovery_busy", "decide_us",
        "evidence_us", "foreign_sources", *(f"fault:{f}" for f in FAULTS),
    },
    "recorder_node": {
        *(f"publishers:/{t}" for t in topics.ALL_TOPICS),
        *(f"messages:/{t}" for t in topics.ALL_TOPICS),
    },
}  # fmt: skip


def test_every_node_reports_on_diagnostics(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """After a healthy 30-step run each node's latest status on /diagnostics is its own
    (name, hardware_id), at level OK with no message, with the keys it documents and
    the values of a run that went well."""
    s = synthesize_to("paper5x5", "G p5", None, tmp_path / "s.json")
    diagnostics = probe.subscribe("/diagnostics", DiagnosticArray, 50)
    recorder = launch(
        "surveillance_sim", "recorder_node", ros_args=["-p", f"bag:={tmp_path / 'bag'}"]
    )
    executor = start_executor(launch, probe, s.path)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        # the recorder hears step 0; a long timeout: no waypoint is missed under load
        ros_args=sim_args(
            WORLDS / "paper5x5.yaml",
            max_steps=30,
            waypoint_timeout=5.0,
            wait_nodes=["recorder_node"],
        ),
    )

    def latest(node: str) -> dict[str, str]:
        mine = _diagnostics_of(diagnostics, node)
        return from_status(mine[-1]) if mine else {}

    def run_over() -> bool:
        return (
            latest("sim_node").get("done") == "True"
            and latest("executor_node").get("step") == "30"
            and int(latest("recorder_node").get(f"messages:/{topics.SIM_STATUS}", 0)) >= 31
        )

    procs = [executor, sim, recorder]
    probe.wait_for(run_over, 60.0, what="the run's end on /diagnostics", watch=procs)
    names = {"sim_node": "sim_node", "executor_node": "executor_node"}
    names["recorder_node"] = "/recorder_node"  # the recorder names its status by its full name
    for n, name in names.items():
        status = _diagnostics_of(diagnostics, n)[-1]
        values = from_status(status)
        assert (status.name, status.hardware_id) == (name, f"/{n}"), status
        assert (status_level(status), status.message) == (0, ""), status
        assert DOCUMENTED_KEYS[n] <= set(values), sorted(DOCUMENTED_KEYS[n] - set(values))
    sim_values, ex_values = latest("sim_node"), latest("executor_node")
    assert sim_values["step"] == "30"
    for key in ("illegal", "missed", "malformed", "foreign"):
        assert sim_values[f"{key}_waypoints"] == "0", key
    assert sim_values["resets"] == "0" and sim_values["foreign_publishers"] == ""
    assert ex_values["node"] != "" and ex_values["exact_in_abstract"] == "True"
    assert ex_values["holds:p5"] == "True" and ex_values["resyncs"] == "0"
    assert all(ex_values[f"fault:{f}"] == "0" for f in FAULTS), ex_values
    assert ex_values["agent"] == sim_values["agent"]
    rec_values = latest("recorder_node")
    assert (rec_values["failure"], rec_values["dropped"]) == ("", "0")
    assert int(rec_values[f"publishers:/{topics.SIM_STATUS}"]) == 1
    assert int(rec_values["messages"]) >= 31
    assert all(a.header.stamp.sec > 0 for a in diagnostics)
    for proc in (sim, executor, recorder):
        stop_cleanly(proc)


def test_a_startup_error_reaches_rosout(
    launch: Callable[..., NodeProcess], probe: TopicProbe
) -> None:
    """Startup errors go through the node's logger: stderr, and /rosout for rqt_console."""
    logs = probe.subscribe("/rosout", Log, ROSOUT)
    node = launch("surveillance_sim", "sim_node", ros_args=["-p", "world:=/no/such/world.yaml"])
    assert node.popen.wait(30) == 2

    def errors() -> list[Log]:
        return [
            m
            for m in logs
            if m.name == "sim_node" and m.level == Log.ERROR and "/no/such/world.yaml" in m.msg
        ]

    probe.wait_for(lambda: bool(errors()), 10.0, what="the startup error on /rosout")
    probe.spin_for(0.5)  # and only once: the node that failed does not publish it too
    lines = [line for line in node.output().splitlines() if "/no/such/world.yaml" in line]
    assert len(lines) == 1 and "[sim_node]: error: " in lines[0], node.output()
    assert [m.msg for m in errors()] == [lines[0].split("[sim_node]: ", 1)[1]]


@pytest.mark.parametrize(
    ("package", "name", "param", "content", "needle"),
    [
        ("surveillance_sim", "sim_node", "world", b"format: x\nname: \xff\n", "not UTF-8"),
        ("surveillance_sim", "sim_node", "world", b'a: &x "lol"\nb: *x\n', "aliases"),
        ("surveillance_synth", "executor_node", "strategy", b"[" * 100_000, "nested"),
        ("surveillance_synth", "executor_node", "strategy", "\ufeff{}".encode("utf-16"), "UTF-8"),
        ("surveillance_synth", "synthesis_node", "game", b"\x00\xff binary", "not UTF-8"),
    ],
)
def test_hostile_files_given_to_nodes_end_in_one_line(
    launch: Callable[..., NodeProcess],
    tmp_path: Path,
    *,
    package: str,
    name: str,
    param: str,
    content: bytes,
    needle: str,
) -> None:
    path = tmp_path / ("f.yaml" if param == "world" else "f.json")
    path.write_bytes(content)
    args = ["-p", f"{param}:={path}"]
    if name == "synthesis_node":
        args += ["-p", "spec:=G p5"]
    node = launch(package, name, ros_args=args)
    assert node.popen.wait(30) == 2
    out = node.output()
    errors = [line for line in out.splitlines() if "error" in line]
    assert len(errors) == 1 and needle in errors[0] and str(path) in errors[0], out
    assert "Traceback" not in out


def test_the_simulator_publishes_clock_equal_to_the_step_stamps(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """Issue 13: /clock (rosgraph_msgs/Clock) carries each step's stamp, k seconds at step k."""
    s = synthesize_to("paper5x5", "G p5", None, tmp_path / "s.json")
    # the publisher keeps the latest time only; this subscriber keeps every one it is sent
    # (history is not part of QoS matching), so a loaded test process loses none
    clocks = probe.subscribe(topics.CLOCK, Clock, qos.STEP)
    poses = probe.subscribe(topics.AGENT_POSE, PoseStamped, qos.STEP)
    # the simulator holds step 0 until the probe is matched on its per-step topics (they
    # are volatile: a 20-step run takes half a second, less than discovery may)
    probe.subscribe(topics.SIM_STATUS, DiagnosticStatus, qos.STEP)
    probe.subscribe(topics.DETECTION, PointStamped, qos.STEP)
    probe.subscribe(topics.TARGET_TRUTH, PoseStamped, qos.STEP)
    executor = launch("surveillance_synth", "executor_node", ros_args=["-p", f"strategy:={s.path}"])
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(WORLDS / "paper5x5.yaml", max_steps=20, wait_nodes=[PROBE_NAME]),
    )
    probe.wait_for(
        lambda: any(c.clock.sec == 20 for c in clocks),
        60.0,
        what="/clock at step 20",
        watch=[sim, executor],
    )
    seen = [c.clock.sec for c in clocks]
    assert all(c.clock.nanosec == 0 for c in clocks)
    # in order, every step from the first heard (step 0 is repeated until acknowledged),
    # and each time is the stamp of a step's messages
    assert seen == sorted(seen) and set(seen) == set(range(seen[0], 21)), seen
    probe.wait_for(lambda: any(p.header.stamp.sec == 20 for p in poses), 10.0, what="pose 20")
    assert set(seen) <= {p.header.stamp.sec for p in poses}
    for proc in (sim, executor):
        stop_cleanly(proc)


def test_may_match_agrees_with_the_middleware_on_profiles_as_the_graph_lists_them(
    probe: TopicProbe,
) -> None:
    """qos.may_match judges a subscription the graph lists as DDS matches it, for the
    suite's publishers and the reliability and durability a tool's subscription sets."""
    node = probe.node
    reliability = (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT)
    durability = (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pairs = []
    for i, pub_qos in enumerate((qos.STEP, qos.LATCHED, best_effort)):
        for j, (r, d) in enumerate((r, d) for r in reliability for d in durability):
            topic = f"qos_check_{i}_{j}"
            pub = node.create_publisher(DiagnosticStatus, topic, pub_qos)
            sub_qos = QoSProfile(depth=5, reliability=r, durability=d)
            probe.subscribe(topic, DiagnosticStatus, sub_qos)
            pairs.append((pub, f"/{topic}"))
    listed = node.get_subscriptions_info_by_topic
    probe.wait_for(lambda: all(listed(t) for _, t in pairs), 20.0, what="the graph")
    verdicts = [qos.may_match(p.qos_profile, listed(t)[0].qos_profile) for p, t in pairs]
    assert 0 < sum(verdicts) < len(verdicts)
    predicted = [p for (p, _), v in zip(pairs, verdicts, strict=True) if v]
    probe.wait_for(
        lambda: all(p.get_subscription_count() == 1 for p in predicted),
        20.0,
        what="the matches may_match predicts",
    )
    probe.spin_for(1.0)  # and no other match comes
    assert [p.get_subscription_count() for p, _ in pairs] == [int(v) for v in verdicts]


def test_the_simulator_holds_step_0_for_named_nodes_not_for_subscriptions_that_never_match(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """With the probe in wait_nodes it hears step 0 on every per-step topic; a subscription
    of its own whose QoS can never match (transient-local, as a tool might ask) is not
    waited for."""
    s = synthesize_to("paper5x5", "G p5", None, tmp_path / "s.json")
    heard = {
        t: probe.subscribe(t, rclpy_class(topics.TYPES[t]), qos.STEP)
        for t in (topics.SIM_STATUS, topics.AGENT_POSE, topics.DETECTION, topics.TARGET_TRUTH)
    }
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    never: list[PoseStamped] = []  # a list of its own (probe.subscribe shares one a topic)
    probe.node.create_subscription(PoseStamped, topics.AGENT_POSE, never.append, latched)
    executor = launch("surveillance_synth", "executor_node", ros_args=["-p", f"strategy:={s.path}"])
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(
            WORLDS / "paper5x5.yaml", max_steps=5, wait_subscribers=0, wait_nodes=[PROBE_NAME]
        ),
    )
    status = heard[topics.SIM_STATUS]
    probe.wait_for(
        lambda: any(from_status(m)["step"] == "5" for m in status),
        60.0,
        what="the run's end",
        watch=[sim, executor],
    )
    first = {t: ms[0] for t, ms in heard.items()}
    steps = [
        int(from_status(m)["step"]) if t == topics.SIM_STATUS else m.header.stamp.sec
        for t, m in first.items()
    ]
    assert steps == [0, 0, 0, 0], first
    assert never == []
    for proc in (sim, executor):
        stop_cleanly(proc)


def test_two_drones_side_by_side_in_their_own_namespaces_and_frames(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    """Issue 13: ``frame_id`` on every node; two runs under /drone1 and /drone2 at once."""
    s = synthesize_to("paper5x5", "G p5", None, tmp_path / "s.json")
    statuses: dict[str, list[DiagnosticStatus]] = {}
    poses: dict[str, list[PoseStamped]] = {}
    procs = []
    for drone in ("drone1", "drone2"):
        ns = ["-r", f"__ns:=/{drone}", "-p", f"frame_id:={drone}/map"]
        statuses[drone] = probe.subscribe(
            f"/{drone}/{topics.EXECUTOR_STATUS}", DiagnosticStatus, qos.STEP
        )
        poses[drone] = probe.subscribe(f"/{drone}/{topics.AGENT_POSE}", PoseStamped, qos.STEP)
        probe.subscribe(f"/{drone}/{topics.SIM_STATUS}", DiagnosticStatus, qos.STEP)
        executor = launch(
            "surveillance_synth", "executor_node", ros_args=[*ns, "-p", f"strategy:={s.path}"]
        )
        procs.append(executor)
        status_topic = f"/{drone}/{topics.EXECUTOR_STATUS}"
        probe.wait_for(  # heard before its run starts: lockstep runs 30 steps in a second
            lambda topic=status_topic: probe.node.count_publishers(topic) >= 1,
            20.0,
            what=f"{drone}'s executor",
            watch=[executor],
        )
        procs.append(
            launch(
                "surveillance_sim",
                "sim_node",
                ros_args=[*ns, *sim_args(WORLDS / "paper5x5.yaml", max_steps=30, seed=7)],
            )
        )

    def done(drone: str) -> bool:
        return any(from_status(m)["step"] == "30" for m in statuses[drone])

    probe.wait_for(lambda: done("drone1") and done("drone2"), 60.0, what="both runs", watch=procs)
    for drone in ("drone1", "drone2"):
        assert {p.header.frame_id for p in poses[drone]} == {f"{drone}/map"}
        steps = {int(from_status(m)["step"]) for m in statuses[drone]}
        assert set(range(31)) <= steps
        assert all(from_status(m)["exact_in_abstract"] == "True" for m in statuses[drone][1:])
    for proc in procs:
        stop_cleanly(proc)
