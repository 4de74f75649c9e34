"""Runs recorded as rosbag2 bags, played back, and turned into a report.

One real closed-loop run (simulator + executor over DDS) is recorded by two recorder
processes at once, MCAP and sqlite3, while a probe in the test process keeps what the
nodes published. The bags are read back with readers that share no code with the
recorder (:mod:`bag_readers`). Other tests stop recorders with signals mid-run, replay a
bag into a fresh subscriber, and run the report on a bag and on damaged bags.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import sqlite3
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_readers import (
    Record,
    metadata,
    plain,
    rclpy_class,
    read_any,
    read_mcap,
    topic_metadata,
)
from closed_loop import (
    Synthesized,
    least_recorded,
    run_closed_loop,
    sim_args,
    start_executor,
    synthesize_to,
    wait_hearing,
)
from PIL import Image

from ros_harness import (
    PROBE_NAME,
    DomainLease,
    NodeProcess,
    TopicProbe,
    executable,
    ros_environment,
    run_report,
    stop_cleanly,
)
from surveillance_msgs_py import qos, topics
from surveillance_msgs_py.grid import GridGeometry
from surveillance_sim.harness.observer import RecorderWatch, RunObserver
from surveillance_sim.recording.bag import BagWriter, make_qos
from surveillance_sim.report import frames as report_frames
from surveillance_sim.report import palette as report_palette

STEPS = 40
STORAGES = ("mcap", "sqlite3")
#: Per-step topics: every step of a run has one message on each (the map is latched).
STEP_TOPICS = tuple(t for t in topics.ALL_TOPICS if t not in topics.LATCHED_TOPICS)
#: The latched topics a recorder records by default (the map, the synthesis summary).
LATCHED = tuple(t for t in topics.ALL_TOPICS if t in topics.LATCHED_TOPICS)


def absolute(topic: str) -> str:
    """The name a recorder in the root namespace records ``topic`` under."""
    return "/" + topic


def step_of(fields: dict[str, Any]) -> int:
    """The step a message (as :func:`bag_readers.plain` fields) belongs to."""
    if "header" in fields:
        return int(fields["header"]["stamp"]["sec"])
    values = {kv["key"]: kv["value"] for kv in fields["values"]}
    return int(values["step"])


def heard_counts(published: dict[str, list[Any]]) -> dict[str, int]:
    """Per step topic, the messages a recorder must have written to hold what the probe
    heard (:func:`closed_loop.least_recorded`)."""
    return {
        t: least_recorded(step_of(plain(m)) for m in published[absolute(t)]) for t in STEP_TOPICS
    }


def capture_all(probe: TopicProbe) -> dict[str, list[Any]]:
    """Subscribe the probe to every topic of the suite; the live lists of messages."""
    return {
        absolute(t): probe.subscribe(
            t,
            rclpy_class(topics.TYPES[t]),
            qos.LATCHED if t in topics.LATCHED_TOPICS else qos.STEP,
        )
        for t in topics.ALL_TOPICS
    }


def recorder(
    launch: Callable[..., NodeProcess], bag: Path, storage: str = "mcap", *extra: str
) -> NodeProcess:
    """Start a recorder node named after its storage."""
    return launch(
        "surveillance_sim",
        "recorder_node",
        ros_args=[
            "-r", f"__node:=recorder_{storage}",
            "-p", f"bag:={bag}",
            "-p", f"storage:={storage}",
            *extra,
        ],
    )  # fmt: skip


def wait_recording(
    watch: RecorderWatch, probe: TopicProbe, names: list[str], procs: list[NodeProcess]
) -> None:
    """Wait until the named recorders report: they have subscribed to all their topics."""
    probe.wait_for(lambda: watch.started(names), 20.0, what=f"{names} to start", watch=procs)


@dataclass
class Recording:
    """A recorded run: its bags and what the probe heard the nodes publish."""

    bags: dict[str, Path]
    published: dict[str, list[Any]]
    window: tuple[int, int]
    observer: RunObserver
    solved: Synthesized
    outputs: dict[str, str] = field(default_factory=dict)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Recording]:
    """One 5x5 ``G p5`` run against the evasive target, recorded in MCAP and sqlite3.

    The synthesis node solves the spec while the recorders listen (its latched summary
    goes into the bags); the test's own solve gives the world and strategy size.
    """
    tmp = tmp_path_factory.mktemp("recorded")
    solved = synthesize_to("paper5x5", "G p5", None, tmp / "p5-library.json")
    with DomainLease() as lease:
        env = ros_environment(lease.domain_id, tmp / "ros_log")
        probe = TopicProbe(lease.domain_id)
        started: list[NodeProcess] = []

        def launch(package: str, name: str, **kw: Any) -> NodeProcess:
            proc = NodeProcess(package, name, env=env, log_dir=tmp, **kw)
            started.append(proc)
            return proc

        try:
            published = capture_all(probe)
            watch = RecorderWatch(probe.node)
            start = time.time_ns()
            bags = {s: tmp / f"run_{s}" for s in STORAGES}
            recs = [recorder(launch, bags[s], s) for s in STORAGES]
            names = [f"recorder_{s}" for s in STORAGES]
            wait_recording(watch, probe, names, recs)
            strategy = tmp / "p5.json"
            synth = launch(
                "surveillance_synth",
                "synthesis_node",
                ros_args=[
                    "-p", f"game:={solved.world_path}",
                    "-p", "spec:=G p5",
                    "-p", f"strategy_out:={strategy}",
                    "-p", "linger:=20.0",
                    "-p", "wait_subscribers:=3",  # the probe and both recorders have it
                ],
            )  # fmt: skip
            probe.wait_for(lambda: not synth.alive, 60.0, what="the synthesis node to finish")
            assert synth.popen.returncode == 0, synth.output()
            assert len(published[absolute(topics.SYNTHESIS_SUMMARY)]) == 1
            obs = run_closed_loop(
                launch,
                probe,
                solved.world_path,
                strategy,
                STEPS,
                before_sim=lambda procs: wait_hearing(watch, probe, names, [*recs, *procs]),
                policy="evasive",
                seed=3,
                wait_subscribers=4,  # probe (2), two recorders
                wait_nodes=[PROBE_NAME, *(f"recorder_{s}" for s in STORAGES)],
            )
            heard = heard_counts(published)
            probe.wait_for(
                lambda: watch.wrote(names, heard),
                60.0,
                what=f"the recorders to write what the probe heard ({heard})",
                watch=recs,
            )
            for proc in recs:
                stop_cleanly(proc)
            end = time.time_ns()
            yield Recording(
                bags,
                published,
                (start, end),
                obs,
                solved,
                {p.name + str(i): p.output() for i, p in enumerate(recs)},
            )
        finally:
            for proc in started:
                proc.kill()
            probe.close()


def last_complete(steps: dict[str, list[dict[str, Any]]]) -> int:
    """The last step every per-step topic has a message of (messages as plain fields)."""
    return min(max(step_of(m) for m in steps[absolute(t)]) for t in STEP_TOPICS)


def by_topic(records: list[Record]) -> dict[str, list[Record]]:
    """Records grouped by topic, in the reader's order."""
    out: dict[str, list[Record]] = {}
    for r in records:
        out.setdefault(r.topic, []).append(r)
    return out


