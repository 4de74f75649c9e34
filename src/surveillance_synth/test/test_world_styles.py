"""Worlds from any YAML emitter (issue 28, item 7): the map as YAML gives it, in any style.

A world dumped by ``yaml.safe_dump`` (block or flow style, or every scalar in one style)
or by ``json.dump`` is the same world; a mistake inside a map written in a quoted, folded
or JSON style names the line and column the character was written at; a ``!!binary``
text field is refused in one line.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib.resources import files
from pathlib import Path
from typing import Any

import pytest
import yaml

from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.files.strict_yaml import character_offsets, compose_yaml
from surveillance_synth.formats.inputs import load_any, load_world_or_map
from synth_testlib import run_cli

WORLDS = sorted(Path(str(files("surveillance_synth") / "worlds")).glob("*.yaml"))

#: Ways a program writes a world: (file suffix, writer of the plain values).
EMITTERS: dict[str, tuple[str, Callable[[Any], str]]] = {
    "safe_dump": (".yaml", yaml.safe_dump),
    "safe_dump_flow": (".yaml", lambda d: yaml.safe_dump(d, default_flow_style=True)),
    "json_dump": (".json", lambda d: json.dumps(d, indent=2)),
    "json_one_line": (".json", json.dumps),
    "json_ascii_escapes": (".json", lambda d: json.dumps(d, ensure_ascii=True)),
    "double_quoted": (".yaml", lambda d: yaml.safe_dump(d, default_style='"')),
    "single_quoted": (".yaml", lambda d: yaml.safe_dump(d, default_style="'")),
    "folded": (".yaml", lambda d: yaml.safe_dump(d, default_style=">")),
    "narrow_double_quoted": (".yaml", lambda d: yaml.safe_dump(d, default_style='"', width=20)),
}


def _game(path: Path) -> dict[str, Any]:
    """What ``export`` prints for ``path`` (the function it calls, in process)."""
    game: dict[str, Any] = load_world_or_map(path).to_game().to_json()
    return game


def test_the_installed_worlds_are_found() -> None:
    assert len(WORLDS) >= 6
    assert {"paper5x5.yaml", "case1.yaml", "team_rooms.yaml"} <= {w.name for w in WORLDS}


@pytest.mark.parametrize("emitter", list(EMITTERS))
@pytest.mark.parametrize("world", WORLDS, ids=lambda p: p.stem)
def test_a_dumped_world_exports_to_the_same_game(world: Path, emitter: str, tmp_path: Path) -> None:
    suffix, dump = EMITTERS[emitter]
    copy = tmp_path / f"{world.stem}{suffix}"  # the same stem: a world without a name
    copy.write_text(dump(yaml.safe_load(world.read_text())), encoding="utf-8")
    assert "map: |" not in copy.read_text()  # the styles under test, not the original's
    assert _game(copy) == _game(world)


def test_export_prints_the_same_game_for_a_json_world(tmp_path: Path) -> None:
    world = next(w for w in WORLDS if w.stem == "case1")
    copy = tmp_path / "case1.json"
    copy.write_text(json.dumps(yaml.safe_load(world.read_text())))
    original, dumped = run_cli("export", world), run_cli("export", copy)
    assert dumped.returncode == 0, dumped.stderr
    assert json.loads(dumped.stdout) == json.loads(original.stdout)


@pytest.mark.parametrize("emitter", ["safe_dump_flow", "json_dump", "json_one_line"])
@pytest.mark.parametrize("suffix", [".json", ".txt"])
def test_a_world_in_json_or_flow_style_is_a_world_to_every_verb(
    emitter: str, suffix: str, tmp_path: Path
) -> None:
    world = next(w for w in WORLDS if w.stem == "paper5x5")
    copy = tmp_path / f"paper5x5{suffix}"
    copy.write_text(EMITTERS[emitter][1](yaml.safe_load(world.read_text())))
    game, read = load_any(copy)  # what solve, verify and kstar load
    assert read is not None and sorted(read.partitions) == sorted(load_any(world)[1].partitions)
    assert game.to_json() == _game(world)


def test_a_game_file_is_still_a_game(tmp_path: Path) -> None:
    world = next(w for w in WORLDS if w.stem == "paper5x5")
    path = tmp_path / "paper5x5.json"
    path.write_text(json.dumps(_game(world)))
    game, read = load_any(path)
    assert read is None
    assert game.to_json() == _game(world)


@pytest.mark.parametrize("emitter", list(EMITTERS))
def test_every_character_of_a_dumped_map_is_found_where_it_was_written(emitter: str) -> None:
    world = next(w for w in WORLDS if w.stem == "case1")
    data = yaml.safe_load(world.read_text())
    data["map"] = data["map"].replace(".", "'", 1).replace(".", "\\", 1)  # quote, escape
    text = EMITTERS[emitter][1](data)
    root = compose_yaml(text, "world")
    node = next(value for key, value in root.value if key.value == "map")
    offsets = character_offsets(text, node)
    assert offsets is not None
    assert len(offsets) == len(node.value) + 1
    for ch, at in zip(node.value, offsets, strict=False):
        if not ch.isspace():
            assert text[at] == ch or (node.style == '"' and text[at] == "\\"), (ch, at)
    assert offsets == sorted(offsets)


GOOD = {
    "format": "surveillance-world/1",
    "name": "small",
    "map": "A..\n.#.\n..T\n",
    "legend": {"G": {"agent": ["goal"]}},
    "partitions": {"two": "aab\na#b\nabb\n"},
}


@pytest.mark.parametrize("emitter", list(EMITTERS))
def test_the_small_world_reads_in_every_style(emitter: str, tmp_path: Path) -> None:
    path = tmp_path / "small.yaml"
    path.write_text(EMITTERS[emitter][1](GOOD))
    world = load_world_or_map(path)
    assert (world.grid.rows, world.grid.cols, len(world.partitions["two"])) == (3, 3, 2)


def _line_col(text: str, offset: int) -> str:
    """``line:column`` (from 1) of ``offset`` in ``text``, for the expected message."""
    line = text.count("\n", 0, offset) + 1
    return f"{line}:{offset - (text.rfind(chr(10), 0, offset) + 1) + 1}"


def _refused(text: str, tmp_path: Path, suffix: str = ".yaml") -> str:
    path = tmp_path / f"world{suffix}"
    path.write_text(text)
    with pytest.raises(InputError) as caught:
        load_world_or_map(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{path}:")
    return message.removeprefix(f"{path}:")


@pytest.mark.parametrize("emitter", ["safe_dump", "safe_dump_flow", "json_dump", "folded"])
def test_an_unknown_character_is_named_at_its_line_and_column(emitter: str, tmp_path: Path) -> None:
    data = dict(GOOD, map="A..\n.#.\n.xT\n")
    text = EMITTERS[emitter][1](data)
    message = _refused(text, tmp_path)
    assert message.startswith(f"{_line_col(text, text.index('.xT') + 1)}: map: unknown character")


def test_an_escaped_character_is_named_at_its_escape(tmp_path: Path) -> None:
    text = json.dumps(dict(GOOD, map="A..\n.#.\n.\u00fcT\n"), ensure_ascii=True)
    message = _refused(text, tmp_path, ".json")
    escape = text.index("\\u00fc")
    assert message.startswith(f"{_line_col(text, escape)}: map: unknown character")


def test_a_ragged_row_is_named_where_it_ends(tmp_path: Path) -> None:
    text = yaml.safe_dump(dict(GOOD, map="A..\n.#\n..T\n"), default_style='"', width=20)
    message = _refused(text, tmp_path)
    assert message.startswith(f"{_line_col(text, text.index('.#') + 2)}: map: row 1 has 2 cells")


def test_a_partition_letter_on_an_obstacle_is_named_in_a_quoted_partition(tmp_path: Path) -> None:
    text = yaml.safe_dump(dict(GOOD, partitions={"two": "aab\naab\nabb\n"}))
    message = _refused(text, tmp_path)
    expected = _line_col(text, text.index("aab", text.index("aab") + 1) + 1)
    assert message.startswith(f"{expected}: partitions.two: 'a' on an obstacle")


def test_a_second_start_is_named_in_a_single_quoted_map(tmp_path: Path) -> None:
    text = yaml.safe_dump(dict(GOOD, map="A.T\n.#.\n..T\n"))
    message = _refused(text, tmp_path)
    assert message.startswith(f"{_line_col(text, text.index('..T') + 2)}: map: a second target")


@pytest.mark.parametrize("field", ["name", "description", "spec", "map"])
def test_binary_text_is_refused_in_one_line(field: str, tmp_path: Path) -> None:
    text = yaml.safe_dump({k: v for k, v in GOOD.items() if k != field})
    text += f"{field}: !!binary aGVsbG8=\n"
    path = tmp_path / "world.yaml"
    path.write_text(text)
    proc = run_cli("export", path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1, proc.stderr
    line = text.count("\n")
    assert f"{path}:{line}:{len(field) + 3}: {field}: expected text, got a '!!binary' value" in (
        proc.stderr
    )
