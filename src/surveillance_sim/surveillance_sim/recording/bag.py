"""Runs as rosbag2 bags: written as messages arrive, read back with checks.

A bag is a folder with ``metadata.yaml`` (version 9) and one storage file, MCAP (the
default, ``ros2`` profile) or sqlite3, of CDR messages, as Jazzy's ``ros2 bag record``
writes it. Writing and reading go through the ``rosbags`` library, so this module needs
no rclpy: the recorder node feeds it the CDR bytes it receives, the report and the player
read bags with it.

:class:`BagWriter` keeps timestamps strictly increasing (the order messages arrived is the
order every reader gives back) and :meth:`BagWriter.flush` puts everything received so far
into the storage file. :func:`read_bag` rejects what is not a complete bag (no folder, no
or broken ``metadata.yaml``, a storage file cut short or overwritten, counts that disagree
with the metadata) with one :class:`BagError` line.

A bag comes from outside: ``metadata.yaml`` is read through
:mod:`surveillance_synth.formats.files` (at most :data:`MAX_METADATA_BYTES`, YAML without
aliases, nesting and nodes bounded) before rosbags reads it, and every storage file (and
sqlite3 journal) must be a regular file of at most ``max_bytes`` (a FIFO, a device or a
link to one is refused before it is opened, so nothing waits on it or reads it forever).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sqlite3
import stat
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import IO, Any

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from surveillance_synth.formats.errors import InputError, exception_line
from surveillance_synth.formats.files.reading import read_text
from surveillance_synth.formats.files.strict_yaml import load_yaml

log = logging.getLogger(__name__)

#: Storage plugins by the names ``ros2 bag record -s`` takes.
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}

#: The largest QoS duration rosbag2 writes ("infinite").
INFINITE = QosTime(sec=2**31 - 1, nsec=2**32 - 1)

#: Largest ``metadata.yaml`` read (bytes). YAML is parsed in pure Python, about 1 MB a
#: second, and rosbags parses it once more; a bag of 500 topics needs about 600 kB.
MAX_METADATA_BYTES = 2 * 2**20
#: Largest ``offered_qos_profiles`` text of one topic (bytes; one publisher's is 500).
MAX_QOS_BYTES = 64 * 2**10
#: Largest storage file :func:`read_bag` reads and :func:`recover_bag` recovers (bytes).
MAX_STORAGE_BYTES = 4 * 2**30
#: The Foxglove scene a recorder writes beside the storage file with ``foxglove:=true``
#: (an MCAP of Foxglove's schemas, not a storage file: ``metadata.yaml`` does not name it).
SCENE_FILE = "foxglove.mcap"
#: Where rosbag2 keeps a topic's QoS profiles in an MCAP channel's metadata.
QOS_KEY = "offered_qos_profiles"


class BagError(Exception):
    """A bag that cannot be written or read; the message is one line naming the bag."""


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a socket" if stat.S_ISSOCK(mode) else "not a regular file"


def _check_regular(info: os.stat_result, path: Path, what: str, limit: int) -> None:
    """Refuse ``path`` unless ``info`` is a regular file of at most ``limit`` bytes."""
    if not stat.S_ISREG(info.st_mode):
        raise BagError(f"{path}: expected {what} (a regular file), this is {_kind(info.st_mode)}")
    if info.st_size > limit:
        raise BagError(f"{path}: {what} of {info.st_size} bytes, at most {limit}")


def stat_regular(path: Path, what: str, limit: int) -> os.stat_result:
    """``path``'s status (links followed), refused unless a regular file within ``limit``."""
    try:
        info = path.stat()
    except ValueError:  # a NUL in the name
        raise BagError(f"{path!r}: cannot read {what}: a NUL character in the name") from None
    except OSError as exc:
        raise BagError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    _check_regular(info, path, what, limit)
    return info


@contextlib.contextmanager
def open_regular(path: Path, what: str, limit: int) -> Iterator[tuple[IO[bytes], int]]:
    """``path`` open for reading, and its size; refused unless a regular file within ``limit``.

    Opened without waiting (``O_NONBLOCK``: a FIFO does not block the open) and checked on
    the open file, so a path swapped after a check is still refused.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise BagError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        _check_regular(info, path, what, limit)
        os.set_blocking(fd, True)
        stream = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with stream:
        yield stream, info.st_size


def parse_offered_qos(raw: Any, where: str) -> list[Qos]:
    """``offered_qos_profiles`` as rosbag2 stores it (YAML text, or a list), read bounded."""
    if raw is None or raw in ("", []):
        return []
    items = raw
    if isinstance(raw, str):
        if len(raw) > MAX_QOS_BYTES:
            raise BagError(f"{where}: {len(raw)} characters, at most {MAX_QOS_BYTES}")
        try:
            items = load_yaml(raw, where)
        except InputError as exc:
            raise BagError(str(exc)) from None
    if not isinstance(items, list) or not all(isinstance(item, dict) for item in items):
        raise BagError(f"{where}: expected a list of QoS profiles (mappings)")
    try:
        return parse_qos(items)
    except Exception as exc:  # rosbags indexes the profiles unchecked
        raise BagError(
            f"{where}: not a QoS profile: {type(exc).__name__}: {exception_line(exc)}"
        ) from None


def typestore() -> Typestore:
    """The message definitions of ROS 2 Jazzy (CDR layouts and RIHS01 type hashes)."""
    return _TYPESTORE


_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def qos_time(nanoseconds: int) -> QosTime:
    """A QoS duration in rosbag2's ``sec``/``nsec`` form; huge values mean infinite."""
    sec, nsec = divmod(max(0, nanoseconds), 10**9)
    return INFINITE if sec >= INFINITE.sec else QosTime(sec=sec, nsec=nsec)