def fields_of(grouped: dict[str, list[Record]]) -> dict[str, list[dict[str, Any]]]:
    """The decoded fields of grouped records."""
    return {t: [r.fields for r in rs] for t, rs in grouped.items()}


def is_subsequence(short: list[Any], long: list[Any]) -> bool:
    """Whether ``short`` is ``long`` with some items left out, order kept."""
    rest = iter(long)
    return all(any(item == other for other in rest) for item in short)


def compare_with_published(
    records: dict[str, list[Record]],
    published: dict[str, list[Any]],
    upto: int | None = None,
    *,
    probe_may_drop: bool = False,
) -> None:
    """Per topic: the bag holds what was published, in the same order, same contents.

    The simulator repeats step 0 until the executor answers, and the executor repeats
    its answer (with its counters): how many of those step-0 copies a subscriber hears
    depends on when discovery matched it with each publisher (the probe or the recorder
    may be the later one), so the two must share a step-0 message; every later step
    must match one for one. With ``upto`` only the messages of steps ``<= upto`` are
    compared. In a long endless run on a loaded machine the probe (Python, in the test
    process) can fall more than the publishers' 1000-message history behind and miss
    messages: with ``probe_may_drop`` what it heard must be in the bag, in its order.
    """
    for topic, sent in published.items():
        want = [plain(m) for m in sent]
        got = [r.fields for r in records.get(topic, [])]
        if topic[1:] in topics.LATCHED_TOPICS:
            assert got == want and len(got) <= 1, topic
            continue
        assert got, f"nothing recorded on {topic}"
        if upto is not None:
            want = [w for w in want if step_of(w) <= upto]
            got = [g for g in got if step_of(g) <= upto]
        got0 = [g for g in got if step_of(g) == 0]
        want0 = [w for w in want if step_of(w) == 0]
        first = ([step_of(g) for g in got[:3]], [step_of(w) for w in want[:3]])
        assert got0 and want0, f"{topic}: first steps recorded {first[0]}, heard {first[1]}"
        assert {json.dumps(g) for g in got0} & {json.dumps(w) for w in want0}, topic
        if probe_may_drop:
            assert is_subsequence(want[len(want0) :], got[len(got0) :]), topic
        else:
            assert got[len(got0) :] == want[len(want0) :], topic
        assert all(step_of(g) == 0 for g in got[: len(got0)]), topic


