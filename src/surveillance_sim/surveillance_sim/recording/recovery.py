"""What a killed recorder left, made a finished bag again (``recover_bag SRC [DST]``).

A recorder stopped by SIGKILL or a power cut leaves its storage file without an index
(MCAP) or with an unfinished journal (sqlite3), and no ``metadata.yaml``. The records
that are whole are read back, each checked (topic, type, QoS, CDR bytes), and written
into a new bag with :class:`~surveillance_sim.recording.bag.BagWriter`; the source is
never written. The storage file is hostile like every input: a regular file of at most
``max_bytes`` (a FIFO, a device or a link to one is refused before it is read), QoS
profiles are bounded strict YAML.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sqlite3
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from mcap.exceptions import EndOfFile, InvalidMagic, UnsupportedCompressionError
from mcap.records import Channel as McapChannel
from mcap.records import Message as McapMessage
from mcap.records import Schema as McapSchema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import (
    Qos,
)

from surveillance_msgs_py import exit_status
from surveillance_sim.recording.bag import (
    MAX_STORAGE_BYTES,
    QOS_KEY,
    SCENE_FILE,
    Bag,
    BagError,
    BagMessage,
    BagWriter,
    open_regular,
    parse_offered_qos,
    read_bag,
)
from surveillance_synth.cli.files import Files, Kind, Read, Written
from surveillance_synth.cli.program import Program
from surveillance_synth.cli.program import run as run_program
from surveillance_synth.formats.errors import exception_line, one_line

log = logging.getLogger(__name__)


_Found = tuple[dict[str, tuple[str, list[Qos]]], list[BagMessage]]
FILES = Files(
    reads=(Read("src", "SRC", folder=True),),
    writes=(Written("dst", "DST", Kind.NEW_FOLDER, beside="src", suffix="-recovered"),),
)


def _recover_mcap(path: Path, max_bytes: int) -> _Found:
    """Every whole record of an MCAP file, up to where it ends or is damaged.

    The ``mcap`` library's stream reader reads the records (chunks opened, compressed or
    not, their CRCs checked); a record cut short or damaged ends the recovery there, and
    what came before it is kept. ``path`` must be a regular file of at most ``max_bytes``.
    """
    with open_regular(path, "an MCAP storage file", max_bytes) as (stream, size):
        return _mcap_records(path, stream, size)


def _mcap_records(path: Path, stream: IO[bytes], size: int) -> _Found:
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    topics: dict[str, tuple[str, list[Qos]]] = {}
    messages: list[BagMessage] = []
    damage = ""
    try:
        reader = StreamReader(stream, validate_crcs=True, record_size_limit=size)
        for record in reader.records:
            if isinstance(record, McapSchema):
                schemas[record.id] = record.name
            elif isinstance(record, McapChannel):
                msgtype = schemas[record.schema_id]
                channels[record.id] = (record.topic, msgtype)
                where = f"{path}: channel {record.topic}: offered_qos_profiles"
                topics[record.topic] = (
                    msgtype,
                    parse_offered_qos(record.metadata.get(QOS_KEY), where),
                )
            elif isinstance(record, McapMessage):
                on, msgtype = channels[record.channel_id]
                messages.append(BagMessage(on, msgtype, record.log_time, bytes(record.data)))
    except EndOfFile:
        pass  # the record the recorder was writing when it stopped
    except BagError as exc:  # a channel's QoS profiles
        damage = str(exc)
    except InvalidMagic:
        raise BagError(f"{path}: not an MCAP file") from None
    except UnsupportedCompressionError as exc:
        raise BagError(f"{path}: {exception_line(exc)}") from None
    except Exception as exc:
        damage = f"{type(exc).__name__}: {exception_line(exc)}"
    if damage:
        if not messages:
            raise BagError(f"{path}: damaged MCAP records, nothing recoverable ({damage})")
        log.warning("%s: damaged after %d messages (%s): kept those", path, len(messages), damage)
    return topics, messages


def _recover_sqlite3(path: Path, max_bytes: int) -> _Found:
    """The committed rows of a sqlite3 storage file (read from a copy; the input is untouched).

    The file and its journal files must be regular files of at most ``max_bytes`` in all,
    and the temporary folder must have room for the copy.
    """
    with tempfile.TemporaryDirectory() as tmp:
        # a copy with its journal: opening it rolls back the transaction left open
        left = max_bytes
        for extra in ("", "-journal", "-wal", "-shm"):
            side = path.with_name(path.name + extra)
            if extra and not side.exists():
                continue
            left -= _copy_regular(side, Path(tmp) / side.name, left)
        db = sqlite3.connect(Path(tmp) / path.name)
        try:
            return _sqlite3_rows(path, db)
        except (sqlite3.Error, KeyError) as exc:
            raise BagError(f"{path}: damaged sqlite3 file: {exception_line(exc)}") from exc
        finally:
            db.close()


def _copy_regular(src: Path, dst: Path, limit: int) -> int:
    """Copy the regular file ``src`` (at most ``limit`` bytes) to ``dst``; the bytes copied."""
    what = "a sqlite3 storage file" if src.suffix == ".db3" else "a sqlite3 journal file"
    with open_regular(src, what, limit) as (stream, size):
        free = shutil.disk_usage(dst.parent).free
        if size > free:
            raise BagError(f"{src}: {size} bytes to copy, {dst.parent} has {free} free")
        copied = 0
        try:
            with dst.open("wb") as out:
                while chunk := stream.read(2**20):
                    copied += len(chunk)
                    if copied > limit:  # the file grew since it was opened
                        raise BagError(f"{src}: {what} of more than {limit} bytes")
                    out.write(chunk)
        except OSError as exc:
            why = exc.strerror or exc
            raise BagError(f"{src}: cannot copy it to {dst.parent}: {why}") from None
    return copied


def _sqlite3_rows(path: Path, db: sqlite3.Connection) -> _Found:
    """The topics and messages of a sqlite3 storage file, each field's type checked."""
    ids = {}
    topics: dict[str, tuple[str, list[Qos]]] = {}
    rows = db.execute("SELECT id, name, type, offered_qos_profiles FROM topics")
    for tid, name, msgtype, qos in rows.fetchall():
        if not isinstance(name, str) or not isinstance(msgtype, str):
            raise BagError(f"{path}: topics row {tid}: expected text name and type")
        ids[tid] = (name, msgtype)
        topics[name] = (
            msgtype,
            parse_offered_qos(qos, f"{path}: topic {name}: offered_qos_profiles"),
        )
    messages = []
    query = "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id"
    for tid, stamp, data in db.execute(query):
        if not isinstance(stamp, int) or not isinstance(data, bytes):
            raise BagError(f"{path}: messages row of topic {tid}: expected integer time, blob data")
        messages.append(BagMessage(*ids[tid], stamp, data))
    return topics, messages


