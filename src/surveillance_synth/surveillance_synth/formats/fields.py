"""The fields of a YAML document with their positions: what every mistake is reported at.

:class:`YamlSource` holds a document composed strictly
(:func:`~surveillance_synth.formats.files.strict_yaml.compose_yaml`) and makes the
one-line :class:`~surveillance_synth.formats.world.WorldError` naming
``file:line:column``; the functions read one field each (an integer, text, a flag, a
side's moves, the sensor's range). World files and Nav2 overlays read their fields here.
:class:`TextRows` are rows of characters (a map, a partition) given as one string in any
of YAML's scalar styles, or a list of strings, with the line and column each character
was written at.
"""

from __future__ import annotations

import bisect
import math
import re
from dataclasses import dataclass, field
from typing import Any, TypeVar

import yaml

from surveillance_synth.formats.errors import shown
from surveillance_synth.formats.files.strict_yaml import character_offsets, compose_yaml
from surveillance_synth.formats.world import MAX_COORDINATE, Side, WorldError
from surveillance_synth.model.misses import MAX_MISSES

NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
PREDICATE = re.compile(r"p_?[0-9]+\Z")
#: The fields of ``agent`` and ``target`` in a world file and in an overlay.
SIDE_FIELDS = {"speed", "may_stay", "start"}
Default = TypeVar("Default", str, None)
#: A mapping's fields by name, as (key node, value node).
Fields = dict[str, tuple[yaml.Node, yaml.Node]]
#: The tags of scalars whose text is read as written: YAML's own scalar types, not
#: ``!!binary`` (bytes) or an application's tag.
TEXT_TAGS = frozenset(
    f"tag:yaml.org,2002:{name}" for name in ("str", "int", "float", "bool", "null", "timestamp")
)
#: Where YAML starts a new line (its marks count lines so): after these, or a lone CR.
_LINE_END = re.compile("\r(?!\n)|[\n\x85\u2028\u2029]")


class YamlSource:
    """Values of a YAML document with the position of every node."""

    def __init__(self, text: str, path: str) -> None:
        self.path = path
        self.text = text
        self.root = compose_yaml(text, path, WorldError)
        self._line_starts: list[int] | None = None

    def position(self, offset: int) -> tuple[int, int]:
        """The (line, column), counted from 0 as YAML's marks are, of a character offset."""
        if self._line_starts is None:
            self._line_starts = [0, *(m.end() for m in _LINE_END.finditer(self.text))]
        line = bisect.bisect_right(self._line_starts, offset) - 1
        return line, offset - self._line_starts[line]

    def text_of(self, node: yaml.Node, what: str) -> str:
        """A scalar's text as YAML gives it (any style); a ``!!binary`` or other tag refused."""
        if not isinstance(node, yaml.ScalarNode):
            kind = "list" if isinstance(node, yaml.SequenceNode) else "mapping"
            raise self.fail(node, f"{what}: expected text, got a {kind}")
        if node.tag not in TEXT_TAGS:
            raise self.fail(node, f"{what}: expected text, got a {short_tag(node.tag)} value")
        return str(node.value)

    def rows(self, node: yaml.Node | None, what: str) -> TextRows:
        """Rows of characters: one string split at its line breaks, or a list of strings.

        The string may be written in any scalar style (a block literal or folded, quoted,
        plain, JSON); final line breaks end the last row.
        """
        if node is None:
            raise self.fail(None, f"{what}: missing field")
        if isinstance(node, yaml.ScalarNode):
            rows = TextRows(self)
            first = 0
            for text in self.text_of(node, what).rstrip("\n").split("\n"):
                rows.add(text, node, first)
                first += len(text) + 1
            return rows
        if isinstance(node, yaml.SequenceNode):
            rows = TextRows(self)
            for item in node.value:
                if not isinstance(item, yaml.ScalarNode):
                    raise self.fail(item, f"{what}: expected a string per row")
                rows.add(self.text_of(item, what), item, 0)
            return rows
        raise self.fail(node, f"{what}: expected a block of rows or a list of strings")

    def fail(
        self, node: yaml.Node | None, msg: str, line: int | None = None, col: int | None = None
    ) -> WorldError:
        """The error to raise: ``msg`` at ``node``'s line and column (or the ones given)."""
        if line is None:
            line = node.start_mark.line if node is not None else 0
            col = node.start_mark.column if node is not None else 0
        return WorldError(f"{self.path}:{line + 1}:{(col or 0) + 1}: {msg}")

    def mapping(self, node: yaml.Node | None, what: str) -> Fields:
        """The fields of a mapping node by name, as (key node, value node)."""
        if not isinstance(node, yaml.MappingNode):
            raise self.fail(node, f"{what}: expected a mapping")
        out: Fields = {}
        for key, value in node.value:
            if not isinstance(key, yaml.ScalarNode):
                raise self.fail(key, f"{what}: expected names as keys, got a {key.id}")
            out[str(key.value)] = (key, value)
        return out

    def scalar(self, node: yaml.Node) -> Any:
        """The value of ``node`` by YAML's safe constructor (no re-parsing of the node)."""
        if node is None:
            return None
        try:
            return yaml.constructor.SafeConstructor().construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise self.fail(node, f"not a plain YAML value ({problem})") from None
        except Exception:  # the safe constructor's own bugs: !!int "", !!bool x
            raise self.fail(
                node, f"not a plain YAML value ({node.tag} {shown(node.value)})"
            ) from None