def check_storage_file(path: Path) -> None:
    """What Jazzy's storage plugins expect of the file beyond its messages."""
    if path.suffix == ".mcap":
        from mcap.reader import make_reader

        with path.open("rb") as f:
            reader = make_reader(f)
            assert reader.get_header().profile == "ros2"
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
            assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
            assert summary.chunk_indexes, "an indexed file: readers can seek"
    else:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            assert {"topics", "messages", "metadata", "schema", "message_definitions"} <= tables
            assert db.execute("SELECT metadata_version FROM metadata").fetchall() == [(9,)]
            encodings = {r[0] for r in db.execute("SELECT encoding FROM message_definitions")}
            assert encodings == {"ros2msg"}
        finally:
            db.close()


@pytest.mark.parametrize("storage", STORAGES)
def test_a_recorded_run_reads_back_with_an_independent_reader(
    recorded: Recording, storage: str
) -> None:
    bag = recorded.bags[storage]
    meta = topic_metadata(bag)
    info = metadata(bag)
    assert info["version"] == 9
    assert info["storage_identifier"] == storage
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert info["relative_file_paths"] == [bag.name + suffix]
    # every suite topic that carried messages, with its type, CDR, a type hash and QoS
    assert set(meta) == {absolute(t) for t in topics.ALL_TOPICS}
    for name, m in meta.items():
        assert m["type"] == topics.TYPES[name[1:]]
        assert m["serialization_format"] == "cdr"
        assert m["type_description_hash"].startswith("RIHS01_")
        offered = m["offered_qos_profiles"]
        assert len(offered) == 1, name  # one publisher per topic
        latched = name[1:] in topics.LATCHED_TOPICS
        assert offered[0]["reliability"] == "reliable"
        assert offered[0]["durability"] == ("transient_local" if latched else "volatile")
        # DDS discovery does not carry history and depth: rosbag2 records them as unknown
        assert offered[0]["depth"] == 0, name
        assert offered[0]["history"] == "unknown", name
    records = read_any(bag)
    grouped = by_topic(records)
    check_storage_file(bag / info["relative_file_paths"][0])
    # counts: the metadata's, the storage file's, and every step of the run once
    assert sum(m["message_count"] for m in meta.values()) == len(records)
    for name, m in meta.items():
        assert m["message_count"] == len(grouped[name]), name
    for t in STEP_TOPICS:
        steps = [step_of(r.fields) for r in grouped[absolute(t)]]
        assert sorted(set(steps)) == list(range(STEPS + 1)), t
    # contents and order against what the nodes published
    compare_with_published(grouped, recorded.published)
    # timestamps: receive times (ns since the epoch) inside the recording's window,
    # strictly increasing in the order the recorder got them, steps in order per topic
    start, end = recorded.window
    stamps = [r.log_time for r in records]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert start < stamps[0] and stamps[-1] < end
    for t in STEP_TOPICS:
        steps = [step_of(r.fields) for r in grouped[absolute(t)]]
        assert steps == sorted(steps), t
    assert info["message_count"] == len(records)
    assert info["starting_time"]["nanoseconds_since_epoch"] == stamps[0]
    assert info["duration"]["nanoseconds"] == stamps[-1] - stamps[0]


def test_both_storages_hold_the_same_run(recorded: Recording) -> None:
    runs = [by_topic(read_any(recorded.bags[s])) for s in STORAGES]
    assert set(runs[0]) == set(runs[1])
    for t in LATCHED:
        assert [r.fields for r in runs[0][absolute(t)]] == [r.fields for r in runs[1][absolute(t)]]
    for t in STEP_TOPICS:
        a = [r.fields for r in runs[0][absolute(t)] if step_of(r.fields) > 0]
        b = [r.fields for r in runs[1][absolute(t)] if step_of(r.fields) > 0]
        assert a == b, t


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_recorder_stopped_mid_run_keeps_everything_up_to_the_signal(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    sig: int,
) -> None:
    solved = synthesize_to("paper5x5", "G p5", None, tmp_path / "p5.json")
    published = capture_all(probe)
    bag = tmp_path / "stopped"
    rec = recorder(launch, bag, "mcap")
    watch = RecorderWatch(probe.node)
    wait_recording(watch, probe, ["recorder_mcap"], [rec])
    obs = RunObserver(probe.node)
    executor = start_executor(launch, probe, solved.path)
    wait_hearing(watch, probe, ["recorder_mcap"], [rec, executor])
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(
            solved.world_path,
            max_steps=0,
            wait_subscribers=3,
            wait_nodes=[PROBE_NAME, "recorder_mcap"],
        ),
    )
    probe.wait_for(lambda: obs.last_step >= 60, 60.0, what="60 steps", watch=[sim, executor, rec])
    at_signal = obs.last_step
    stop_cleanly(rec, sig)
    assert not obs.done and sim.alive  # the run was still going
    for proc in (sim, executor):
        stop_cleanly(proc)
    records = read_any(bag)  # mcap's reader checks the summary, index and footer
    grouped = by_topic(records)
    meta = topic_metadata(bag)
    for name, m in meta.items():
        assert m["message_count"] == len(grouped[name]), name
    last = max(step_of(r.fields) for r in grouped[absolute(topics.SIM_STATUS)])
    # what DDS had delivered when the signal came is in the bag (drained before closing)
    assert last >= at_signal, (last, at_signal)
    # every step up to the last complete one is there on every per-step topic
    complete = last_complete(fields_of(grouped))
    assert complete >= at_signal - 1
    for t in STEP_TOPICS:
        steps = {step_of(r.fields) for r in grouped[absolute(t)]}
        assert set(range(complete + 1)) <= steps, t
    heard = last_complete({t: [plain(m) for m in ms] for t, ms in published.items()})
    compare_with_published(grouped, published, upto=min(complete, heard), probe_may_drop=True)
    assert "closed" in rec.output()


