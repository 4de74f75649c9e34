"""Bags written with :class:`BagWriter` and read with :func:`read_bag` (no rclpy, no DDS).

The storage files are also opened with other readers (sqlite3, mcap's stream reader)
to show that :meth:`BagWriter.flush` puts messages on disk before the bag is closed.
"""

from __future__ import annotations

import os
import random
import resource
import shutil
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.records import Message
from mcap.stream_reader import StreamReader

from surveillance_msgs_py import exit_status
from surveillance_sim.recording.bag import (
    BagError,
    BagWriter,
    make_qos,
    read_bag,
    typestore,
)
from surveillance_sim.recording.recovery import recover_bag
from synth_testlib import files_under, one_line_refusal, run_module

STATUS = "diagnostic_msgs/msg/DiagnosticStatus"


def status_cdr(step: int) -> bytes:
    """A DiagnosticStatus for ``step`` in CDR."""
    ts = typestore()
    cls = ts.types[STATUS]
    kv = ts.types["diagnostic_msgs/msg/KeyValue"]
    msg = cls(level=0, name="t", message="", hardware_id="", values=[kv("step", str(step))])
    return bytes(ts.serialize_cdr(msg, STATUS))


def write(path: Path, storage: str, stamps: list[int], *, close: bool = True) -> BagWriter:
    """A bag with one status topic and one message per stamp."""
    w = BagWriter(path, storage)
    w.add_topic("/s", STATUS, [make_qos(reliable=True, transient_local=False, depth=10)])
    for i, stamp in enumerate(stamps):
        w.write("/s", status_cdr(i), stamp)
    if close:
        w.close()
    return w


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_messages_come_back_in_order_with_strictly_increasing_stamps(
    tmp_path: Path, storage: str
) -> None:
    stamps = [100, 100, 50, 200, 200, 10**18]
    write(tmp_path / "b", storage, stamps)
    bag = read_bag(tmp_path / "b")
    assert bag.storage == storage
    got = [m.timestamp for m in bag.messages]
    assert got == [100, 101, 102, 200, 201, 10**18]
    assert [m.decode().values[0].value for m in bag.messages] == [str(i) for i in range(6)]
    assert bag.topics["/s"].count == 6 and bag.topics["/s"].msgtype == STATUS
    qos = bag.topics["/s"].offered_qos[0]
    assert qos.depth == 10 and qos.reliability.name == "RELIABLE"
    assert read_bag(tmp_path / "b" / "metadata.yaml").messages == bag.messages
    assert read_bag(tmp_path / "b", topics=["/other"]).messages == []


def test_flush_puts_sqlite3_messages_on_disk_before_the_bag_is_closed(tmp_path: Path) -> None:
    w = write(tmp_path / "b", "sqlite3", [1, 2, 3], close=False)
    db = tmp_path / "b" / "b.db3"

    def rows() -> int:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            return int(con.execute("SELECT count(*) FROM messages").fetchone()[0])
        finally:
            con.close()

    assert rows() == 0  # still in the open transaction
    w.flush()
    assert rows() == 3
    w.write("/s", status_cdr(3), 4)
    assert rows() == 3
    w.close()
    assert rows() == 4


def test_flush_puts_mcap_messages_on_disk_before_the_bag_is_closed(tmp_path: Path) -> None:
    w = write(tmp_path / "b", "mcap", [1, 2, 3], close=False)
    path = tmp_path / "b" / "b.mcap"

    def on_disk() -> int:
        snapshot = tmp_path / "snap.mcap"
        shutil.copy(path, snapshot)
        with snapshot.open("rb") as f:
            count = 0
            try:
                for record in StreamReader(f, emit_chunks=False).records:
                    count += isinstance(record, Message)
            except Exception:  # the file ends without a footer: it is not closed yet
                pass
            return count

    assert on_disk() == 0  # the open chunk is in memory
    w.flush()
    assert on_disk() == 3
    w.close()
    assert on_disk() == 3
    assert len(read_bag(tmp_path / "b").messages) == 3