@dataclass
class TextRows:
    """Rows of characters read from YAML, and where each character was written.

    A position is found only when an error names it
    (:func:`~surveillance_synth.formats.files.strict_yaml.character_offsets`); should a
    scalar's text not give its characters one by one, the scalar's start stands for them.
    """

    src: YamlSource
    texts: list[str] = field(default_factory=list)
    #: Each row's scalar and the index in its value of the row's first character.
    origins: list[tuple[yaml.ScalarNode, int]] = field(default_factory=list)
    _offsets: dict[int, list[int] | None] = field(default_factory=dict)

    def add(self, text: str, node: yaml.ScalarNode, first: int) -> None:
        """Append the row ``text``, written from character ``first`` of ``node``'s value."""
        self.texts.append(text)
        self.origins.append((node, first))

    def at(self, row: int, index: int) -> tuple[int, int]:
        """The (line, column) of character ``index`` of ``row`` (one past the end: its end)."""
        node, first = self.origins[row]
        if id(node) not in self._offsets:
            self._offsets[id(node)] = character_offsets(self.src.text, node)
        offsets = self._offsets[id(node)]
        if offsets is None:
            return node.start_mark.line, node.start_mark.column
        return self.src.position(offsets[min(first + index, len(offsets) - 1)])


def short_tag(tag: str) -> str:
    """A YAML tag as it is written: ``!!binary`` for ``tag:yaml.org,2002:binary``."""
    return shown(tag.replace("tag:yaml.org,2002:", "!!", 1))


def field_node(fields: Fields, key: str) -> yaml.Node | None:
    """The value node of ``key`` in ``fields``, None when absent."""
    return fields[key][1] if key in fields else None


def check_keys(src: YamlSource, fields: Fields, allowed: set[str], what: str) -> None:
    """Refuse a field not in ``allowed`` (one line naming it and the ones expected)."""
    for name, (key, _) in fields.items():
        if name not in allowed:
            raise src.fail(
                key,
                f"{what}: unknown field {shown(name)} "
                f"(expected one of {', '.join(sorted(allowed))})",
            )


def check_format(src: YamlSource, top: Fields, expected: str) -> None:
    """Refuse a document whose ``format`` field is not ``expected``."""
    node = field_node(top, "format")
    if node is None or src.scalar(node) != expected:
        raise src.fail(node, f"format: expected {expected!r}")


def int_field(src: YamlSource, node: yaml.Node | None, what: str, default: int, low: int) -> int:
    """An integer field ``>= low``; ``default`` when absent."""
    if node is None:
        return default
    value = src.scalar(node)
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise src.fail(node, f"{what}: expected an integer >= {low}, got {shown(value)}")
    return value