def recover_bag(src: Path | str, dst: Path | str, *, max_bytes: int = MAX_STORAGE_BYTES) -> Bag:
    """Make a finished bag at ``dst`` of what an unfinished one at ``src`` holds.

    A recorder killed without closing (SIGKILL, a crash, power loss) leaves its storage
    file with every flushed message but no index and no ``metadata.yaml``. This reads
    the file record by record (MCAP: whole records up to where it ends, chunks opened;
    sqlite3: the committed rows, from a copy) and writes a new bag of the same storage.
    The storage file (and a sqlite3 journal) must be a regular file, ``max_bytes`` at
    most; ``src`` is never written.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise BagError(f"{src}: no such bag folder")
    files = [f for f in sorted(src.glob("*.mcap")) if f.name != SCENE_FILE] or sorted(
        src.glob("*.db3")
    )
    if len(files) != 1:
        raise BagError(f"{src}: expected one .mcap or .db3 storage file, found {len(files)}")
    storage = "mcap" if files[0].suffix == ".mcap" else "sqlite3"
    reader = _recover_mcap if storage == "mcap" else _recover_sqlite3
    found, messages = reader(files[0], max_bytes)
    if not messages:
        raise BagError(f"{files[0]}: no message could be recovered")
    if dst.exists():
        raise BagError(f"{dst}: exists already (give another DST)")
    # written beside ``dst`` and renamed into place: a full disk leaves no partial bag
    try:
        scratch = Path(tempfile.mkdtemp(prefix=".recover-", dir=dst.parent))
    except OSError as exc:
        raise BagError(f"{dst.parent}: cannot write there: {exc.strerror or exc}") from None
    try:
        writer = BagWriter(scratch / dst.name, storage)
        kept = set()
        for topic, (msgtype, qos) in found.items():
            try:
                writer.add_topic(topic, msgtype, qos)
                kept.add(topic)
            except BagError as exc:  # a damaged type name
                log.warning("%s: %s: its messages are left out", files[0], exc)
        messages = [m for m in messages if m.topic in kept]
        if not messages:
            raise BagError(f"{files[0]}: no message of a known type could be recovered")
        for m in messages:
            writer.write(m.topic, m.data, m.timestamp)
        writer.close()
        (scratch / dst.name).rename(dst)
    except (OSError, sqlite3.Error) as exc:
        why = getattr(exc, "strerror", None) or exception_line(exc)
        raise BagError(f"{dst}: cannot write the recovered bag: {why}") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    log.info("recovered %d messages from %s into %s", len(messages), src, dst)
    return read_bag(dst, max_bytes=sys.maxsize)  # written here, whatever its size


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``recover_bag``."""
    parser.add_argument("src", help="the unfinished bag's folder")
    parser.add_argument("dst", nargs="?", help="the new bag's folder (default: SRC-recovered)")
    parser.add_argument(
        "--max-mb",
        type=int,
        default=MAX_STORAGE_BYTES // 2**20,
        help="largest storage file recovered, in MB (default %(default)s)",
    )


def run(args: argparse.Namespace) -> int:
    """Recover the bag; exit 0, or 2 with one line (a :class:`BagError`)."""
    dst = args.dst  # SRC-recovered unless given (FILES)
    if not 0 < args.max_mb <= 2**40:
        raise BagError(f"--max-mb: expected a positive number of MB, got {args.max_mb}")
    bag = recover_bag(args.src, dst, max_bytes=args.max_mb * 2**20)
    print(
        f"recover_bag: {len(bag.messages)} messages on {len(bag.topics)} topics -> {one_line(dst)}"
    )
    return exit_status.OK


PROGRAM = Program(
    "recover_bag",
    "A finished bag of what a killed recorder left.",
    add_arguments,
    run,
    input_errors=(BagError,),
    files=FILES,
)


def main(argv: Sequence[str] | None = None) -> int:
    """``recover_bag SRC [DST]``: a finished bag of what a killed recorder left; exit 0 or 2."""
    return run_program(PROGRAM, argv)


if __name__ == "__main__":
    sys.exit(main())