def test_a_closed_bag_is_read_and_damage_is_reported(tmp_path: Path) -> None:
    write(tmp_path / "good", "mcap", list(range(1, 3000)))
    cases: dict[str, tuple[Path, str]] = {}
    for name in ("cut", "zero", "flip"):
        shutil.copytree(tmp_path / "good", tmp_path / name)
        (tmp_path / name / "good.mcap").rename(tmp_path / name / f"{name}.mcap")
        meta = tmp_path / name / "metadata.yaml"
        meta.write_text(meta.read_text().replace("good.mcap", f"{name}.mcap"))
    data = (tmp_path / "cut" / "cut.mcap").read_bytes()
    (tmp_path / "cut" / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    cases["cut"] = (tmp_path / "cut", "not a readable rosbag2 bag")
    (tmp_path / "zero" / "zero.mcap").write_bytes(b"")
    cases["zero"] = (tmp_path / "zero", "empty")
    raw = bytearray((tmp_path / "flip" / "flip.mcap").read_bytes())
    for i in range(len(raw) // 4, len(raw) // 4 + 4000):
        raw[i] ^= 0xFF
    (tmp_path / "flip" / "flip.mcap").write_bytes(bytes(raw))
    cases["flip"] = (tmp_path / "flip", "damaged")
    (tmp_path / "nometa").mkdir()
    (tmp_path / "nometa" / "x.mcap").write_bytes(data)
    cases["nometa"] = (tmp_path / "nometa", "no metadata.yaml (it holds x.mcap)")
    (tmp_path / "empty").mkdir()
    cases["empty"] = (tmp_path / "empty", "no metadata.yaml (empty folder)")
    cases["missing"] = (tmp_path / "missing", "no such bag")
    (tmp_path / "file").write_text("x")
    cases["file"] = (tmp_path / "file", "this is a file")
    for name, (path, words) in cases.items():
        with pytest.raises(BagError) as info:
            read_bag(path)
        text = str(info.value)
        assert str(path) in text and words in text, (name, text)
        assert "\n" not in text, name
    assert len(read_bag(tmp_path / "good").messages) == 2999


def test_the_writer_refuses_what_it_cannot_write(tmp_path: Path) -> None:
    (tmp_path / "there").mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "there")
    with pytest.raises(BagError, match="storage: expected one of mcap, sqlite3"):
        BagWriter(tmp_path / "new", "db3")
    with pytest.raises(BagError, match="does not exist"):
        BagWriter(tmp_path / "no" / "bag")
    w = BagWriter(tmp_path / "new")
    with pytest.raises(BagError, match="cannot record type"):
        w.add_topic("/x", "no_such_pkg/msg/Thing", [])
    w.close()
    assert read_bag(tmp_path / "new").messages == []


def test_the_report_names_the_topic_of_a_message_that_breaks_the_conventions(
    tmp_path: Path,
) -> None:
    from rclpy.serialization import serialize_message

    from surveillance_msgs_py import topics
    from surveillance_msgs_py.convert import map_msg, pose_msg
    from surveillance_msgs_py.grid import GridGeometry
    from surveillance_msgs_py.status import to_status
    from surveillance_sim.report.run import load_run

    g = GridGeometry(2, 3)
    qos = [make_qos(reliable=True, transient_local=False, depth=1)]
    pose = pose_msg(g, 4, 1)
    pose.header.frame_id = "odom"
    cases = {
        "no-step": (topics.SIM_STATUS, to_status("sim_node", {"agent": 1}), "'step' key"),
        "odom": (topics.AGENT_POSE, pose, "header.frame_id: expected 'map', got 'odom'"),
    }
    for name, (topic, msg, words) in cases.items():
        w = BagWriter(tmp_path / name)
        first = [(topics.MAP, map_msg(g, [2])), (topics.SIM_STATUS, to_status("s", {"step": 0}))]
        for t, m in [*first, (topic, msg)]:
            if not w.has_topic("/" + t):
                w.add_topic("/" + t, topics.TYPES[t], qos)
            w.write("/" + t, serialize_message(m), 1)
        w.close()
        with pytest.raises(BagError) as info:
            load_run(read_bag(tmp_path / name))
        assert f"{tmp_path / name}: {topic}: " in str(info.value) and words in str(info.value)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_left_unfinished_is_recovered_up_to_its_last_flush(
    tmp_path: Path, storage: str
) -> None:
    w = write(tmp_path / "b", storage, list(range(1, 201)), close=False)
    w.flush()
    for i in range(200, 230):  # written after the last flush: not on disk
        w.write("/s", status_cdr(i), 1000 + i)
    # what a killed recorder leaves: a copy of the folder as it is on disk now
    shutil.copytree(tmp_path / "b", tmp_path / "killed")
    w.close()
    with pytest.raises(BagError, match="recover_bag makes a bag of it"):
        read_bag(tmp_path / "killed")
    bag = recover_bag(tmp_path / "killed", tmp_path / "recovered")
    assert bag.storage == storage
    assert [m.decode().values[0].value for m in bag.messages] == [str(i) for i in range(200)]
    assert [m.timestamp for m in bag.messages] == list(range(1, 201))
    assert bag.topics["/s"].offered_qos[0].depth == 10
    with pytest.raises(BagError, match="exists already"):
        recover_bag(tmp_path / "killed", tmp_path / "recovered")


def test_an_mcap_file_cut_inside_a_record_is_recovered_up_to_the_cut(tmp_path: Path) -> None:
    w = write(tmp_path / "b", "mcap", list(range(1, 101)), close=False)
    w.flush()  # one chunk of 100 messages
    for i in range(100, 150):
        w.write("/s", status_cdr(i), 1000 + i)
    w.flush()  # a second chunk of 50
    w.close()
    data = (tmp_path / "b" / "b.mcap").read_bytes()
    (tmp_path / "cut").mkdir()
    second_chunk_ends = data.rindex(status_cdr(149)) + len(status_cdr(149))
    (tmp_path / "cut" / "cut.mcap").write_bytes(data[: second_chunk_ends - 10])
    bag = recover_bag(tmp_path / "cut", tmp_path / "recovered")
    assert [m.decode().values[0].value for m in bag.messages] == [str(i) for i in range(100)]
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not mcap")
    with pytest.raises(BagError, match="not an MCAP file"):
        recover_bag(tmp_path / "junk", tmp_path / "r2")
    with pytest.raises(BagError, match=r"expected one \.mcap or \.db3"):
        recover_bag(tmp_path / "recovered" / "..", tmp_path / "r3")


@pytest.mark.parametrize("seed", range(12))
def test_flipped_bytes_are_recovered_around_or_refused_in_one_line(
    tmp_path: Path, seed: int
) -> None:
    """Issue 12: 20 flipped bytes in an MCAP crashed the recovery inside rosbags."""
    w = write(tmp_path / "b", "mcap", list(range(1, 301)), close=False)
    for k in range(3):
        for i in range(100):
            w.write("/s", status_cdr(1000 + 100 * k + i), 5000 + 100 * k + i)
        w.flush()
    data = bytearray((tmp_path / "b" / "b.mcap").read_bytes())
    rng = random.Random(seed)
    for _ in range(20):
        data[rng.randrange(8, len(data))] = rng.randrange(256)
    (tmp_path / "flipped").mkdir()
    (tmp_path / "flipped" / "flipped.mcap").write_bytes(bytes(data))
    try:
        bag = recover_bag(tmp_path / "flipped", tmp_path / "recovered")
    except BagError as exc:
        assert "\n" not in str(exc) and "flipped" in str(exc)
        assert not (tmp_path / "recovered").exists()
    else:
        assert bag.messages  # what was before the damage, read back as a whole bag
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".recover")] == []