def text_field(src: YamlSource, node: yaml.Node, what: str) -> str:
    """A text field: a string, number or boolean scalar; empty (null) is a mistake.

    A value of another type (``!!binary`` bytes, a ``!!set``) is refused, not printed.
    """
    value = src.scalar(node)
    if value is None:
        got = "an empty value"
    elif isinstance(value, list | dict):
        got = f"a {type(value).__name__}"
    elif node.tag not in TEXT_TAGS:
        got = f"a {short_tag(node.tag)} value"
    else:
        return str(value)
    raise src.fail(node, f"{what}: expected text, got {got}")


def optional_text(src: YamlSource, top: Fields, key: str, default: Default) -> str | Default:
    """The text field ``key`` of ``top``, ``default`` when absent."""
    node = field_node(top, key)
    return text_field(src, node, key) if node is not None else default


def bool_field(src: YamlSource, node: yaml.Node | None, what: str, default: bool) -> bool:
    """A true/false field; ``default`` when absent."""
    if node is None:
        return default
    value = src.scalar(node)
    if not isinstance(value, bool):
        raise src.fail(node, f"{what}: expected true or false, got {shown(value)}")
    return value


def is_label_name(name: object) -> bool:
    """Whether ``name`` may name a label: a NAME not shaped like a predicate ``p<K>``."""
    return isinstance(name, str) and bool(NAME.match(name)) and not PREDICATE.match(name)


def side_moves(src: YamlSource, fields: Fields, side: str, start: int) -> Side:
    """The :class:`Side` starting at ``start`` with the ``speed`` and ``may_stay`` of ``fields``."""
    return Side(
        start=start,
        speed=int_field(src, field_node(fields, "speed"), f"{side}.speed", 1, 1),
        may_stay=bool_field(src, field_node(fields, "may_stay"), f"{side}.may_stay", False),
    )


def is_number(value: Any) -> bool:
    """Whether ``value`` is a finite int or float (not a bool, not an int beyond a float)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer of hundreds of digits
        return False


def is_coordinates(value: Any, n: int) -> bool:
    """Whether ``value`` is a list of ``n`` finite numbers of at most :data:`MAX_COORDINATE`."""
    return (
        isinstance(value, list)
        and len(value) == n
        and all(is_number(v) and abs(v) <= MAX_COORDINATE for v in value)
    )


def sensor_range_field(
    src: YamlSource,
    node: yaml.Node | None,
    diagonal: float,
    unit: str,
    cell: float = 1.0,
) -> float | None:
    """``sensor: {range}`` in cells (``range / cell``), given in ``unit``.

    None (unlimited) when absent, null, or beyond the map's ``diagonal`` in cells
    (``.inf`` included).
    """
    if node is None:
        return None
    sensor = src.mapping(node, "sensor")
    check_keys(src, sensor, {"range", "misses"}, "sensor")
    range_node = field_node(sensor, "range")
    reach = src.scalar(range_node) if range_node is not None else None
    if reach is None:
        return None
    if not isinstance(reach, int | float) or isinstance(reach, bool) or not reach > 0:
        raise src.fail(range_node, f"sensor.range: expected {unit} > 0 or null, got {shown(reach)}")
    if reach >= diagonal * cell:  # compared before dividing: an integer may exceed a float
        return None
    in_cells = float(reach / cell)
    if not in_cells > 0:
        raise src.fail(range_node, f"sensor.range: {shown(reach)} {unit} is too small")
    return in_cells


def sensor_misses_field(src: YamlSource, node: yaml.Node | None) -> int:
    """``sensor: {misses}``: how many consecutive detections the detector may miss.

    An integer from 0 (the default: it never misses) to
    :data:`~surveillance_synth.model.misses.MAX_MISSES`; the game then has ``m + 1``
    copies of each target location (CONTRACT §1's ``target.cells``).
    """
    if node is None:
        return 0
    sensor = src.mapping(node, "sensor")
    misses_node = field_node(sensor, "misses")
    if misses_node is None:
        return 0
    value = src.scalar(misses_node)
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_MISSES:
        raise src.fail(
            misses_node, f"sensor.misses: expected an integer 0 to {MAX_MISSES}, got {shown(value)}"
        )
    return value