def make_qos(
    *,
    reliable: bool,
    transient_local: bool,
    depth: int,
    history: int = 1,
    deadline_ns: int = 2**63 - 1,
    lifespan_ns: int = 2**63 - 1,
    lease_ns: int = 2**63 - 1,
    liveliness: int = 1,
) -> Qos:
    """A publisher's offered QoS profile as rosbag2 records it in ``metadata.yaml``.

    ``history`` and ``liveliness`` take the rmw enum values (history 1 keep-last, 2
    keep-all, anything else unknown, as discovery reports it).
    """
    return Qos(
        history=QosHistory(history) if history in (0, 1, 2) else QosHistory.UNKNOWN,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=qos_time(deadline_ns),
        lifespan=qos_time(lifespan_ns),
        liveliness=QosLiveliness(liveliness)
        if liveliness in (1, 2, 3)
        else QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=qos_time(lease_ns),
        avoid_ros_namespace_conventions=False,
    )


class BagWriter:
    """A rosbag2 bag being recorded: topics added as they appear, messages as they arrive."""

    def __init__(self, path: Path | str, storage: str = "mcap") -> None:
        if storage not in STORAGES:
            raise BagError(f"storage: expected one of {', '.join(STORAGES)}, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: exists already; a bag is never overwritten")
        if not self.path.parent.is_dir():
            raise BagError(f"{self.path}: the folder {self.path.parent} does not exist")
        self.storage = storage
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"{self.path}: cannot create the bag: {exc}") from exc
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._last_ns = 0
        self._unflushed = 0
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos]) -> None:
        """Declare ``topic`` of type ``msgtype`` (``pkg/msg/Name``) with its publishers' QoS."""
        if topic in self._connections:
            return
        try:
            conn = self._writer.add_connection(
                topic, msgtype, typestore=_TYPESTORE, offered_qos_profiles=list(offered_qos)
            )
        except Exception as exc:  # rosbags raises several kinds for unknown types
            raise BagError(f"{topic}: cannot record type {msgtype!r}: {exc}") from exc
        self._connections[topic] = conn
        self.counts[topic] = 0

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` was declared."""
        return topic in self._connections

    def write(self, topic: str, data: bytes | memoryview, timestamp_ns: int) -> int:
        """Append one CDR message; returns the timestamp used (strictly after the last)."""
        stamp = max(timestamp_ns, self._last_ns + 1)
        self._writer.write(self._connections[topic], stamp, bytes(data))
        self._last_ns = stamp
        self.counts[topic] += 1
        self._unflushed += 1
        return stamp

    def flush(self) -> None:
        """Put every message written so far into the storage file on disk.

        The MCAP writer keeps the open chunk in memory and the sqlite3 writer one
        transaction until the bag is closed; this ends the chunk or commits, so a
        recorder that dies without closing leaves its messages in the file.
        """
        if self._unflushed == 0 or self.closed:
            return
        store = self._writer.storage
        if isinstance(store, McapWriter):
            if store.chunk.bio.tell():
                store.close_chunk()
            store.bio.flush()
        elif isinstance(store, Sqlite3Writer):
            store.conn.commit()
        self._unflushed = 0

    def close(self) -> None:
        """Finish the bag: the storage file's index and ``metadata.yaml``."""
        if self.closed:
            return
        self.closed = True
        self._writer.close()
        log.info("bag %s closed: %d messages", self.path, sum(self.counts.values()))


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag as ``metadata.yaml`` describes it."""

    name: str
    msgtype: str
    count: int
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, receive time (ns since the epoch), CDR bytes."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes

    def decode(self) -> Any:
        """The message as a ``rosbags`` object with the ROS field names."""
        return _TYPESTORE.deserialize_cdr(self.data, self.msgtype)


@dataclass
class Bag:
    """A bag read completely: its topics and its messages in timestamp order."""

    path: Path
    storage: str
    topics: dict[str, BagTopic]
    messages: list[BagMessage] = field(default_factory=list)

    def on(self, topic: str) -> list[BagMessage]:
        """The messages of ``topic``, in order."""
        return [m for m in self.messages if m.topic == topic]

    @property
    def duration_ns(self) -> int:
        """Time between the first and the last message."""
        if not self.messages:
            return 0
        return self.messages[-1].timestamp - self.messages[0].timestamp


def read_bag(
    path: Path | str,
    topics: Iterable[str] | None = None,
    *,
    max_bytes: int = MAX_STORAGE_BYTES,
) -> Bag:
    """Read the bag at ``path`` (its folder or its ``metadata.yaml``), checking it is whole.

    Only ``topics`` are kept when given. Raises :class:`BagError` for a missing or empty
    folder, a broken ``metadata.yaml``, a storage file cut short or damaged, or message
    counts that disagree with the metadata; and, before rosbags opens anything, for a
    ``metadata.yaml`` beyond :data:`MAX_METADATA_BYTES` or its bounds on YAML, or a storage
    file it names that is not a regular file of at most ``max_bytes``.
    """
    p = Path(path)
    if p.name == "metadata.yaml":
        p = p.parent
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if not p.is_dir():
        raise BagError(f"{p}: a rosbag2 bag is a folder with metadata.yaml, this is a file")
    if not (p / "metadata.yaml").exists():
        listing = sorted(x.name for x in p.iterdir())
        what = "empty folder" if not listing else f"it holds {', '.join(listing[:4])}"
        hint = "; was the recorder killed? recover_bag makes a bag of it" if listing else ""
        raise BagError(f"{p}: not a finished bag: no metadata.yaml ({what}){hint}")
    _check_metadata(p / "metadata.yaml", max_bytes)
    wanted = None if topics is None else set(topics)
    storage = "mcap" if any(f.name != SCENE_FILE for f in p.glob("*.mcap")) else "sqlite3"
    try:
        with Reader(p) as reader:
            infos: dict[str, BagTopic] = {}
            for conn in reader.connections:
                ext: Any = conn.ext
                infos[conn.topic] = BagTopic(
                    conn.topic,
                    conn.msgtype,
                    conn.msgcount,
                    tuple(ext.offered_qos_profiles),
                )
            chosen = [c for c in reader.connections if wanted is None or c.topic in wanted]
            # (rosbags reads every connection when given none)
            messages = [
                BagMessage(conn.topic, conn.msgtype, stamp, bytes(raw))
                for conn, stamp, raw in (reader.messages(connections=chosen) if chosen else ())
            ]
    except BagError:
        raise
    except ReaderError as exc:
        raise BagError(f"{p}: not a readable rosbag2 bag: {exception_line(exc)}") from exc
    except (sqlite3.Error, OSError, EOFError, ValueError, KeyError, IndexError) as exc:
        raise BagError(f"{p}: damaged storage file: {exception_line(exc)}") from exc
    except Exception as exc:  # the storage readers raise struct/yaml errors on damage
        raise BagError(f"{p}: damaged bag: {type(exc).__name__}: {exception_line(exc)}") from exc
    bag = Bag(p, storage, infos, messages)
    _check_counts(bag, wanted)
    return bag


def _check_metadata(meta: Path, max_bytes: int) -> None:
    """Refuse a ``metadata.yaml`` rosbags should not read, or storage files it should not open.

    The file is read bounded and strict (:mod:`surveillance_synth.formats.files`); the
    storage files it names (as rosbags finds them: by name, in the bag's folder) must be
    regular files of at most ``max_bytes``; each topic's QoS profiles must be YAML.
    """
    stat_regular(meta, "bag metadata", MAX_METADATA_BYTES)
    try:
        data = load_yaml(read_text(meta, "bag metadata", limit=MAX_METADATA_BYTES), str(meta))
    except InputError as exc:
        raise BagError(str(exc)) from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{meta}: expected a mapping 'rosbag2_bagfile_information'")
    names = info.get("relative_file_paths")
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise BagError(f"{meta}: relative_file_paths: expected a list of file names")
    for name in names:
        stat_regular(meta.parent / PurePath(name).name, "a storage file", max_bytes)
    entries = info.get("topics_with_message_count")
    for k, entry in enumerate(entries if isinstance(entries, list) else []):
        topic = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if isinstance(topic, dict):
            where = f"{meta}: topics_with_message_count[{k}]: offered_qos_profiles"
            parse_offered_qos(topic.get("offered_qos_profiles"), where)


def _check_counts(bag: Bag, wanted: set[str] | None) -> None:
    got: dict[str, int] = {}
    for m in bag.messages:
        got[m.topic] = got.get(m.topic, 0) + 1
    for info in bag.topics.values():
        if wanted is not None and info.name not in wanted:
            continue
        if got.get(info.name, 0) != info.count:
            raise BagError(
                f"{bag.path}: damaged storage file: {info.name} has {got.get(info.name, 0)} "
                f"messages, metadata.yaml says {info.count}"
            )