def test_a_file_with_no_message_left_is_a_failure(tmp_path: Path) -> None:
    w = write(tmp_path / "b", "mcap", list(range(1, 50)), close=False)
    w.close()
    data = (tmp_path / "b" / "b.mcap").read_bytes()
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "empty.mcap").write_bytes(data[:40])  # the header alone
    with pytest.raises(BagError, match="no message could be recovered"):
        recover_bag(tmp_path / "empty", tmp_path / "r")
    assert not (tmp_path / "r").exists()


def _small_files() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


def test_recovery_onto_a_full_disk_leaves_nothing_behind(tmp_path: Path) -> None:
    """A file size limit stands in for the full disk: one line, exit 2, no partial bag."""
    w = write(tmp_path / "b", "mcap", list(range(1, 2001)), close=False)
    w.flush()
    shutil.copytree(tmp_path / "b", tmp_path / "killed")
    w.close()
    done = subprocess.run(
        [sys.executable, "-m", "surveillance_sim.recording.recovery", str(tmp_path / "killed")],
        capture_output=True,
        text=True,
        preexec_fn=_small_files,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "cannot write the recovered bag" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "killed"]


def run_recover(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """``recover_bag ARGS`` as a subprocess; a hang fails the test instead of hanging CI."""
    return run_module("surveillance_sim.recording.recovery", *args, timeout=120)


def listing(folder: Path) -> list[tuple[str, int, str]]:
    """Name, mode and link target of each entry: what "input untouched" compares."""
    return sorted(
        (p.name, p.lstat().st_mode, str(p.readlink()) if p.is_symlink() else "")
        for p in folder.iterdir()
    )


def _killed_sqlite3(folder: Path) -> Path:
    """A sqlite3 storage file as a killed recorder leaves it (its messages committed)."""
    w = write(folder / "b", "sqlite3", list(range(1, 21)), close=False)
    w.flush()
    (folder / "killed").mkdir()
    shutil.copy(folder / "b" / "b.db3", folder / "killed" / "x.db3")
    w.close()
    return folder / "killed" / "x.db3"


DB3, MCAP = "a sqlite3 storage file (a regular file)", "an MCAP storage file (a regular file)"


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("x.db3 -> /dev/zero", f"x.db3: expected {DB3}, this is a device"),
        ("x.mcap fifo", f"x.mcap: expected {MCAP}, this is a FIFO"),
        ("x.db3 fifo", f"x.db3: expected {DB3}, this is a FIFO"),
        ("x.db3-journal fifo", "x.db3-journal: expected a sqlite3 journal file (a regular file)"),
        ("x.mcap folder", f"x.mcap: expected {MCAP}, this is a directory"),
    ],
)
def test_recover_bag_refuses_what_is_not_a_regular_file(
    tmp_path: Path, name: str, words: str
) -> None:
    """Red team: a link to /dev/zero was copied until the disk was full, a FIFO blocked the
    open forever or ended in shutil.SpecialFileError. Now: one line, exit 2, no output."""
    src = tmp_path / "killed"
    if name.startswith("x.db3-journal"):
        _killed_sqlite3(tmp_path)
        os.mkfifo(src / "x.db3-journal")
    else:
        src.mkdir()
        if name.endswith("/dev/zero"):
            (src / "x.db3").symlink_to("/dev/zero")
        elif name.endswith("folder"):
            (src / "x.mcap").mkdir()
        else:
            os.mkfifo(src / name.split(maxsplit=1)[0])
    before = listing(src)
    done = run_recover(src)
    assert done.returncode == exit_status.BAD_INPUT, done.stderr
    assert done.stderr.count("\n") == 1 and words in done.stderr, done.stderr
    assert done.stderr.startswith(f"recover_bag: error: {src}/x."), done.stderr
    assert listing(src) == before
    assert not (tmp_path / "killed-recovered").exists()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recover_bag_refuses_a_storage_file_beyond_its_bound(tmp_path: Path, storage: str) -> None:
    w = write(tmp_path / "b", storage, list(range(1, 201)), close=False)
    w.flush()
    shutil.copytree(tmp_path / "b", tmp_path / "killed")
    w.close()
    size = (tmp_path / "killed" / f"b.{'mcap' if storage == 'mcap' else 'db3'}").stat().st_size
    with pytest.raises(BagError, match=rf"of {size} bytes, at most 1000$"):
        recover_bag(tmp_path / "killed", tmp_path / "r", max_bytes=1000)
    assert not (tmp_path / "r").exists()
    assert len(recover_bag(tmp_path / "killed", tmp_path / "r", max_bytes=size).messages) == 200
    (tmp_path / "big").mkdir()
    (tmp_path / "big" / "x.mcap").write_bytes(b"")
    os.truncate(tmp_path / "big" / "x.mcap", 3 * 2**20)
    done = run_recover(tmp_path / "big", "--max-mb", "2")
    assert done.returncode == 2 and f"of {3 * 2**20} bytes, at most {2 * 2**20}" in done.stderr
    done = run_recover(tmp_path / "big", "--max-mb", "0")
    assert done.returncode == 2 and "--max-mb: expected a positive number" in done.stderr


