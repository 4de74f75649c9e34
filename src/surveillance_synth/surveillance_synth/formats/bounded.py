"""The suite's files as they come from outside: read bounded and strict, written atomically.

Every file the command line (CONTRACT §5) and the nodes read goes through here: game and
strategy files (JSON, CONTRACT §1 and §4), world files (YAML), partitions and
counterexamples. A file is hostile until checked, so reading is bounded before any
parsing starts:

- size: at most :data:`MAX_FILE_BYTES` (``SURVEILLANCE_MAX_FILE_MB`` raises it);
- text: UTF-8, strictly (a UTF-16 file or a binary one is refused with the byte offset);
- only regular files (a FIFO, a device, a directory is refused before it is opened);
- JSON: no NaN or Infinity, no key twice in one object, integers and nesting bounded;
- YAML: no aliases at all (a hand-written world never needs one, and "billion laughs"
  needs them), nesting at most :data:`MAX_YAML_DEPTH` levels and :data:`MAX_YAML_NODES`
  nodes, no duplicate keys.

Each refusal is an :class:`~surveillance_synth.formats.errors.InputError` (or the subclass the
caller names) with one line that names the file and what was expected. Files are
written to a temporary file in the target's folder and renamed over it, so a full disk
or a signal leaves the old file or none, never a truncated one.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import stat
import sys
from pathlib import Path
from typing import Any

from surveillance_synth.formats.errors import InputError, shown

#: Largest file read (bytes); ``SURVEILLANCE_MAX_FILE_MB`` in the environment overrides it.
MAX_FILE_BYTES = 256 * 2**20
#: Largest value any bound may be raised to (a setting beyond it is this).
MAX_SETTING = 2**40

#: Most locations of a side of a game, or cells of a world's map; line of sight alone
#: costs |L|^2 bits. ``SURVEILLANCE_MAX_LOCATIONS`` in the environment overrides it.
MAX_LOCATIONS = 40_000
#: Most work line of sight may take for a world: free cells x cells in range x path
#: length, about 10 s here (a 70x70 open map with unlimited range; 100x100 would take
#: a minute). ``SURVEILLANCE_MAX_SIGHT_WORK`` raises it.
MAX_SIGHT_WORK = 2_000_000_000
#: Largest world file (YAML is parsed in pure Python, about 1 MB a second).
MAX_WORLD_BYTES = 2 * 2**20
#: Most YAML nodes a world file may hold (a map is one; legends and partitions a few).
MAX_YAML_NODES = 20_000
#: Deepest nesting of a YAML document (a world file needs 4 levels).
MAX_YAML_DEPTH = 32


def _setting(name: str, default: int, scale: int = 1) -> int:
    """An integer bound from the environment: a positive finite number, else the default."""
    raw = os.environ.get(name, "")
    try:
        value = float(raw) * scale if raw else float(default)
    except ValueError:
        return default
    if not math.isfinite(value) or value <= 0:
        return default
    return max(1, min(int(value), MAX_SETTING))


def max_file_bytes() -> int:
    """The size bound in force: :data:`MAX_FILE_BYTES` or ``SURVEILLANCE_MAX_FILE_MB``."""
    return _setting("SURVEILLANCE_MAX_FILE_MB", MAX_FILE_BYTES, 2**20)


def max_sight_work() -> int:
    """The bound in force on line-of-sight work (:data:`MAX_SIGHT_WORK`, or the env)."""
    return _setting("SURVEILLANCE_MAX_SIGHT_WORK", MAX_SIGHT_WORK)


def max_locations() -> int:
    """The location bound in force: :data:`MAX_LOCATIONS` or ``SURVEILLANCE_MAX_LOCATIONS``."""
    return _setting("SURVEILLANCE_MAX_LOCATIONS", MAX_LOCATIONS)


def check_locations(count: int, what: str, error: type[InputError] = InputError) -> None:
    """Refuse ``count`` locations beyond :func:`max_locations` (one line naming ``what``)."""
    limit = max_locations()
    if count > limit:
        raise error(
            f"{what}: {count} locations, at most {limit} "
            "(--max-locations or SURVEILLANCE_MAX_LOCATIONS raises the bound)"
        )


#: (device, inode) of every file :func:`read_bytes` has read since :func:`forget_reads`.
_READ: set[tuple[int, int]] = set()


def read_bytes(
    path: Path | str,
    what: str,
    error: type[InputError] = InputError,
    *,
    limit: int | None = None,
) -> bytes:
    """The bytes of the regular file ``path``, refused beyond ``limit`` bytes (one-line errors).

    ``what`` names the file's role ("game file", "map image"); ``limit`` defaults to
    :func:`max_file_bytes`.
    """
    p = Path(path)
    head = f"{p}: "
    limit = max_file_bytes() if limit is None else min(limit, max_file_bytes())
    try:
        info = p.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise error(f"{head}{what} is {kind}")
        if info.st_size > limit:
            raise error(
                f"{head}{what} is larger than {_megabytes(limit)} "
                "(--max-file-mb or SURVEILLANCE_MAX_FILE_MB raises the bound)"
            )
        # O_NONBLOCK: should the path have become a FIFO since, opening does not wait
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as stream:
            opened = os.fstat(stream.fileno())
            _READ.add((opened.st_dev, opened.st_ino))
            data = stream.read(info.st_size + 1)
    except InputError:
        raise
    except ValueError:  # a NUL in the path
        raise error(f"{shown(str(p))}: cannot read {what}: a NUL character in the name") from None
    except OSError as exc:
        raise error(f"{head}cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"{head}{what} is larger than {_megabytes(limit)}")
    return data


def forget_reads() -> None:
    """Start a new command: no file counts as read yet (see :func:`refuse_input_as_output`)."""
    _READ.clear()


def refuse_input_as_output(path: Path | str, option: str) -> None:
    """Refuse to write ``path`` when it is a file this command has read (same inode).

    ``import-map MAP.yaml -o MAP.yaml`` (or ``-o`` its image) and ``solve WORLD
    --strategy-out WORLD`` would otherwise replace an input without a word. Links are
    followed, as the writer follows them.
    """
    try:
        info = Path(path).stat()
    except (OSError, ValueError):
        return  # nothing there yet (or no such name): not an input
    if (info.st_dev, info.st_ino) in _READ:
        raise InputError(
            f"{option}: {shown(str(path))} is one of this command's inputs; "
            "expected a new file or another output"
        )


def read_text(
    path: Path | str,
    what: str,
    error: type[InputError] = InputError,
    *,
    limit: int | None = None,
) -> str:
    """The UTF-8 text of ``path`` (:func:`read_bytes`), strictly decoded (one-line errors)."""
    data = read_bytes(path, what, error, limit=limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{Path(path)}: {what} is not UTF-8 text (byte {exc.start})") from None


def _megabytes(n: int) -> str:
    return f"{n / 2**20:.6g} MB"


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise _TokenError(f"duplicate key {shown(key)} in an object")
            seen.add(key)
    return out


def _no_constant(token: str) -> Any:
    raise _TokenError(f"{token} is not a JSON number")


class _TokenError(ValueError):
    """A JSON token refused by a bound (carried out of :func:`json.loads`)."""


def parse_json(text: str, where: str, error: type[InputError] = InputError) -> Any:
    """Parse JSON text strictly: no NaN or Infinity, no key twice in an object.

    Integers are bounded by Python's 4 300 digits and nesting by its recursion guard.
    """
    try:
        data = json.loads(text, parse_constant=_no_constant, object_pairs_hook=_pairs)
    except json.JSONDecodeError as exc:
        raise error(
            f"{where}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except _TokenError as exc:
        raise error(f"{where}: {exc}") from None
    except RecursionError:
        raise error(f"{where}: JSON nested too deeply") from None
    except ValueError as exc:  # Python's own bound: integers of more than 4 300 digits
        digits = re.search(r"has (\d+) digits", str(exc))
        what = f"{digits.group(1)} digits" if digits else "too many digits"
        raise error(
            f"{where}: an integer of {what}, at most {sys.get_int_max_str_digits()}"
        ) from None
    return data


def load_json(path: Path | str, what: str, error: type[InputError] = InputError) -> Any:
    """Read and parse a JSON file (:func:`read_text`, then :func:`parse_json`)."""
    return parse_json(read_text(path, what, error), str(path), error)


def compose_yaml(text: str, where: str, error: type[InputError] = InputError) -> Any:
    """The node graph of one YAML document, or ``error`` naming ``where:line:column``.

    Strict: no aliases, bounded nesting and size, no duplicate keys
    (:mod:`surveillance_synth.formats.strict_yaml`, imported on first use: PyYAML is slow
    to import and most commands read no YAML).
    """
    from surveillance_synth.formats.strict_yaml import compose  # noqa: PLC0415

    return compose(text, where, error)


def load_yaml(text: str, where: str, error: type[InputError] = InputError) -> Any:
    """The plain values of one YAML document (:func:`compose_yaml`, then the safe constructor).

    For YAML whose positions the caller does not report (a bag's ``metadata.yaml``); the
    same bounds hold: no aliases, depth and node count bounded, no key twice.
    """
    import yaml  # noqa: PLC0415 (slow to import; most commands read no YAML)

    node = compose_yaml(text, where, error)
    if node is None:
        return None
    try:
        return yaml.constructor.SafeConstructor().construct_document(node)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{where}: not a plain YAML value ({problem})") from None
    except Exception:  # the safe constructor's own bugs: !!int "", !!bool x
        raise error(f"{where}: not a plain YAML value ({shown(node.tag)})") from None


def write_atomic(path: Path | str, data: str | bytes, *, sync: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder and a rename.

    On any failure (a full disk, a signal) the temporary file is removed and ``path``
    keeps its old content, or stays absent; the OSError is raised for the caller to
    report. ``sync`` flushes the data to the disk before the rename (it survives a
    power cut too); many small files of one report may skip it.
    """
    p = Path(path)
    if not p.name:
        raise IsADirectoryError(errno.EISDIR, "not a file name", str(p))
    if p.is_symlink():
        if not p.exists():
            raise FileNotFoundError(errno.ENOENT, "a symbolic link to nothing", str(p))
        p = p.resolve()  # replace what the link points to, not the link
    if p.exists() and not p.is_file():
        raise IsADirectoryError(
            errno.EISDIR if p.is_dir() else errno.EINVAL, "not a regular file", str(p)
        )
    raw = data.encode("utf-8") if isinstance(data, str) else data
    import tempfile  # noqa: PLC0415 (only to write; most reads never do)

    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or ".")
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(raw)
            stream.flush()
            if sync:
                os.fsync(stream.fileno())
        try:
            mode = p.stat().st_mode & 0o777
        except OSError:
            mode = 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