def check_replay(
    probe: TopicProbe,
    player: NodeProcess,
    records: dict[str, list[Record]],
    heard: dict[str, list[Any]],
) -> None:
    """The player published every record of the bag, per topic in the bag's order."""
    total = sum(len(v) for v in records.values())
    probe.wait_for(
        lambda: sum(len(v) for v in heard.values()) >= total,
        60.0,
        what=f"{total} replayed messages",
        watch=[player],
    )
    probe.wait_for(lambda: not player.alive, 20.0, what="the player to finish")
    assert player.popen.returncode == 0, player.output()
    for name, rs in records.items():
        assert [plain(m) for m in heard[name]] == [r.fields for r in rs], name


#: Playback speed of the timed replay: slow enough that its length is well above jitter.
RATE = 0.5


def test_the_player_replays_a_bag_into_a_fresh_subscriber(
    recorded: Recording, launch: Callable[..., NodeProcess], probe: TopicProbe
) -> None:
    bag = recorded.bags["mcap"]
    # the per-step topics only: the run, without the wait for synthesis before it
    records = {
        name: rs
        for name, rs in by_topic(read_mcap(bag / f"{bag.name}.mcap")).items()
        if name[1:] in STEP_TOPICS
    }
    heard = capture_all(probe)
    arrivals: list[float] = []
    probe.node.create_subscription(
        rclpy_class(topics.TYPES[topics.SIM_STATUS]),
        topics.SIM_STATUS,
        lambda _m: arrivals.append(time.monotonic()),
        qos.STEP,
    )
    player = launch(
        "surveillance_sim",
        "player_node",
        ros_args=[
            "-p", f"bag:={bag}",
            "-p", "wait_subscribers:=1",
            "-p", f"rate:={RATE}",
            "-p", f"topics:=[{','.join(STEP_TOPICS)}]",
            "-p", "linger:=0.5",
        ],
    )  # fmt: skip
    check_replay(probe, player, records, heard)
    for t in LATCHED:
        assert heard[absolute(t)] == [], t  # not chosen, not played
    # the recorded timing, slowed down RATE times: the replay takes at least that long
    # (a lower bound: a loaded machine only makes it longer)
    recorded_span = (rs := records[absolute(topics.SIM_STATUS)])[-1].log_time - rs[0].log_time
    assert arrivals[-1] - arrivals[0] >= 0.8 * recorded_span / 1e9 / RATE


def test_the_player_as_fast_as_possible_keeps_order(
    recorded: Recording, launch: Callable[..., NodeProcess], probe: TopicProbe
) -> None:
    bag = recorded.bags["sqlite3"]
    records = by_topic(read_any(bag))
    heard = capture_all(probe)
    player = launch(
        "surveillance_sim",
        "player_node",
        ros_args=["-p", f"bag:={bag}", "-p", "rate:=0.0", "-p", "wait_subscribers:=1"],
    )
    check_replay(probe, player, records, heard)


def classify(rgb: tuple[int, int, int]) -> str:
    """What a frame's shade pixel says of its cell."""
    names = {
        report_palette.EXACT: "exact",
        report_palette.ABSTRACT: "abstract",
        report_palette.OBSTACLE: "obstacle",
        report_palette.WHITE: "free",
    }
    return names[rgb]