@pytest.mark.parametrize(
    ("qos", "words"),
    [
        ("[{history: 1", "offered_qos_profiles:1:13: malformed YAML"),
        ("- &a {}\n- *a\n", "aliases (*name) are not allowed"),
        ("[1, 2]", "expected a list of QoS profiles (mappings)"),
        ("[{history: 1}]", "not a QoS profile: KeyError"),
    ],
)
def test_recover_bag_refuses_a_db3_whose_qos_profiles_are_not_yaml(
    tmp_path: Path, qos: str, words: str
) -> None:
    """Red team: a db3 whose offered_qos_profiles is not YAML ended in rosbags' ReaderError."""
    db3 = _killed_sqlite3(tmp_path)
    with sqlite3.connect(db3) as db:
        db.execute("UPDATE topics SET offered_qos_profiles = ?", (qos,))
    before = db3.read_bytes()
    done = run_recover(tmp_path / "killed")
    assert done.returncode == exit_status.BAD_INPUT, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert f"{db3}: topic /s: offered_qos_profiles" in done.stderr and words in done.stderr
    assert db3.read_bytes() == before
    assert not (tmp_path / "killed-recovered").exists()


def test_read_bag_reads_metadata_bounded_and_strict(tmp_path: Path) -> None:
    """``metadata.yaml`` is read through the bounded reader before rosbags reads it."""
    write(tmp_path / "good", "mcap", [1, 2, 3])
    meta = (tmp_path / "good" / "metadata.yaml").read_text()
    alias = meta.replace("message_count: 3\n  relative", "message_count: &n 3\n  x: *n\n  relative")
    cases = {
        "alias": (alias, "aliases (*name) are not allowed"),
        "deep": (meta + "  deep: " + "[" * 40 + "]" * 40 + "\n", "nested deeper than 32 levels"),
        "big": (meta + "#" * (2 * 2**20), "bag metadata of "),
        "names": (
            meta.replace("  - good.mcap", "  - [good.mcap]"),
            "relative_file_paths: expected a list of file names",
        ),
        "qos": (
            meta.replace("      - avoid_ros", "      - 7\n      - avoid_ros"),
            "offered_qos_profiles: expected a list of QoS profiles",
        ),
        "dir": (
            meta.replace("  - good.mcap", "  - .."),
            "expected a storage file (a regular file), this is a directory",
        ),
    }
    for name, (text, words) in cases.items():
        shutil.copytree(tmp_path / "good", tmp_path / name)
        (tmp_path / name / "metadata.yaml").write_text(text)
        with pytest.raises(BagError) as info:
            read_bag(tmp_path / name)
        assert words in str(info.value) and "\n" not in str(info.value), (name, info.value)
        assert f"{tmp_path / name}" in str(info.value), name
    assert len(read_bag(tmp_path / "good").messages) == 3


