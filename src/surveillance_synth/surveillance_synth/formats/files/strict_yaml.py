"""Strict YAML for files from outside: PyYAML's safe loader without aliases or duplicates.

A hand-written world never needs an alias (and "billion laughs" needs them); nesting is
bounded by :data:`~surveillance_synth.formats.files.limits.MAX_YAML_DEPTH` levels and
:data:`~surveillance_synth.formats.files.limits.MAX_YAML_NODES` nodes; a key given twice
is refused with its line and column. :func:`character_offsets` finds where each character
of a string came from in the text, in any of YAML's scalar styles (PyYAML gives a
scalar's start and end only), so that a mistake inside a world's map names its line and
column however the map was written.
"""

from __future__ import annotations

import re
from typing import Any

import yaml
from yaml.composer import ComposerError

from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.files.limits import MAX_YAML_DEPTH, MAX_YAML_NODES


class StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases, duplicate keys or deep nesting."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        """Compose one node, refusing an alias and nesting beyond :data:`MAX_YAML_DEPTH`."""
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise ComposerError(None, None, "aliases (*name) are not allowed", event.start_mark)
        self._depth += 1
        self._nodes += 1
        try:
            if self._nodes > MAX_YAML_NODES:
                event = self.peek_event()  # type: ignore[no-untyped-call]
                raise ComposerError(
                    None, None, f"more than {MAX_YAML_NODES} YAML nodes", event.start_mark
                )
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


# YAML 1.1 (PyYAML) reads an exponent without a dot ("5e-2", "1e+03") as text; JSON and
# YAML 1.2 writers (and yaml-cpp, map_saver's) write such numbers: read them as floats.
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9]+(?:\.[0-9]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def compose_yaml(text: str, where: str, error: type[InputError] = InputError) -> yaml.Node | None:
    """The node graph of one YAML document, or ``error`` naming ``where:line:column``.

    Strict (:class:`StrictLoader`): no aliases, bounded nesting and size, no duplicate keys.
    """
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


def load_yaml(text: str, where: str, error: type[InputError] = InputError) -> Any:
    """The plain values of one YAML document (:func:`compose_yaml`, then the safe constructor).

    For YAML whose positions the caller does not report (a bag's ``metadata.yaml``); the
    same bounds hold: no aliases, depth and node count bounded, no key twice.
    """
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


#: YAML's line breaks, and its white space: what folding drops or turns into a space or
#: a line break.
_BREAKS = frozenset("\r\n\x85\u2028\u2029")
_BLANKS = _BREAKS | {" ", "\t"}


def character_offsets(text: str, node: yaml.ScalarNode) -> list[int] | None:
    """Where in ``text`` each character of ``node.value`` was written (character offsets).

    PyYAML marks a scalar's start and end only, but a world's map needs each cell's line
    and column in whatever style it was written: a block literal or folded, single or
    double quoted (escapes, folded line breaks), plain. The value is PyYAML's; each of
    its characters is matched in turn to the scalar's text: a character written as
    itself to itself, an escape (``\\n``, ``\\x41``) or a doubled quote to where it
    starts, and white space that folding made to the next character written (indentation
    and folded line breaks are passed over). The list ends with one more offset, the end
    of the scalar's text. None when the text does not give the value that way (the
    caller falls back to the node's start).
    """
    value: str = node.value
    start, end = node.start_mark.index, node.end_mark.index
    if node.style in ("|", ">"):  # the content starts on the line after the header
        header_end = text.find("\n", start, end)
        start = end if header_end < 0 else header_end + 1
    elif node.style in ("'", '"'):
        start, end = start + 1, end - 1
    offsets: list[int] = []
    j = start
    for ch in value:
        while j < end and ch not in _BLANKS and _dropped(text, j, node.style):
            j += 1  # indentation, a folded line break, an escaped one: not in the value
        if j >= end:
            if ch not in _BLANKS:
                return None
            offsets.append(end)  # kept final line breaks
            continue
        written, width = _written(text, j, node.style)
        if written == ch:
            offsets.append(j)
            j += width
        elif ch in _BLANKS:
            offsets.append(j)  # a space or a line break made by folding
        else:
            return None
    offsets.append(j)
    return offsets


def _dropped(text: str, j: int, style: str | None) -> bool:
    """Whether the scalar's text at ``j`` may stand for nothing (white space, ``\\`` of a break)."""
    if text[j] in _BLANKS:
        return True
    return style == '"' and text[j] == "\\" and text[j + 1 : j + 2] in _BREAKS


def _written(text: str, j: int, style: str | None) -> tuple[str | None, int]:
    """The character the scalar's text at ``j`` stands for, and how many it spans."""
    if style == '"' and text[j] == "\\":
        code = text[j + 1 : j + 2]
        if code in yaml.scanner.Scanner.ESCAPE_REPLACEMENTS:
            return yaml.scanner.Scanner.ESCAPE_REPLACEMENTS[code], 2
        digits = yaml.scanner.Scanner.ESCAPE_CODES.get(code)
        if digits is not None:
            try:
                return chr(int(text[j + 2 : j + 2 + digits], 16)), 2 + digits
            except ValueError:
                return None, 1
        return None, 1
    if style == "'" and text.startswith("''", j):
        return "'", 2
    return text[j], 1