@pytest.mark.parametrize("storage", STORAGES)
def test_the_report_draws_the_published_beliefs(
    recorded: Recording, tmp_path: Path, node_env: dict[str, str], storage: str
) -> None:
    out = tmp_path / "report"
    # by default the unseen target's true cell is outlined (the bag has the truth);
    # one of the two leaves it out
    truth = storage == "sqlite3"
    args = [str(recorded.bags[storage]), "--out", str(out), *([] if truth else ["--no-truth"])]
    done = run_report(args, node_env)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    world = recorded.solved.world
    rows, cols = world.grid.rows, world.grid.cols
    px = report_frames.auto_cell_px(GridGeometry(rows, cols))
    assert px * cols >= report_palette.GRID_PX or px == report_palette.MIN_CELL_PX
    frames = sorted((out / "frames").glob("step_*.png"))
    assert [f.name for f in frames] == [f"step_{k:05d}.png" for k in range(STEPS + 1)]
    layout = report_frames.frame_layout(GridGeometry(rows, cols), px, last_step=STEPS, truth=truth)
    size = layout.size
    obs = recorded.observer
    for k, path in enumerate(frames):
        img = Image.open(path)
        assert img.format == "PNG" and img.size == size
        pixels = np.asarray(img.convert("RGB"))
        shade = {}
        for cell in range(rows * cols):
            y, x = layout.shade_pixel(cell)
            shade[cell] = classify(tuple(int(v) for v in pixels[y, x]))  # type: ignore[arg-type]
        exact = {c for c, s in shade.items() if s == "exact"}
        only_abstract = {c for c, s in shade.items() if s == "abstract"}
        # exactly the beliefs the executor published at step k (as the probe heard them)
        assert exact == set(obs.exact[k]), k
        assert only_abstract == set(obs.abstract[k] - obs.exact[k]), k
        assert {c for c, s in shade.items() if s == "obstacle"} == set(world.grid.obstacles)
        # the agent where the simulator had it, the target where it was seen
        y, x = layout.cell_box(int(obs.sim[k]["agent"]))
        assert tuple(pixels[y + px // 2, x + px // 2]) in (
            report_palette.AGENT,
            report_palette.TARGET,
        )
        target = layout.cell_box(int(obs.sim[k]["target"]))
        middle = tuple(pixels[target[0] + px // 2, target[1] + px // 2])
        corner = tuple(pixels[target[0] + px // 4 + 1, target[1] + px // 4 + 1])
        if obs.sim[k]["seen"] != "":
            assert middle == corner == report_palette.TARGET, k
        elif truth:
            assert corner == report_palette.TARGET and middle != report_palette.TARGET, k
        else:
            assert report_palette.TARGET not in (middle, corner), k
    gif = Image.open(out / "run.gif")
    assert gif.format == "GIF" and gif.size == size and gif.n_frames == STEPS + 1
    assert gif.info["loop"] == 0 and gif.info["duration"] == 100  # --delay 10 (1/100 s)
    gif.seek(STEPS)
    last = np.asarray(gif.convert("RGB"))
    assert np.array_equal(last, np.asarray(Image.open(frames[-1]).convert("RGB")))
    plot = Image.open(out / "belief.png")
    assert plot.format == "PNG" and plot.size == (720, 320)
    summary = json.loads((out / "summary.json").read_text())
    live = obs.summary()
    for key in ("steps", "largest_exact", "largest_abstract", "faults", "spec_held", "G p5"):
        assert summary[key] == live[key], key
    assert summary["threshold"] == 5 and summary["spec_held"] is True
    assert summary["synthesis_spec"] == "G p5"
    assert summary["synthesis_answer"] == "realizable"
    text = (out / "summary.txt").read_text()
    assert f"steps: {STEPS}" in text and "spec_held: True" in text
    assert str(STEPS) in done.stdout and "held" in done.stdout


def damaged_bags(src: Path, tmp: Path) -> dict[str, Path]:
    """Copies of a good MCAP bag broken in the ways a user meets (and two non-bags)."""
    out: dict[str, Path] = {}

    def copy(name: str) -> Path:
        dst = tmp / name
        shutil.copytree(src, dst)
        return dst

    storage = f"{src.name}.mcap"
    cut = copy("truncated")
    data = (cut / storage).read_bytes()
    (cut / storage).rename(cut / f"{cut.name}.mcap")
    (cut / f"{cut.name}.mcap").write_bytes(data[: len(data) // 2])
    _fix_names(cut, storage)
    out["truncated"] = cut
    bad = copy("corrupt")
    (bad / storage).rename(bad / f"{bad.name}.mcap")
    raw = bytearray((bad / f"{bad.name}.mcap").read_bytes())
    for i in range(len(raw) // 3, len(raw) // 3 + 2000):
        raw[i] ^= 0xA5
    (bad / f"{bad.name}.mcap").write_bytes(bytes(raw))
    _fix_names(bad, storage)
    out["corrupt"] = bad
    gone = copy("no-metadata")
    (gone / "metadata.yaml").unlink()
    out["no-metadata"] = gone
    junk = copy("broken-metadata")
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: [9\n")
    out["broken-metadata"] = junk
    empty = tmp / "empty-folder"
    empty.mkdir()
    out["empty-folder"] = empty
    none = tmp / "no-messages"
    writer = BagWriter(none, "mcap")
    writer.add_topic(
        absolute(topics.MAP),
        topics.TYPES[topics.MAP],
        [make_qos(reliable=True, transient_local=True, depth=1)],
    )
    writer.close()
    out["no-messages"] = none
    out["missing"] = tmp / "never-recorded"
    file = tmp / "a-file"
    file.write_text("not a bag\n")
    out["a-file"] = file
    return out


def _fix_names(bag: Path, old: str) -> None:
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace(old, f"{bag.name}.mcap"))


def test_the_report_refuses_damaged_bags_with_one_line(
    recorded: Recording, tmp_path: Path, node_env: dict[str, str]
) -> None:
    expected = {
        "truncated": "not a readable rosbag2 bag",
        # where the flipped bytes land decides which check sees them first: the chunk
        # checksum, the message counts, or the decoding of a message
        "corrupt": ("damaged", "Chunk checksum mismatch"),
        "no-metadata": "no metadata.yaml",
        "broken-metadata": "metadata.yaml",
        "empty-folder": "empty folder",
        "no-messages": "no messages",
        "missing": "no such bag",
        "a-file": "this is a file",
    }
    cases = damaged_bags(recorded.bags["mcap"], tmp_path)
    assert set(cases) == set(expected)
    for name, bag in cases.items():
        out = tmp_path / f"{name}-report"
        done = run_report([str(bag), "--out", str(out)], node_env)
        assert done.returncode == 2, (name, done.stdout, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1, (name, done.stderr)
        assert lines[0].startswith("report: error: "), name
        words = expected[name]
        alternatives = (words,) if isinstance(words, str) else words
        assert str(bag) in lines[0], (name, lines[0])
        assert any(w in lines[0] for w in alternatives), (name, lines[0])
        assert "Traceback" not in done.stderr
        assert not (out / "run.gif").exists()


def test_a_report_into_a_folder_it_cannot_write_is_one_line(
    recorded: Recording, tmp_path: Path, node_env: dict[str, str]
) -> None:
    locked = tmp_path / "locked"
    (locked / "frames").mkdir(parents=True)
    locked.chmod(0o500)
    (locked / "frames").chmod(0o500)
    try:
        if os.access(locked / "frames", os.W_OK):  # root ignores modes: a file in the way
            (locked / "frames").chmod(0o700)
            locked.chmod(0o700)
            (locked / "frames").rmdir()
            (locked / "frames").write_text("a file where the frames folder goes")
        done = run_report([str(recorded.bags["mcap"]), "--out", str(locked)], node_env)
    finally:
        locked.chmod(0o700)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("report: error: ") and str(locked) in lines[0], lines[0]


def test_a_recorder_with_nothing_to_hear_leaves_an_empty_bag_the_report_refuses(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    node_env: dict[str, str],
) -> None:
    bag = tmp_path / "quiet"
    rec = recorder(launch, bag, "sqlite3")
    wait_recording(RecorderWatch(probe.node), probe, ["recorder_sqlite3"], [rec])
    stop_cleanly(rec, signal.SIGTERM)
    assert (bag / "metadata.yaml").is_file() and (bag / "quiet.db3").is_file()
    assert read_any(bag) == []
    done = run_report([str(bag)], node_env)
    assert done.returncode == 2 and "no messages" in done.stderr, done.stderr


def test_recorder_parameters_are_checked(
    launch: Callable[..., NodeProcess], tmp_path: Path
) -> None:
    existing = tmp_path / "exists"
    existing.mkdir()
    x = tmp_path / "x"
    cases = {
        "bag: a folder": [],
        "storage: expected one of mcap, sqlite3": ["-p", f"bag:={x}", "-p", "storage:=rosbag"],
        "exists already": ["-p", f"bag:={existing}"],
        "does not exist": ["-p", f"bag:={tmp_path / 'no' / 'such' / 'bag'}"],
    }
    for what, args in cases.items():
        proc = launch("surveillance_sim", "recorder_node", ros_args=args)
        assert proc.popen.wait(30) == 2, proc.output()
        text = proc.output().strip()
        assert what in text and "Traceback" not in text, text
        assert len(text.splitlines()) == 1, text
    assert not x.exists()
    player = launch("surveillance_sim", "player_node", ros_args=["-p", f"bag:={existing}"])
    assert player.popen.wait(30) == 2
    assert "no metadata.yaml" in player.output() and "Traceback" not in player.output()


def test_a_recorder_given_other_topics_subscribes_once_it_discovers_them(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    bag = tmp_path / "other"
    rec = recorder(
        launch,
        bag,
        "sqlite3",
        "-p", "topics:=[chatter/other, surveillance/map]",
        "-p", "discovery_period:=0.1",
    )  # fmt: skip
    watch = RecorderWatch(probe.node)
    probe.wait_for(lambda: "recorder_sqlite3" in watch.latest, 20.0, what="its status", watch=[rec])
    assert watch.latest["recorder_sqlite3"]["publishers:/chatter/other"] == "0"
    profile = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.publisher("chatter/other", String, profile)
    probe.wait_for(
        lambda: pub.get_subscription_count() >= 1, 20.0, what="the recorder to subscribe"
    )
    sent = [f"message {i}" for i in range(20)]
    for text in sent:  # within the publisher's history (depth 50): none is dropped
        pub.publish(String(data=text))
    probe.wait_for(
        lambda: watch.latest["recorder_sqlite3"].get("messages:/chatter/other") == "20",
        20.0,
        what="20 messages recorded",
        watch=[rec],
    )
    stop_cleanly(rec)
    meta = topic_metadata(bag)
    assert set(meta) == {"/chatter/other"}  # the map had no publisher
    assert meta["/chatter/other"]["type"] == "std_msgs/msg/String"
    offered = meta["/chatter/other"]["offered_qos_profiles"]
    assert [(q["reliability"], q["durability"]) for q in offered] == [("reliable", "volatile")]
    assert [r.fields["data"] for r in read_any(bag)] == sent


def test_a_recorder_behind_the_run_takes_what_was_sent_before_the_signal(
    launch: Callable[..., NodeProcess], probe: TopicProbe, tmp_path: Path
) -> None:
    # The recorder is frozen (SIGSTOP) for most of a run, so when the run is over
    # everything after step 20 still waits for it (in its socket buffers, or
    # with the publishers for resending); it is then resumed and told to stop at once:
    # the bag must hold the whole run anyway.
    solved = synthesize_to("paper5x5", "G p5", None, tmp_path / "p5.json")
    bag = tmp_path / "behind"
    # what it never received comes again at the publishers' next heartbeat (3 s)
    rec = recorder(launch, bag, "mcap", "-p", "drain_quiet:=4.0", "-p", "drain_limit:=20.0")
    watch = RecorderWatch(probe.node)
    wait_recording(watch, probe, ["recorder_mcap"], [rec])
    steps = 300
    obs = RunObserver(probe.node)
    executor = start_executor(launch, probe, solved.path)
    wait_hearing(watch, probe, ["recorder_mcap"], [rec, executor])
    sim = launch(
        "surveillance_sim",
        "sim_node",
        # at the run's end the simulator stays up until the recorder has every message
        # (linger: at most a minute), so it is there to resend what the recorder missed
        ros_args=sim_args(
            solved.world_path,
            max_steps=steps,
            wait_subscribers=2,
            wait_nodes=["recorder_mcap"],
            linger=60.0,
        ),
    )
    procs = [sim, executor]
    try:
        probe.wait_for(lambda: obs.last_step >= 20, 60.0, what="step 20", watch=procs)
        rec.popen.send_signal(signal.SIGSTOP)
        probe.wait_for(lambda: obs.done, 60.0, what=f"{steps} steps", watch=procs)
    finally:
        resumed = time.time_ns()
        rec.popen.send_signal(signal.SIGCONT)
    stop_cleanly(rec, signal.SIGINT)  # the publishers are still there to resend
    for proc in procs:
        stop_cleanly(proc)
    records = read_any(bag)
    # the freeze mattered: part of the run reached the recorder only once it resumed
    # (the bag's timestamps are the times DDS received the messages)
    late = [r for r in records if r.log_time > resumed]
    assert len(late) > 8 * 10, len(late)
    grouped = by_topic(records)
    for t in STEP_TOPICS:
        steps_in_bag = {step_of(r.fields) for r in grouped[absolute(t)]}
        assert steps_in_bag == set(range(steps + 1)), (
            t,
            sorted(set(range(steps + 1)) - steps_in_bag),
        )


@pytest.mark.parametrize("storage", STORAGES)
def test_a_killed_recorder_leaves_a_bag_recover_bag_makes_whole(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    node_env: dict[str, str],
    storage: str,
) -> None:
    solved = synthesize_to("paper5x5", "G p5", None, tmp_path / "p5.json")
    published = capture_all(probe)
    bag = tmp_path / "killed"
    rec = recorder(launch, bag, storage, "-p", "flush_period:=0.05")
    watch = RecorderWatch(probe.node)
    wait_recording(watch, probe, [f"recorder_{storage}"], [rec])
    obs = RunObserver(probe.node)  # one of the simulator's 3 status subscribers
    executor = start_executor(launch, probe, solved.path)
    wait_hearing(watch, probe, [f"recorder_{storage}"], [rec, executor])
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(
            solved.world_path,
            max_steps=0,
            wait_subscribers=3,
            wait_nodes=[PROBE_NAME, f"recorder_{storage}"],
        ),
    )
    procs = [sim, executor]
    name = f"recorder_{storage}"

    def written(n: int) -> bool:
        status = watch.latest.get(name, {})
        return all(int(status.get(f"messages:/{t}", "0")) >= n for t in STEP_TOPICS)

    # killed once it has written 30 messages of every per-step topic and flushed them to
    # its storage file (its status counts both; flush_period is 0.05 s)
    probe.wait_for(lambda: obs.last_step >= 40, 60.0, what="40 steps", watch=[*procs, rec])
    probe.wait_for(lambda: written(30), 60.0, what="30 steps written", watch=[*procs, rec])
    least = int(watch.latest[name]["messages"])
    probe.wait_for(
        lambda: int(watch.latest[name]["flushed"]) >= least,
        60.0,
        what=f"{least} messages flushed",
        watch=[*procs, rec],
    )
    rec.popen.send_signal(signal.SIGKILL)
    rec.popen.wait(10)
    for proc in procs:
        stop_cleanly(proc)
    done = run_report([str(bag)], node_env)
    assert done.returncode == 2 and "recover_bag makes a bag of it" in done.stderr
    tool = executable("surveillance_sim", "recover_bag", node_env)
    fixed = subprocess.run(
        [str(tool), str(bag)], capture_output=True, text=True, env=node_env, check=False
    )
    assert fixed.returncode == 0, fixed.stderr
    whole = tmp_path / "killed-recovered"
    grouped = by_topic(read_any(whole))  # the independent reader, index and all
    for name, m in topic_metadata(whole).items():
        assert m["message_count"] == len(grouped[name]), name
    assert set(grouped) >= {absolute(t) for t in STEP_TOPICS}
    complete = last_complete(fields_of(grouped))
    assert complete >= 20  # 30 messages a topic, less step-0 repeats
    for t in STEP_TOPICS:
        assert set(range(complete + 1)) <= {step_of(r.fields) for r in grouped[absolute(t)]}, t
    heard = last_complete({t: [plain(m) for m in ms] for t, ms in published.items()})
    compare_with_published(grouped, published, upto=min(complete, heard), probe_may_drop=True)
    assert run_report([str(whole)], node_env).returncode == 0


@pytest.mark.parametrize("storage", STORAGES)
def test_a_full_disk_stops_the_recorder_with_one_line_and_status_1(
    launch: Callable[..., NodeProcess],
    probe: TopicProbe,
    tmp_path: Path,
    node_env: dict[str, str],
    storage: str,
) -> None:
    """Issue 12: a full disk gave a 61-line traceback and a run that went on unrecorded.

    A file size limit on the recorder's process stands in for the full disk: its storage
    file cannot grow past 150 kB (EFBIG, as ENOSPC would)."""
    solved = synthesize_to("paper5x5", "G p5", None, tmp_path / "p5.json")
    bag = tmp_path / "full"
    watch = RecorderWatch(probe.node)
    old_limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    old_handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # inherited: EFBIG, not death
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, old_limit[1]))
    try:
        rec = recorder(launch, bag, storage, "-p", "flush_period:=0.05")
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, old_limit)
        signal.signal(signal.SIGXFSZ, old_handler)
    name = f"recorder_{storage}"
    wait_recording(watch, probe, [name], [rec])
    executor = start_executor(launch, probe, solved.path)
    sim = launch(
        "surveillance_sim",
        "sim_node",
        ros_args=sim_args(solved.world_path, max_steps=0, wait_subscribers=1),
    )
    probe.wait_for(lambda: not rec.alive, 120.0, what="the recorder to stop", watch=[sim, executor])
    assert rec.popen.returncode == 1, rec.output()[-3000:]
    out = rec.output()
    assert "Traceback" not in out
    errors = [line for line in out.splitlines() if "cannot write the bag" in line]
    assert len(errors) == 1, out[-3000:]
    # its last status was acknowledged before it exited; the probe may not have taken it yet
    probe.wait_for(
        lambda: bool(watch.latest.get(name, {}).get("failure")), 10.0, what="the failure status"
    )
    status = watch.latest[name]
    assert status["failure"].startswith("cannot write the bag"), status
    assert sim.alive and executor.alive  # the run itself goes on
    for proc in (sim, executor):
        stop_cleanly(proc)
    # what reached the disk is still a bag, or recover_bag makes one of it
    tool = executable("surveillance_sim", "recover_bag", node_env)
    if not (bag / "metadata.yaml").exists():
        fixed = subprocess.run(
            [str(tool), str(bag)], capture_output=True, text=True, env=node_env, check=False
        )
        assert fixed.returncode == 0, fixed.stderr
        bag = tmp_path / "full-recovered"
    # every message the recorder said it had flushed before the disk filled is in it; how
    # many that is depends on the storage and on the bursts of a lockstep run (21 flushed,
    # then 172 messages between two flushes, on a quiet machine)
    flushed = int(status["flushed"])
    assert flushed > 0, status
    grouped = by_topic(read_any(bag))
    assert sum(len(v) for v in grouped.values()) >= flushed, (status, bag)