def test_recover_bag_refuses_an_mcap_channel_whose_qos_profiles_are_not_yaml(
    tmp_path: Path,
) -> None:
    from mcap.writer import Writer

    (tmp_path / "killed").mkdir()
    path = tmp_path / "killed" / "x.mcap"
    with path.open("wb") as stream:
        out = Writer(stream)
        out.start(profile="ros2")
        schema = out.register_schema(STATUS, "ros2msg", b"")
        qos = {"offered_qos_profiles": "- &a {}\n- *a\n"}
        channel = out.register_channel("/s", "cdr", schema, metadata=qos)
        out.add_message(channel, log_time=1, data=status_cdr(0), publish_time=1)
        out.finish()
    done = run_recover(tmp_path / "killed")
    assert done.returncode == exit_status.BAD_INPUT, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert f"{path}: channel /s: offered_qos_profiles:" in done.stderr
    assert "aliases (*name) are not allowed" in done.stderr


def test_recover_bag_refuses_to_write_into_the_bag_it_recovers(tmp_path: Path) -> None:
    """Red team: ``recover_bag BAG BAG/x.mcap`` wrote into the damaged bag, and the next
    try found two storage files there. Refused in one line before any work."""
    w = write(tmp_path / "b", "mcap", list(range(1, 21)), close=False)
    w.flush()
    shutil.copytree(tmp_path / "b", tmp_path / "killed")  # what a killed recorder leaves
    w.close()
    bag = tmp_path / "killed"
    before = files_under(bag)
    into = bag / "x.mcap"
    done = run_recover(bag, into)
    one_line_refusal(done, "recover_bag", "DST", str(into), "inside the input folder", str(bag))
    assert files_under(bag) == before and sorted(p.name for p in bag.iterdir()) == ["b.mcap"]
    done = run_recover(bag)
    assert done.returncode == 0, done.stderr  # the next try still finds one storage file
    assert (tmp_path / "killed-recovered" / "metadata.yaml").is_file()
