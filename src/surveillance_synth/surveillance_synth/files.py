"""The suite's files as they come from outside: read bounded and strict, written atomically.

Every file the command line (CONTRACT §5) and the nodes read goes through here: game and
strategy files (JSON, CONTRACT §1 and §4), world files (YAML), partitions and
counterexamples. A file is hostile until checked, so reading is bounded before any
parsing starts:

- size: at most :data:`MAX_FILE_BYTES` (``SURVEILLANCE_MAX_FILE_MB`` raises it);
- text: UTF-8, strictly (a UTF-16 file or a binary one is refused with the byte offset);
- JSON: integers of at most :data:`MAX_INT_DIGITS` digits, nesting bounded by the parser's
  recursion guard;
- YAML: no aliases at all (a hand-written world never needs one, and "billion laughs"
  needs them), nesting at most :data:`MAX_YAML_DEPTH` levels, no duplicate keys.

Each refusal is an :class:`~surveillance_synth.errors.InputError` (or the subclass the
caller names) with one line that names the file and what was expected. Files are
written to a temporary file in the target's folder and renamed over it, so a full disk
or a signal leaves the old file or none, never a truncated one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError

from surveillance_synth.errors import InputError

#: Largest file read (bytes); ``SURVEILLANCE_MAX_FILE_MB`` in the environment overrides it.
MAX_FILE_BYTES = 256 * 2**20
#: Most locations of a side of a game, or cells of a world's map; line of sight alone
#: costs |L|^2 bits. ``SURVEILLANCE_MAX_LOCATIONS`` in the environment overrides it.
MAX_LOCATIONS = 40_000
#: Largest world file (YAML is parsed in pure Python, about 1 MB a second).
MAX_WORLD_BYTES = 8 * 2**20
#: Digits of the longest integer a JSON file may hold (location numbers, memories, steps).
MAX_INT_DIGITS = 18
#: Deepest nesting of a YAML document (a world file needs 4 levels).
MAX_YAML_DEPTH = 32


def _setting(name: str, default: int, scale: int = 1) -> int:
    raw = os.environ.get(name, "")
    try:
        value = int(float(raw) * scale) if raw else default
    except ValueError:
        return default
    return value if value > 0 else default


def max_file_bytes() -> int:
    """The size bound in force: :data:`MAX_FILE_BYTES` or ``SURVEILLANCE_MAX_FILE_MB``."""
    return _setting("SURVEILLANCE_MAX_FILE_MB", MAX_FILE_BYTES, 2**20)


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


def read_text(
    path: Path | str,
    what: str,
    error: type[InputError] = InputError,
    *,
    limit: int | None = None,
) -> str:
    """The UTF-8 text of ``path``, refused beyond ``limit`` bytes (one-line errors).

    ``what`` names the file's role ("game file", "strategy file"); ``limit`` defaults to
    :func:`max_file_bytes`.
    """
    p = Path(path)
    head = f"{p}: "
    limit = max_file_bytes() if limit is None else min(limit, max_file_bytes())
    try:
        with p.open("rb") as stream:
            if os.fstat(stream.fileno()).st_size > limit:
                raise error(
                    f"{head}{what} is larger than {limit >> 20} MB "
                    "(SURVEILLANCE_MAX_FILE_MB raises the bound)"
                )
            data = stream.read(limit + 1)
    except OSError as exc:
        raise error(f"{head}cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"{head}{what} is larger than {limit >> 20} MB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{head}{what} is not UTF-8 text (byte {exc.start})") from None


def _bounded_int(token: str) -> int:
    digits = len(token.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _TokenError(
            f"an integer of {digits} digits ({token[:12]}...), at most {MAX_INT_DIGITS}"
        )
    return int(token)


def _no_constant(token: str) -> Any:
    raise _TokenError(f"{token} is not a JSON number")


class _TokenError(ValueError):
    """A JSON token refused by a bound (carried out of :func:`json.loads`)."""


def parse_json(text: str, where: str, error: type[InputError] = InputError) -> Any:
    """Parse JSON text strictly: bounded integers and nesting, no NaN or Infinity."""
    try:
        return json.loads(text, parse_int=_bounded_int, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise error(
            f"{where}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except _TokenError as exc:
        raise error(f"{where}: {exc}") from None
    except RecursionError:
        raise error(f"{where}: JSON nested too deeply") from None


def load_json(path: Path | str, what: str, error: type[InputError] = InputError) -> Any:
    """Read and parse a JSON file (:func:`read_text`, then :func:`parse_json`)."""
    return parse_json(read_text(path, what, error), str(path), error)


class StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases, duplicate keys or deep nesting."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        """Compose one node, refusing an alias and nesting beyond :data:`MAX_YAML_DEPTH`."""
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise ComposerError(None, None, "aliases (*name) are not allowed", event.start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                event = self.peek_event()  # type: ignore[no-untyped-call]
                raise ComposerError(
                    None, None, f"nested deeper than {MAX_YAML_DEPTH} levels", event.start_mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_mapping_node(self, anchor: Any) -> yaml.MappingNode:
        """Compose a mapping, refusing a key given twice (with its line and column)."""
        node: yaml.MappingNode = super().compose_mapping_node(anchor)
        seen: set[str] = set()
        for key, _ in node.value:
            if isinstance(key, yaml.ScalarNode):
                if key.value in seen:
                    raise ComposerError(None, None, f"duplicate key {key.value!r}", key.start_mark)
                seen.add(key.value)
        return node


def compose_yaml(text: str, where: str, error: type[InputError] = InputError) -> yaml.Node | None:
    """The node graph of one YAML document, or ``error`` naming ``where:line:column``."""
    loader = None
    try:
        loader = StrictLoader(text)
        return loader.get_single_node()
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        raise error(
            f"{where}:{line}:{col}: malformed YAML: character #x{exc.character:04x} is not allowed"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f"{mark.line + 1}:{mark.column + 1}" if mark else "1:1"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{where}:{at}: malformed YAML: {problem}") from None
    except RecursionError:
        raise error(f"{where}: YAML nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def write_atomic(path: Path | str, data: str | bytes, *, sync: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder and a rename.

    On any failure (a full disk, a signal) the temporary file is removed and ``path``
    keeps its old content, or stays absent; the OSError is raised for the caller to
    report. ``sync`` flushes the data to the disk before the rename (it survives a
    power cut too); many small files of one report may skip it.
    """
    p = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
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
